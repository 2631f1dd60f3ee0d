"""Read a bag (folder, metadata.yaml, or one storage file), intact, split, truncated or damaged.

:class:`BagReader` yields :class:`BagMessage` (topic, type, log_time, publish_time, raw CDR
bytes and, on request, the decoded message) in log-time order over every storage file of
the bag (:mod:`.layout`: a split bag's files are merged; sqlite3 ``.db3`` files through
:mod:`.db3`).  Per MCAP file (:class:`.mcap_file.McapFile`):

- An intact file (footer and summary present, the summary's CRC matching) is read through
  its chunk indexes, chunk CRCs checked; an unchunked one (rosbag2's ``fastwrite`` preset)
  is streamed in file order.
- A file without a valid footer/summary (a recorder killed with SIGKILL), or whose summary
  fails its CRC, is scanned record by record from the start: every complete chunk whose CRC
  matches is used, reading stops at the first incomplete record, and ``truncated_at`` (byte
  offset) and ``problem`` say so.  :meth:`McapFile.scan` (``store-rig info``, recovery)
  also checks the data section's CRC when the file has one, and in an indexed file resumes
  after a broken record at the next chunk the index knows.
- A chunk whose CRC does not match or whose data does not decompress (a flipped bit) is
  *damaged*: :meth:`BagReader.messages` raises :class:`BagError` naming the file, the chunk's
  byte offset and log-time span and what is wrong, unless the caller passes a ``damage`` list
  (recovery), in which case the chunk is skipped, the chunks after it are read, and a
  :class:`Damage` (what was lost, per topic, from the chunk's message index) is appended.

Messages are merged across chunks (and files) into log-time order exactly: a chunk (file) is
read only once every message before its first log time has been emitted, so memory stays at
about one chunk per file being read.  Decoding uses ``mcap_ros2`` with the schema text
stored in the file (no ROS install needed); :func:`ros_message_class` gives the rclpy class
for a type name when the caller wants rclpy objects.
"""
from __future__ import annotations

import heapq
import os
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Iterator

from . import qos as qosmod
from .layout import BagError, Layout, resolve
from .mcap_file import BagMessage, McapFile, TopicInfo, _opt
from .writer import RUN_CONFIG_RECORD

if TYPE_CHECKING:
    import tempfile

    from .db3 import Db3File

__all__ = ["BagError", "BagMessage", "BagReader", "McapFile", "TopicInfo", "resolve"]


def open_file(path: Path, layout: Layout, bag: str) -> McapFile | Db3File:
    """The storage reader of one file of ``layout`` (:class:`McapFile` or db3.Db3File)."""
    decompress = layout.compression_mode == "message"
    if layout.storage == "sqlite3":
        from .db3 import Db3File

        return Db3File(path, bag, layout.topics, decompress)
    return McapFile(path, bag, decompress)


