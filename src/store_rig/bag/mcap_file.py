"""One MCAP storage file of a bag (:class:`McapFile`), intact, truncated or damaged: its facts,
topics and log-time ordered messages, and the record-by-record scan (:func:`scan`) that
finds what is complete, what is damaged and what was lost, per topic (:class:`Damage`).

The types a bag's files share (:class:`BagMessage`, :class:`TopicInfo`, :class:`ScanResult`)
are defined here, where the sqlite3 reader (:mod:`.db3`) takes them from as well.
"""
from __future__ import annotations

import heapq
import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Callable, Collection, Iterable, Iterator, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, MessageIndex, Metadata, Schema, Statistics
from mcap.stream_reader import MAGIC_SIZE, CRCValidationError, breakup_chunk, get_chunk_data_stream

from . import qos as qosmod
from .layout import MCAP_MAGIC as MAGIC
from .layout import BagError

if TYPE_CHECKING:
    from mcap.records import ChunkIndex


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
    schema_text: str = ""
    schema_encoding: str = ""
    message_encoding: str = ""
    offered_qos: list = field(default_factory=list)   # :mod:`.qos` profile dicts (normalised)
    type_hash: str = ""
    count: int = 0
    first_time: int | None = None   # ns; known without a full pass only for a scanned
    last_time: int | None = None    # (truncated) file; bag_info() gives them for every bag


@dataclass
class Damage:
    """A damaged (skipped) region of one storage file and what it held."""

    file: str
    offset: int                    # byte offset of the damaged record
    reason: str
    start: int | None = None       # log-time span (ns) of the lost messages, when known
    end: int | None = None
    lost: dict = field(default_factory=dict)   # topic -> message count (from the message index)
    region_end: int | None = None  # for unreadable records: the offset where reading resumed
    exact_span: bool = False       # start/end from the message index (else the chunk header's)

    @property
    def lost_count(self) -> int | None:
        return sum(self.lost.values()) if self.lost else None

    def describe(self) -> str:
        """One line: where, when, what was lost, why."""
        span = ("" if self.start is None else
                f", log time {self.start * 1e-9:.6f}-{self.end * 1e-9:.6f} s")  # type: ignore[operator]  # set with start
        if self.lost:
            what = f"{self.lost_count} messages (" + ", ".join(
                f"{t} {n}" for t, n in sorted(self.lost.items())) + ")"
        else:
            what = "messages not countable (no readable message index)"
        where = (f"chunk at byte {self.offset}" if self.region_end is None
                 else f"bytes {self.offset}-{self.region_end}")
        return f"{Path(self.file).name} {where}{span}: {what}: {self.reason}"


@dataclass
class _ChunkRef:
    offset: int            # file offset of the chunk record (opcode byte)
    start: int
    end: int
    count: int


@dataclass
class ScanResult:
    """What a linear pass over one storage file found."""

    file_size: int = 0
    header_profile: str = ""
    header_library: str = ""
    chunks: list = field(default_factory=list)          # _ChunkRef, complete and CRC-valid
    damaged: list = field(default_factory=list)         # Damage, skipped chunks
    loose_count: int = 0                                 # Message records outside chunks
    loose_sorted: bool = True                            # ... in log-time order in the file
    loose_last: int = -1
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
    last_record: Any = None                              # (during the pass) the record just read
    data_crc: int = 0                                    # CRC32 of the data section read so far
    data_problem: str = ""                               # data section CRC mismatch ("" if none)

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


_RECORD_HEAD = struct.Struct("<BQ")       # opcode, record length


_MESSAGE_HEAD = struct.Struct("<HIQQ")    # channel id, sequence, log time, publish time


class ChunkDamaged(Exception):
    """A chunk record that cannot be used (internal: turned into :class:`Damage`)."""


