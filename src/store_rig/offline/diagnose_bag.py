"""One bag diagnosed against a model file, its input checked first: every sample finite and
within what the rig can produce, and a note when the bag is not intact (the diagnosis then
uses what could be read).  ``store-rig diagnose`` and ``design-test`` use it for one bag,
the campaign (:mod:`store_rig.commands.diagnose_many`) in each worker.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..mismatch.diagnose import Diagnosis
    from ..mismatch.recording import Recording


def check_samples(rec: Recording, path: str) -> None:
    """Every channel finite and within what the rig can produce (the import's limits),
    naming the channel and the first sample beyond (a model cannot be fitted to 1e300)."""
    import numpy as np

    from ..errors import UserError
    from .csv_format import CHANNEL_OF, LIMITS

    limit = {ch: LIMITS[col][0] for col, ch in CHANNEL_OF.items()}
    for ch, y in rec.channels.items():
        bad = np.flatnonzero(~np.isfinite(y) | (np.abs(y) > limit.get(ch, np.inf)))
        if bad.size:
            k = int(bad[0])
            raise UserError(f"{path}: channel {ch}: sample {k} (t = {k * rec.dt:.6g} s) is {y[k]:.4g}, "
                            f"not a reading of this rig" + (f" (|value| <= {limit[ch]:g})" if ch in limit else ""))


def note_integrity(path: str, rec: Recording) -> None:
    """Say so when the bag is not intact: the diagnosis then uses what could be read."""
    from ..bag.info import bag_info

    info = bag_info(path)
    if info.integrity != "ok":
        print(f"note: {path} is {info.integrity} ({info.integrity_detail}); diagnosing the {rec.n * rec.dt:.2f} s "
              f"of samples that could be read")


def diagnose_bag(bag: str, model: str, progress: bool = False) -> Diagnosis:
    """The diagnosis of one bag against the model file (input checked as for one bag)."""
    import os

    from ..errors import UserError
    from ..mismatch.bagio import read_recording
    from ..mismatch.diagnose import diagnose
    from ..model.config import load_run

    if not os.path.exists(bag):
        raise UserError(f"{bag}: no such bag")
    cfg = load_run(model)
    rec = read_recording(bag)
    check_samples(rec, bag)
    note_integrity(bag, rec)
    return diagnose(rec, cfg, progress=progress)