class BagReader:
    """Messages and facts of one bag (every storage file of it).

    Parameters
    ----------
    path : bag folder, its metadata.yaml, or one storage file (.mcap, .db3).
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.layout = resolve(path)
        self.folder, self.metadata = self.layout.folder, self.layout.metadata
        self.bag = str(path)
        # the decompressed copies of a compression_mode: file bag
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        try:
            paths = self._decompressed() if self.layout.compression_mode == "file" else self.layout.files
            self.files = [open_file(p, self.layout, self.bag) for p in paths]
        except OSError as exc:        # unreadable (permissions, I/O error)
            raise BagError(f"{exc.filename or path}: cannot read ({exc.strerror or exc})") from None
        self.mcap_path = self.files[0].path     # first storage file (named in messages)
        self.file_size = sum(f.size for f in self.files)
        self._topics: dict | None = None

    def _decompressed(self) -> list:
        """rosbag2 per-file compression: each zstd file decompressed (streaming) into a
        temporary folder that lives as long as this reader; returns the copies' paths."""
        import tempfile

        import zstandard

        self._tmp = tempfile.TemporaryDirectory(prefix="store_rig_bag_")
        out = []
        for src in self.layout.files:
            dst = Path(self._tmp.name) / (src.name[:-5] if src.name.endswith(".zstd") else src.name)
            try:
                with open(src, "rb") as fi, open(dst, "wb") as fo:
                    zstandard.ZstdDecompressor().copy_stream(fi, fo)
            except zstandard.ZstdError as exc:
                raise BagError(f"{src}: does not decompress (compression_mode file, zstd: {exc})") from None
            out.append(dst)
        return out

    # ----------------------------------------------------------------- facts
    @property
    def indexed(self) -> bool:
        """Every storage file is closed and indexed."""
        return all(f.indexed for f in self.files)

    @property
    def truncated(self) -> bool:
        return not self.indexed

    @property
    def truncated_at(self) -> int | None:
        """Byte offset where reading stopped in the first file that is not closed."""
        return next((f.truncated_at for f in self.files if not f.indexed), None)

    @property
    def problem(self) -> str:
        probs = [(f.path.name, f.problem) for f in self.files if f.problem]
        if len(self.files) == 1:
            return probs[0][1] if probs else ""
        return "; ".join(f"{name}: {p}" for name, p in probs)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> TopicInfo over every file; types and QoS the files do not give come
        from metadata.yaml."""
        if self._topics is None:
            self._topics = self._make_topics()
        return self._topics

    def _make_topics(self) -> dict[str, TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for f in self.files:
            for ti in f.topic_infos():
                have = out.get(ti.name)
                if have is None:
                    out[ti.name] = ti
                    continue
                have.count += ti.count
                have.type = have.type or ti.type
                have.schema_text = have.schema_text or ti.schema_text
                have.offered_qos = qosmod.dedupe(have.offered_qos + ti.offered_qos)
                have.first_time = _opt(min, have.first_time, ti.first_time)
                have.last_time = _opt(max, have.last_time, ti.last_time)
        for name, mt in self.layout.topics.items():
            ti = out.setdefault(name, TopicInfo(name, mt.type, message_encoding=mt.serialization_format))
            ti.type = ti.type or mt.type
            ti.offered_qos = ti.offered_qos or mt.offered_qos
            ti.type_hash = ti.type_hash or mt.type_hash
        return out

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def run_config(self) -> str | None:
        """YAML text of the run configuration stored with the bag, if any."""
        for f in self.files:
            data = f.metadata_records().get(RUN_CONFIG_RECORD)
            if data is not None:
                return data.get("yaml")
        return None

    # -------------------------------------------------------------- messages
    def messages(self, topics: Iterable[str] | None = None, decode: bool = False,
                 damage: list | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (ties: file order, then earlier file), optionally only
        some topics.  A damaged chunk raises :class:`BagError`; with a ``damage`` list it is
        skipped and a :class:`Damage` appended (recovery)."""
        wanted = set(topics) if topics is not None else None
        if len(self.files) == 1:
            yield from self.files[0].messages(wanted, decode, damage)
            return
        pending = sorted(((f.start, i, f) for i, f in enumerate(self.files) if f.start is not None),
                         key=lambda x: (x[0], x[1]))
        heap: list = []

        def advance(i: int, it: Iterator[BagMessage]) -> None:
            m = next(it, None)
            if m is not None:
                heapq.heappush(heap, (m.log_time, i, m, it))

        while pending or heap:
            while pending and (not heap or pending[0][0] <= heap[0][0]):
                _, i, f = pending.pop(0)
                advance(i, f.messages(wanted, decode, damage))
            if heap:
                _, i, m, it = heapq.heappop(heap)
                yield m
                advance(i, it)


def ros_message_class(type_name: str) -> type:
    """The rclpy message class of ``'pkg/msg/Name'`` (imports ``pkg.msg``)."""
    import importlib

    from .schema import split_type

    pkg, name = split_type(type_name)
    try:
        module = importlib.import_module(f"{pkg}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {pkg}/msg/{name} is not importable here ({exc}); "
                       "source scripts/env.sh or build the interface package") from None
