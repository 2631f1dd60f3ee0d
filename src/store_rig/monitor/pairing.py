"""Blocks of several sensor channels joined by their first sample (ROS-free).

The ``lco_detector`` node classifies one channel with partners (the plunge RVDT for the
flutter margin, the gust probe as the excitation); ``store-rig analyze`` must join the
recorded blocks by the same rule to reproduce it, so both use :class:`BlockPairer`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

#: real time: blocks pending before one is released without its partners
PATIENCE = 4


class BlockPairer:
    """Release blocks in order of first sample once every channel in ``need`` has arrived.

    In sim time (``deterministic``) a block waits for its partners (lockstep delivers them);
    in real time a lost partner must not stall the stream: once :data:`PATIENCE` blocks are
    pending, the oldest goes on with the channels it has.
    """

    def __init__(self, need: Iterable[str], deterministic: bool):
        self.need = set(need)
        self.deterministic = bool(deterministic)
        self.pending: dict[int, dict] = {}      # first sample -> {channel: samples}

    def add(self, k0: int, channel: str, samples: NDArray[np.float64]) -> list[tuple[int, dict]]:
        """Take one block; return the (first sample, {channel: samples}) now complete, in order."""
        self.pending.setdefault(k0, {})[channel] = samples
        out = []
        for k in sorted(self.pending):
            got = self.pending[k]
            if not self.need <= set(got) and (self.deterministic or len(self.pending) < PATIENCE):
                break
            del self.pending[k]
            out.append((k, got))
        return out
