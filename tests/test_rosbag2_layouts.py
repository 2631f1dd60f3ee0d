"""Bags in every layout rosbag2 writes (tests/rosbag2_layouts.py) are read by BagReader and
``store-rig info``, message for message as written, and agree with the independent rosbags
reader where it reads them.

Layouts: metadata.yaml versions 1-9 (integer QoS enums and QoS as YAML text before 9, paths
with the folder name before 4), split bags (5 MCAP files, channel ids differing between
files; also without metadata.yaml), chunk compression zstd/lz4/none, no chunks (rosbag2's
fastwrite preset), per-message zstd
compression, a message type installed nowhere (listed and decoded from the bag's schema,
skipped by ``play`` with its name), sqlite3 .db3 files (Foxy/Humble and Iron+ tables).
"""
from __future__ import annotations

import re

import pytest

from conftest_bag import bag_env, store_rig  # noqa: F401  (fixture)
from rosbag2_layouts import default_topics, write_bag, write_mcap
from store_rig.bag import BagError, BagReader
from store_rig.bag.info import bag_info


def _read(bag, **kw) -> list[tuple]:
    return [(m.topic, m.log_time, m.data) for m in BagReader(bag).messages(**kw)]


def _rosbags(bag) -> list[tuple]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def _info_ok(bag, messages: int) -> str:
    out = store_rig("info", bag, env=None)
    assert out.returncode == 0 and out.stderr == "", out.stderr
    assert "Integrity:      OK" in out.stdout and f"Messages:       {messages}" in out.stdout, out.stdout
    return out.stdout


@pytest.mark.parametrize("version", range(1, 10))
def test_every_metadata_version_is_read(tmp_path, version):
    bag = tmp_path / f"v{version}"
    want = write_bag(bag, version=version)
    assert _read(bag) == want
    assert _rosbags(bag) == want                       # the independent reader agrees
    info = bag_info(bag)
    assert info.metadata_version == version and info.integrity == "ok"
    by_name = {t.name: t for t in info.topics}
    assert by_name["/chatter"].count == 60 and by_name["/widget"].count == 30
    text = _info_ok(bag, len(want))
    if version < 4:        # no QoS recorded before version 4
        assert by_name["/chatter"].reliability == "?" and by_name["/chatter"].publishers == 0
        return
    # QoS from the channels (integers as YAML text before v9) as names; Foxy "infinite"
    # durations as infinite
    assert (by_name["/chatter"].reliability, by_name["/chatter"].durability) == ("reliable", "volatile")
    assert (by_name["/widget"].reliability, by_name["/widget"].durability) == ("best_effort", "transient_local")
    qos = BagReader(bag).topics["/widget"].offered_qos[0]
    assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807} and qos["liveliness"] == "automatic"
    assert re.search(r"^/widget\s+acme_msgs/msg/Widget \*\s+30\s+10\.00\s+best_effort/transient_local", text, re.M)


def test_metadata_qos_used_when_the_channels_carry_none(tmp_path):
    """A v4 bag (integer enums as YAML text in metadata.yaml) whose channels hold no QoS: the
    metadata's profiles are used (the case that ended in a TypeError)."""
    bag = tmp_path / "v4"
    topics = default_topics()
    want = write_bag(bag, topics, version=4)
    write_mcap(bag / "v4_0.mcap", topics, want, version=3)      # channels without QoS
    info = {t.name: t for t in bag_info(bag).topics}
    assert (info["/widget"].reliability, info["/widget"].durability) == ("best_effort", "transient_local")
    _info_ok(bag, 90)


def test_split_bag_of_five_files(tmp_path):
    bag = tmp_path / "split"
    want = write_bag(bag, version=8, split=5)
    assert len(list(bag.glob("*.mcap"))) == 5
    assert _read(bag) == want and _rosbags(bag) == want
    assert _read(bag, topics=["/widget"]) == [w for w in want if w[0] == "/widget"]
    r = BagReader(bag)
    assert r.message_count == len(want) and r.topics["/chatter"].count == 60
    text = _info_ok(bag, len(want))
    assert "mcap, 5 files (split bag)" in text and text.count("File:  ") == 5
    # a killed rosbag2 recorder writes no metadata.yaml: the files are taken in index order
    (bag / "metadata.yaml").unlink()
    assert _read(bag) == want
    assert "metadata.yaml:  missing" in _info_ok(bag, len(want))


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none", "unchunked"])
def test_chunk_compression(tmp_path, compression):
    bag = tmp_path / compression
    want = write_bag(bag, compression=compression)
    assert _read(bag) == want and _rosbags(bag) == want
    _info_ok(bag, len(want))


