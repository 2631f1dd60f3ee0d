"""Is a gust cycle fit for identification?  Excitation and data checks, each with a reason.

A cycle publishes coefficients only if every check passes; otherwise the identifier
publishes the reason and no coefficients (issue 3).  The checks:

* missing data -- NaN/inf samples, a gap in a channel's sample indices, an out-of-order
  block, or the filter restart that follows any of them (:class:`DataEvent`);
* run conditions -- no airstream, an airspeed ramp, a condition change inside the cycle, the
  wrong DOF lock for the coefficient;
* gust off -- the gust-angle amplitude from the probe below ``min_gust_deg``;
* frequency far from resonance -- seed 000 Sec. III.C sets the gust "very close or equal to
  the plunge (or pitch) natural frequency"; |f / f_n - 1| > ``resonance_tolerance`` is refused;
* signal at the noise floor -- SNR of C_z below ``snr_min``; the noise of C_z is the
  transducers' white noise (declared in the stream or estimated, :func:`noise_from_data`)
  propagated through the conditioning and Eqs. (5)-(6) (:func:`snr`);
* ill-conditioned fit -- condition number of the regressor matrix (LSP) or of the Jacobian
  (output error) above the method's limit: a near single-harmonic cycle cannot separate
  three coefficients.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np


@dataclass(frozen=True)
class ExcitationLimits:
    """Thresholds of the checks (all configurable as node parameters)."""

    min_gust_deg: float = 0.1            # deg, gust-angle amplitude
    resonance_tolerance: float = 0.15    # |f / f_n - 1|
    snr_min: float = 2.0                 # C_z signal rms / broadband noise rms
    cond_max_lsp: float = 1.0e3          # unit-norm columns
    cond_max_oe: float = 1.0e4
    no_cycle_timeout: float = 2.0        # s without a gust cycle -> one "no excitation" report


@dataclass(frozen=True)
class DataEvent:
    """A stretch of samples [k0, k1) of a channel that cannot be used, and why."""

    channel: str
    k0: int
    k1: int
    cause: str          # "nan", "gap", "out_of_order", "settling"

    def describe(self, dt: float) -> str:
        n = self.k1 - self.k0
        what = {"nan": f"{n} non-finite sample{'s' if n != 1 else ''}",
                "gap": f"gap of {n} sample{'s' if n != 1 else ''}",
                "out_of_order": f"out-of-order block of {n} sample{'s' if n != 1 else ''} dropped",
                "settling": f"filter restart ({n} samples settling)"}.get(self.cause, self.cause)
        return f"{what} on {self.channel} at t = {self.k0 * dt:.4f} s"


def effective_noise(declared: float, quantization: float) -> float:
    """White-noise standard deviation of a channel: declared noise plus quantization q^2/12."""
    return math.sqrt(max(declared, 0.0) ** 2 + max(quantization, 0.0) ** 2 / 12.0)


def noise_from_data(x: np.ndarray) -> float:
    """Robust white-noise estimate from the second difference (signal curvature negligible
    at 800 Hz): sigma = 1.4826 MAD(x(i+1) - 2 x(i) + x(i-1)) / sqrt(6)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 8:
        return math.nan
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    mad = np.median(np.abs(d2 - np.median(d2)))
    return float(1.4826 * mad / math.sqrt(6.0))


def snr(c: np.ndarray, noise_rms: float) -> float:
    """Signal-to-noise ratio of a C_z record: rms of its noise-free part over the noise rms."""
    c = np.asarray(c, float)
    var = float(np.var(c))
    if not noise_rms > 0:
        return math.inf if var > 0 else 0.0
    return math.sqrt(max(var - noise_rms ** 2, 0.0)) / noise_rms


def gust_reason(alpha_g: np.ndarray, limits: ExcitationLimits) -> str:
    amp = math.degrees(math.sqrt(2.0) * float(np.std(alpha_g))) if alpha_g.size else 0.0
    if not amp >= limits.min_gust_deg:
        return f"gust off or too weak: alpha_G amplitude {amp:.3g} deg < {limits.min_gust_deg:g} deg"
    return ""


def frequency_reason(f: float, f_n: float, limits: ExcitationLimits) -> str:
    dev = abs(f / f_n - 1.0)
    if not dev <= limits.resonance_tolerance:
        return (f"excitation {f:.3g} Hz far from the natural frequency {f_n:.3g} Hz "
                f"(|f/f_n - 1| = {dev:.2f} > {limits.resonance_tolerance:g})")
    return ""


def snr_reason(value: float, coefficient: str, limits: ExcitationLimits) -> str:
    if not value >= limits.snr_min:
        return f"C_{coefficient} at the noise floor: SNR {value:.3g} < {limits.snr_min:g}"
    return ""


def condition_reason(cond: float, limit: float) -> str:
    if not cond <= limit:
        return (f"insufficient excitation: condition number {cond:.3g} > {limit:g} "
                "(too close to a single harmonic to separate the coefficients)")
    return ""


def events_reason(events: Iterable[DataEvent], k0: int, k1: int, dt: float) -> str:
    """Reason naming the data events that overlap samples [k0, k1), or ''."""
    hit = [e for e in events if e.k0 < k1 and e.k1 > k0]
    if not hit:
        return ""
    parts = [e.describe(dt) for e in hit[:3]]
    more = f" (+{len(hit) - 3} more)" if len(hit) > 3 else ""
    return "missing data: " + "; ".join(parts) + more
