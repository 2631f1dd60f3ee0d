"""Read a bag folder (or a bare ``.mcap``), intact or truncated.

:class:`BagReader` yields :class:`BagMessage` (topic, type, log_time, publish_time, raw CDR
bytes and, on request, the decoded message) in log-time order.

- An intact file (footer and summary present) is read through its indexes by the ``mcap``
  library's seeking reader, chunk CRCs checked.
- A file without a valid footer/summary (a recorder killed with SIGKILL) is scanned record
  by record from the start: every complete chunk whose CRC matches is used, reading stops at
  the first incomplete or corrupt record, and ``truncated`` / ``truncated_at`` (byte offset)
  say so.  Messages are merged across chunks into log-time order exactly (chunks are visited
  by their start time, as the indexed reader does).

Decoding uses ``mcap_ros2`` with the schema text stored in the file (no ROS install needed);
:func:`store_rig.bag.reader.ros_message_class` gives the rclpy class for a type name when
the caller wants rclpy objects.
"""
from __future__ import annotations

import heapq
import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema,
                          Statistics)
from mcap.stream_reader import MAGIC_SIZE, breakup_chunk, get_chunk_data_stream

from ..errors import UserError
from . import qos as qosmod
from .writer import RUN_CONFIG_RECORD
from .. import yamlio

MAGIC = b"\x89MCAP0\r\n"


class BagError(UserError):
    """Not a bag, unreadable file, or a bag whose content is inconsistent."""


class BagMessage(NamedTuple):
    topic: str
    type: str
    log_time: int          # ns, recorder clock
    publish_time: int      # ns, publisher's source timestamp
    sequence: int
    data: bytes            # CDR, encapsulation header included
    msg: object = None     # decoded message (mcap_ros2 dynamic object) when requested


@dataclass
class TopicInfo:
    name: str
    type: str
    channel_id: int
    schema_text: str = ""
    schema_encoding: str = ""
    message_encoding: str = ""
    offered_qos_text: str = ""      # the channel's offered_qos_profiles (YAML), parsed on first use
    type_hash: str = ""
    count: int = 0
    first_time: int | None = None   # ns; known without a full pass only for a scanned
    last_time: int | None = None    # (truncated) file; bag_info() gives them for every bag

    @property
    def offered_qos(self) -> list:
        """The publishers' offered QoS profiles (:mod:`store_rig.bag.qos` dicts; [] if unreadable)."""
        if not hasattr(self, "_offered_qos"):
            try:
                self._offered_qos = qosmod.load(self.offered_qos_text) if self.offered_qos_text else []
            except Exception:
                self._offered_qos = []
        return self._offered_qos


@dataclass
class _ChunkRef:
    offset: int            # file offset of the chunk record (opcode byte)
    start: int
    end: int
    count: int


