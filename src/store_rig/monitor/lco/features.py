"""What the LCO detector measures on the cycles and samples: the sensor-noise level, the
envelope's growth rate and its random-walk wander, Welch spectra and their peaks and line
widths, commensurate frequencies, the largest Lyapunov exponent (Rosenstein) and the
period-multiple test of the cycle amplitudes.
"""
from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, Literal, cast, overload

import numpy as np
import scipy.fft
from numba import njit
from scipy import special

from .cycles import _pairwise_sum, block_means

if TYPE_CHECKING:
    #: what :func:`spectral_peaks` returns: (frequencies Hz, powers, bin width Hz), and with
    #: ``with_widths`` the half-power widths (Hz) as well
    _Peaks = tuple[np.ndarray, np.ndarray, float]
    _PeaksWidths = tuple[np.ndarray, np.ndarray, float, np.ndarray]


# -- statistics -----------------------------------------------------------------------------
@njit(cache=True)
def _noise_std_kernel(x: np.ndarray) -> float:
    d1 = x[1:] - x[:-1]
    d2 = d1[1:] - d1[:-1]                   # np.diff(x, 2)
    return 1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0)


def noise_std(x: np.ndarray) -> float:
    """Measurement-noise standard deviation from the second difference (robust, MAD):
    1.4826 median|d2 - median d2| / sqrt(6), d2 = np.diff(x, 2) (compiled for finite x;
    the medians are order statistics, so the value is numpy's)."""
    x = np.asarray(x, dtype=float)
    if x.size < 8:
        return 0.0
    if not np.isfinite(x).all():
        d2 = np.diff(x, 2)
        return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))
    return float(_noise_std_kernel(x))


def envelope_wander(t: np.ndarray, amp: np.ndarray, max_lag_fraction: float = 0.25) -> float:
    """Relative diffusion coefficient d (1/s) of the envelope: the random-walk part of ln(amp).

    The envelope of a lightly damped mode driven by broadband turbulence is the modulus of a
    complex Ornstein-Uhlenbeck process z, dz = -r z dt + sqrt(Q) dW (r the modal decay rate):
    over lags tau << 1/r its logarithm moves as a random walk, Var(ln A(t + tau) - ln A(t)) =
    d tau with d = Q / (2 A^2) (the radial half of E|dz|^2 = Q dt), on top of the white scatter
    of the measured amplitudes (Rice 1944, Sec. 3.7; Stratonovich 1963, Vol. 1, Ch. 9).  The
    envelope of a limit cycle in the same turbulence is held by the nonlinearity: its
    amplitude fluctuations relax at the cycle's own (fast) rate, and A is set far above the
    turbulence level, so d is orders of magnitude smaller.

    Estimate: the residuals e_k of ln(amp) about its least-squares line, their variogram
    V(m) = mean (e_{k+m} - e_k)^2 over the lags tau_m = mean (t_{k+m} - t_k) up to
    ``max_lag_fraction`` of the span S, fitted by V = c + d tau (1 - 0.8 tau / S) (least
    squares, d clipped at 0).  The factor (1 - 0.8 tau / S) is the mean loss of a random walk's
    increment variance to the detrending: for W with Var W(t) = d t on [0, S] and OLS residual
    W - a - b t, E (increment)^2 = d tau - 2 tau E[b dW] + tau^2 E[b^2] = d tau (1 - 0.8 tau / S)
    averaged over the window (E b^2 = 6 d / (5 S), E[b dW] = d tau / S).  c takes up the white
    scatter (2 sigma^2).  0 with fewer than 3 lags (too few points).
    """
    t = np.asarray(t, dtype=float)
    a = np.asarray(amp, dtype=float)
    n = t.size
    if n < 8 or (a <= 0).any():
        return 0.0
    span = float(t[-1] - t[0])
    if not span > 0:
        return 0.0
    la = np.log(a)
    tm = t - t.mean()
    sxx = float(tm @ tm)
    e = la - la.mean()
    e = e - (float(tm @ e) / sxx) * tm
    m_max = int(max_lag_fraction * (n - 1))
    if m_max < 3:
        return 0.0
    V = np.empty(m_max)
    x = np.empty(m_max)
    for m in range(1, m_max + 1):
        de = e[m:] - e[:-m]
        V[m - 1] = float(de @ de) / de.size
        tau = float(np.mean(t[m:] - t[:-m]))
        x[m - 1] = tau * (1.0 - 0.8 * tau / span)
    xc = x - x.mean()
    sx = float(xc @ xc)
    if not sx > 0:
        return 0.0
    return max(0.0, float(xc @ (V - V.mean())) / sx)