def chunk_messages(chunk: Chunk, channel_ids: Collection[int] | None = None) -> list:
    """The Message records of a chunk, in file order (those of ``channel_ids`` if given).

    The chunk is decompressed and its CRC checked by the mcap library
    (``get_chunk_data_stream``); the records are then split with two ``struct`` reads each
    (MCAP spec: record = opcode u8, length u64, body; Message body = channel_id u16,
    sequence u32, log_time u64, publish_time u64, data).  Raises :class:`ChunkDamaged`
    saying what is wrong when the CRC does not match or the data does not decompress/split.
    """
    try:
        stream, n = get_chunk_data_stream(chunk, validate_crc=True)
    except Exception as exc:
        raise _damaged(exc, chunk) from None
    buf = memoryview(stream.read(n))
    out = []
    pos = 0
    head, mhead = _RECORD_HEAD, _MESSAGE_HEAD
    while pos + head.size <= n:
        opcode, length = head.unpack_from(buf, pos)
        pos += head.size
        if pos + length > n:
            raise ChunkDamaged(f"a record of {length} bytes runs past the end of the chunk")
        if opcode == Opcode.MESSAGE:
            cid, seq, log_time, pub_time = mhead.unpack_from(buf, pos)
            if channel_ids is None or cid in channel_ids:
                out.append(Message(channel_id=cid, log_time=log_time, data=bytes(buf[pos + mhead.size:pos + length]),
                                   publish_time=pub_time, sequence=seq))
        pos += length
    return out


def _damaged(exc: Exception, chunk: Chunk) -> ChunkDamaged:
    """What is wrong with a chunk that failed to decompress or to match its CRC."""
    if isinstance(exc, CRCValidationError):
        return ChunkDamaged(f"CRC mismatch (stored {exc.expected:#010x}, computed {exc.actual:#010x})")
    return ChunkDamaged(f"its {chunk.compression or 'uncompressed'} data does not decompress "
                        f"({exc.__class__.__name__}: {exc})")


_READERS: dict[int, Callable[[ReadDataStream], Any]] = {Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read, Opcode.METADATA: Metadata.read,
            Opcode.HEADER: Header.read, Opcode.DATA_END: DataEnd.read, Opcode.FOOTER: Footer.read,
            Opcode.STATISTICS: Statistics.read, Opcode.MESSAGE_INDEX: MessageIndex.read}


def _read_record_body(opcode: int, length: int, body: bytes):
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, length)
    reader = _READERS.get(opcode)
    return reader(stream) if reader else None


def _chunk_records(records: list, res: ScanResult) -> tuple:
    """Count the messages of a valid chunk's records into ``res`` (schemas/channels too);
    returns (messages, first log time, last log time) as the messages say (the chunk
    header's times are outside its CRC)."""
    n, first, last = 0, None, None
    for r in records:
        if isinstance(r, Message):
            n += 1
            _count(res, r)
            first = r.log_time if first is None else min(first, r.log_time)
            last = r.log_time if last is None else max(last, r.log_time)
        elif isinstance(r, Schema):
            res.schemas[r.id] = r
        elif isinstance(r, Channel):
            res.channels[r.id] = r
    return n, first, last


def _index_into(damage: Damage, index: MessageIndex, channels: dict | None) -> None:
    """Add a message index's entries (the messages of a damaged chunk) to ``damage``, per
    topic (per channel id when ``channels`` is None: :func:`_name_losses` names them)."""
    if not index.records:
        return
    topic: int | str
    if channels is None:
        topic = index.channel_id
    else:
        ch = channels.get(index.channel_id)
        topic = ch.topic if ch else f"channel {index.channel_id}"
    damage.lost[topic] = damage.lost.get(topic, 0) + len(index.records)
    times = [t for t, _ in index.records]
    exact = damage.exact_span
    damage.start = min(times) if not exact else min(damage.start, min(times))  # type: ignore[type-var]  # exact: set
    damage.end = max(times) if not exact else max(damage.end, max(times))  # type: ignore[type-var]
    damage.exact_span = True


