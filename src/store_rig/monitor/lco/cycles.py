"""Cycle tracking for the LCO detector: the compiled one-pass cycle segmentation (upward
zero crossings with hysteresis; amplitude, period and mean of each cycle), the block means and
filters it runs on, and the ring buffers of samples and per-cycle values.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import signal

try:    # the routines scipy.signal.sosfilt and lfilter end in, without their per-call checks
    from scipy.signal._sigtools import _linear_filter
    from scipy.signal._sosfilt import _sosfilt
except ImportError:                          # pragma: no cover - another scipy layout
    _linear_filter = _sosfilt = None


# -- cycle segmentation (compiled: one pass per sample) -----------------------------------
# integer state: [phase, have_start]; phase 0 wait for y < -h, 1 armed (wait for the upward
# zero crossing), 2 wait for y > +h
# float state: [y_prev, t_start, ymax, ymin, sumsq, count, k_max, k_prev_valid]
@njit(cache=True)
def _scan(y: np.ndarray, k0: int, h: float, max_len: float, ist: np.ndarray, fst: np.ndarray, out: np.ndarray) -> int:
    """Run the Schmitt trigger over ``y`` (global index of y[0] is ``k0``).

    Writes one row per completed cycle into ``out``: [t_start, t_end (fractional sample
    indices), y_max, y_min, rms, k_of_max]; returns the number of rows.
    """
    n_out = 0
    for i in range(y.shape[0]):
        v = y[i]
        k = k0 + i
        phase = ist[0]
        if fst[7] > 0.0:
            yp = fst[0]
            if phase == 1 and yp < 0.0 <= v:
                tc = (k - 1) + (-yp) / (v - yp)
                if ist[1] == 1 and tc - fst[1] <= max_len and fst[5] > 0:
                    out[n_out, 0] = fst[1]
                    out[n_out, 1] = tc
                    out[n_out, 2] = fst[2]
                    out[n_out, 3] = fst[3]
                    out[n_out, 4] = math.sqrt(fst[4] / fst[5])
                    out[n_out, 5] = fst[6]
                    n_out += 1
                ist[1] = 1
                fst[1] = tc
                fst[2] = -1e300
                fst[3] = 1e300
                fst[4] = 0.0
                fst[5] = 0.0
                phase = 2
        if phase == 2 and v > h:
            phase = 0
        elif phase == 0 and v < -h:
            phase = 1
        ist[0] = phase
        if ist[1] == 1:
            if k - fst[1] > max_len:      # too long: drop the partial cycle
                ist[1] = 0
            else:
                if v > fst[2]:
                    fst[2] = v
                    fst[6] = k
                if v < fst[3]:
                    fst[3] = v
                fst[4] += v * v
                fst[5] += 1.0
        fst[0] = v
        fst[7] = 1.0
    return n_out


@njit(cache=True)
def _pairwise_sum(a: np.ndarray, s: int, n: int, step: int = 1) -> float:
    """numpy's pairwise sum of a[s], a[s + step], ... (n terms, n <= 128: one leaf,
    sequential below 8 terms, else eight running sums combined as
    ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), then the remainder), so that the
    result is identical to ``a[s:s + n * step:step].sum()``."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[s + i * step]
        return res
    r0, r1, r2, r3 = a[s], a[s + step], a[s + 2 * step], a[s + 3 * step]
    r4, r5, r6, r7 = a[s + 4 * step], a[s + 5 * step], a[s + 6 * step], a[s + 7 * step]
    i = 8
    while i < n - (n % 8):
        b = s + i * step
        r0 += a[b]
        r1 += a[b + step]
        r2 += a[b + 2 * step]
        r3 += a[b + 3 * step]
        r4 += a[b + 4 * step]
        r5 += a[b + 5 * step]
        r6 += a[b + 6 * step]
        r7 += a[b + 7 * step]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[s + i * step]
        i += 1
    return res


@njit(cache=True)
def _block_means_kernel(y: np.ndarray, start: int, m: int, r: int) -> np.ndarray:
    out = np.empty(m)
    for k in range(m):
        out[k] = _pairwise_sum(y, start + k * r, r, 1) / r
    return out


def block_means(y: np.ndarray, r: int, align_end: bool = False) -> np.ndarray:
    """Means of consecutive blocks of r samples of y (the incomplete block dropped at the
    end, or at the start with ``align_end``): ``y[...].reshape(-1, r).mean(axis=1)``, to
    the last bit, without its per-row overhead."""
    m = y.size // r
    start = y.size - m * r if align_end else 0
    if r > 128 or m == 0:
        return y[start:start + m * r].reshape(m, r).mean(axis=1)
    return _block_means_kernel(y, start, m, r)