def random_walk_slope_var(t: np.ndarray) -> float:
    """Variance (1/s^2, per unit diffusion 1/s) of the least-squares slope fitted at the times
    ``t`` to a random walk W with Var(W(t_j) - W(t_i)) = t_j - t_i:
    sum_u (t_u - t_{u-1}) (sum_{k >= u} w_k)^2, w_k = (t_k - tbar) / Sxx (the slope is sum w_k W_k
    and Cov(W_j, W_k) = min(t_j, t_k) - t_0).  For evenly spread t over a span S it tends to
    6 / (5 S)."""
    t = np.asarray(t, dtype=float)
    if t.size < 3:
        return math.nan
    tm = t - t.mean()
    sxx = float(tm @ tm)
    if not sxx > 0:
        return math.nan
    w = tm / sxx
    tail = np.cumsum(w[::-1])[::-1][1:]          # sum_{k >= u} w_k for u = 1 .. n - 1
    return float(np.diff(t) @ (tail * tail))


def envelope_growth(t: np.ndarray, amp: np.ndarray, confidence: float = 0.99, scatter_floor: float = 0.0,
                    wander: float = 0.0) -> tuple[float, float, float, float]:
    """Slope of ln(amp) against t by least squares: ``(g, se, lo, hi)`` in 1/s.

    se is the OLS standard error inflated for serially correlated residuals (a randomly
    modulated envelope varies smoothly from cycle to cycle): with r1 the lag-1
    autocorrelation of the residuals (clipped to [0, 0.95]), se = se_OLS sqrt((1 + r1) / (1 - r1))
    and the Student quantile uses n_eff - 2 degrees of freedom, n_eff = n (1 - r1) / (1 + r1)
    (at least 1).  The interval is g +- t_{(1+confidence)/2} se.  NaN for fewer than 3
    points; se = 0 (lo = hi = g) for an exact fit.  ``scatter_floor``: least standard
    deviation of ln(amp) about the line (the amplitude's measurement noise; the residual
    variance is taken as at least its square, so that a few points that happen to line up
    do not give a narrow interval).  ``wander``: the envelope's relative diffusion coefficient d
    (1/s, :func:`envelope_wander`): its random walk adds d :func:`random_walk_slope_var` (t)
    (about 6 d / (5 S) over a span S) to se^2, a variance the residuals of a window shorter
    than the envelope's correlation time do not show.
    """
    t = np.asarray(t, dtype=float)
    a = np.asarray(amp, dtype=float)
    n = t.size
    if n < 3 or (a <= 0).any():
        return math.nan, math.nan, math.nan, math.nan
    la = np.log(a)
    tm = t - np.add.reduce(t) / n          # = t.mean() (numpy's sum, divided by n)
    sxx = float(np.dot(tm, tm))
    if sxx <= 0:
        return math.nan, math.nan, math.nan, math.nan
    dla = la - np.add.reduce(la) / n
    g = float(np.dot(tm, dla) / sxx)
    res = dla - g * tm
    ss = float(np.dot(res, res))
    s2 = max(ss / (n - 2), scatter_floor * scatter_floor)
    r1 = float(np.dot(res[1:], res[:-1]) / ss) if ss > 0 else 0.0
    r1 = min(max(r1, 0.0), 0.95)
    infl = (1 + r1) / (1 - r1)
    se2 = s2 / sxx * infl
    if wander > 0:
        se2 += wander * random_walk_slope_var(t)
    se = math.sqrt(se2)
    dof = max(1.0, n / infl - 2)
    q = float(special.stdtrit(dof, 0.5 + 0.5 * confidence))   # Student t quantile (= stats.t.ppf)
    return g, se, g - q * se, g + q * se


def _hann_periodic(n: int) -> np.ndarray:
    """The periodic (DFT-even) Hann window of n samples, 0.5 + 0.5 cos(phi) with phi from
    -pi to pi over n + 1 points, computed as scipy.signal.windows.hann(n, sym=False)
    computes it (the same values to the last bit) without its array-API overhead."""
    if n <= 1:
        return np.ones(n)
    w = 0.5 * np.cos(np.linspace(-np.pi, np.pi, n + 1))
    w += 0.5
    return w[:-1]