@dataclass
class ScanResult:
    """What a linear pass over the file found."""

    file_size: int = 0
    header_profile: str = ""
    header_library: str = ""
    chunks: list = field(default_factory=list)          # _ChunkRef, complete and CRC-valid
    loose_messages: list = field(default_factory=list)  # Message records outside chunks
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)        # name -> dict
    counts: dict = field(default_factory=dict)          # channel id -> messages
    first: dict = field(default_factory=dict)           # channel id -> first log time
    last: dict = field(default_factory=dict)
    data_end: bool = False
    footer: bool = False
    statistics: Statistics | None = None
    truncated_at: int | None = None                     # byte offset where reading stopped
    problem: str = ""                                    # why it stopped early ("" if clean)
    valid_end: int = 0                                   # end offset of the last good record

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def resolve(path) -> tuple[Path, Path | None, dict | None]:
    """(mcap file, bag folder or None, metadata.yaml content or None) for a path.

    Raises :class:`BagError` with a message naming the path when it is missing, is not a
    bag folder, or its metadata.yaml is unreadable.
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such file or folder")
    if p.is_file():
        if p.name == "metadata.yaml":
            return resolve(p.parent)
        return p, None, None
    meta = None
    meta_path = p / "metadata.yaml"
    if meta_path.is_file():
        try:
            doc = yamlio.safe_load(meta_path.read_text(encoding="utf-8"))
        except yaml.YAMLError as exc:
            raise BagError(f"{meta_path}: not valid YAML ({exc.__class__.__name__})") from None
        if not isinstance(doc, dict) or "rosbag2_bagfile_information" not in doc:
            raise BagError(f"{meta_path}: no rosbag2_bagfile_information mapping")
        meta = doc["rosbag2_bagfile_information"]
        if meta.get("storage_identifier") != "mcap":
            raise BagError(f"{meta_path}: storage_identifier {meta.get('storage_identifier')!r} "
                           "is not 'mcap' (only MCAP bags are supported)")
        files = meta.get("relative_file_paths") or []
        if len(files) > 1:
            raise BagError(f"{p}: split bags ({len(files)} files) are not supported")
        if files:
            f = p / Path(files[0]).name
            if f.is_file():
                return f, p, meta
            raise BagError(f"{p}: metadata.yaml names {files[0]}, which does not exist")
    mcaps = sorted(p.glob("*.mcap"))
    if len(mcaps) == 1:
        return mcaps[0], p, meta
    if not mcaps:
        raise BagError(f"{p}: not a bag (no metadata.yaml naming an .mcap file, no .mcap file)")
    raise BagError(f"{p}: {len(mcaps)} .mcap files and no metadata.yaml to choose one")


_RECORD_HEAD = struct.Struct("<BQ")       # opcode, record length
_MESSAGE_HEAD = struct.Struct("<HIQQ")    # channel id, sequence, log time, publish time


def chunk_messages(chunk: Chunk, channel_ids=None) -> list:
    """The Message records of a chunk, in file order (those of ``channel_ids`` if given).

    The chunk is decompressed and its CRC checked by the mcap library
    (``get_chunk_data_stream``); the records are then split with two ``struct`` reads each
    (MCAP spec: record = opcode u8, length u64, body; Message body = channel_id u16,
    sequence u32, log_time u64, publish_time u64, data), the same records as
    ``mcap.stream_reader.breakup_chunk`` without a Python call per field.
    """
    stream, n = get_chunk_data_stream(chunk, validate_crc=True)
    buf = memoryview(stream.read(n))
    out = []
    pos = 0
    head, mhead = _RECORD_HEAD, _MESSAGE_HEAD
    while pos + head.size <= n:
        opcode, length = head.unpack_from(buf, pos)
        pos += head.size
        if pos + length > n:
            raise BagError(f"chunk record of {length} bytes runs past the end of its chunk")
        if opcode == Opcode.MESSAGE:
            cid, seq, log_time, pub_time = mhead.unpack_from(buf, pos)
            if channel_ids is None or cid in channel_ids:
                out.append(Message(channel_id=cid, log_time=log_time, data=bytes(buf[pos + mhead.size:pos + length]),
                                   publish_time=pub_time, sequence=seq))
        pos += length
    return out


def _read_record_body(opcode: int, length: int, body: bytes):
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.CHUNK:
        return Chunk.read(stream)
    if opcode == Opcode.SCHEMA:
        return Schema.read(stream)
    if opcode == Opcode.CHANNEL:
        return Channel.read(stream)
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, length)
    if opcode == Opcode.METADATA:
        return Metadata.read(stream)
    if opcode == Opcode.HEADER:
        return Header.read(stream)
    if opcode == Opcode.DATA_END:
        return DataEnd.read(stream)
    if opcode == Opcode.FOOTER:
        return Footer.read(stream)
    if opcode == Opcode.STATISTICS:
        return Statistics.read(stream)
    return None


def scan(mcap_path, progress=None) -> ScanResult:
    """One linear pass: every record, chunk CRCs checked, counts and time spans per channel.

    ``progress``, if given, is called with the number of bytes consumed so far.
    Never raises on a damaged file: the result says where and why reading stopped.
    """
    res = ScanResult(file_size=os.path.getsize(mcap_path))
    with open(mcap_path, "rb") as f:
        if f.read(MAGIC_SIZE) != MAGIC:
            raise BagError(f"{mcap_path}: not an MCAP file (bad magic bytes)")
        pos = MAGIC_SIZE
        res.valid_end = pos
        in_summary = False
        while True:
            head = f.read(9)
            if len(head) == 0:
                res.truncated_at, res.problem = pos, "file ends without footer"
                break
            if len(head) < 9:
                res.truncated_at, res.problem = pos, "incomplete record header"
                break
            opcode, length = struct.unpack("<BQ", head)
            present = res.file_size - pos - 9
            if length > present:
                res.truncated_at = pos
                res.problem = (f"incomplete {_opname(opcode)} record "
                               f"({max(present, 0)} of {length} bytes present)")
                break
            body = f.read(length)
            if len(body) < length:
                res.truncated_at = pos
                res.problem = (f"incomplete {_opname(opcode)} record "
                               f"({len(body)} of {length} bytes present)")
                break
            try:
                rec = _read_record_body(opcode, length, body)
            except Exception as exc:  # malformed record body
                res.truncated_at, res.problem = pos, f"malformed {_opname(opcode)} record: {exc}"
                break
            if isinstance(rec, Chunk):
                try:
                    records = breakup_chunk(rec, validate_crc=True)
                except Exception as exc:
                    res.truncated_at, res.problem = pos, f"corrupt chunk: {exc}"
                    break
                n = 0
                for r in records:
                    if isinstance(r, Message):
                        n += 1
                        _count(res, r)
                    elif isinstance(r, Schema):
                        res.schemas[r.id] = r
                    elif isinstance(r, Channel):
                        res.channels[r.id] = r
                res.chunks.append(_ChunkRef(pos, rec.message_start_time, rec.message_end_time, n))
            elif isinstance(rec, Message) and not in_summary:
                res.loose_messages.append(rec)
                _count(res, rec)
            elif isinstance(rec, Schema):
                res.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                res.channels.setdefault(rec.id, rec)
            elif isinstance(rec, Metadata):
                res.metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Header):
                res.header_profile, res.header_library = rec.profile, rec.library
            elif isinstance(rec, DataEnd):
                res.data_end = True
                in_summary = True
            elif isinstance(rec, Statistics):
                res.statistics = rec
            pos += 9 + length
            res.valid_end = pos
            if progress is not None:
                progress(pos)
            if isinstance(rec, Footer):
                tail = f.read(MAGIC_SIZE)
                if tail != MAGIC:
                    res.truncated_at, res.problem = pos, "footer not followed by closing magic"
                else:
                    res.footer = True
                break
    return res


def _ends_with_magic(path, size: int) -> bool:
    if size < 2 * MAGIC_SIZE:
        return False
    with open(path, "rb") as f:
        f.seek(size - MAGIC_SIZE)
        return f.read(MAGIC_SIZE) == MAGIC


def _count(res: ScanResult, msg: Message) -> None:
    cid = msg.channel_id
    res.counts[cid] = res.counts.get(cid, 0) + 1
    t = msg.log_time
    if cid not in res.first or t < res.first[cid]:
        res.first[cid] = t
    if cid not in res.last or t > res.last[cid]:
        res.last[cid] = t


def _opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"opcode-{opcode:#x}"


class BagReader:
    """Messages and facts of one bag.

    Parameters
    ----------
    path : bag folder, its metadata.yaml, or an .mcap file.
    """

    def __init__(self, path):
        self.mcap_path, self.folder, self.metadata = resolve(path)
        self.file_size = os.path.getsize(self.mcap_path)
        with open(self.mcap_path, "rb") as f:
            if f.read(MAGIC_SIZE) != MAGIC:
                raise BagError(f"{self.mcap_path}: not an MCAP file (bad magic bytes)")
        self._summary = None
        self._scan: ScanResult | None = None
        if _ends_with_magic(self.mcap_path, self.file_size):
            try:
                with open(self.mcap_path, "rb") as f:
                    self._summary = SeekingReader(f).get_summary()
            except Exception:  # any parse failure of the tail means "no usable index"
                self._summary = None
        if self._summary is not None and not self._summary.chunk_indexes:
            stats = self._summary.statistics
            if stats is None or stats.message_count:
                self._summary = None    # messages but no chunk index: not the layout we use
        if self._summary is None:
            self._scan = scan(self.mcap_path)
        self._decoders: dict = {}
        self._topics: dict | None = None

    # ----------------------------------------------------------------- facts
    @property
    def indexed(self) -> bool:
        """The file has a footer and summary (chunk indexes, statistics)."""
        return self._summary is not None

    @property
    def truncated(self) -> bool:
        return self._summary is None

    @property
    def truncated_at(self) -> int | None:
        return None if self._summary is not None else self._scan.truncated_at

    @property
    def problem(self) -> str:
        return "" if self._summary is not None else self._scan.problem

    def scan(self, progress=None) -> ScanResult:
        """Full linear pass (CRC check of every chunk); cached."""
        if self._scan is None:
            self._scan = scan(self.mcap_path, progress)
        return self._scan

    def _schemas_channels(self):
        if self._summary is not None:
            return self._summary.schemas, self._summary.channels
        return self._scan.schemas, self._scan.channels

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> TopicInfo (counts from the summary, or from the scan if truncated)."""
        if self._topics is None:
            self._topics = self._make_topics()
        return self._topics

    def _make_topics(self) -> dict[str, TopicInfo]:
        schemas, channels = self._schemas_channels()
        if self._summary is not None:
            counts = dict(self._summary.statistics.channel_message_counts) if self._summary.statistics else {}
            first = last = {}
        else:
            counts, first, last = self._scan.counts, self._scan.first, self._scan.last
        out: dict[str, TopicInfo] = {}
        for cid, ch in sorted(channels.items()):
            schema = schemas.get(ch.schema_id)
            out[ch.topic] = TopicInfo(
                name=ch.topic, type=schema.name if schema else "", channel_id=cid,
                schema_text=schema.data.decode("utf-8", "replace") if schema else "",
                schema_encoding=schema.encoding if schema else "",
                message_encoding=ch.message_encoding,
                offered_qos_text=ch.metadata.get("offered_qos_profiles", ""),
                type_hash=ch.metadata.get("topic_type_hash", ""),
                count=counts.get(cid, 0), first_time=first.get(cid), last_time=last.get(cid))
        return out

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def run_config(self) -> str | None:
        """YAML text of the run configuration stored with the bag, if any."""
        for name, data in self._metadata_records().items():
            if name == RUN_CONFIG_RECORD:
                return data.get("yaml")
        return None

    def _metadata_records(self) -> dict:
        if self._summary is None:
            return self._scan.metadata
        out = {}
        with open(self.mcap_path, "rb") as f:
            for m in SeekingReader(f).iter_metadata():
                out[m.name] = dict(m.metadata)
        return out

    @property
    def header(self) -> tuple[str, str]:
        """(profile, library) of the MCAP header."""
        with open(self.mcap_path, "rb") as f:
            h = SeekingReader(f).get_header()
        return h.profile, h.library

    # -------------------------------------------------------------- messages
    def _decoder(self, schema: Schema | None, channel: Channel):
        key = channel.id
        if key not in self._decoders:
            from mcap_ros2.decoder import DecoderFactory

            if schema is None:
                raise BagError(f"topic {channel.topic}: no schema, cannot decode")
            self._decoders[key] = DecoderFactory().decoder_for(channel.message_encoding, schema)
        return self._decoders[key]

    def messages(self, topics: Iterable[str] | None = None, decode: bool = False) -> Iterator[BagMessage]:
        """Messages in log-time order (ties: file order), optionally only some topics."""
        wanted = set(topics) if topics is not None else None
        if self._summary is not None:
            yield from self._indexed_messages(wanted, decode)
        else:
            yield from self._scanned_messages(wanted, decode)

    def _make(self, schema, channel, m: Message, decode: bool) -> BagMessage:
        data = bytes(m.data)
        msg = self._decoder(schema, channel)(data) if decode else None
        return BagMessage(channel.topic, schema.name if schema else "", m.log_time,
                          m.publish_time, m.sequence, data, msg)

    def _indexed_messages(self, wanted, decode):
        schemas, channels = self._schemas_channels()
        refs = [(ci.message_start_time, ci.chunk_start_offset) for ci in self._summary.chunk_indexes]
        yield from self._merged(refs, [], schemas, channels, wanted, decode)

    def _scanned_messages(self, wanted, decode):
        res = self._scan
        refs = [(c.start, c.offset) for c in res.chunks]
        yield from self._merged(refs, res.loose_messages, res.schemas, res.channels, wanted, decode)

    def _merged(self, refs, loose, schemas, channels, wanted, decode):
        """Messages of the chunks at ``refs`` ((first log time, file offset)) and of ``loose``,
        merged into log-time order (ties: file order); a chunk is read only once every message
        before its first log time has been emitted, so memory stays at about one chunk."""
        ids = None if wanted is None else {cid for cid, ch in channels.items() if ch.topic in wanted}
        heap: list = []
        order = 0

        def push(m: Message):
            nonlocal order
            if m.channel_id not in channels or (ids is not None and m.channel_id not in ids):
                return
            heapq.heappush(heap, (m.log_time, order, m))
            order += 1

        for m in loose:
            push(m)
        with open(self.mcap_path, "rb") as f:
            for start, offset in sorted(refs):
                while heap and heap[0][0] < start:
                    yield self._emit(heapq.heappop(heap)[2], schemas, channels, decode)
                f.seek(offset)
                opcode, length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
                chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(length))))
                for m in chunk_messages(chunk, ids):
                    push(m)
        while heap:
            yield self._emit(heapq.heappop(heap)[2], schemas, channels, decode)

    def _emit(self, m: Message, schemas, channels, decode) -> BagMessage:
        ch = channels[m.channel_id]
        return self._make(schemas.get(ch.schema_id), ch, m, decode)


def ros_message_class(type_name: str):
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


def recover(src, dst, overwrite: bool = False) -> int:
    """Copy every readable message of the bag ``src`` (e.g. truncated by a killed recorder)
    into a new, closed and indexed bag ``dst``; returns the number of messages copied.

    Topics keep their type, schema text, offered QoS and type hash; messages keep their log
    time, publish time, sequence and bytes; the stored run configuration is carried over.
    """
    from .writer import BagWriter

    reader = BagReader(src)
    topics = reader.topics
    writer = BagWriter(dst, run_config=reader.run_config, overwrite=overwrite)
    try:
        for name, ti in topics.items():
            writer.add_topic(name, ti.type, ti.offered_qos, ti.type_hash, schema_text=ti.schema_text)
        n = 0
        for m in reader.messages():
            writer.write(m.topic, m.data, m.log_time, m.publish_time, m.sequence)
            n += 1
    finally:
        writer.close()
    return n
