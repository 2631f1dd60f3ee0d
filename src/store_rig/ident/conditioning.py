"""Signal conditioning for identification: matched filters, difference stencils, sensor fusion.

Matched conditioning
--------------------
Seed 000 (Sec. III.C) uses the accelerations *after* a low-pass filter and velocities from a
three-point formula.  The accelerometers' Butterworth (4th order, 50 Hz by default) lags
12.8 deg at 4.29 Hz, and C_z of Eqs. (5)-(6) is a small difference of large inertia and
stiffness terms (at resonance m h'' and K_h h cancel to about 3 %), so one filtered term
beside unfiltered ones ruins C_z.  Every signal entering an identification is therefore
passed through the *same* chain of linear filters:

* each channel gets the conditioning elements of the other used channels that it lacks
  (the accelerometer Butterworth for the RVDTs and the probe, the probe's pneumatic lag for
  the RVDTs and accelerometers, integer transport delays), with the same digital realisation
  as :mod:`store_rig.model.sensors`;
* all channels then pass an identification low-pass (Butterworth, 4th order, default cut-off
  2.5 times the natural frequency of the free DOF), the "same 4th-order Butterworth" of seed
  001 for the frequency response.

The chain is causal and linear, so it commutes with the linear relations used (Eqs. 5-8 with
constant u; differences) and the relation between the conditioned signals is exact; its
phase lag is harmless because it is identical on every signal.  Nonlinear functions of the
signals (Delta C_z(alpha) of Eq. 10) are evaluated on the raw samples and conditioned
afterwards (:meth:`ConditioningChain.apply_offline`).

Fusion of displacement and acceleration transducers
---------------------------------------------------
The improved estimator uses a minimum-variance combination of the RVDT displacement y and
the accelerometer a of the same DOF.  With white noise of standard deviations s_y and s_a,
the Wiener-optimal acceleration estimate at angular frequency w is

    z''_hat = a - X(w) (a - D2 y),   X(w) = (w^2 K s_y^2 + m s_a^2) / (m w^4 s_y^2 + m s_a^2)

which minimises the noise of K z + m z'' (the C_z of Eqs. 5-6) at every frequency: near
resonance it takes the displacement (its noise is multiplied by |K - m w^2| ~ 0), above it
the accelerometer.  (a - D2 y) contains noise only, so X changes no signal, whatever its
realisation; X is zero-phase and is applied as a symmetric FIR with all other signals
delayed by its half length (streaming-safe).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from scipy import signal

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

#: decay to this fraction counts as "settled" after a filter (re)start
SETTLE_FRACTION = 1.0e-4


@dataclass(frozen=True)
class Element:
    """One linear conditioning element: ``("butter", fc_hz, order)``, ``("lag", tau_s)`` or
    ``("delay", n_samples)``."""

    kind: str
    a: float
    b: int = 0

    def settle_samples(self, fs: float) -> int:
        """Samples until a start transient has decayed to :data:`SETTLE_FRACTION`."""
        ln = math.log(1.0 / SETTLE_FRACTION)
        if self.kind == "butter":
            # slowest pole pair of a Butterworth of order n: damping sin(pi / (2 n))
            zeta = math.sin(math.pi / (2 * self.b))
            return int(math.ceil(ln / (zeta * 2 * math.pi * self.a) * fs))
        if self.kind == "lag":
            return int(math.ceil(ln * self.a * fs))
        return int(self.a)


def channel_elements(sensor_cfg: dict, dt: float) -> list[Element]:
    """Analog conditioning of one ``sensors.<channel>`` section as elements."""
    out = []
    if sensor_cfg["lowpass_hz"] > 0:
        out.append(Element("butter", float(sensor_cfg["lowpass_hz"]), int(sensor_cfg["lowpass_order"])))
    if sensor_cfg["lag"] > 0:
        out.append(Element("lag", float(sensor_cfg["lag"])))
    n_delay = int(round(sensor_cfg["delay"] / dt))
    if n_delay > 0:
        out.append(Element("delay", float(n_delay)))
    return out


@njit(cache=True)
def sos_run(sos: NDArray[np.float64], z: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Second-order sections, transposed direct form II; ``z`` (n_sections, 2) is updated."""
    y = np.empty(x.size)
    ns = sos.shape[0]
    for n in range(x.size):
        v = x[n]
        for s in range(ns):
            out = sos[s, 0] * v + z[s, 0]
            z[s, 0] = sos[s, 1] * v - sos[s, 4] * out + z[s, 1]
            z[s, 1] = sos[s, 2] * v - sos[s, 5] * out
            v = out
        y[n] = v
    return y


