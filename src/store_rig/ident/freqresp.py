"""Frequency-response identification of C(k) (seed 001 Sec. IV-V).

For each constant-frequency step of a gust sweep, the transfer function at the excitation
frequency is the ratio of the Fourier transforms of the unsteady and the quasi-steady
coefficient (seed 001 Eqs. 4, 8):

    C(k) = F[C_z,US](w) / F[C_z,QS](w),   k = w l / (2 u)   (seed 000's reduced frequency)

* quasi-steady coefficient: seed 001 evaluates the *static* aerodynamics at the measured
  angle of attack ("interpolating functions of the static aerodynamics ... at the same forced
  alpha measured in the dynamic test"): C_z,QS(t) = C_z0(alpha(t)) = a_z alpha - Delta C_z(alpha)
  (Eq. 10 of seed 000, the configured static curve);
* unsteady coefficient: the measured total C_z minus the non-circulatory ("added mass") part,
  which seed 001 takes from theory; in Eqs. (7)-(8) that part is the instantaneous
  s_z t_tau alpha', subtracted with a given s_z (default: the seed's published value),
  so C_z,US = C_z1 (+ C_z2) and, for the ONERA model, C(k) = (lambda + 2 i k delta / a) /
  (lambda + 2 i k) (:func:`onera_ck`);
* both signals have passed the same 4th-order Butterworth (the identification low-pass of
  :mod:`.conditioning`, applied to every signal), so the filter cancels in the ratio;
* trimming: the last 10 % of the step is dropped, the start trimmed by p in 50 uniform
  values between 30 % and 50 % (transients), each record then cut to whole cycles between
  upward zero crossings of C_z,QS, zero-padded to three times its length, and C(k) taken at
  the bin of the excitation frequency (bin 3 n_cycles, exactly on the frequency for whole
  cycles);
* uncertainty: the standard deviation over the 50 trims of gain and phase, root-sum-squared
  with a frequency-invariant instrument term of 1.5 % (taken, as in seed 001, as 1.5 % of the
  complex number: 1.5 % of the gain and 0.015 rad of phase); bands are 3 sigma.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from scipy import special

from ..model import params as P
from ..model.plant import stall_delta, static_coefficient

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

N_TRIMS = 50
TRIM_START = (0.30, 0.50)
TRIM_END = 0.10
PAD_FACTOR = 3
INSTRUMENT = 0.015


@dataclass
class CkPoint:
    """C(k) at one excitation frequency, with its 1-sigma uncertainty."""

    coefficient: str
    frequency: float        # Hz
    k: float                # reduced frequency w l / (2 u)
    real: float
    imag: float
    gain: float
    phase: float            # rad
    gain_sigma: float
    phase_sigma: float      # rad
    gain_sigma_trim: float
    phase_sigma_trim: float
    cycles: float           # mean number of whole cycles used per trim
    airspeed: float
    t_start: float
    t_end: float

    def as_dict(self) -> dict:
        return asdict(self)


def theodorsen(k: npt.ArrayLike) -> NDArray[np.complex128]:
    """Theodorsen's function C(k) = H1(2)(k) / (H1(2)(k) + i H0(2)(k))."""
    k = np.asarray(k, dtype=float)
    h1 = special.hankel2(1, k)
    h0 = special.hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def onera_ck(k: npt.ArrayLike, lam: float, delta: float, a: float) -> NDArray[np.complex128]:
    """Circulatory C(k) of Eq. (8): C_z1 / (a alpha) = (lambda + 2 i k delta / a) / (lambda + 2 i k)."""
    k = np.asarray(k, dtype=float)
    return (lam + 2j * k * delta / a) / (lam + 2j * k)


@njit(cache=True)
def _static_array(alpha: NDArray[np.float64], p: NDArray[np.float64], base: int) -> NDArray[np.float64]:
    out = np.empty(alpha.size)
    for i in range(alpha.size):
        out[i] = static_coefficient(alpha[i], p, base)
    return out


@njit(cache=True)
def _stall_array(alpha: NDArray[np.float64], p: NDArray[np.float64], base: int) -> NDArray[np.float64]:
    out = np.empty(alpha.size)
    for i in range(alpha.size):
        out[i] = stall_delta(alpha[i], p, base)[0]
    return out


def static_curve(rp: P.RigParams, coefficient: str, alpha: npt.ArrayLike) -> np.ndarray:
    """C_z0(alpha) of Eq. (10) for the configured static curve (vectorised plant function)."""
    base = P.P_L_BASE if coefficient == "L" else P.P_M_BASE
    return _static_array(np.ascontiguousarray(alpha, dtype=float), rp.vector(), base)


def stall_increment(rp: P.RigParams, coefficient: str, alpha: npt.ArrayLike) -> np.ndarray:
    """Delta C_z(alpha) of Eq. (10) (0 for |alpha| <= alpha_s)."""
    base = P.P_L_BASE if coefficient == "L" else P.P_M_BASE
    return _stall_array(np.ascontiguousarray(alpha, dtype=float), rp.vector(), base)


def _upward_crossings(x: np.ndarray) -> np.ndarray:
    return np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0] + 1


