"""Bag format: what BagWriter produces is a rosbag2 bag that independent readers accept.

Messages are serialized by ``rosbags`` (not by our code), written with BagWriter, then read
back by rosbags.highlevel.AnyReader on the folder and by the ``mcap`` reader with the
``mcap_ros2`` decoder; truncated copies of the file are read by our reader and ``store-rig
info``.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest_bag import cdr, header, store_rig
from store_rig.bag import BagReader, BagWriter
from store_rig.bag.info import bag_info
from store_rig.bag.schema import SEPARATOR, SchemaError, msg_definition

QOS_RELIABLE = {"history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
                "deadline": {"sec": 9223372036, "nsec": 854775807},
                "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": "automatic",
                "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
                "avoid_ros_namespace_conventions": False}
QOS_LATCHED = dict(QOS_RELIABLE, durability="transient_local")
RUN_CONFIG = "run:\n  name: format_test\n  seed: 7\n"
T0 = 1_000_000_000
#: RIHS01 type hash of PlantState as rclpy reports it for a publisher (rosbags checks it)
PLANT_HASH = "RIHS01_2dce6c30626893edc26abbe6aa6104b47b49529fd5e1eb2fae8704c08e18eda1"


def _plant(i: int) -> dict:
    n = 40
    return dict(header=header(i // 20, (i % 20) * 50_000_000, "rig"), first_sample=i * n,
                sample_period=1 / 800, h=list(np.sin(np.arange(n) + i) * 1e-3),
                phi=list(np.cos(np.arange(n) + i) * 1e-2), theta0=0.01 * i)


def _write_bag(path: Path, n: int = 120, chunk_size: int = 4096, flush_every: int = 0, close: bool = True):
    """A bag with PlantState, SensorSamples and a latched String; returns (writer, expected)."""
    w = BagWriter(path, chunk_size=chunk_size, run_config=RUN_CONFIG)
    w.add_topic("/store_plant/state", "store_rig_msgs/msg/PlantState", [QOS_RELIABLE], PLANT_HASH)
    w.add_topic("/sensors/rvdt_pitch", "store_rig_msgs/msg/SensorSamples", [QOS_RELIABLE])
    w.add_topic("/note", "std_msgs/msg/String", [QOS_LATCHED])
    expected = []
    for i in range(n):
        t = T0 + i * 50_000_000
        for topic, typ, fields, dt in (
                ("/store_plant/state", "store_rig_msgs/msg/PlantState", _plant(i), 0),
                ("/sensors/rvdt_pitch", "store_rig_msgs/msg/SensorSamples",
                 dict(header=header(i, 0), first_sample=i * 40, channel="rvdt_pitch", unit="rad",
                      samples=list(np.linspace(0, 1, 40) * i), noise_std=1e-4), 1000)):
            data = cdr(typ, **fields)
            w.write(topic, data, t + dt, publish_time=t + dt - 10, sequence=i + 1)
            expected.append((topic, t + dt, data))
        if i % 50 == 0:
            data = cdr("std_msgs/msg/String", data=f"note {i}")
            w.write("/note", data, t + 2000)
            expected.append(("/note", t + 2000, data))
        if flush_every and (i + 1) % flush_every == 0:
            w.flush()
    if close:
        w.close()
    return w, expected


def test_schema_has_every_nested_definition_once():
    text = msg_definition("store_rig_msgs/msg/PlantState")
    assert text.startswith("# True state of the store model")
    assert text.count("MSG: std_msgs/Header\n") == 1
    assert text.count("MSG: builtin_interfaces/Time\n") == 1
    assert text.index("MSG: std_msgs/Header") < text.index("MSG: builtin_interfaces/Time")
    assert text.count(SEPARATOR + "\nMSG: ") == 2
    # same-package nested names without a package prefix (geometry_msgs/Pose -> Point)
    pose = msg_definition("geometry_msgs/msg/PoseStamped")
    for t in ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose",
              "geometry_msgs/Point", "geometry_msgs/Quaternion"):
        assert pose.count(f"MSG: {t}\n") == 1, t
    with pytest.raises(SchemaError, match="no_such_pkg/msg/Nothing"):
        msg_definition("no_such_pkg/msg/Nothing")


def test_stamp_of_stamped_types_read_from_cdr():
    from store_rig.bag.schema import cdr_stamp_ns, msg_text, starts_with_stamp

    for t in ("store_rig_msgs/msg/PlantState", "store_rig_msgs/msg/LcoStatus", "rosgraph_msgs/msg/Clock"):
        assert starts_with_stamp(msg_text(t)), t
    for t in ("store_rig_msgs/msg/LockstepAck", "std_msgs/msg/String"):
        assert not starts_with_stamp(msg_text(t)), t
    data = cdr("store_rig_msgs/msg/PlantState", header=header(12, 345, "x"), first_sample=9)
    assert cdr_stamp_ns(data) == 12 * 10**9 + 345


def test_bag_opens_in_rosbags_and_mcap_with_all_fields(tmp_path):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "fmt"
    _, expected = _write_bag(bag)
    by_time = sorted(expected, key=lambda e: e[1])

    # rosbags on the folder: types come from the bag's own schema text
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/store_plant/state": "store_rig_msgs/msg/PlantState",
            "/sensors/rvdt_pitch": "store_rig_msgs/msg/SensorSamples", "/note": "std_msgs/msg/String"}
        got = []
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            got.append((conn.topic, t, bytes(raw), msg))
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert [(g[0], g[1], g[2]) for g in got] == by_time
    plant = [g[3] for g in got if g[0] == "/store_plant/state"]
    assert plant[7].first_sample == 280 and plant[7].header.frame_id == "rig"
    assert plant[7].header.stamp.nanosec == 7 * 50_000_000
    np.testing.assert_array_equal(plant[7].h, np.sin(np.arange(40) + 7) * 1e-3)
    assert qos["/note"][0].durability.name == "TRANSIENT_LOCAL"
    assert qos["/store_plant/state"][0].reliability.name == "RELIABLE"

    # mcap reader + mcap_ros2 decoder on the .mcap file
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap_file = bag / "fmt_0.mcap"
    with open(mcap_file, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        assert r.get_header().profile == "ros2"
        summary = r.get_summary()
        assert summary.statistics.message_count == len(expected)
        assert len(summary.chunk_indexes) > 1
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        decoded = list(r.iter_decoded_messages(log_time_order=True))
        meta = {m.name: m.metadata for m in r.iter_metadata()}
    assert [(c.topic, m.log_time, bytes(m.data)) for _, c, m, _ in decoded] == by_time
    sensors = [d for _, c, _, d in decoded if c.topic == "/sensors/rvdt_pitch"]
    assert sensors[3].channel == "rvdt_pitch" and list(sensors[3].samples) == pytest.approx(
        list(np.linspace(0, 1, 40) * 3))
    assert meta["store_rig.run_config"]["yaml"] == RUN_CONFIG
    assert "serialized_metadata" in meta["rosbag2"]
    schema_text = next(s.data.decode() for s in summary.schemas.values()
                       if s.name == "store_rig_msgs/msg/PlantState")
    assert "MSG: std_msgs/Header" in schema_text and "MSG: builtin_interfaces/Time" in schema_text
    chan = next(c for c in summary.channels.values() if c.topic == "/store_plant/state")
    assert yaml.safe_load(chan.metadata["offered_qos_profiles"]) == [QOS_RELIABLE]
    assert chan.metadata["topic_type_hash"] == PLANT_HASH

    # chunk CRCs are written (non-zero) and verified by a CRC-checking read
    from mcap.stream_reader import StreamReader

    with open(mcap_file, "rb") as f:
        chunks = [rec for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records
                  if type(rec).__name__ == "Chunk"]
    assert chunks and all(c.uncompressed_crc != 0 for c in chunks)


def test_metadata_yaml_fields(tmp_path):
    bag = tmp_path / "meta"
    _, expected = _write_bag(bag)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["meta_0.mcap"] and (bag / "meta_0.mcap").is_file()
    times = [e[1] for e in expected]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    assert info["message_count"] == len(expected)
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/store_plant/state"]["message_count"] == 120
    assert topics["/note"]["message_count"] == 3
    md = topics["/note"]["topic_metadata"]
    assert md["type"] == "std_msgs/msg/String" and md["serialization_format"] == "cdr"
    assert md["offered_qos_profiles"] == [QOS_LATCHED]
    assert info["files"][0]["path"] == "meta_0.mcap" and info["files"][0]["message_count"] == len(expected)
    assert info["custom_data"]["store_rig.status"] == "closed"
    assert "&id" not in (bag / "metadata.yaml").read_text()     # no YAML anchors/aliases


def test_provisional_metadata_while_recording(tmp_path):
    bag = tmp_path / "live"
    w, expected = _write_bag(bag, n=40, flush_every=20, close=False)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"]["store_rig.status"] == "recording"
    assert info["message_count"] == len(expected)          # all flushed at message 40
    # the open file has no summary yet: our reader scans it and reports it as not closed
    r = BagReader(bag)
    assert r.truncated and r.message_count == len(expected)
    w.close()
    r = BagReader(bag)
    assert r.indexed and not r.truncated and r.message_count == len(expected)


@pytest.mark.parametrize("cut", ["footer", "summary", "mid_chunk", "after_two_chunks", "header_only"])
def test_truncated_file_read_to_last_complete_chunk(tmp_path, cut):
    src = tmp_path / "full"
    _, expected = _write_bag(src, n=120, chunk_size=4096)
    data = (src / "full_0.mcap").read_bytes()
    from mcap.reader import make_reader

    with open(src / "full_0.mcap", "rb") as f:
        idx = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    end_of = lambda c: c.chunk_start_offset + c.chunk_length + c.message_index_length  # noqa: E731
    cuts = {"footer": len(data) - 5, "summary": end_of(idx[-1]) + 20,
            "mid_chunk": idx[3].chunk_start_offset + idx[3].chunk_length // 2,
            "after_two_chunks": end_of(idx[1]), "header_only": idx[0].chunk_start_offset + 5}
    n_chunks = {"footer": len(idx), "summary": len(idx), "mid_chunk": 3, "after_two_chunks": 2,
                "header_only": 0}[cut]
    by_time = sorted(expected, key=lambda e: e[1])
    want = sum(1 for e in by_time if any(c.message_start_time <= e[1] <= c.message_end_time
                                         for c in idx[:n_chunks]))
    bag = tmp_path / "cut"
    bag.mkdir()
    shutil.copy(src / "metadata.yaml", bag / "metadata.yaml")
    meta = (bag / "metadata.yaml").read_text().replace("full_0.mcap", "cut_0.mcap")
    (bag / "metadata.yaml").write_text(meta)
    (bag / "cut_0.mcap").write_bytes(data[:cuts[cut]])

    r = BagReader(bag)
    assert r.truncated and not r.indexed
    assert r.truncated_at is not None and r.truncated_at <= cuts[cut]
    got = [(m.topic, m.log_time, m.data) for m in r.messages()]
    assert got == by_time[:want]
    assert r.run_config == RUN_CONFIG          # written before the first chunk
    info = bag_info(bag)
    assert info.integrity == "truncated" and info.message_count == want and info.chunks == n_chunks


def test_truncated_merge_keeps_log_time_order_across_overlapping_chunks(tmp_path):
    """Chunks whose time ranges overlap (late arrivals) still come out in log-time order."""
    bag = tmp_path / "ovl"
    w = BagWriter(bag, chunk_size=1024)
    w.add_topic("/a", "std_msgs/msg/String", [QOS_RELIABLE])
    rng = np.random.default_rng(3)
    times = [T0 + int(t) for t in (np.arange(300) * 1_000_000 + rng.integers(-30, 30, 300) * 1_000_000)]
    for i, t in enumerate(times):
        w.write("/a", cdr("std_msgs/msg/String", data=f"{i}"), t)
        if i % 37 == 36:
            w.flush()
    w.flush()
    cut = tmp_path / "ovl2"
    cut.mkdir()
    (cut / "ovl2_0.mcap").write_bytes((bag / "ovl_0.mcap").read_bytes())   # no footer: never closed
    r = BagReader(cut)
    assert r.truncated
    got = [m.log_time for m in r.messages()]
    assert got == sorted(times)
    w.close()
    assert [m.log_time for m in BagReader(bag).messages()] == sorted(times)


def test_info_cli_reports_and_errors(tmp_path):
    env = None  # inherits this environment
    bag = tmp_path / "cli"
    _, expected = _write_bag(bag, n=30)
    ok = store_rig("info", bag, env=env)
    assert ok.returncode == 0, ok.stderr
    assert "Integrity:      OK" in ok.stdout and f"Messages:       {len(expected)}" in ok.stdout
    assert "/store_plant/state" in ok.stdout and "20.00" in ok.stdout      # 20 Hz
    # truncated: exit 0 (readable) but reported; --strict makes it 1
    data = (bag / "cli_0.mcap").read_bytes()
    (bag / "cli_0.mcap").write_bytes(data[: len(data) // 2])
    tr = store_rig("info", bag, env=env)
    assert tr.returncode == 0, tr.stderr
    assert "TRUNCATED" in tr.stdout and "Truncated at:   byte" in tr.stdout
    assert store_rig("info", "--strict", bag, env=env).returncode == 1
    # not a bag: exit 2 with a message naming the path
    missing = store_rig("info", tmp_path / "nope", env=env)
    assert missing.returncode == 2 and "nope: no such file or folder" in missing.stderr
    (tmp_path / "plain").mkdir()
    assert store_rig("info", tmp_path / "plain", env=env).returncode == 2
    (tmp_path / "x.mcap").write_text("not an mcap file")
    bad = store_rig("info", tmp_path / "x.mcap", env=env)
    assert bad.returncode == 2 and "not an MCAP file" in bad.stderr