def sos_rest(sos: np.ndarray, x0: float) -> np.ndarray:
    """State of :func:`sos_run` at rest with constant input ``x0``."""
    z = np.zeros((sos.shape[0], 2))
    v = x0
    for s in range(sos.shape[0]):
        b0, b1, b2, _, a1, a2 = sos[s]
        g = (b0 + b1 + b2) / (1.0 + a1 + a2)
        out = g * v
        z[s, 1] = b2 * v - a2 * out
        z[s, 0] = out - b0 * v
        v = out
    return z


def lag_section(tau: float, fs: float) -> np.ndarray:
    """1 / (tau s + 1) by the bilinear transform, as one section (same as the sensor's)."""
    k = 2.0 * tau * fs
    return np.array([[1.0 / (k + 1.0), 1.0 / (k + 1.0), 0.0, 1.0, (1.0 - k) / (k + 1.0), 0.0]])


@functools.lru_cache(maxsize=64)
def _butter_sos(order: int, cutoff: float, fs: float) -> np.ndarray:
    """Low-pass Butterworth sections (a channel's chain is restarted after every gap, and
    the same few designs recur: each is computed once)."""
    return np.ascontiguousarray(signal.butter(order, cutoff, fs=fs, output="sos"))


class _Stage:
    """Streaming state of one element; ``start(x0)`` puts it at rest at value x0."""

    def __init__(self, el: Element, fs: float):
        self.el = el
        self.state: np.ndarray = None  # type: ignore[assignment]  # set by start() before run()
        if el.kind == "butter":
            self.sos = _butter_sos(int(el.b), float(el.a), float(fs)).copy()
        elif el.kind == "lag":
            self.sos = lag_section(el.a, fs)
        else:
            self.n = int(el.a)

    def start(self, x0: float) -> None:
        if self.el.kind == "delay":
            self.state = np.full(self.n, x0)
        else:
            self.state = sos_rest(self.sos, x0)

    def run(self, x: np.ndarray) -> np.ndarray:
        if self.el.kind != "delay":
            return sos_run(self.sos, self.state, np.ascontiguousarray(x, dtype=float))
        joined = np.concatenate((self.state, x))
        self.state = joined[x.size:]
        return joined[:x.size]


