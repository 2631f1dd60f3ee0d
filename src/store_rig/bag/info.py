"""What a bag holds and whether it is intact: the engine of ``store-rig info``.

:func:`bag_info` reads every chunk of every storage file once (CRC-checked) and returns a
:class:`BagInfo`: topics, types (from the schemas stored in the bag, so types never seen
here are listed too, marked when their interface is not installed), message counts, rates,
start/end/duration, the storage facts (layout, files, profile, chunk count) and an integrity
verdict, the worst over the files:

- ``ok``: footer, summary and indexes present, and the counts of the summary statistics
  equal what the chunks hold (sqlite3: ``PRAGMA quick_check`` passes);
- ``partial``: intact, but a copy made by ``--recover`` of a bag that lost data (the copy's
  ``store_rig.recovery`` record says what);
- ``inconsistent``: indexed, but the summary disagrees with the chunks;
- ``truncated``: no valid footer/summary (e.g. the recorder was killed); the messages of
  every complete chunk are readable and ``truncated_at`` gives the byte offset where the
  first incomplete record starts.  Independent readers (mcap ``make_reader``, rosbags)
  cannot open such a file until it is recovered: the report says so and gives the command;
- ``damaged``: a chunk fails its CRC check or does not decompress (listed with what it held);
- ``mixed``: intact, but holding more than one run (:func:`store_rig.bag.runs.check`).

Rates are per topic, ``(count - 1) / (last - first)`` in Hz on the recorder's clock (sim
time for a sim-time run), i.e. the mean message rate over the topic's own span.
"""
from __future__ import annotations

import datetime as _dt
import os
import shlex
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from . import runs
from .mcap_file import ScanResult
from .reader import BagReader
from .recover import RECOVERY_RECORD
from .schema import SchemaError, msg_text, nested_names
from .writer import STATUS_KEY

SEVERITY = ["ok", "partial", "inconsistent", "truncated", "damaged"]


@dataclass
class TopicSummary:
    name: str
    type: str
    count: int
    first_time: int | None
    last_time: int | None
    rate_hz: float | None
    reliability: str
    durability: str
    publishers: int
    nested_types: list = field(default_factory=list)
    installed: bool = True          # the type's interface definition is installed here


@dataclass
class FileSummary:
    path: str
    size: int
    profile: str
    library: str
    chunks: int
    integrity: str
    detail: str
    truncated_at: int | None = None
    recovered_bytes: int = 0        # bytes of the file that hold usable records


@dataclass
class BagInfo:
    path: str
    storage: str                  # "mcap" / "sqlite3"
    compression: str              # rosbag2_compression mode: "", "message", "file" (zstd)
    metadata_version: int | None  # metadata.yaml version (None: no metadata.yaml)
    file_size: int                # bytes, all storage files
    metadata_yaml: str            # "closed", "recording (provisional)", "missing", ...
    integrity: str                # see module docstring
    integrity_detail: str
    truncated_at: int | None      # byte offset in the first file that is not closed
    chunks: int
    message_count: int
    start_ns: int | None
    end_ns: int | None
    has_run_config: bool
    files: list = field(default_factory=list)       # FileSummary
    damaged: list = field(default_factory=list)     # one line per damaged chunk
    recover_command: str | None = None              # what to run when not intact
    topics: list = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9

    def as_dict(self) -> dict:
        d = asdict(self)
        d["duration_s"] = self.duration_s
        return d


def _check_file(f: Any, res: ScanResult) -> tuple[str, str]:
    """(integrity, detail) of one storage file from its scan."""
    if f.storage == "sqlite3":
        return ("damaged", res.problem) if res.problem else ("ok", "sqlite3: quick_check ok")
    if f.summary_problem:
        return "damaged", (f"{f.summary_problem}: the summary is not used; the data section, "
                           f"scanned instead, holds {res.message_count} messages in "
                           f"{len(res.chunks)} intact chunks" + (f" and {len(res.damaged)} damaged"
                                                                 if res.damaged else ""))
    if res.damaged:
        lost = sum(d.lost_count or 0 for d in res.damaged)
        n = len(res.chunks) + len(res.damaged)
        return "damaged", (f"{len(res.damaged)} of {n} chunks damaged ({lost} messages unreadable), "
                           f"{len(res.chunks)} intact" + ("" if f.indexed else f"; also {_truncated(res)}"))
    if not f.indexed:
        return "truncated", _truncated(res)
    if res.data_problem:
        return "damaged", (f"{res.data_problem} while all {len(res.chunks)} chunk CRCs match: a "
                           "record outside the chunks (a metadata record such as the stored run "
                           "configuration, a message index) is damaged")
    stats = f.summary.statistics
    got = {k: v for k, v in res.counts.items() if v}
    if stats is None:
        return "inconsistent", "summary has no statistics record"
    if {k: v for k, v in stats.channel_message_counts.items() if v} != got or stats.message_count != res.message_count:
        return "inconsistent", (f"summary statistics count {stats.message_count} messages, "
                                f"chunks hold {res.message_count}")
    if res.problem:
        return "inconsistent", f"indexed, but scanning stopped: {res.problem}"
    return "ok", (f"indexed: footer, summary, {len(f.summary.chunk_indexes)} chunk indexes; "
                  f"all {len(res.chunks)} chunk CRCs match; counts agree with summary")


