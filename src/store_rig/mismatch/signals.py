"""Signal conditioning for the mismatch tool: gust from the probe, derivatives, noise floors.

The measured gust angle (seed 000 Sec. II, two-tube probe) is recovered from the pressure
difference Delta p = probe_gain q alpha_G seen through the probe's first-order pneumatic
lag tau (``sensors.gust_probe.lag``)::

    y = Delta p / (probe_gain q),  alpha_G = y + tau y'   (inverse of 1 / (tau s + 1))

after a zero-phase low-pass that keeps the band the structure responds to.  Derivatives are
fourth-order central differences.  A channel's white noise floor is read off its spectrum
well above the structural band, where the recording holds nothing but noise.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal


def derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """dx/dt by the 5-point central difference (error O(dt^4)); one-sided 2nd order at the ends."""
    x = np.asarray(x, dtype=float)
    d = np.empty_like(x)
    d[2:-2] = (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * dt)
    d[1] = (x[2] - x[0]) / (2 * dt)
    d[-2] = (x[-1] - x[-3]) / (2 * dt)
    d[0] = (-3 * x[0] + 4 * x[1] - x[2]) / (2 * dt)
    d[-1] = (3 * x[-1] - 4 * x[-2] + x[-3]) / (2 * dt)
    return d


def lowpass_zero_phase(x: np.ndarray, dt: float, cutoff: float, order: int = 4) -> np.ndarray:
    """Butterworth low-pass run forwards and backwards (no phase), odd-extension padding."""
    fs = 1.0 / dt
    if cutoff <= 0 or cutoff >= 0.5 * fs:
        return np.asarray(x, dtype=float).copy()
    sos = signal.butter(order, cutoff, fs=fs, output="sos")
    return signal.sosfiltfilt(sos, x, padtype="odd", padlen=min(len(x) - 1, int(3 * fs / cutoff)))


def lowpass_power_response(f: np.ndarray, dt: float, cutoff: float, order: int = 4) -> np.ndarray:
    """|H(f)|^2 of :func:`lowpass_zero_phase` (forward-backward: the square of the magnitude)."""
    if cutoff <= 0 or cutoff >= 0.5 / dt:
        return np.ones_like(f)
    sos = signal.butter(order, cutoff, fs=1.0 / dt, output="sos")
    _, h = signal.sosfreqz(sos, worN=f, fs=1.0 / dt)
    return np.abs(h) ** 4


GUST_CUTOFF = 150.0  # Hz, zero-phase low-pass of the probe signal


def gust_from_probe(delta_p: np.ndarray, dt: float, u: np.ndarray, probe_gain: float, rho: float,
                    lag: float, cutoff: float = GUST_CUTOFF) -> tuple[np.ndarray, np.ndarray]:
    """Gust angle alpha_G (rad) and its rate (rad/s) from the probe's pressure difference (Pa).

    ``u`` is the airspeed (m/s, scalar or per sample); ``lag`` the probe's first-order lag (s).
    """
    u = np.broadcast_to(np.asarray(u, dtype=float), np.shape(delta_p))
    q = 0.5 * rho * u * u
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.where(q > 1e-9, np.asarray(delta_p, dtype=float) / (probe_gain * np.maximum(q, 1e-9)), 0.0)
    y = lowpass_zero_phase(y, dt, cutoff)
    yd = derivative(y, dt)
    alpha = y + lag * yd
    return alpha, derivative(alpha, dt)


def white_noise_std(x: np.ndarray, dt: float, band: tuple[float, float] = (0.45, 0.95)) -> float:
    """Standard deviation of the white noise on ``x``, from the median Welch PSD level in a
    band given as fractions of the Nyquist frequency (default 180-380 Hz at 800 Hz).

    The median over many Welch bins is corrected to the mean of a chi^2 estimate.
    """
    fs = 1.0 / dt
    nper = min(1024, len(x))
    f, p = signal.welch(np.asarray(x, dtype=float), fs=fs, nperseg=nper, detrend="linear")
    sel = (f >= band[0] * fs / 2) & (f <= band[1] * fs / 2)
    if not np.any(sel):
        return float(np.std(np.diff(x)) / math.sqrt(2))
    nseg = max(1, 2 * len(x) // nper - 1)
    dof = 2 * nseg
    # median of chi2_dof / dof -> mean 1 correction (Wilson-Hilferty approximation)
    med_over_mean = (1 - 2 / (9 * dof)) ** 3
    level = float(np.median(p[sel])) / med_over_mean      # one-sided PSD, unit^2/Hz
    return math.sqrt(level * fs / 2)


def tukey(n: int, ramp: int) -> np.ndarray:
    """Flat window with half-cosine ramps of ``ramp`` samples at each end."""
    w = np.ones(n)
    ramp = max(1, min(ramp, n // 2))
    k = np.arange(ramp)
    r = 0.5 * (1 - np.cos(math.pi * (k + 0.5) / ramp))
    w[:ramp] = r
    w[n - ramp:] = r[::-1]
    return w


def fundamental_analytic(alpha: np.ndarray, dt: float, f0: float, rel_band: float = 0.35) -> np.ndarray:
    """Analytic signal z = A e^{i psi} of the gust's fundamental (band f0 (1 +- rel_band)).

    Zero-phase band-pass then the Hilbert transform; |z| is the envelope, arg z the phase.
    """
    fs = 1.0 / dt
    lo, hi = f0 * (1 - rel_band), min(f0 * (1 + rel_band), 0.45 * fs)
    sos = signal.butter(3, [lo, hi], btype="bandpass", fs=fs, output="sos")
    xb = signal.sosfiltfilt(sos, alpha, padtype="odd")
    return signal.hilbert(xb)


def dominant_frequency(x: np.ndarray, dt: float, fmin: float = 0.3, fmax: float = 40.0) -> float:
    """Frequency (Hz) of the largest spectral peak of ``x`` in [fmin, fmax], parabolic refined."""
    n = len(x)
    w = np.hanning(n)
    sp = np.abs(np.fft.rfft((x - np.mean(x)) * w))
    f = np.fft.rfftfreq(n, dt)
    sel = np.flatnonzero((f >= fmin) & (f <= fmax))
    if sel.size < 3:
        return float("nan")
    k = sel[np.argmax(sp[sel])]
    if 0 < k < len(sp) - 1:
        a, b, c = np.log(sp[k - 1] + 1e-300), np.log(sp[k] + 1e-300), np.log(sp[k + 1] + 1e-300)
        den = a - 2 * b + c
        off = 0.5 * (a - c) / den if den != 0 else 0.0
    else:
        off = 0.0
    return float((k + off) * (f[1] - f[0]))