class ConditioningChain:
    """Causal chain of elements for one channel, fed block by block.

    Non-finite input samples give NaN output and restart the chain at the next finite
    sample (at rest at that value); :attr:`settle` samples after each (re)start are reported
    as not settled.  ``process`` returns ``(y, settled)``.
    """

    def __init__(self, elements: list[Element], fs: float):
        self.elements = list(elements)
        self.fs = fs
        self.stages = [_Stage(e, fs) for e in self.elements]
        self.settle = max((e.settle_samples(fs) for e in self.elements), default=0)
        self.running = False
        self.since_start = 0
        self.starts = 0               # (re)starts so far

    def reset(self) -> None:
        self.running = False

    def process(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        y = np.full(x.size, np.nan)
        settled = np.zeros(x.size, dtype=bool)
        finite = np.isfinite(x)
        i = 0
        n = x.size
        while i < n:
            if not finite[i]:
                self.running = False
                j = i + 1
                while j < n and not finite[j]:
                    j += 1
                i = j
                continue
            j = i + 1
            while j < n and finite[j]:
                j += 1
            seg = x[i:j]
            if not self.running:
                for st in self.stages:
                    st.start(seg[0])
                self.running = True
                self.since_start = 0
                self.starts += 1
            out = seg
            for st in self.stages:
                out = st.run(out)
            y[i:j] = out
            idx = self.since_start + np.arange(j - i)
            settled[i:j] = idx >= self.settle
            self.since_start += j - i
            i = j
        return y, settled

    def apply_offline(self, x: np.ndarray) -> np.ndarray:
        """The chain over a whole array from rest at its first value (fresh states)."""
        chain = ConditioningChain(self.elements, self.fs)
        return chain.process(x)[0]

    def impulse_response(self, n: int) -> np.ndarray:
        """First ``n`` samples of the chain's response to a unit impulse from zero state."""
        x = np.zeros(n)
        x[0] = 1.0
        chain = ConditioningChain(self.elements, self.fs)
        for st in chain.stages:
            st.start(0.0)
        chain.running = True
        out = x
        for st in chain.stages:
            out = st.run(out)
        return out


def matched_chains(channel_elements_map: dict, ident: Element, fs: float) -> dict:
    """Per channel the chain that makes every channel's total conditioning identical.

    ``channel_elements_map``: channel -> its own analog elements.  Each chain holds the
    elements of the union that the channel lacks, plus ``ident`` (identification low-pass).
    Returns channel -> :class:`ConditioningChain`; the key ``"*"`` holds the full chain
    (union + ident) for derived raw quantities such as Delta C_z(alpha).
    """
    union: list[Element] = []
    for els in channel_elements_map.values():
        for e in els:
            if e not in union:
                union.append(e)
    chains = {}
    for ch, els in channel_elements_map.items():
        chains[ch] = ConditioningChain([e for e in union if e not in els] + [ident], fs)
    chains["*"] = ConditioningChain(union + [ident], fs)
    return chains


# -- difference stencils (seed 000 Sec. III.C) ----------------------------------------------
def d1(x: np.ndarray, dt: float) -> np.ndarray:
    """Three-point velocity x'(i) = (x(i+1) - x(i-1)) / (2 dt); NaN at both ends."""
    out = np.full(x.shape, np.nan)
    out[1:-1] = (x[2:] - x[:-2]) / (2.0 * dt)
    return out


def d2_3(x: np.ndarray, dt: float) -> np.ndarray:
    """Three-point acceleration x''(i) = (x(i-1) - 2 x(i) + x(i+1)) / dt^2 (seed's formula)."""
    out = np.full(x.shape, np.nan)
    out[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (dt * dt)
    return out


def d2_5(x: np.ndarray, dt: float) -> np.ndarray:
    """Five-point acceleration (error (w dt)^4 / 90 instead of (w dt)^2 / 12); NaN at ends.

    Used where a displacement's second difference stands beside a large stiffness term
    (fusion), where the three-point error of 1e-4 would be amplified 30-fold in C_z.
    """
    out = np.full(x.shape, np.nan)
    out[2:-2] = (-x[4:] + 16.0 * x[3:-1] - 30.0 * x[2:-2] + 16.0 * x[1:-3] - x[:-4]) / (12.0 * dt * dt)
    return out


# -- displacement/acceleration fusion -----------------------------------------------------
class Fusion:
    """Minimum-variance acceleration and displacement from an RVDT and an accelerometer.

    Parameters
    ----------
    inertia, stiffness : float
        m and K of the free DOF (kg, N/m or kg m^2, N m/rad).
    sigma_y, sigma_a : float
        White-noise standard deviations of displacement (m or rad) and acceleration
        (m/s^2 or rad/s^2) samples (quantization included by the caller).
    fs : float
        Sample rate, Hz.
    half_length : int, optional
        Half length M of the symmetric FIR (delay M samples); default: until the two-sided
        impulse response has decayed to 1e-4.

    The crossover w_c = sqrt(s_a / s_y) is clamped to [2 pi 0.2 Hz, 2 pi 0.4 fs] so that a
    noise-free or one-sided declaration still gives a finite filter.
    """

    def __init__(self, inertia: float, stiffness: float, sigma_y: float, sigma_a: float, fs: float,
                 half_length: int | None = None, max_half_length: float = 0.5):
        self.m = float(inertia)
        self.K = float(stiffness)
        self.fs = float(fs)
        sy = max(float(sigma_y), 0.0)
        sa = max(float(sigma_a), 0.0)
        # degenerate declarations: a noise-free transducer is used alone
        if sa == 0.0:
            self.mode = "accelerometer"          # also when both are noise-free (the seed's choice)
        elif sy == 0.0:
            self.mode = "displacement"
        else:
            self.mode = "wiener"
        self.M = 0
        self.taps = np.ones(1)
        self.sigma_y, self.sigma_a = sy, sa
        self.wc = math.sqrt(sa / sy) if self.mode == "wiener" else math.nan
        if self.mode != "wiener":
            return
        wmin, wmax = 2 * math.pi * 0.2, 2 * math.pi * 0.4 * fs
        wc = min(max(self.wc, wmin), wmax)
        self.sigma_a = sy * wc * wc
        self.wc = wc
        ln = math.log(1.0 / SETTLE_FRACTION)
        if half_length is None:
            # poles of the factor 1 / (s_y s^2 + sqrt(2 s_y s_a) s + s_a): w_c, damping 0.707
            half_length = int(math.ceil(ln / (0.7071 * wc) * fs))
        # a longer filter buys little: truncated (tapered) beyond max_half_length; the signal
        # stays exact whatever the taps (complementary form), only the noise weighting changes
        self.M = int(min(half_length, max(1, int(max_half_length * fs))))
        self.truncated = half_length > self.M
        self.taps = self._design()

    def weight(self, w: npt.ArrayLike) -> NDArray[np.float64]:
        """X(w): the displacement's share of the acceleration estimate (real, 0..1+)."""
        w = np.asarray(w, dtype=float)
        m, K, sy, sa = self.m, self.K, self.sigma_y, self.sigma_a
        return (w ** 2 * K * sy ** 2 + m * sa ** 2) / (m * w ** 4 * sy ** 2 + m * sa ** 2)

    def _design(self) -> np.ndarray:
        """Symmetric FIR of X: the zero-phase response of |P|^2 with
        P(s) = (sqrt(K) s_y s + sqrt(m) s_a) / (sqrt(m) (s_y s^2 + sqrt(2 s_y s_a) s + s_a))."""
        m, K, sy, sa = self.m, self.K, self.sigma_y, self.sigma_a
        num = [math.sqrt(K) * sy, math.sqrt(m) * sa]
        den = [math.sqrt(m) * sy, math.sqrt(m) * math.sqrt(2 * sy * sa), math.sqrt(m) * sa]
        b, a = signal.bilinear(num, den, fs=self.fs)
        n = 4 * self.M + 1
        x = np.zeros(n)
        x[2 * self.M] = 1.0
        fwd = signal.lfilter(b, a, x)
        both = signal.lfilter(b, a, fwd[::-1])[::-1]
        taps = both[self.M:3 * self.M + 1].copy()
        taps = 0.5 * (taps + taps[::-1])        # exactly symmetric
        if getattr(self, "truncated", False):
            taps *= signal.windows.tukey(taps.size, 0.5)
        return taps

    def acceleration(self, y: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
        """Fused acceleration on samples [M + 2, n - M - 2) of the inputs (NaN elsewhere)."""
        if self.mode == "accelerometer":
            return np.array(a, dtype=float, copy=True)
        if self.mode == "displacement":
            return d2_5(y, dt)
        diff = a - d2_5(y, dt)
        out = np.full(y.shape, np.nan)
        n = y.size
        lo, hi = self.M + 2, n - self.M - 2
        if hi <= lo:
            return out
        seg = diff[2:n - 2]
        conv = np.convolve(seg, self.taps, mode="valid")     # output k <-> input k + M + 2
        out[lo:hi] = a[lo:hi] - conv
        return out
