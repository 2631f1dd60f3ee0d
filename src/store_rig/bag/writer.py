"""BagWriter: a rosbag2-compatible bag folder (``metadata.yaml`` + one MCAP file).

Layout written (what ``ros2 bag record -s mcap`` produces on Jazzy, read back by
``rosbags.highlevel.AnyReader``, the ``mcap`` reader with ``mcap_ros2``, ``ros2 bag play``):

- ``<bag>/<bag-name>_0.mcap``: header profile ``ros2``; per type a Schema record (name
  ``pkg/msg/Name``, encoding ``ros2msg``, complete nested definitions, see
  :mod:`store_rig.bag.schema`); per topic a Channel record (message encoding ``cdr``,
  user data ``offered_qos_profiles`` (YAML text) and ``topic_type_hash``); messages in
  compressed chunks with message indexes and chunk CRCs; summary with chunk/metadata
  indexes and statistics.  The run configuration, when given, is a Metadata record
  ``store_rig.run_config`` (key ``yaml``) written first, so even a truncated file keeps it;
  at close a Metadata record ``rosbag2`` holds ``serialized_metadata`` as rosbag2 does.
- ``<bag>/metadata.yaml``: ``rosbag2_bagfile_information`` version 9.  While recording it is
  rewritten (atomically) each time a chunk has reached the file, with exactly the messages of
  the complete chunks and ``custom_data: {store_rig.status: recording}``; so after a kill it
  counts what a reader recovers, short by at most the one chunk written while the process
  died between the two writes.  That provisional file is written in YAML's JSON form (the
  same content; ~25x cheaper to write than the block style, which matters at one rewrite per
  chunk); :meth:`BagWriter.close` writes the final one in block style
  (``store_rig.status: closed``).

Chunks: the writer closes a chunk itself once ``chunk_size`` bytes of messages are in it, or
at :meth:`BagWriter.flush`; a closed chunk is handed to the operating system at once (written
and the file object flushed; with ``fsync`` also forced to the device), so what
:attr:`_Topic.flushed` counts survives a kill of the process (and, with ``fsync``, a power
loss).

Times are integer nanoseconds: ``log_time`` (when the recorder received the message, on its
clock: sim time in sim-time mode) and ``publish_time`` (the publisher's source timestamp).
Callers write log times in non-decreasing order, as rosbag2 does (the strict-order readers,
``mcap doctor --strict-message-order``, require it); the writer does not reorder.
The writer never re-serializes: it stores the CDR bytes it is given.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer

from ..errors import UserError
from . import qos as qosmod
from .schema import full_type, msg_definition

METADATA_VERSION = 9
RUN_CONFIG_RECORD = "store_rig.run_config"
STATUS_KEY = "store_rig.status"
LIBRARY = "store_rig bag writer"

COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    qos: list = field(default_factory=list)
    type_hash: str = ""
    count: int = 0          # messages handed to the writer
    flushed: int = 0        # of which in complete chunks handed to the operating system


class BagWriter:
    """Write one bag folder.

    Parameters
    ----------
    path : str or Path
        Bag folder to create.  It must not exist, or be an empty folder, unless
        ``overwrite`` (then an existing bag there is replaced).
    chunk_size : int
        Bytes of uncompressed messages per MCAP chunk (a chunk is also closed at each
        :meth:`flush`).  Smaller chunks lose less on a crash and compress less.
    compression : {"zstd", "lz4", "none"}
    run_config : str, optional
        YAML text of the run configuration, stored as Metadata record ``store_rig.run_config``.
    records : dict, optional
        Further Metadata records written at the start, ``{name: {key: text}}`` (the recorder
        stores the recording host there: :mod:`store_rig.bag.recording_host`).
    fsync : bool
        Force every closed chunk (and metadata.yaml) to the device, not only to the
        operating system: survives a power loss, costs a disk flush per chunk.
    ros_distro : str
        Written to metadata.yaml.
    """

    def __init__(self, path: str | os.PathLike[str], *, chunk_size: int = 256 * 1024, compression: str = "zstd",
                 run_config: str | None = None, overwrite: bool = False, ros_distro: str = "jazzy",
                 records: dict | None = None, fsync: bool = False):
        self.path = Path(path)
        if compression not in COMPRESSION:
            raise UserError(f"bag compression {compression!r}: expected one of {sorted(COMPRESSION)}")
        if chunk_size < 1024:
            raise UserError(f"bag chunk_size {chunk_size}: must be >= 1024 bytes")
        if self.path.exists():
            if not self.path.is_dir():
                raise UserError(f"bag path {self.path} exists and is not a folder")
            contents = list(self.path.iterdir())
            if contents and not overwrite:
                raise UserError(f"bag folder {self.path} already exists and is not empty "
                                "(choose another path or pass overwrite)")
            for item in contents:
                if item.is_file() and (item.suffix == ".mcap" or item.name == "metadata.yaml"):
                    item.unlink()
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_name = f"{self.path.name}_0.mcap"
        self.mcap_path = self.path / self.mcap_name
        self.ros_distro = ros_distro
        self.chunk_size = int(chunk_size)
        self.fsync = bool(fsync)
        self._stream = open(self.mcap_path, "wb")
        # chunks are closed here (_close_chunk), never by the mcap writer behind our back, so
        # the counts of what is on disk stay exact
        self._writer = Writer(self._stream, chunk_size=2 ** 62,
                              compression=COMPRESSION[compression], enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile="ros2", library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._open_bytes = 0                      # bytes of messages in the open chunk
        self._open_span: tuple[int, int] | None = None       # log times in the open chunk
        self._flushed_span: tuple[int, int] | None = None    # log times in the closed chunks
        self.closed = False
        self.bytes_in = 0
        if run_config is not None:
            self._writer.add_metadata(RUN_CONFIG_RECORD, {"yaml": str(run_config)})
        for name, data in (records or {}).items():
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._writer.flush()
        self._write_metadata(final=False)

    # ------------------------------------------------------------------ topics
    @property
    def topics(self) -> dict[str, _Topic]:
        return self._topics

    def add_topic(self, name: str, type_name: str, offered_qos: list | None = None,
                  type_hash: str = "", schema_text: str | None = None) -> int:
        """Register a topic (idempotent for the same type); returns its channel id.

        ``offered_qos`` is a list of profile dicts (:mod:`store_rig.bag.qos`), fixed from now
        on: metadata.yaml repeats the channel's list exactly (rosbags pairs them by it).
        ``type_hash`` (RIHS01_...) must be the type's real hash or empty (rosbags checks it).
        ``schema_text`` defaults to the complete definition found on AMENT_PREFIX_PATH.
        """
        type_name = full_type(type_name)
        if name in self._topics:
            topic = self._topics[name]
            if topic.type != type_name:
                raise UserError(f"topic {name}: recorded as {topic.type}, now offered as {type_name}")
            return topic.channel_id
        if type_name not in self._schemas:
            text = schema_text if schema_text is not None else msg_definition(type_name)
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=text.encode("utf-8"))
        offered = qosmod.dedupe(list(offered_qos or []))
        channel_id = self._writer.register_channel(
            topic=name, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qosmod.dump(offered), "topic_type_hash": type_hash or ""})
        self._topics[name] = _Topic(name, type_name, channel_id, offered, type_hash or "")
        return channel_id

    def add_metadata(self, name: str, data: dict) -> None:
        """Store a Metadata record ``name`` (string keys and values) in the MCAP file."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    # ---------------------------------------------------------------- messages
    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized (CDR) message of a registered topic; times in ns."""
        t = self._topics[topic]
        log_time = int(log_time)
        self._writer.add_message(channel_id=t.channel_id, log_time=log_time, data=data,
                                 publish_time=int(log_time if publish_time is None else publish_time),
                                 sequence=int(sequence) & 0xFFFFFFFF)
        t.count += 1
        self.bytes_in += len(data)
        self._open_bytes += len(data)
        self._open_span = _span(self._open_span, log_time, log_time)
        if self._open_bytes >= self.chunk_size:
            self._close_chunk()

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self._topics.values())

    @property
    def pending(self) -> int:
        """Messages in the open chunk (not yet in the file)."""
        return sum(t.count - t.flushed for t in self._topics.values())

    def flush(self) -> None:
        """Close the open chunk and hand it to the file (and metadata.yaml its counts), so every
        message written so far survives a kill of this process; nothing to do when none is open."""
        if not self.closed and self.pending:
            self._close_chunk()

    def _close_chunk(self) -> None:
        self._writer.flush()                 # chunk + its message indexes written, stream flushed
        if self.fsync:
            os.fsync(self._stream.fileno())
        for t in self._topics.values():
            t.flushed = t.count
        if self._open_span is not None:
            self._flushed_span = _span(self._flushed_span, *self._open_span)
        self._open_bytes, self._open_span = 0, None
        self._write_metadata(final=False)

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes, footer) and write the final metadata.yaml."""
        if self.closed:
            return
        for t in self._topics.values():
            t.flushed = t.count
        if self._open_span is not None:
            self._flushed_span = _span(self._flushed_span, *self._open_span)
        info = self._info(final=True)
        self._writer.add_metadata("rosbag2", {"serialized_metadata": yaml.dump(
            info["rosbag2_bagfile_information"], Dumper=qosmod.NoAliasDumper, sort_keys=False)})
        self._writer.finish()
        if self.fsync:
            self._stream.flush()
            os.fsync(self._stream.fileno())
        self._stream.close()
        self.closed = True
        self._write_yaml(info)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---------------------------------------------------------------- metadata
    def _info(self, final: bool) -> dict:
        start, end = self._flushed_span or (0, 0)
        count = sum(t.flushed for t in self._topics.values())
        return {"rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": int(end - start)},
            "starting_time": {"nanoseconds_since_epoch": int(start)},
            "message_count": int(count),
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": t.qos,
                    "type_description_hash": t.type_hash,
                },
                 "message_count": int(t.flushed)}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_name],
            "files": [{
                "path": self.mcap_name,
                "starting_time": {"nanoseconds_since_epoch": int(start)},
                "duration": {"nanoseconds": int(end - start)},
                "message_count": int(count),
            }],
            "custom_data": {STATUS_KEY: "closed" if final else "recording",
                            "store_rig.updated_unix_ns": str(time.time_ns())},
            "ros_distro": self.ros_distro,
        }}

    def _write_metadata(self, final: bool) -> None:
        self._write_yaml(self._info(final), block_style=final)

    def _write_yaml(self, info: dict, block_style: bool = True) -> None:
        tmp = self.path / ".metadata.yaml.tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            if block_style:
                yaml.dump(info, f, Dumper=qosmod.NoAliasDumper, sort_keys=False, default_flow_style=False)
            else:                 # JSON is YAML: same content, written in a fraction of the time
                json.dump(info, f, indent=1)
                f.write("\n")
            if self.fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, self.path / "metadata.yaml")


def _span(span: tuple[int, int] | None, lo: int, hi: int) -> tuple[int, int]:
    """The (first, last) log-time span ``span`` widened to cover ``lo`` .. ``hi``."""
    return (lo, hi) if span is None else (min(span[0], lo), max(span[1], hi))