def scan(mcap_path: str | os.PathLike[str], progress: Callable[[int], object] | None = None,
         resume: Iterable[int] = ()) -> ScanResult:
    """One linear pass: every record, chunk CRCs checked, counts and time spans per channel.

    ``progress``, if given, is called with the number of bytes consumed so far.  A chunk
    that fails its CRC check or does not decompress is recorded in ``damaged`` (with what its
    message index says it held) and skipped.  An incomplete or malformed record ends the
    pass (``truncated_at``) unless ``resume`` (byte offsets of chunks, from the file's chunk
    index) holds a later offset: then the bytes up to it are recorded as one damaged region
    and the pass goes on there.  Never raises on a damaged file: the result says where and why.
    """
    res = ScanResult(file_size=os.path.getsize(mcap_path), data_crc=zlib.crc32(MAGIC))
    resume = sorted(resume)
    with open(mcap_path, "rb") as f:
        if f.read(MAGIC_SIZE) != MAGIC:
            raise BagError(f"{mcap_path}: not an MCAP file (bad magic bytes)")
        pos = res.valid_end = MAGIC_SIZE
        in_summary = False
        damaged: Damage | None = None     # the damaged chunk whose message indexes follow
        while True:
            problem, opcode, length = _scan_one(f, res, str(mcap_path), pos)
            if problem is None and opcode == Opcode.MESSAGE_INDEX:
                if damaged is not None:
                    _index_into(damaged, res.last_record, None)
            elif problem is None and opcode == Opcode.CHUNK:
                damaged = res.last_record
            elif problem is None:
                damaged = None
                in_summary = _scan_record(res, res.last_record, in_summary)
            else:
                nxt = next((o for o in resume if o > pos), None)
                if nxt is None:
                    res.truncated_at, res.problem = pos, problem
                    break
                res.damaged.append(Damage(str(mcap_path), pos, f"unreadable records ({problem})",
                                          region_end=nxt))
                damaged = None
                f.seek(nxt)
                pos = nxt
                continue
            pos += 9 + length
            res.valid_end = pos
            if progress is not None:
                progress(pos)
            if opcode == Opcode.FOOTER:
                if f.read(MAGIC_SIZE) != MAGIC:
                    res.truncated_at, res.problem = pos, "footer not followed by closing magic"
                else:
                    res.footer = True
                break
    res.last_record = None
    _name_losses(res)
    return res


def _scan_one(f: BinaryIO, res: ScanResult, path: str, pos: int) -> tuple:
    """Read the record at ``pos`` (``res.last_record``: the parsed record, or for a chunk its
    Damage or None); returns (problem or None, opcode, length)."""
    head = f.read(9)
    if len(head) < 9:
        return ("file ends without footer" if not head else "incomplete record header"), None, 0
    opcode, length = _RECORD_HEAD.unpack(head)
    body = f.read(length) if length <= res.file_size - pos - 9 else b""
    if len(body) < length:
        return (f"incomplete {_opname(opcode)} record "
                f"({max(res.file_size - pos - 9, 0)} of {length} bytes present)"), opcode, length
    if not res.data_end and opcode != Opcode.DATA_END:
        res.data_crc = zlib.crc32(body, zlib.crc32(head, res.data_crc))
    if opcode == Opcode.CHUNK:
        res.last_record = _scan_chunk(res, path, pos, length, body)
        return None, opcode, length
    try:
        res.last_record = _read_record_body(opcode, length, body)
    except Exception as exc:  # malformed record body
        return f"malformed {_opname(opcode)} record: {exc}", opcode, length
    return None, opcode, length


def _name_losses(res: ScanResult) -> None:
    """Channel ids of the damaged chunks' losses -> topic names (channels seen anywhere)."""
    for d in res.damaged:
        d.lost = {(res.channels[k].topic if k in res.channels else f"channel {k}") if isinstance(k, int)
                  else k: n for k, n in d.lost.items()}