def test_per_message_compression(tmp_path):
    bag = tmp_path / "msgzstd"
    want = write_bag(bag, version=6, message_compression=True)
    assert _read(bag) == want
    assert _rosbags(bag) == want
    assert [m.msg.data for m in BagReader(bag).messages(["/chatter"], decode=True)][:2] == ["hello 0", "hello 1"]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_per_file_compression(tmp_path, storage):
    bag = tmp_path / "filezstd"
    want = write_bag(bag, version=5, split=2, storage=storage, file_compression=True)
    assert sorted(p.name for p in bag.iterdir()) == ["filezstd_0.%s.zstd" % ("mcap" if storage == "mcap" else "db3"),
                                                      "filezstd_1.%s.zstd" % ("mcap" if storage == "mcap" else "db3"),
                                                      "metadata.yaml"]
    assert _read(bag) == want and _rosbags(bag) == want
    _info_ok(bag, len(want))


def test_type_installed_nowhere_is_listed_and_decoded_from_the_bag(tmp_path):
    bag = tmp_path / "unknown"
    write_bag(bag)
    info = {t.name: t for t in bag_info(bag).topics}
    assert info["/widget"].type == "acme_msgs/msg/Widget" and not info["/widget"].installed
    assert info["/widget"].nested_types == ["acme_msgs/Part"] and info["/chatter"].installed
    w = [m.msg for m in BagReader(bag).messages(["/widget"], decode=True)]
    assert len(w) == 30 and w[0].label == "w1" and [p.id for p in w[1].parts] == [3, -3]


@pytest.mark.parametrize("version", [3, 5, 9])
def test_sqlite3_bags(tmp_path, version):
    bag = tmp_path / f"db{version}"
    want = write_bag(bag, version=version, storage="sqlite3", split=2)
    assert _read(bag) == want and _rosbags(bag) == want
    text = _info_ok(bag, len(want))
    assert "sqlite3, 2 files (split bag)" in text and "sqlite3: quick_check ok" not in text
    assert bag_info(bag).files[0].detail == "sqlite3: quick_check ok"
    r = BagReader(bag)
    assert [m.msg.data for m in r.messages(["/chatter"], decode=True)][:1] == ["hello 0"]
    if version >= 7:   # Iron+ tables carry the definitions: the unknown type decodes
        assert next(BagReader(bag).messages(["/widget"], decode=True)).msg.label == "w1"
    else:              # Humble tables do not: one clear error naming the topic
        with pytest.raises(BagError, match="topic /widget: no message definition in the bag"):
            next(BagReader(bag).messages(["/widget"], decode=True))


def test_unusable_layouts_are_one_clear_line(tmp_path):
    bag = tmp_path / "bad"
    write_bag(bag, version=5, split=2)
    (bag / "bad_1.mcap").unlink()
    out = store_rig("info", bag, env=None)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "relative_file_paths names bad_1.mcap, missing from" in out.stderr
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("storage_identifier: mcap", "storage_identifier: rosbag_v1"))
    out = store_rig("info", bag, env=None)
    assert out.returncode == 2 and "storage_identifier 'rosbag_v1' is not one of mcap, sqlite3" in out.stderr
    db = tmp_path / "x.db3"
    db.write_bytes(b"SQLite format 3\x00" + b"\x00" * 100)
    out = store_rig("info", db, env=None)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "x.db3" in out.stderr, out.stderr


def test_play_publishes_installed_types_and_names_the_others(bag_env, tmp_path):  # noqa: F811  (fixture)
    """``play --fast`` of a split bag: every /chatter message reaches a subscriber; /widget,
    whose interface is installed nowhere, is named as not replayed."""
    from conftest_bag import read_until, spawn, stop

    bag = tmp_path / "play"
    write_bag(bag, topics=default_topics(n=40), version=7, split=3)
    sub = spawn(SUBSCRIBER, bag_env, tmp_path, "sub", 40)
    try:
        read_until(sub, r"^READY", 60)
        out = store_rig("play", bag, "--fast", "--wait-subscribers", "1", env=bag_env, timeout=120)
        assert out.returncode == 0, out.stderr
        assert "acme_msgs/msg/Widget" in out.stdout + out.stderr and "/widget" in out.stdout, out.stdout
        assert re.search(r"published 40 messages on 1 topics", out.stdout), out.stdout
        got = read_until(sub, r"^GOT (\d+)", 30)
        assert int(got.group(1)) == 40
    finally:
        stop(sub)


SUBSCRIBER = r"""
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from std_msgs.msg import String
want = int(sys.argv[1])
rclpy.init()
node = Node("layout_sub")
got = []
node.create_subscription(String, "/chatter", lambda m: got.append(m.data),
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                    history=HistoryPolicy.KEEP_LAST))
print("READY", flush=True)
end = time.monotonic() + 90
while len(got) < want and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
assert got == [f"hello {i}" for i in range(len(got))], got[:5]
print("GOT", len(got), flush=True)
"""
