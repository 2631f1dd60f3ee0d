"""``store-rig info --recover``: what is readable of a bag, copied into a new closed bag, and
exactly what was not.

Every intact chunk of every storage file is copied (a damaged chunk is skipped and the
chunks after it are kept); the lost part is reported per damaged chunk (file, byte offset,
log-time span, messages per topic from the chunk's message index) and per truncated file
(the bytes after the last complete record, with the log time of the last message kept).
The new bag carries a Metadata record ``store_rig.recovery`` (source, whether anything was
lost, the report), so ``store-rig info`` on it says PARTIAL, never OK, when data was lost.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from .mcap_file import Damage
from .reader import BagReader
from .writer import BagWriter

if TYPE_CHECKING:
    from .db3 import Db3File
    from .mcap_file import McapFile

RECOVERY_RECORD = "store_rig.recovery"


@dataclass
class Recovery:
    """What :func:`recover` copied and lost."""

    source: str
    destination: str
    copied: int = 0
    damaged: list = field(default_factory=list)      # Damage
    truncated: list = field(default_factory=list)    # one line per truncated file
    suspect: list = field(default_factory=list)      # one line per file whose data CRC fails

    @property
    def complete(self) -> bool:
        return not self.damaged and not self.truncated and not self.suspect

    def lost_lines(self) -> list[str]:
        """One line per lost (or doubtful) region (empty when nothing was lost)."""
        return [d.describe() for d in self.damaged] + list(self.truncated) + list(self.suspect)

    def report(self) -> str:
        """What ``store-rig info --recover`` prints."""
        lines = [f"recovered {self.copied} messages into {self.destination}"]
        if self.complete:
            lines.append("nothing lost: every chunk of the source was intact")
        else:
            lines.append(f"PARTIAL: lost {_lost_total(self.damaged, self.truncated)}:")
            lines += [f"  {line}" for line in self.lost_lines()]
        return "\n".join(lines)

    def record(self) -> dict:
        """The ``store_rig.recovery`` metadata record."""
        return {"source": self.source, "complete": str(self.complete).lower(),
                "copied": str(self.copied), "lost": "\n".join(self.lost_lines())}


def _lost_total(damaged: list, truncated: list) -> str:
    counted = [d.lost_count for d in damaged if d.lost_count is not None]
    parts = []
    if damaged:
        parts.append(f"{sum(counted)} messages in {len(damaged)} damaged chunk(s)"
                     + ("" if len(counted) == len(damaged) else " (some not countable)"))
    if truncated:
        parts.append(f"the unreadable end of {len(truncated)} file(s)")
    return " and ".join(parts) or "no message, but a record outside the chunks is damaged"


def _truncation(f: McapFile | Db3File) -> str | None:
    """The lost tail of a file that is not closed (None if it is)."""
    res = f.scan()
    if res.truncated_at is None or res.data_end:    # complete, or cut only in the summary
        return None
    last = max(res.last.values(), default=None)
    after = "" if last is None else f" (after log time {last * 1e-9:.6f} s, the last message kept)"
    return (f"{Path(f.path).name}: bytes {res.valid_end}-{res.file_size} unreadable{after}: "
            f"{res.problem}; the messages there cannot be counted")


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str], overwrite: bool = False) -> Recovery:
    """Copy every readable message of the bag ``src`` into a new, closed and indexed bag
    ``dst`` (see module docstring).

    Topics keep their type, schema text, offered QoS and type hash; messages keep their log
    time, publish time, sequence and bytes; the stored run configuration is carried over.
    """
    reader = BagReader(src)
    out = Recovery(str(src), str(dst))
    writer = BagWriter(dst, run_config=reader.run_config, overwrite=overwrite)
    try:
        for name, ti in reader.topics.items():
            writer.add_topic(name, ti.type, ti.offered_qos, ti.type_hash, schema_text=ti.schema_text)
        damage: list[Damage] = []
        for m in reader.messages(damage=damage):
            writer.write(m.topic, m.data, m.log_time, m.publish_time, m.sequence)
            out.copied += 1
        out.damaged = damage
        out.truncated = [t for t in map(_truncation, reader.files) if t]
        out.suspect = [f"{Path(f.path).name}: {f.scan().data_problem}: the metadata records copied "
                       "(run configuration) may be wrong" for f in reader.files if f.scan().data_problem]
        writer.add_metadata(RECOVERY_RECORD, out.record())
    except BaseException as exc:
        writer.add_metadata(RECOVERY_RECORD, {"source": str(src), "complete": "false",
                                              "copied": str(out.copied),
                                              "lost": f"recovery stopped: {exc}"})
        raise
    finally:
        writer.close()
    return out