def _scan_chunk(res: ScanResult, path: str, pos: int, length: int, body: bytes) -> Damage | None:
    """Count a chunk into ``res``; a damaged one is recorded and returned (else None)."""
    rec = None
    try:
        rec = Chunk.read(ReadDataStream(io.BytesIO(body)))
    except Exception as exc:
        reason = f"malformed chunk header ({exc.__class__.__name__}: {exc})"
    else:
        try:
            records = breakup_chunk(rec, validate_crc=True)
        except Exception as exc:      # CRC, decompression, record framing
            reason = str(_damaged(exc, rec))
        else:
            n, first, last = _chunk_records(records, res)
            res.chunks.append(_ChunkRef(pos, rec.message_start_time if first is None else first,
                                        rec.message_end_time if last is None else last, n))
            return None
    d = Damage(path, pos, reason,
               rec.message_start_time if rec else None, rec.message_end_time if rec else None)
    res.damaged.append(d)
    return d


def _scan_record(res: ScanResult, rec: Any, in_summary: bool) -> bool:
    """Fold one non-chunk record into ``res``; returns whether the summary section began."""
    if isinstance(rec, Message) and not in_summary:
        res.loose_count += 1
        res.loose_sorted = res.loose_sorted and rec.log_time >= res.loose_last
        res.loose_last = rec.log_time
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
        stored = rec.data_section_crc
        if stored and stored != res.data_crc and not res.damaged:
            res.data_problem = (f"data section CRC mismatch (stored {stored:#010x}, computed "
                                f"{res.data_crc:#010x})")
        return True
    elif isinstance(rec, Statistics):
        res.statistics = rec
    return in_summary


def _summary_problem(path: str | os.PathLike[str], size: int) -> str:
    """Why the summary section cannot be trusted ('' if its CRC matches or none is stored).

    MCAP spec: the footer's summary_crc covers every byte from the summary start through the
    footer's summary_offset_start field; the summary (chunk indexes, statistics, schemas,
    channels) is otherwise not checksummed, and a reader trusting a damaged one reads the
    wrong chunks or in the wrong order.
    """
    footer = size - MAGIC_SIZE - 29          # footer record: opcode, length 20, u64, u64, u32
    if footer < MAGIC_SIZE:
        return ""
    with open(path, "rb") as f:
        f.seek(footer)
        opcode, length, start, _offsets, stored = struct.unpack("<BQQQI", f.read(29))
        if opcode != Opcode.FOOTER or length != 20 or not stored or not start:
            return ""
        if start > footer:
            return f"the footer's summary offset {start} lies past the footer"
        f.seek(start)
        crc, left = 0, footer + 25 - start
        while left > 0:
            block = f.read(min(left, 1 << 20))
            crc = zlib.crc32(block, crc)
            left -= len(block)
    if crc != stored:
        return f"summary section CRC mismatch (stored {stored:#010x}, computed {crc:#010x})"
    return ""


def _ends_with_magic(path: str | os.PathLike[str], size: int) -> bool:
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


def damage_hint(bag: str) -> str:
    """What to run about a damaged or truncated bag (appended to error messages)."""
    return f"`store-rig info {bag}` lists the damage; `store-rig info {bag} --recover NEW_BAG` keeps every intact chunk"