def sosfilt_1d(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.sosfilt(sos, x, zi=zi)`` for a 1-D float64 x: ``(y, zf)``, computed by
    the same compiled routine (so identically), without the wrapper's validation."""
    if _sosfilt is None:
        return signal.sosfilt(sos, x, zi=zi)
    y = np.array(x, dtype=float, order="C").reshape(1, -1)
    z = np.array(zi, dtype=float, order="C").reshape(1, -1, 2)
    _sosfilt(sos, y, z)
    return y.reshape(-1), z.reshape(-1, 2)


def lfilter_1d(b: np.ndarray, a: np.ndarray, x: np.ndarray, zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.lfilter(b, a, x, zi=zi)`` for 1-D float64 b, a (len(a) > 1), x:
    ``(y, zf)`` by the same compiled routine."""
    if _linear_filter is None or len(a) < 2:
        return signal.lfilter(b, a, x, zi=zi)
    return _linear_filter(b, a, np.asarray(x, dtype=float), -1, zi)


# -- the detector -------------------------------------------------------------------------
class _Ring:
    """Fixed-size buffer of the latest samples.

    Every sample is stored twice (at p and p + n of a 2 n buffer), so that any run of up to
    n consecutive samples is one contiguous slice: the reads return read-only views (valid
    until the next :meth:`extend`), no copies.
    """

    def __init__(self, n: int):
        self.buf = np.zeros(2 * n)
        self.n = n
        self.pos = 0            # where the next sample goes
        self.count = 0          # samples written since the last clear

    def extend(self, x: np.ndarray) -> None:
        m = x.size
        n = self.n
        if m >= n:
            self.buf[:n] = x[-n:]
            self.buf[n:] = x[-n:]
            self.pos = 0
        else:
            p = self.pos
            j = p + m
            self.buf[p:j] = x               # first copy up to n, second copy beyond
            if j <= n:
                self.buf[p + n:j + n] = x
            else:
                self.buf[p + n:] = x[: n - p]
                self.buf[: j - n] = x[n - p:]
            self.pos = j % n
        self.count += m

    def _view(self, start: int, stop: int) -> np.ndarray:
        """Ring positions [start, stop), -n <= start <= stop <= n."""
        v = self.buf[start + self.n: stop + self.n]
        v.flags.writeable = False
        return v

    def last(self, m: int) -> np.ndarray:
        """The latest ``m`` samples (fewer if not yet written), oldest first."""
        m = min(m, self.count, self.n)
        if m <= 0:
            return np.zeros(0)
        return self._view(self.pos - m, self.pos)

    def window(self, end: int, m: int) -> np.ndarray:
        """Samples [end - m, end) counted since the last clear (clipped to what is kept)."""
        end = min(end, self.count)
        lag = self.count - end
        m = min(m, self.n - lag, end)
        if m <= 0:
            return np.zeros(0)
        stop = (self.pos - lag) % self.n
        if stop == 0:
            stop = self.n
        return self._view(stop - m, stop)

    def clear(self) -> None:
        self.count = 0
        self.pos = 0


class _CycleHistory:
    """The latest ``keep`` cycles' values (one row per quantity), each a contiguous array,
    so that the tests read them as views instead of rebuilding arrays from the cycle dicts."""

    FIELDS = ("ts", "te", "tm", "T", "amp", "ymax")
    ROW = {name: i for i, name in enumerate(FIELDS)}

    def __init__(self, keep: int):
        self.keep = keep
        self.cap = 4 * keep
        self.a = np.zeros((len(self.FIELDS), self.cap))
        self.end = 0                # columns [end - size, end) are valid
        self.size = 0

    def append(self, values: tuple[float, ...]) -> None:
        if self.end == self.cap:     # move the kept ones to the front
            self.a[:, : self.keep - 1] = self.a[:, self.cap - self.keep + 1:]
            self.end = self.keep - 1
            self.size = min(self.size, self.keep - 1)
        self.a[:, self.end] = values
        self.end += 1
        self.size = min(self.size + 1, self.keep)

    def last(self, name: str, m: int) -> np.ndarray:
        """The latest min(m, size) values of ``name``, oldest first (a view: not to be written)."""
        m = min(m, self.size)
        return self.a[self.ROW[name], self.end - m: self.end]

    def clear(self) -> None:
        self.end = self.size = 0