def _truncated(res: ScanResult) -> str:
    return (f"no valid footer/summary ({res.problem}); {res.message_count} messages readable "
            f"from {len(res.chunks)} complete chunks; {res.file_size - res.valid_end} bytes after "
            f"byte {res.valid_end} unreadable")


def _scan_all(reader: BagReader, progress: bool) -> list[ScanResult]:
    bar = None
    if progress and reader.file_size > 50 * 2**20:
        from tqdm import tqdm

        bar = tqdm(total=reader.file_size, unit="B", unit_scale=True, desc="scanning", leave=False)
    out = []
    try:
        for f in reader.files:
            last = [0]

            def advance(pos: int, last: list[int] = last) -> None:
                bar.update(pos - last[0])  # type: ignore[union-attr]  # passed only with a bar
                last[0] = pos

            out.append(f.scan(progress=advance if bar is not None else None))
    finally:
        if bar is not None:
            bar.close()
    return out


def bag_info(path: str | os.PathLike[str], progress: bool = False) -> BagInfo:
    """Inspect the bag at ``path`` (folder, metadata.yaml or storage file); see module docstring.

    Raises :class:`store_rig.bag.reader.BagError` for a missing path or a non-bag.
    """
    reader = BagReader(path)
    scans = _scan_all(reader, progress)
    files, damaged = [], []
    for src, f, res in zip(reader.layout.files, reader.files, scans):
        integrity, detail = _check_file(f, res)
        files.append(FileSummary(str(src), res.file_size, res.header_profile, res.header_library,
                                 len(res.chunks), integrity, detail,
                                 None if f.indexed else res.truncated_at, res.valid_end))
        damaged += [d.describe() for d in res.damaged]
    integrity = max((fs.integrity for fs in files), key=SEVERITY.index)
    bad = [fs for fs in files if fs.integrity != "ok"]
    if len(files) == 1:
        detail = files[0].detail
    elif not bad:
        detail = f"all {len(files)} files intact"
    else:
        detail = "; ".join(f"{Path(fs.path).name}: {fs.integrity.upper()}: {fs.detail}" for fs in bad)
    records = {}
    for res in reversed(scans):
        records.update(res.metadata)
    recovery = records.get(RECOVERY_RECORD)
    if integrity == "ok" and recovery and recovery.get("complete") != "true":
        integrity = "partial"
        detail = (f"a recovered copy of {recovery.get('source')} that lost: "
                  + "; ".join((recovery.get("lost") or "?").splitlines())
                  + " (the copy itself is intact)")
    mixed = runs.check(reader)
    if mixed:
        integrity = "mixed" if integrity == "ok" else integrity
        detail = "more than one run in the bag: " + "; ".join(mixed) + f" ({detail})"
    topics = _topics(reader, scans)
    firsts = [t.first_time for t in topics if t.first_time is not None]
    lasts = [t.last_time for t in topics if t.last_time is not None]
    count = sum(res.message_count for res in scans)
    first_cut = next((fs.truncated_at for fs in files if fs.truncated_at is not None), None)
    return BagInfo(
        path=str(reader.folder or reader.mcap_path), storage=reader.layout.storage,
        compression=reader.layout.compression_mode,
        metadata_version=reader.layout.version, file_size=sum(fs.size for fs in files),
        metadata_yaml=_metadata_state(reader, count), integrity=integrity, integrity_detail=detail,
        truncated_at=first_cut, chunks=sum(fs.chunks for fs in files), message_count=count,
        start_ns=min(firsts) if firsts else None, end_ns=max(lasts) if lasts else None,
        has_run_config="store_rig.run_config" in records, files=files, damaged=damaged,
        recover_command=_recover_command(path, reader) if integrity in ("truncated", "damaged") else None,
        topics=topics)


def _metadata_state(reader: BagReader, count: int) -> str:
    meta = reader.metadata
    if meta is None:
        return "missing" if reader.folder is not None else "n/a (bare storage file)"
    status = (meta.get("custom_data") or {}).get(STATUS_KEY)
    state = {"closed": "closed", "recording": "provisional (written while recording)"}.get(status, "present")  # type: ignore[arg-type]
    if reader.layout.version is not None:
        state += f", version {reader.layout.version}"
    if reader.layout.ros_distro:
        state += f" ({reader.layout.ros_distro})"
    listed = meta.get("message_count")
    if status != "recording" and isinstance(listed, int) and listed != count:
        state += f"; its message_count {listed} != {count} in file"
    return state