class McapFile:
    """One MCAP storage file of a bag: its facts and its messages.

    Parameters
    ----------
    path : the .mcap file.
    bag : the bag as the user named it (for messages).
    decompress : undo rosbag2 per-message zstd compression (``compression_mode: message``).
    """

    storage = "mcap"

    def __init__(self, path: str | os.PathLike[str], bag: str = "", decompress: bool = False):
        self.path = Path(path)
        self.bag = bag or str(path)
        self.decompress = decompress
        self.size = os.path.getsize(self.path)
        with open(self.path, "rb") as f:
            if f.read(MAGIC_SIZE) != MAGIC:
                raise BagError(f"{self.path}: not an MCAP file (bad magic bytes)")
        self.summary = None
        self._scan: ScanResult | None = None
        self.summary_problem = _summary_problem(self.path, self.size) if _ends_with_magic(self.path, self.size) else ""
        if _ends_with_magic(self.path, self.size) and not self.summary_problem:
            try:
                with open(self.path, "rb") as f:
                    self.summary = SeekingReader(f).get_summary()
            except Exception:  # any parse failure of the tail means "no usable index"
                self.summary = None
        if self.summary is not None and not self.summary.chunk_indexes:
            stats = self.summary.statistics
            if stats is None:
                self.summary = None    # no chunk index and no statistics: read by scanning
            elif stats.message_count:
                self._scan = scan(self.path)   # unchunked (rosbag2 "fastwrite"): messages loose
        if self.summary is None:
            self._scan = scan(self.path)
        self._decoders: dict = {}

    # ----------------------------------------------------------------- facts
    @property
    def indexed(self) -> bool:
        """The file has a footer and summary (chunk indexes, statistics)."""
        return self.summary is not None

    @property
    def truncated_at(self) -> int | None:
        return None if self.summary is not None else self._scan.truncated_at  # type: ignore[union-attr]  # scanned when no summary

    @property
    def problem(self) -> str:
        if self.summary is not None:
            return ""
        return self.summary_problem or self._scan.problem  # type: ignore[union-attr]  # scanned when no summary

    @property
    def start(self) -> int | None:
        """Log time (ns) of the file's first message (None: no messages)."""
        if self.summary is not None:
            stats = self.summary.statistics
            if stats is not None and stats.message_count:
                return stats.message_start_time
            return min((ci.message_start_time for ci in self.summary.chunk_indexes), default=None)
        return min(self._scan.first.values(), default=None)  # type: ignore[union-attr]  # scanned when no summary

    def scan(self, progress: Callable[[int], object] | None = None) -> ScanResult:
        """Full linear pass (CRC check of every chunk), resuming after unreadable records at
        the next chunk the chunk index knows; cached."""
        if self._scan is None:
            index = sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)  # type: ignore[union-attr]  # not scanned: a summary
            self._scan = scan(self.path, progress, [c.chunk_start_offset for c in index])
            with open(self.path, "rb") as f:
                for d in self._scan.damaged:
                    if d.region_end is not None:
                        self._region_losses(f, d, index)
        return self._scan

    def _region_losses(self, f: BinaryIO, d: Damage, index: list) -> None:
        """What the chunks indexed inside an unreadable region held."""
        for ci in index:
            if d.offset <= ci.chunk_start_offset < d.region_end:
                lost = self._damage(f, ci.chunk_start_offset, ci, "")
                for t, n in lost.lost.items():
                    d.lost[t] = d.lost.get(t, 0) + n
                d.start = _opt(min, d.start, lost.start)
                d.end = _opt(max, d.end, lost.end)

    def schemas_channels(self) -> tuple[dict[int, Schema], dict[int, Channel]]:
        if self.summary is not None:
            return self.summary.schemas, self.summary.channels
        return self._scan.schemas, self._scan.channels  # type: ignore[union-attr]  # scanned when no summary

    def topic_infos(self) -> list[TopicInfo]:
        """The file's topics (counts from the summary, or from the scan if not indexed)."""
        schemas, channels = self.schemas_channels()
        first: dict[int, int]
        last: dict[int, int]
        if self.summary is not None:
            stats = self.summary.statistics
            counts = dict(stats.channel_message_counts) if stats else {}
            first = last = {}
        else:
            counts, first, last = self._scan.counts, self._scan.first, self._scan.last  # type: ignore[union-attr]
        out = []
        for cid, ch in sorted(channels.items()):
            schema = schemas.get(ch.schema_id)
            try:
                offered = qosmod.load(ch.metadata.get("offered_qos_profiles", ""))
            except Exception:          # unreadable user data: the metadata.yaml's are used
                offered = []
            out.append(TopicInfo(
                name=ch.topic, type=schema.name if schema else "",
                schema_text=schema.data.decode("utf-8", "replace") if schema else "",
                schema_encoding=schema.encoding if schema else "",
                message_encoding=ch.message_encoding, offered_qos=offered,
                type_hash=ch.metadata.get("topic_type_hash", ""),
                count=counts.get(cid, 0), first_time=first.get(cid), last_time=last.get(cid)))
        return out

    def metadata_records(self) -> dict:
        """Metadata records, name -> dict."""
        if self.summary is None:
            return self._scan.metadata  # type: ignore[union-attr]  # scanned when no summary
        out = {}
        try:
            with open(self.path, "rb") as f:
                for m in SeekingReader(f).iter_metadata():
                    out[m.name] = dict(m.metadata)
        except Exception:    # a damaged metadata record: as if absent (info's scan names it)
            pass
        return out

    # -------------------------------------------------------------- messages
    def _decoder(self, schema: Schema | None, channel: Channel):
        key = channel.id
        if key not in self._decoders:
            from mcap_ros2.decoder import DecoderFactory

            if schema is None or not schema.data:
                raise BagError(f"{self.path}: topic {channel.topic}: no message definition in the "
                               "bag, cannot decode")
            try:
                decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)
            except Exception as exc:     # a schema text the decoder cannot parse
                raise BagError(f"{self.path}: topic {channel.topic}: the bag's definition of "
                               f"{schema.name} does not parse ({exc})") from None
            if decoder is None:
                raise BagError(f"{self.path}: topic {channel.topic}: cannot decode "
                               f"{channel.message_encoding!r} with a {schema.encoding!r} schema")
            self._decoders[key] = decoder
        return self._decoders[key]

    def messages(self, wanted: set | None, decode: bool, damage: list | None) -> Iterator[BagMessage]:
        """Messages in log-time order (ties: file order) of the topics ``wanted`` (None: all).

        A damaged chunk raises :class:`BagError`, or, with a ``damage`` list (recovery), is
        skipped and recorded there; then the chunks are those the linear scan found intact
        (:meth:`scan`), not those the summary indexes, so a damaged summary loses nothing.
        """
        res = self._scan
        refs: list[tuple[int, int, ChunkIndex | None]]
        if self.summary is not None and damage is None:
            refs = [(ci.message_start_time, ci.chunk_start_offset, ci)
                    for ci in self.summary.chunk_indexes]
        else:
            res = self.scan()
            if res.damaged:
                if damage is None:
                    raise self._error(res.damaged[0])
                damage.extend(res.damaged)
            refs = [(c.start, c.offset, None) for c in res.chunks]
        loose: Iterator[Message] = iter(())
        if res is not None and res.loose_count:
            loose = _loose_messages(self.path, res.valid_end)
            if not res.loose_sorted:       # out of order in the file: sorted in memory
                loose = iter(sorted(loose, key=lambda m: m.log_time))
        schemas, channels = self.schemas_channels()
        for m in self._merged(refs, loose, channels, wanted, damage):
            ch = channels[m.channel_id]
            yield self._make(schemas.get(ch.schema_id), ch, m, decode)

    def _make(self, schema: Schema | None, channel: Channel, m: Message, decode: bool) -> BagMessage:
        data = bytes(m.data)
        if self.decompress:
            data = _zstd_message(data, self.path, channel.topic, m.log_time)
        msg = self._decoder(schema, channel)(data) if decode else None
        return BagMessage(channel.topic, schema.name if schema else "", m.log_time,
                          m.publish_time, m.sequence, data, msg)

    def _merged(self, refs: list[tuple[int, int, ChunkIndex | None]], loose: Iterator[Message],
                channels: dict[int, Channel], wanted: Collection[str] | None, damage: list | None):
        """Message records of the chunks at ``refs`` ((first log time, offset, chunk index))
        and of ``loose`` (messages outside chunks, an iterator in log-time order), merged into
        log-time order (ties: file order); a chunk is read only once every message before its
        first log time has been emitted."""
        ids = None if wanted is None else {cid for cid, ch in channels.items() if ch.topic in wanted}
        heap: list = []
        order = 0

        def push(m: Message):
            nonlocal order
            if m.channel_id not in channels or (ids is not None and m.channel_id not in ids):
                return
            heapq.heappush(heap, (m.log_time, order, m))
            order += 1

        head = next(loose, None)
        with open(self.path, "rb") as f:
            for start, offset, index in sorted(refs, key=lambda r: (r[0], r[1])):
                while head is not None and head.log_time < start:
                    push(head)
                    head = next(loose, None)
                while heap and heap[0][0] < start:
                    yield heapq.heappop(heap)[2]
                try:
                    msgs = self._read_chunk(f, offset, ids)
                except ChunkDamaged as exc:
                    d = self._damage(f, offset, index, str(exc))
                    if damage is None:
                        raise self._error(d) from None
                    damage.append(d)
                    continue
                for m in msgs:
                    push(m)
        while head is not None:
            push(head)
            while heap and heap[0][0] <= head.log_time:
                yield heapq.heappop(heap)[2]
            head = next(loose, None)
        while heap:
            yield heapq.heappop(heap)[2]

    def _read_chunk(self, f: BinaryIO, offset: int, ids: Collection[int] | None) -> list:
        f.seek(offset)
        head = f.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            raise ChunkDamaged("the chunk index points past the end of the file")
        opcode, length = _RECORD_HEAD.unpack(head)
        if opcode != Opcode.CHUNK or length > self.size - offset - 9:
            raise ChunkDamaged(f"no chunk record at the offset its index gives ({_opname(opcode)}, "
                               f"{length} bytes)")
        try:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(length))))
        except Exception as exc:
            raise ChunkDamaged(f"malformed chunk header ({exc.__class__.__name__}: {exc})") from None
        return chunk_messages(chunk, ids)

    def _damage(self, f: BinaryIO, offset: int, index: ChunkIndex | None, reason: str) -> Damage:
        """The Damage of an indexed chunk: lost messages per topic from its message indexes."""
        d = Damage(str(self.path), offset, reason,
                   index.message_start_time if index else None, index.message_end_time if index else None)
        _, channels = self.schemas_channels()
        for _cid, pos in sorted((index.message_index_offsets if index else {}).items()):
            try:
                f.seek(pos)
                opcode, length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
                if opcode == Opcode.MESSAGE_INDEX and length < self.size:
                    _index_into(d, MessageIndex.read(ReadDataStream(io.BytesIO(f.read(length)))), channels)
            except Exception:        # an unreadable index: that channel's loss is not counted
                continue
        return d

    def _error(self, d: Damage) -> BagError:
        return BagError(f"{self.bag}: damaged: {d.describe()}; {damage_hint(self.bag)}")


