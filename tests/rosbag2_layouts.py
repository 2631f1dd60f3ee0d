"""Bags laid out as rosbag2 (Foxy ... Jazzy) writes them, for the reader tests.

Written with the ``mcap`` library's writer and Python's ``sqlite3`` (never with the code under
test), following rosbag2's own layouts (rosbag2_storage yaml.hpp / qos.cpp,
rosbag2_storage_mcap, rosbag2_storage_default_plugins' sqlite3 schema):

- ``metadata.yaml`` of version 1-9: the keys each version added (see
  ``store_rig.bag.layout``); before version 4 the file paths carry the folder name; versions
  4-8 store ``offered_qos_profiles`` as YAML *text* with rmw enum integers, 9 as a sequence
  with names; Foxy-era "infinite" durations ``{sec: 2147483647, nsec: 4294967295}``;
- MCAP files (profile ``ros2``, schemas ``ros2msg``, channel user data
  ``offered_qos_profiles`` in the same form as the version's metadata, none before version
  4, which had no QoS), chunk compression
  zstd, lz4 or none, split over several files with the channels registered in a different
  order per file (so channel ids differ between files, as they may in rosbag2), or
  unchunked (messages outside chunks, rosbag2's ``fastwrite`` preset);
- sqlite3 ``.db3`` files: ``topics``/``messages`` (+ ``offered_qos_profiles`` from version 4,
  + ``type_description_hash``, ``schema``, ``metadata``, ``message_definitions`` from 7).

Messages are CDR built with ``rosbags``: ``/chatter`` std_msgs/String, ``/widget`` of a type
no installation has (``acme_msgs/msg/Widget`` with a nested ``acme_msgs/Part``), defined only
by the schema text in the bag.
"""
from __future__ import annotations

import sqlite3
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer

T0 = 1_700_000_000_000_000_000          # ns, a wall-clock recording (2023)
SEPARATOR = "=" * 80
WIDGET_DEF = "float64 x\nstring label\nPart[] parts\n"
PART_DEF = "int32 id\n"
WIDGET_SCHEMA = f"{WIDGET_DEF}{SEPARATOR}\nMSG: acme_msgs/Part\n{PART_DEF}"
STRING_SCHEMA = "string data\n"
FOXY_INFINITE = {"sec": 2147483647, "nsec": 4294967295}
COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def qos_int(reliability: int = 1, durability: int = 2) -> dict:
    """A profile as rosbag2 before metadata version 9 writes it (rmw enum integers)."""
    return {"history": 3, "depth": 0, "reliability": reliability, "durability": durability,
            "deadline": dict(FOXY_INFINITE), "lifespan": dict(FOXY_INFINITE), "liveliness": 1,
            "liveliness_lease_duration": dict(FOXY_INFINITE), "avoid_ros_namespace_conventions": False}


def qos_named(reliability: str = "reliable", durability: str = "volatile") -> dict:
    """A profile as rosbag2 version 9 (Jazzy) writes it."""
    inf = {"sec": 9223372036, "nsec": 854775807}
    return {"history": "unknown", "depth": 0, "reliability": reliability, "durability": durability,
            "deadline": inf, "lifespan": inf, "liveliness": "automatic",
            "liveliness_lease_duration": inf, "avoid_ros_namespace_conventions": False}


@dataclass
class Topic:
    name: str
    type: str
    schema: str
    reliability: int = 1          # rmw: 1 reliable, 2 best effort
    durability: int = 2           # rmw: 1 transient local, 2 volatile
    hash: str = ""
    messages: list = field(default_factory=list)    # (log_time ns, cdr bytes)

    def qos(self, version: int) -> list:
        names = {1: "reliable", 2: "best_effort"}, {1: "transient_local", 2: "volatile"}
        if version >= 9:
            return [qos_named(names[0][self.reliability], names[1][self.durability])]
        return [qos_int(self.reliability, self.durability)]


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(WIDGET_DEF.replace("Part[]", "acme_msgs/Part[]"), "acme_msgs/msg/Widget"))
    ts.register(get_types_from_msg(PART_DEF, "acme_msgs/msg/Part"))
    return ts