def _topics(reader: BagReader, scans: list) -> list[TopicSummary]:
    """Per topic (by name, over every file): counts, span, rate, QoS, nested types."""
    stats: dict = {}
    for res in scans:
        for cid, n in res.counts.items():
            ch = res.channels.get(cid)
            if ch is None:
                continue
            s = stats.setdefault(ch.topic, [0, None, None])
            s[0] += n
            s[1] = res.first[cid] if s[1] is None else min(s[1], res.first[cid])
            s[2] = res.last[cid] if s[2] is None else max(s[2], res.last[cid])
    out = []
    for name, ti in reader.topics.items():
        count, first, last = stats.get(name, (0, None, None))
        rate = None
        if count > 1 and first is not None and last is not None and last > first:
            rate = (count - 1) / ((last - first) * 1e-9)
        rel = sorted({str(p.get("reliability", "?")) for p in ti.offered_qos}) or ["?"]
        dur = sorted({str(p.get("durability", "?")) for p in ti.offered_qos}) or ["?"]
        out.append(TopicSummary(name, ti.type, count, first, last, rate, "/".join(rel), "/".join(dur),
                                len(ti.offered_qos), nested_names(ti.schema_text), _installed(ti.type)))
    return out


def _installed(type_name: str) -> bool:
    try:
        msg_text(type_name)
        return True
    except SchemaError:
        return False


def _recover_command(path: str | os.PathLike[str], reader: BagReader) -> str:
    """``store-rig info BAG --recover NEW`` with a NEW that does not exist yet."""
    base = Path(str(reader.folder or reader.mcap_path.with_suffix(""))).as_posix().rstrip("/")
    new, k = f"{base}_recovered", 2
    while Path(new).exists():
        new, k = f"{base}_recovered{k}", k + 1
    return f"store-rig info {shlex.quote(str(path))} --recover {shlex.quote(new)}"


def _stamp(ns: int | None) -> str:
    if ns is None:
        return "-"
    s = ns * 1e-9
    if s > 9.5e8:  # a wall-clock time (after 2000): show the date too
        when = _dt.datetime.fromtimestamp(s, tz=_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]
        return f"{s:.3f} s ({when} UTC)"
    return f"{s:.6f} s (sim time)"


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n}"


def _file_lines(info: BagInfo) -> list[str]:
    out = []
    for fs in info.files:
        verdict = f", {fs.integrity.upper()}" if len(info.files) > 1 else ""
        what = ("sqlite3" if info.storage == "sqlite3"
                else f"profile {fs.profile or '-'}, {fs.chunks} chunks")
        out.append(f"File:           {fs.path} ({_size(fs.size)}, {what}{verdict})")
    return out


def format_info(info: BagInfo) -> str:
    """Human-readable report (what ``store-rig info`` prints)."""
    layout = (f"{info.storage}, {len(info.files)} file{'s' if len(info.files) > 1 else ''}"
              + (" (split bag)" if len(info.files) > 1 else "")
              + {"message": "; zstd per message", "file": "; zstd per file (sizes: decompressed)"}.get(
                  info.compression, ""))
    lines = [f"Bag:            {info.path}", f"Storage:        {layout}"] + _file_lines(info) + [
        f"metadata.yaml:  {info.metadata_yaml}",
        f"Integrity:      {info.integrity.upper()}: {info.integrity_detail}",
    ]
    lines += [f"Damaged:        {d}" for d in info.damaged]
    if info.truncated_at is not None:
        fs = next(f for f in info.files if f.truncated_at is not None)
        lines.append(f"Truncated at:   byte {fs.truncated_at} of {fs.size}"
                     + (f" ({Path(fs.path).name})" if len(info.files) > 1 else ""))
        lines.append("Readers:        independent readers (mcap make_reader, rosbags) cannot open "
                     "this bag until it is recovered; store-rig reads its complete chunks")
    if info.recover_command:
        lines.append(f"Recover with:   {info.recover_command}")
    lines += [
        f"Run config:     {'stored (store_rig.run_config)' if info.has_run_config else 'none'}",
        f"Start:          {_stamp(info.start_ns)}",
        f"End:            {_stamp(info.end_ns)}",
        f"Duration:       {info.duration_s:.3f} s",
        f"Messages:       {info.message_count}",
        "",
    ]
    wn = max([len("topic")] + [len(t.name) for t in info.topics])
    wt = max([len("type")] + [len(t.type) + 2 for t in info.topics])
    lines.append(f"{'topic':<{wn}}  {'type':<{wt}}  {'count':>7}  {'rate Hz':>9}  qos (pubs)")
    for t in info.topics:
        rate = f"{t.rate_hz:9.2f}" if t.rate_hz is not None else f"{'-':>9}"
        typ = t.type + ("" if t.installed else " *")
        lines.append(f"{t.name:<{wn}}  {typ:<{wt}}  {t.count:>7}  {rate}  "
                     f"{t.reliability}/{t.durability} ({t.publishers})")
    if any(not t.installed for t in info.topics):
        lines.append("* interface not installed here (listed from the bag's schema; play skips it)")
    return "\n".join(lines)