def _loose_messages(path: str | os.PathLike[str], end: int) -> Iterator[Message]:
    """The Message records outside chunks of an MCAP file, in file order, up to byte ``end``
    (chunks are skipped by seeking)."""
    with open(path, "rb") as f:
        pos = MAGIC_SIZE
        f.seek(pos)
        while pos + 9 <= end:
            opcode, length = _RECORD_HEAD.unpack(f.read(9))
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                return
            if opcode == Opcode.MESSAGE:
                yield Message.read(ReadDataStream(io.BytesIO(f.read(length))), length)
            else:
                f.seek(length, os.SEEK_CUR)
            pos += 9 + length


def _zstd_message(data: bytes, path: str | os.PathLike[str], topic: str, log_time: int) -> bytes:
    """A message's CDR from rosbag2 per-message zstd compression."""
    import zstandard

    try:
        return zstandard.ZstdDecompressor().decompressobj().decompress(data)
    except zstandard.ZstdError as exc:
        raise BagError(f"{path}: {topic} message at log time {log_time * 1e-9:.6f} s does not "
                       f"decompress (compression_mode message, zstd: {exc})") from None


def _opt(fn: Callable[[list[int]], int], a: int | None, b: int | None) -> int | None:
    vals = [v for v in (a, b) if v is not None]
    return fn(vals) if vals else None
