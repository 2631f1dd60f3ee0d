"""How closely the live results in a bag must equal ``store-rig analyze``'s offline ones.

The live nodes and ``analyze`` run the same code on the same samples, so on the same machine
the results are bit-identical (``exact``).  On another CPU the compiled kernels and the BLAS
round differently (1 ulp = 2.2e-16 relative), and the output-error fit turns that into more:
its Brent search stops anywhere within its window of ``1e-6 |log lambda| + 1e-10``
(:mod:`store_rig.ident.output_error`), so two machines may stop up to ~4 such windows apart
-- at most ~2e-5 in lambda over the search range -- and every quantity evaluated at the fit
moves with it (measured on an AMD EPYC against the reference bags: 1e-9 .. 2.2e-5 relative in
``output_error`` values, standard errors and re-simulated loops; 4.8e-10 in the LCO results).
``cross-machine`` bounds each field by what its computation can explain:

- coefficient ``values``: ``|live - offline| <= max(0.01 stderr, 1e-4 |value|)`` -- a hundredth
  of the value's own standard error changes no conclusion (a z-score by 0.01), and 1e-4 is
  5x the Brent window for estimates so precise that a hundredth of their error is below it;
- quantities evaluated at the fitted coefficients (``stderr``, ``scatter``,
  ``condition_number``, ``loop_simulated``): relative 1e-3 of the field's largest magnitude,
  ~10x the Brent window times the sensitivities seen (<= 5), and a tenth of the last digit a
  standard error is read to;
- quantities computed from the samples without a stopping rule (``snr``, ``frequency``,
  ``airspeed``, ``theta0``, ``loop_alpha``, ``loop_measured``, every LCO number): relative
  1e-7 -- ~5e8 ulp, 200x the largest difference measured, while a real change of the data
  or the method (a sample, a condition, a filter) moves them by far more;
- labels, reasons, counts and names: equal.

Arrays are compared against their largest magnitude (not element by element, where a zero
crossing would make any rounding "relative 1").  NaN equals NaN, an infinity the same
infinity.  A number ``REL`` instead applies one relative bound to every numeric field.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

#: identification fields by how they are computed (see the module docstring)
FITTED = ("stderr", "scatter", "condition_number", "loop_simulated")
COMPUTED = ("snr", "frequency", "airspeed", "theta0", "loop_alpha", "loop_measured")


@dataclass(frozen=True)
class LiveTolerance:
    """Bounds of the live/offline comparison; ``reason`` says why this one applies."""

    name: str
    computed_rel: float          # quantities computed from the samples (relative)
    fitted_rel: float            # quantities evaluated at the fitted coefficients (relative)
    values_stderr: float         # coefficient values: this fraction of their standard error ...
    values_rel: float            # ... or this relative difference, whichever is larger
    reason: str = ""

    def with_reason(self, reason: str) -> "LiveTolerance":
        return LiveTolerance(self.name, self.computed_rel, self.fitted_rel, self.values_stderr,
                             self.values_rel, reason)

    def to_json(self) -> dict:
        return {"name": self.name, "computed_rel": self.computed_rel, "fitted_rel": self.fitted_rel,
                "values_stderr_fraction": self.values_stderr, "values_rel": self.values_rel,
                "reason": self.reason}

    def field_within(self, key: str, live: npt.ArrayLike, offline: npt.ArrayLike,
                     stderr: NDArray[np.float64] | None = None) -> bool:
        """Whether identification field ``key`` agrees (``stderr``: the values' standard errors)."""
        if key == "values":
            return within(live, offline, self.values_rel, elementwise=True,
                          floor=None if stderr is None else self.values_stderr * stderr)
        return within(live, offline, self.fitted_rel if key in FITTED else self.computed_rel)


EXACT = LiveTolerance("exact", 0.0, 0.0, 0.0, 0.0)
CROSS_MACHINE = LiveTolerance("cross-machine", 1e-7, 1e-3, 0.01, 1e-4)
NAMES = {"exact": EXACT, "cross-machine": CROSS_MACHINE}


def uniform(rel: float) -> LiveTolerance:
    """One relative bound for every numeric field."""
    return LiveTolerance(f"relative {rel:g}", rel, rel, 0.0, rel, "given on the command line")


def parse(text: str) -> LiveTolerance | str:
    """``auto``, ``exact``, ``cross-machine`` or a relative bound > 0; ValueError otherwise."""
    if text == "auto" or text in NAMES:
        return text if text == "auto" else NAMES[text]
    try:
        rel = float(text)
    except ValueError:
        rel = float("nan")
    if not rel > 0 or rel == float("inf"):
        raise ValueError(f"expected auto, exact, cross-machine or a relative bound > 0, got {text!r}")
    return uniform(rel)


def within(a: npt.ArrayLike, b: npt.ArrayLike, rel: float, *, elementwise: bool = False,
           floor: npt.ArrayLike | None = None) -> bool:
    """``a`` and ``b`` (numbers or arrays) agree within ``rel`` of the larger magnitude (of each
    element with ``elementwise``, else of the whole array) or within ``floor`` (absolute, per
    element); NaN equals NaN, an infinity the same infinity, -0.0 equals 0.0."""
    a = np.atleast_1d(np.asarray(a, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    if a.shape != b.shape:
        return False
    if a.tobytes() == b.tobytes():
        return True
    same = (np.isnan(a) & np.isnan(b)) | (a == b)
    fin = np.isfinite(a) & np.isfinite(b)
    if not np.all(same | fin):
        return False
    mag = np.maximum(np.abs(np.where(fin, a, 0.0)), np.abs(np.where(fin, b, 0.0)))
    allow = rel * (mag if elementwise else np.max(mag, initial=0.0))
    if floor is not None:
        f = np.atleast_1d(np.asarray(floor, dtype=float))
        if f.shape == a.shape:
            allow = np.maximum(allow, np.where(np.isfinite(f), f, 0.0))
    diff = np.abs(np.where(fin, a - b, 0.0))
    return bool(np.all(diff <= allow))
