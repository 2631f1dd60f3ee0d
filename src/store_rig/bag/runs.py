"""Whether a bag holds exactly one run: the check behind the recorder's and ``store-rig info``'s
verdict on mixed runs.

Every stream of a run (GustState, PlantState, SensorSamples) counts its blocks up by
``first_sample`` from 0; a block on a topic whose ``first_sample`` repeats or goes back behind
the stream's latest is another run's (two runs publishing on one topic: duplicated or
overlapping samples).  Every RunConditions carries the id of its run (``run_id``, empty in
bags recorded before it existed); two ids in one bag are two runs.  Reads the CDR bytes
directly (no ROS install needed), a few bytes per message.
"""
from __future__ import annotations

import struct
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .reader import BagReader

STREAM_TYPES = frozenset(f"store_rig_msgs/msg/{t}" for t in ("GustState", "PlantState", "SensorSamples"))
CONDITIONS_TYPE = "store_rig_msgs/msg/RunConditions"


def _align(pos: int, size: int) -> int:
    return pos + (-(pos - 4)) % size           # CDR alignment counts from the encapsulation header


def _string(data: bytes, pos: int) -> tuple[str, int]:
    pos = _align(pos, 4)
    (n,) = struct.unpack_from("<I", data, pos)
    return bytes(data[pos + 4:pos + 3 + n]).decode("utf-8", "replace"), pos + 4 + n


def _after_header(data: bytes) -> int:
    """Offset just after a leading std_msgs/Header (stamp, frame_id)."""
    return _string(data, 12)[1]


def first_sample(data: bytes) -> int:
    """``first_sample`` of a stream message (it follows the header)."""
    return struct.unpack_from("<Q", data, _align(_after_header(data), 8))[0]


def run_id(data: bytes) -> str:
    """``run_id`` of a RunConditions message ("" when the message predates the field)."""
    pos = _align(_after_header(data), 8) + 5 * 8 + 1        # five float64, dof_mode
    for _ in range(2):                                       # aero_model, configuration
        pos = _string(data, pos)[1]
    return _string(data, pos)[0] if _align(pos, 4) + 4 <= len(data) else ""


class RunCheck:
    """Feed every message (:meth:`add`); :attr:`problems` says how the bag mixes runs."""

    def __init__(self):
        self._latest: dict[str, int] = {}        # topic -> highest first_sample so far
        self._behind: dict[str, list] = {}       # topic -> [count, (first k0, latest then)]
        self.run_ids: dict[str, str] = {}        # run id -> topic it was first heard on

    def add(self, topic: str, type_name: str, data: bytes) -> None:
        try:
            if type_name in STREAM_TYPES:
                k0 = first_sample(data)
                latest = self._latest.get(topic)
                if latest is not None and k0 <= latest:
                    self._behind.setdefault(topic, [0, (k0, latest)])[0] += 1
                self._latest[topic] = k0 if latest is None else max(k0, latest)
            elif type_name == CONDITIONS_TYPE:
                rid = run_id(data)
                if rid:
                    self.run_ids.setdefault(rid, topic)
        except (struct.error, IndexError):
            pass        # an undecodable message is the bag reader's and the analysis' concern

    @property
    def problems(self) -> list[str]:
        out = [f"{t}: {n} blocks repeat or go back in first_sample (the first at sample {k0} after {latest}), "
               "so more than one run published on it" for t, (n, (k0, latest)) in sorted(self._behind.items())]
        if len(self.run_ids) > 1:
            out.append("RunConditions of " + str(len(self.run_ids)) + " runs: "
                       + ", ".join(f"{rid} ({t})" for rid, t in sorted(self.run_ids.items())))
        return out


def check(reader: BagReader) -> list[str]:
    """Problems of a :class:`store_rig.bag.BagReader`'s bag (empty: it holds one run)."""
    wanted = [n for n, t in reader.topics.items() if t.type in STREAM_TYPES or t.type == CONDITIONS_TYPE]
    rc = RunCheck()
    for m in reader.messages(wanted, damage=[]):    # damaged chunks: named by info's scan
        rc.add(m.topic, m.type, m.data)
    return rc.problems