def default_topics(n: int = 60, period_ns: int = 50_000_000) -> list[Topic]:
    """``/chatter`` (String, reliable, n messages) and ``/widget`` (unknown type, best effort,
    transient local, n // 2 messages, interleaved), times from T0."""
    ts = _typestore()
    String, Widget, Part = (ts.types[t] for t in ("std_msgs/msg/String", "acme_msgs/msg/Widget",
                                                 "acme_msgs/msg/Part"))
    chatter = Topic("/chatter", "std_msgs/msg/String", STRING_SCHEMA,
                    hash="RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")
    widget = Topic("/widget", "acme_msgs/msg/Widget", WIDGET_SCHEMA, reliability=2, durability=1)
    for i in range(n):
        chatter.messages.append((T0 + i * period_ns, bytes(ts.serialize_cdr(
            String(data=f"hello {i}"), "std_msgs/msg/String"))))
        if i % 2:
            w = Widget(x=0.5 * i, label=f"w{i}", parts=[Part(id=i), Part(id=-i)])
            widget.messages.append((T0 + i * period_ns + 7, bytes(ts.serialize_cdr(w, "acme_msgs/msg/Widget"))))
    return [chatter, widget]


def expected(topics: list[Topic]) -> list[tuple]:
    """(topic, log_time, data) of every message in log-time order."""
    return sorted(((t.name, lt, d) for t in topics for lt, d in t.messages), key=lambda e: e[1])


def _qos_text(profiles: list) -> str:
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False)


