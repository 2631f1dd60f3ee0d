"""What a bag holds and whether it is intact: the engine of ``store-rig info``.

:func:`bag_info` reads every chunk once (CRC-checked) and returns a :class:`BagInfo`:
topics, types, message counts, rates, start/end/duration, the storage facts (profile,
compression, chunk count) and an integrity verdict:

- ``ok``: footer, summary and indexes present, and the counts of the summary statistics
  equal what the chunks hold;
- ``truncated``: no valid footer/summary (e.g. the recorder was killed); the messages of
  every complete chunk are recovered and ``truncated_at`` gives the byte offset where the
  first incomplete or corrupt record starts;
- ``inconsistent``: indexed, but the summary disagrees with the chunks;
- ``mixed``: intact, but holding more than one run (:func:`store_rig.bag.runs.check`).

Rates are per topic, ``(count - 1) / (last - first)`` in Hz on the recorder's clock (sim
time for a sim-time run), i.e. the mean message rate over the topic's own span.
"""
from __future__ import annotations

import datetime as _dt
from dataclasses import asdict, dataclass, field

from . import runs
from .reader import BagReader, ScanResult
from .schema import nested_names
from .writer import STATUS_KEY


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


@dataclass
class BagInfo:
    path: str
    mcap_file: str
    file_size: int
    profile: str
    library: str
    metadata_yaml: str            # "closed", "recording (provisional)", "missing", ...
    integrity: str                # "ok", "truncated", "inconsistent"
    integrity_detail: str
    truncated_at: int | None
    recovered_bytes: int          # bytes of the file that hold usable records
    chunks: int
    message_count: int
    start_ns: int | None
    end_ns: int | None
    has_run_config: bool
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


def bag_info(path, progress: bool = False) -> BagInfo:
    """Inspect the bag at ``path`` (folder, metadata.yaml or .mcap); see module docstring.

    Raises :class:`store_rig.bag.reader.BagError` for a missing path or a non-bag.
    """
    reader = BagReader(path)
    bar = None
    cb = None
    if progress and reader.file_size > 50 * 2**20:
        from tqdm import tqdm

        bar = tqdm(total=reader.file_size, unit="B", unit_scale=True, desc="scanning", leave=False)
        last = [0]

        def advance(pos):
            bar.update(pos - last[0])
            last[0] = pos

        cb = advance
    try:
        res: ScanResult = reader.scan(progress=cb)
    finally:
        if bar is not None:
            bar.close()

    if reader.indexed:
        stats = reader._summary.statistics
        expected = dict(stats.channel_message_counts) if stats else {}
        got = {k: v for k, v in res.counts.items() if v}
        if stats is None:
            integrity, detail = "inconsistent", "summary has no statistics record"
        elif {k: v for k, v in expected.items() if v} != got or stats.message_count != res.message_count:
            integrity = "inconsistent"
            detail = (f"summary statistics count {stats.message_count} messages, "
                      f"chunks hold {res.message_count}")
        elif res.problem:
            integrity, detail = "inconsistent", f"indexed, but scanning stopped: {res.problem}"
        else:
            integrity = "ok"
            detail = (f"indexed: footer, summary, {len(reader._summary.chunk_indexes)} chunk indexes; "
                      f"all {len(res.chunks)} chunk CRCs match; counts agree with summary")
    else:
        integrity = "truncated"
        lost = res.file_size - res.valid_end
        detail = (f"no valid footer/summary ({res.problem}); recovered {res.message_count} messages "
                  f"from {len(res.chunks)} complete chunks; {lost} bytes after byte "
                  f"{res.valid_end} unreadable")

    mixed = runs.check(reader)
    if mixed:
        integrity = "mixed" if integrity == "ok" else integrity
        detail = "more than one run in the bag: " + "; ".join(mixed) + f" ({detail})"

    meta = reader.metadata
    if meta is None:
        meta_state = "missing" if reader.folder is not None else "n/a (bare .mcap file)"
    else:
        status = (meta.get("custom_data") or {}).get(STATUS_KEY)
        meta_state = {"closed": "closed", "recording": "provisional (written while recording)"}.get(
            status, "present")
        if status != "recording" and int(meta.get("message_count", -1)) != res.message_count:
            meta_state += f"; its message_count {meta.get('message_count')} != {res.message_count} in file"

    topics = []
    for name, ti in reader.topics.items():
        cid = ti.channel_id
        count = res.counts.get(cid, 0)
        first, last = res.first.get(cid), res.last.get(cid)
        rate = None
        if count > 1 and first is not None and last is not None and last > first:
            rate = (count - 1) / ((last - first) * 1e-9)
        rel = sorted({p.get("reliability", "?") for p in ti.offered_qos}) or ["?"]
        dur = sorted({p.get("durability", "?") for p in ti.offered_qos}) or ["?"]
        topics.append(TopicSummary(name, ti.type, count, first, last, rate, "/".join(rel),
                                   "/".join(dur), len(ti.offered_qos), nested_names(ti.schema_text)))
    firsts = [t.first_time for t in topics if t.first_time is not None]
    lasts = [t.last_time for t in topics if t.last_time is not None]
    return BagInfo(
        path=str(reader.folder or reader.mcap_path), mcap_file=str(reader.mcap_path),
        file_size=res.file_size, profile=res.header_profile, library=res.header_library,
        metadata_yaml=meta_state, integrity=integrity, integrity_detail=detail,
        truncated_at=None if reader.indexed else res.truncated_at,
        recovered_bytes=res.valid_end, chunks=len(res.chunks),
        message_count=res.message_count, start_ns=min(firsts) if firsts else None,
        end_ns=max(lasts) if lasts else None, has_run_config="store_rig.run_config" in res.metadata,
        topics=topics)


def _stamp(ns: int | None) -> str:
    if ns is None:
        return "-"
    s = ns * 1e-9
    if s > 9.5e8:  # a wall-clock time (after 2000): show the date too
        when = _dt.datetime.fromtimestamp(s, tz=_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]
        return f"{s:.3f} s ({when} UTC)"
    return f"{s:.6f} s (sim time)"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n}"


def format_info(info: BagInfo) -> str:
    """Human-readable report (what ``store-rig info`` prints)."""
    lines = [
        f"Bag:            {info.path}",
        f"File:           {info.mcap_file} ({_size(info.file_size)}, profile {info.profile or '-'}, "
        f"{info.chunks} chunks)",
        f"metadata.yaml:  {info.metadata_yaml}",
        f"Integrity:      {info.integrity.upper()}: {info.integrity_detail}",
    ]
    if info.truncated_at is not None:
        lines.append(f"Truncated at:   byte {info.truncated_at} of {info.file_size}")
    lines += [
        f"Run config:     {'stored (store_rig.run_config)' if info.has_run_config else 'none'}",
        f"Start:          {_stamp(info.start_ns)}",
        f"End:            {_stamp(info.end_ns)}",
        f"Duration:       {info.duration_s:.3f} s",
        f"Messages:       {info.message_count}",
        "",
    ]
    wn = max([len("topic")] + [len(t.name) for t in info.topics])
    wt = max([len("type")] + [len(t.type) for t in info.topics])
    lines.append(f"{'topic':<{wn}}  {'type':<{wt}}  {'count':>7}  {'rate Hz':>9}  qos (pubs)")
    for t in info.topics:
        rate = f"{t.rate_hz:9.2f}" if t.rate_hz is not None else f"{'-':>9}"
        lines.append(f"{t.name:<{wn}}  {t.type:<{wt}}  {t.count:>7}  {rate}  "
                     f"{t.reliability}/{t.durability} ({t.publishers})")
    return "\n".join(lines)