def transfer_at(c_us: np.ndarray, c_qs: np.ndarray, start: int, end: int,
                pad: int = PAD_FACTOR) -> tuple[complex, float, int] | None:
    """C at the excitation bin for one trim [start, end); None if fewer than 2 whole cycles.

    Returns (complex C, frequency in cycles per sample, number of cycles).
    """
    qs = c_qs[start:end]
    qs = qs - qs.mean()
    cr = _upward_crossings(qs)
    if cr.size < 3:
        return None
    i0, i1 = start + int(cr[0]), start + int(cr[-1])
    ncyc = cr.size - 1
    u = c_qs[i0:i1] - c_qs[i0:i1].mean()
    y = c_us[i0:i1] - c_us[i0:i1].mean()
    n = u.size
    # bin pad * ncyc of the DFT of the record zero-padded to pad * n samples, evaluated directly
    U, Y = _dft_bin(u, y, pad * ncyc, pad * n)
    if U == 0:
        return None
    return Y / U, ncyc / n, ncyc


@njit(cache=True)
def _dft_bin(u: NDArray[np.float64], y: NDArray[np.float64], kb: int, npad: int) -> tuple[complex, complex]:
    """Bin kb of the npad-point DFTs of u and y (zero-padded): sum_k x_k exp(-2 pi i kb k / npad)."""
    ur = ui = yr = yi = 0.0
    w = 2.0 * math.pi * kb / npad
    for k in range(u.size):
        ph = w * k
        cs, sn = math.cos(ph), math.sin(ph)
        ur += u[k] * cs
        ui -= u[k] * sn
        yr += y[k] * cs
        yi -= y[k] * sn
    return complex(ur, ui), complex(yr, yi)


def transfer_function(c_us: NDArray[np.float64], c_qs: NDArray[np.float64], fs: float, *, n_trims: int = N_TRIMS,
                      trim_start: tuple[float, float] = TRIM_START, trim_end: float = TRIM_END,
                      pad: int = PAD_FACTOR, instrument: float = INSTRUMENT) -> dict | None:
    """Seed 001's C(k) at the excitation frequency of one constant-frequency record.

    Returns a dict (value, gain, phase, sigmas, frequency in Hz, cycles) or None when no trim
    holds two whole cycles.
    """
    c_us = np.asarray(c_us, float)
    c_qs = np.asarray(c_qs, float)
    n = c_us.size
    end = int(round(n * (1.0 - trim_end)))
    vals, freqs, cycles = [], [], []
    for p in np.linspace(trim_start[0], trim_start[1], n_trims):
        r = transfer_at(c_us, c_qs, int(round(p * n)), end, pad)
        if r is None:
            continue
        vals.append(r[0])
        freqs.append(r[1] * fs)
        cycles.append(r[2])
    if len(vals) < 2:
        return None
    vals = np.array(vals)  # type: ignore[assignment]
    gains = np.abs(vals)
    phases = np.unwrap(np.angle(vals))
    g, ph = float(gains.mean()), float(phases.mean())
    sg_t, sp_t = float(gains.std(ddof=1)), float(phases.std(ddof=1))
    return {
        "value": g * complex(math.cos(ph), math.sin(ph)), "gain": g, "phase": ph,
        "gain_sigma": math.hypot(sg_t, instrument * g), "phase_sigma": math.hypot(sp_t, instrument),
        "gain_sigma_trim": sg_t, "phase_sigma_trim": sp_t,
        "frequency": float(np.mean(freqs)), "cycles": float(np.mean(cycles)), "trims": len(vals),
    }


def bode_plot(points: list[CkPoint], path: str, model_curves: dict | None = None, title: str = "") -> str:
    """Gain and phase of C(k) with 3-sigma bars beside Theodorsen's C(k); PNG at ``path``.

    ``model_curves``: label -> callable k -> complex C (e.g. the ONERA C(k) of the
    identified or configured coefficients).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    ks = np.array([p.k for p in points])
    kmax = max(0.5, 1.2 * ks.max()) if ks.size else 0.5
    kk = np.linspace(1e-3, kmax, 400)
    th = theodorsen(kk)
    ax1.plot(kk, np.abs(th), "k-", lw=1, label="Theodorsen C(k)")
    ax2.plot(kk, np.degrees(np.angle(th)), "k-", lw=1)
    for _i, (label, fn) in enumerate((model_curves or {}).items()):
        cc = fn(kk)
        ax1.plot(kk, np.abs(cc), ls="--", lw=1, label=label)
        ax2.plot(kk, np.degrees(np.angle(cc)), ls="--", lw=1)
    if points:
        g = np.array([p.gain for p in points])
        ph = np.degrees([p.phase for p in points])
        ax1.errorbar(ks, g, yerr=3 * np.array([p.gain_sigma for p in points]), fmt="o", ms=4, capsize=3,
                     label="measured (3 sigma)")
        ax2.errorbar(ks, ph, yerr=3 * np.degrees([p.phase_sigma for p in points]), fmt="o", ms=4, capsize=3)
    ax1.set_ylabel("|C(k)|")
    ax2.set_ylabel("phase of C(k), deg")
    ax2.set_xlabel("reduced frequency k = w l / (2 u)")
    ax1.grid(True, alpha=0.3)
    ax2.grid(True, alpha=0.3)
    ax1.legend(fontsize=8)
    if title:
        ax1.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