def _parts(topics: list[Topic], split: int) -> list[list[tuple]]:
    """Messages (topic, time, data) cut into ``split`` consecutive time ranges."""
    every = expected(topics)
    size = -(-len(every) // split)
    return [every[k * size:(k + 1) * size] for k in range(split)]


def write_mcap(path: Path, topics: list[Topic], messages: list[tuple], version: int = 9,
               compression: str = "zstd", chunk_size: int = 2048, reverse: bool = False,
               metadata: dict | None = None) -> None:
    """One MCAP file as rosbag2_storage_mcap writes it (``reverse``: register channels in
    reverse order, so their ids differ from another file's; ``metadata``: name -> dict of
    Metadata records, written first, with the data section's CRC enabled)."""
    with open(path, "wb") as f:
        if compression == "unchunked":      # rosbag2's "fastwrite" storage preset
            w = Writer(f, use_chunking=False, enable_crcs=False)
        else:
            w = Writer(f, chunk_size=chunk_size, compression=COMPRESSION[compression],
                       enable_data_crcs=bool(metadata))
        w.start(profile="ros2", library="rosbag2_storage_mcap (test layout)")
        for name, values in (metadata or {}).items():
            w.add_metadata(name, values)
        ids = {}
        for t in (reversed(topics) if reverse else topics):
            sid = w.register_schema(name=t.type, encoding="ros2msg", data=t.schema.encode())
            meta = {"offered_qos_profiles": _qos_text(t.qos(version))} if version >= 4 else {}
            if version >= 7:
                meta["topic_type_hash"] = t.hash
            ids[t.name] = w.register_channel(topic=t.name, message_encoding="cdr", schema_id=sid, metadata=meta)
        for seq, (name, lt, data) in enumerate(messages):
            w.add_message(channel_id=ids[name], log_time=lt, publish_time=lt, data=data, sequence=seq)
        w.finish()


def write_db3(path: Path, topics: list[Topic], messages: list[tuple], version: int = 9) -> None:
    """One sqlite3 storage file as rosbag2_storage_default_plugins writes it."""
    db = sqlite3.connect(path)
    cols = ["id INTEGER PRIMARY KEY", "name TEXT NOT NULL", "type TEXT NOT NULL",
            "serialization_format TEXT NOT NULL"]
    if version >= 4:
        cols.append("offered_qos_profiles TEXT NOT NULL")
    if version >= 7:
        cols.append("type_description_hash TEXT NOT NULL")
        db.execute("CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL)")
        db.execute("INSERT INTO schema VALUES (4, 'jazzy')")
        db.execute("CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, "
                   "metadata TEXT NOT NULL)")
        db.execute("CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, "
                   "encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, "
                   "type_description_hash TEXT NOT NULL)")
    db.execute(f"CREATE TABLE topics({', '.join(cols)})")
    db.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
               "timestamp INTEGER NOT NULL, data BLOB NOT NULL)")
    db.execute("CREATE INDEX timestamp_idx ON messages (timestamp ASC)")
    ids = {}
    for i, t in enumerate(topics, start=1):
        row = [i, t.name, t.type, "cdr"]
        if version >= 4:
            row.append(_qos_text(t.qos(version)))
        if version >= 7:
            row.append(t.hash)
            db.execute("INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, "
                       "type_description_hash) VALUES (?, 'ros2msg', ?, ?)", (t.type, t.schema, t.hash))
        db.execute(f"INSERT INTO topics VALUES ({', '.join('?' * len(row))})", row)
        ids[t.name] = i
    db.executemany("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                   [(ids[name], lt, data) for name, lt, data in messages])
    db.commit()
    db.close()


def metadata(folder: Path, topics: list[Topic], files: list[str], parts: list[list[tuple]],
             version: int, storage: str = "mcap", compression_mode: str = "") -> dict:
    """The ``rosbag2_bagfile_information`` mapping of ``version``."""
    every = [m for p in parts for m in p]
    start = min(m[1] for m in every)
    info = {
        "version": version, "storage_identifier": storage,
        "relative_file_paths": [f"{folder.name}/{f}" if version < 4 else f for f in files],
        "duration": {"nanoseconds": max(m[1] for m in every) - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": len(every),
        "topics_with_message_count": [],
    }
    for t in topics:
        tm = {"name": t.name, "type": t.type, "serialization_format": "cdr"}
        if version >= 4:
            tm["offered_qos_profiles"] = t.qos(version) if version >= 9 else _qos_text(t.qos(version))
        if version >= 7:
            tm["type_description_hash"] = t.hash
        info["topics_with_message_count"].append({"topic_metadata": tm, "message_count": len(t.messages)})
    if version >= 3:
        info["compression_format"] = "zstd" if compression_mode else ""
        info["compression_mode"] = compression_mode.upper()
    if version >= 5:
        info["files"] = [{"path": f, "starting_time": {"nanoseconds_since_epoch": p[0][1]},
                          "duration": {"nanoseconds": p[-1][1] - p[0][1]}, "message_count": len(p)}
                         for f, p in zip(files, parts)]
    if version >= 6:
        info["custom_data"] = {}
    if version >= 8:
        info["ros_distro"] = "jazzy" if version >= 9 else "iron"
    return {"rosbag2_bagfile_information": info}


def write_bag(folder: Path, topics: list[Topic] | None = None, *, version: int = 9, split: int = 1,
              storage: str = "mcap", compression: str = "zstd", chunk_size: int = 2048,
              message_compression: bool = False, file_compression: bool = False) -> list[tuple]:
    """A rosbag2 bag folder; returns the expected (topic, log_time, data) in log-time order.

    ``message_compression``: rosbag2_compression's ``compression_mode: message`` (each
    message's data one zstd frame); the expected data are the uncompressed bytes.
    ``file_compression``: ``compression_mode: file`` (each storage file one zstd stream,
    ``<name>.zstd`` in relative_file_paths, the uncompressed name in ``files``).
    """
    import zstandard

    topics = topics if topics is not None else default_topics()
    folder.mkdir(parents=True)
    parts = _parts(topics, split)
    ext = {"mcap": "mcap", "sqlite3": "db3"}[storage]
    files = [f"{folder.name}_{k}.{ext}" for k in range(split)]
    for k, (name, part) in enumerate(zip(files, parts)):
        stored = [(t, lt, zstandard.ZstdCompressor().compress(d) if message_compression else d)
                  for t, lt, d in part]
        if storage == "mcap":
            write_mcap(folder / name, topics, stored, version, compression, chunk_size, reverse=bool(k % 2))
        else:
            write_db3(folder / name, topics, stored, version)
    mode = "message" if message_compression else "file" if file_compression else ""
    if file_compression:
        for name in files:
            raw = folder / name
            (folder / f"{name}.zstd").write_bytes(zstandard.ZstdCompressor().compress(raw.read_bytes()))
            raw.unlink()
    doc = metadata(folder, topics, files, parts, version, storage, mode)
    if file_compression:
        doc["rosbag2_bagfile_information"]["relative_file_paths"] = [f"{n}.zstd" for n in files]
    (folder / "metadata.yaml").write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return expected(topics)