@functools.lru_cache(maxsize=64)
def _welch_plan(nper: int, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Scaled Hann window and frequencies (Hz) of :func:`welch_psd` for ``nper``-sample segments.

    The window is scaled to a density as scipy.signal.welch scales it (ShortTimeFFT
    ``scale_to='psd'``): w / sqrt(sum(w^2) fs), the sum taken in sample order.
    """
    w = _hann_periodic(nper)
    T = 1 / fs
    s = np.cumsum(w * w)[-1]                 # sequential sum, as the builtin sum scipy uses
    win = w * (1 / np.sqrt(s / T))
    win.setflags(write=False)
    f = scipy.fft.rfftfreq(nper, T)
    f.setflags(write=False)
    return win, f


def welch_psd(y: np.ndarray, fs: float, nper: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD ``(f Hz, P unit^2/Hz)`` of ``y``: Hann segments of ``nper``
    samples, 50 % overlap, each segment's mean removed, periodograms averaged.

    The same operations in the same order as ``scipy.signal.welch(y, fs, "hann", nper,
    nper // 2, detrend="constant")``, so the result is identical to the last bit, without
    its per-call set-up (window construction, per-segment loop), which dominates for the
    short records here.
    """
    win, f = _welch_plan(int(nper), float(fs))
    y = np.ascontiguousarray(y, dtype=float)
    nover = nper // 2
    hop = nper - nover
    nseg = (y.size - nover) // hop
    seg = np.ndarray((nseg, nper), dtype=float, buffer=y, strides=(hop * 8, 8))   # overlapping views
    seg = seg - seg.mean(axis=-1, keepdims=True)
    S = scipy.fft.rfft(seg * win, n=nper, axis=-1)
    # (frequency, segment) layout as scipy's spectrogram: the mean below sums in its order
    P = np.ascontiguousarray((S.real ** 2 + S.imag ** 2).T)
    P[1:-1 if nper % 2 == 0 else None] *= 2
    return f, (P.mean(axis=-1) if nseg > 1 else P.reshape(P.shape[0]))


@overload
def spectral_peaks(y: np.ndarray, dt: float, segment: float, f_min: float, f_max: float,
                   rel_power: float, max_peaks: int, with_widths: Literal[False] = False) -> _Peaks: ...


@overload
def spectral_peaks(y: np.ndarray, dt: float, segment: float, f_min: float, f_max: float,
                   rel_power: float, max_peaks: int, with_widths: Literal[True]) -> _PeaksWidths: ...


def spectral_peaks(y: np.ndarray, dt: float, segment: float, f_min: float, f_max: float,
                   rel_power: float, max_peaks: int, with_widths: bool = False) -> _Peaks | _PeaksWidths:
    """Welch PSD peaks of ``y``: ``(freqs Hz, powers, bin width Hz[, half-power widths Hz])``,
    strongest first.

    Hann segments of ``segment`` s (at most the record), 50 % overlap, mean removed;
    local maxima above ``rel_power`` times the strongest one in [f_min, f_max], refined by
    a parabola through the log PSD of the three bins around each.
    """
    y = np.asarray(y, dtype=float)
    nper = int(min(y.size, round(segment / dt)))
    if nper < 16:
        return cast("_Peaks | _PeaksWidths",
                    (np.zeros(0), np.zeros(0), math.nan) + ((np.zeros(0),) if with_widths else ()))
    f, p = welch_psd(y, 1.0 / dt, nper)
    df = f[1] - f[0]
    band = (f >= f_min) & (f <= f_max)
    if not band.any() or p[band].max() <= 0:
        return cast("_Peaks | _PeaksWidths",
                    (np.zeros(0), np.zeros(0), df) + ((np.zeros(0),) if with_widths else ()))
    pmax = p[band].max()
    i = np.flatnonzero(band)
    i = i[(i > 0) & (i < f.size - 1)]
    i = i[(p[i] >= p[i - 1]) & (p[i] > p[i + 1]) & (p[i] >= rel_power * pmax)]
    idx = sorted(i.tolist(), key=lambda k: -p[k])
    fr, pw, wd = [], [], []
    for i in idx[:max_peaks]:
        a, b, c = np.log(p[i - 1:i + 2] + 1e-300)
        den = a - 2 * b + c
        s = 0.5 * (a - c) / den if den < 0 else 0.0
        fr.append(f[i] + s * df)
        pw.append(p[i])
        wd.append(_half_power_width(p, i) * df)
    if with_widths:
        return np.array(fr), np.array(pw), df, np.array(wd)
    return np.array(fr), np.array(pw), df


def line_widths(y: np.ndarray, dt: float, segment: float, freqs: np.ndarray) -> np.ndarray:
    """Half-power widths (in bins of a Welch PSD with ``segment`` s Hann segments, 50 %
    overlap) of the peaks nearest ``freqs``: about 1.44 for a spectral line, more for the
    resonance of a damped mode excited by broadband turbulence.  Averaging several
    segments keeps the random spikes of a single periodogram from looking like lines."""
    y = np.asarray(y, dtype=float)
    nper = int(min(y.size, round(segment / dt)))
    out = np.full(len(freqs), np.inf)
    if nper < 16:
        return out
    f, p = welch_psd(y, 1.0 / dt, nper)
    df = f[1] - f[0]
    for j, fr in enumerate(freqs):
        i = int(round(fr / df))
        if not 1 <= i < f.size - 1:
            continue
        lo, hi = max(1, i - 1), min(f.size - 2, i + 1)
        i = lo + int(np.argmax(p[lo:hi + 1]))
        out[j] = _half_power_width(p, i)
    return out


def _half_power_width(p: np.ndarray, i: int) -> float:
    """Width (bins) of the PSD peak at bin ``i`` where it has fallen to half, interpolated."""
    half = 0.5 * p[i]
    lo = i
    while lo > 0 and p[lo - 1] > half:
        lo -= 1
    hi = i
    while hi < p.size - 1 and p[hi + 1] > half:
        hi += 1
    left = 0.0 if lo == 0 else (lo - 1) + (half - p[lo - 1]) / (p[lo] - p[lo - 1])
    right = hi + 1 if hi == p.size - 1 else hi + (p[hi] - half) / (p[hi] - p[hi + 1])
    return float(right - left)


def commensurate(f1: float, f2: float, tol: float, qmax: int) -> tuple[int, int] | None:
    """``(p, q)`` with |f2/f1 - p/q| within the ratio uncertainty, q <= qmax; else None.

    ``tol`` is the frequency uncertainty (Hz) of each peak; the ratio's uncertainty is
    (f2/f1) (tol/f1 + tol/f2).
    """
    r = f2 / f1
    dr = r * (tol / f1 + tol / f2)
    for q in range(1, qmax + 1):
        p = round(r * q)
        if p > 0 and abs(r - p / q) <= dr:
            return int(p), q
    return None


@njit(cache=True, inline="always")
def _sq_dist(u: np.ndarray, v: np.ndarray, t: int, dim: int) -> float:
    """Squared Euclidean distance of the vectors u and v[t] (length dim), summed as scipy's
    cKDTree sums it (four running sums over blocks of four coordinates, added in order,
    then the remaining coordinates one by one), so the same neighbour is the nearest."""
    if dim == 4:                            # the default embedding, unrolled
        e0 = u[0] - v[t, 0]
        e1 = u[1] - v[t, 1]
        e2 = u[2] - v[t, 2]
        e3 = u[3] - v[t, 3]
        return e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
    acc0 = acc1 = acc2 = acc3 = 0.0
    d = 0
    while d + 4 <= dim:
        e0 = u[d] - v[t, d]
        e1 = u[d + 1] - v[t, d + 1]
        e2 = u[d + 2] - v[t, d + 2]
        e3 = u[d + 3] - v[t, d + 3]
        acc0 += e0 * e0
        acc1 += e1 * e1
        acc2 += e2 * e2
        acc3 += e3 * e3
        d += 4
    s = acc0 + acc1 + acc2 + acc3
    while d < dim:
        e = u[d] - v[t, d]
        s += e * e
        d += 1
    return s


@njit(cache=True)
def _nearest_far(z: np.ndarray, dim: int, tau: int, nref: int, step: int,
                 theiler: int) -> tuple[np.ndarray, np.ndarray]:
    """For the reference points i = 0, step, 2 step, ... < nref of the delay embedding
    e(j) = (z[j + d tau])_{d < dim}: the nearest e(j), j < nref (Euclidean, :func:`_sq_dist`),
    with |j - i| > theiler.

    Exact nearest-neighbour search on a square grid over the first two coordinates (about
    2 nref cells): the cells are searched in square rings around the reference's cell until
    a ring lies farther than the best distance found (with a margin of one cell for the
    rounding of the cell assignment); ties go to the smaller j.  The same neighbours as a
    k-d tree query of the 2 theiler + 3 nearest points (at most 2 theiler + 1 of them are
    within theiler).  Returns ``(i_ref, j_ref)`` of the references that have such a
    neighbour at a distance > 0.
    """
    x = z[:nref]
    yv = z[tau:tau + nref]
    x_lo, x_hi = x.min(), x.max()
    y_lo, y_hi = yv.min(), yv.max()
    g = max(1, int(math.sqrt(2.0 * nref)))
    span = max(x_hi - x_lo, y_hi - y_lo)
    cell = span / g if span > 0 else 1.0
    gx = min(g, int((x_hi - x_lo) / cell) + 1)
    gy = min(g, int((y_hi - y_lo) / cell) + 1)
    cx = np.empty(nref, dtype=np.int64)
    cy = np.empty(nref, dtype=np.int64)
    start = np.zeros(gx * gy + 1, dtype=np.int64)
    for j in range(nref):
        cx[j] = min(gx - 1, int((x[j] - x_lo) / cell))
        cy[j] = min(gy - 1, int((yv[j] - y_lo) / cell))
        start[cx[j] * gy + cy[j] + 1] += 1
    for c in range(gx * gy):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    pts = np.empty(nref, dtype=np.int64)     # point indices by cell, increasing within a cell
    emb = np.empty((nref, dim))              # their delay vectors, in the same order
    for j in range(nref):
        c = cx[j] * gy + cy[j]
        t = fill[c]
        pts[t] = j
        for d in range(dim):
            emb[t, d] = z[j + d * tau]
        fill[c] += 1
    nq = (nref + step - 1) // step
    i_ref = np.empty(nq, dtype=np.int64)
    j_ref = np.empty(nq, dtype=np.int64)
    qv = np.empty(dim)
    m = 0
    rmax = max(gx, gy)
    for q in range(nq):
        i = q * step
        for d in range(dim):
            qv[d] = z[i + d * tau]
        qx, qy = cx[i], cy[i]
        best = np.inf
        bj = -1
        for rr in range(rmax + 1):
            if rr >= 2:
                bound = (rr - 1) * cell
                if bound * bound * (1.0 - 1e-9) > best:
                    break
            for ix in range(max(0, qx - rr), min(gx - 1, qx + rr) + 1):
                # the ring: whole columns at its left and right edges, else the two ends
                iy_step = 1 if (ix == qx - rr or ix == qx + rr) else 2 * rr
                iy = qy - rr
                while iy <= qy + rr:
                    if 0 <= iy < gy:
                        c = ix * gy + iy
                        for t in range(start[c], start[c + 1]):
                            j = pts[t]
                            if abs(j - i) > theiler:
                                s = _sq_dist(qv, emb, t, dim)
                                if s < best or (s == best and j < bj):
                                    best = s
                                    bj = j
                    if rr == 0:
                        break
                    iy += iy_step
        if bj >= 0 and math.sqrt(best) > 0:
            i_ref[m] = i
            j_ref[m] = bj
            m += 1
    return i_ref[:m], j_ref[:m]


@njit(cache=True)
def _pair_distances(z: np.ndarray, i_ref: np.ndarray, j_ref: np.ndarray, dim: int, tau: int, kmax: int) -> np.ndarray:
    """dd[a, k] = |e(i_ref[a] + k) - e(j_ref[a] + k)| for k = 0 .. kmax, e(j) = (z[j + d tau])_d
    the delay vectors (squares summed over d in order, as numpy.linalg.norm sums fewer than 8
    terms; the loop over k is innermost so that it vectorises)."""
    out = np.zeros((i_ref.size, kmax + 1))
    for a in range(i_ref.size):
        row = out[a]
        for d in range(dim):
            zi = z[i_ref[a] + d * tau:]
            zj = z[j_ref[a] + d * tau:]
            for k in range(kmax + 1):
                e = zi[k] - zj[k]
                row[k] += e * e
        for k in range(kmax + 1):
            row[k] = math.sqrt(row[k])
    return out


def lyapunov_rosenstein(y: np.ndarray, dt: float, f0: float, dim: int = 4, horizon: float = 6.0,
                        points_per_cycle: int = 24, max_refs: int = 400) -> float:
    """Largest-Lyapunov-like exponent (1/s) of ``y`` by Rosenstein et al. (1993).

    y is block-averaged to about ``points_per_cycle`` samples per period 1/f0, embedded with
    delay = a quarter period in ``dim`` dimensions and scaled by its rms.  Each point's
    nearest neighbour more than one period away in time (for up to ``max_refs`` reference
    points spread evenly over the record) is followed for ``horizon`` periods;
    lambda is the least-squares slope of the mean log distance between 0.5 and ``horizon``
    periods.  About 0 for periodic and quasi-periodic motion, > 0 for chaotic motion
    (and for noise-driven motion, which the floor excludes before this is asked).
    The neighbour search is exact (:func:`_nearest_far`; the same neighbours as a k-d tree
    query of the 2 theiler + 3 nearest points).
    """
    y = np.asarray(y, dtype=float)
    if not (f0 > 0) or y.size < 16:
        return math.nan
    r = max(1, int(round(1.0 / (f0 * dt * points_per_cycle))))
    m = y.size // r
    z = block_means(y, r)
    h = r * dt
    ppc = 1.0 / (f0 * h)                    # points per cycle after averaging
    tau = max(1, int(round(ppc / 4)))
    theiler = int(math.ceil(ppc))
    kmax = int(math.ceil(horizon * ppc))
    n = m - (dim - 1) * tau
    if n - kmax < 4 * theiler + 8:
        return math.nan
    s = np.std(z)
    if s <= 0:
        return math.nan
    z = (z - z.mean()) / s
    nref = n - kmax
    i_ref, j_ref = _nearest_far(z, dim, tau, nref, max(1, nref // max_refs), theiler)
    if i_ref.size < 8:
        return math.nan
    ks = np.arange(kmax + 1)
    if dim < 8:
        dd = _pair_distances(z, i_ref, j_ref, dim, tau, kmax)
    else:                                   # numpy sums 8 or more terms pairwise
        emb = np.column_stack([z[i * tau: i * tau + n] for i in range(dim)])
        dd = np.linalg.norm(emb[i_ref[:, None] + ks[None, :]] - emb[j_ref[:, None] + ks[None, :]], axis=2)
    curve = np.mean(np.log(np.maximum(dd, 1e-300)), axis=0)
    sel = ks >= 0.5 * ppc
    if sel.sum() < 3:
        return math.nan
    slope = np.polyfit(ks[sel] * h, curve[sel], 1)[0]
    return float(slope)


@njit(cache=True)
def _class_steady(x: np.ndarray, s: int, step: int, k: int, tol: float) -> bool:
    """Whether x[s], x[s + step], ... (k terms) all lie within +-tol (relative) of their
    mean, the mean > 0 (mean and deviations as numpy computes them; a NaN deviation
    does not count against, as numpy's max of it does not compare greater)."""
    m = _pairwise_sum(x, s, k, step) / k
    if m <= 0:
        return False
    dev = -np.inf
    for i in range(k):
        d = abs(x[s + i * step] - m)
        if d != d:
            return True
        if d > dev:
            dev = d
    return not dev > tol * m


@njit(cache=True)
def _periodic_multiple(amp: np.ndarray, per: np.ndarray, k: int, pmax: int, tol: float) -> int:
    for p in range(1, pmax + 1):
        n = p * k
        if amp.size < n:
            break
        base = amp.size - n
        good = True
        for rcls in range(p):
            if not (_class_steady(amp, base + rcls, p, k, tol) and _class_steady(per, base + rcls, p, k, tol)):
                good = False
                break
        if good:
            return p
    return 0


def periodic_multiple(amp: np.ndarray, per: np.ndarray, k: int, pmax: int, tol: float) -> int:
    """Smallest p <= pmax for which the last p*k cycles are period-p steady, else 0.

    Steady: in every residue class modulo p, amplitudes and periods lie within +-tol of
    the class mean (``tol`` relative).
    """
    amp = np.ascontiguousarray(amp, dtype=float)
    per = np.ascontiguousarray(per, dtype=float)
    if k > 128:                             # beyond one leaf of numpy's pairwise sum
        return _periodic_multiple_np(amp, per, k, pmax, tol)
    return int(_periodic_multiple(amp, per, int(k), int(pmax), float(tol)))


def _periodic_multiple_np(amp: np.ndarray, per: np.ndarray, k: int, pmax: int, tol: float) -> int:
    for p in range(1, pmax + 1):
        n = p * k
        if amp.size < n:
            break
        a = amp[-n:]
        T = per[-n:]
        good = True
        for rcls in range(p):
            ac = a[rcls::p]
            tc = T[rcls::p]
            ma = ac.mean()
            mt = tc.mean()
            if ma <= 0 or np.max(np.abs(ac - ma)) > tol * ma or np.max(np.abs(tc - mt)) > tol * mt:
                good = False
                break
        if good:
            return p
    return 0
