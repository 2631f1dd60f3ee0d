"""The LCO detector (:class:`LcoDetector`): samples in, one :class:`~.classes.CycleReport` per
cycle out; the method, its steps and their statistics are in the package's docstring
(:mod:`store_rig.monitor.lco`).  Also the settings a run file gives the detector
(:func:`thresholds_for_config`) and whole records classified offline (:func:`detect_record`,
:func:`classify_record`).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

from .classes import CycleReport, LcoThresholds
from .classify import _Classification
from .cycles import _CycleHistory, _Ring, _scan, lfilter_1d, sosfilt_1d
from .features import (
    noise_std,
)


class LcoDetector(_Classification):
    """Streaming LCO detector: feed blocks of samples, get one :class:`CycleReport` per cycle.

    Parameters
    ----------
    dt : float
        Sample period, s.
    channel : str
        Name of the signal (for reports and messages), e.g. ``"rvdt_pitch"`` (rad).
    **thresholds
        Fields of :class:`LcoThresholds` to change.
    """

    # state set by reset() (the state the classification steps share is declared in the mixin)
    t_first: float | None           # s, time of sample 0 (None before the first block)
    _zi: np.ndarray | None          # high-pass filter state (None until init_seconds are in)
    _x0: float | None               # signal unit, first sample (None until then)
    _h: float | None                # signal unit, hysteresis of the trigger (None: to be computed)
    _init_x: list[np.ndarray]       # blocks held until the filter is initialised (signal unit)
    _init_u: list[np.ndarray]       # their airspeeds, m/s
    _init_e: list[np.ndarray]       # their excitations

    def __init__(self, dt: float, channel: str = "rvdt_pitch", **thresholds):
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"sample period dt must be > 0, got {dt!r}")
        self.dt = float(dt)
        self.channel = channel
        self.th = LcoThresholds.from_kw(**thresholds)
        th = self.th
        if th.highpass_hz >= 0.5 / self.dt:
            raise ValueError(f"highpass_hz {th.highpass_hz} must be below the Nyquist frequency {0.5 / self.dt}")
        self._sos = signal.butter(2, th.highpass_hz, btype="highpass", fs=1.0 / self.dt, output="sos")
        # slow equilibrium reference for the stops (first-order low-pass)
        self._ref_b, self._ref_a = signal.butter(1, th.stop_reference_hz, fs=1.0 / self.dt)
        # the longest window plus one chunk (chunks end at the 1-s noise updates), so that a
        # window ending inside a chunk is never clipped; the spectrum and Lyapunov windows end
        # up to one spectrum_update earlier than the others
        self._n_update = max(1, int(round(th.spectrum_update / self.dt)))
        n_buf = int(round(max(max(th.spectrum_window, th.lyapunov_window) + th.spectrum_update, th.noise_seconds,
                              th.sustain_window) / self.dt)) + int(round(1.0 / self.dt)) + 2
        self._ring = _Ring(n_buf)
        self._n_init = max(1, int(round(th.init_seconds / self.dt)))
        self._n_noise = max(16, int(round(th.noise_seconds / self.dt)))
        self._noise_every = max(1, int(round(1.0 / self.dt)))
        self._max_len = th.max_period / self.dt
        self._keep = max(th.growth_cycles, max(th.steady_cycles, th.steady_cycles_entry) * th.max_period_multiple,
                         th.poincare_cycles + 1, math.ceil(th.equivalence_seconds * th.f_max)) + 2
        self._hist = _CycleHistory(self._keep)
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything (a new run)."""
        self.t_first = None          # s, time of sample 0
        self.k = 0                   # samples processed (index of the next one)
        self._k_in = 0               # samples received (processed + held)
        self._zi = None
        self._init_x, self._init_u, self._init_e = [], [], []   # held until the filter is initialised
        self._x0 = None
        self._sigma = 0.0
        self._cycles = []            # dicts of completed cycles
        self._hist.clear()           # the same cycles' values as arrays
        self._n_cycles = 0
        self._reset_trigger()
        self._ring.clear()
        self._ring_y = _Ring(self._ring.n)
        self._ring_e = _Ring(self._ring.n)   # the excitation signal (NaN where none was given)
        self._ring_base = 0          # global index of the first sample in the rings
        self._spec_cache = None      # ((ring base, update index), spectrum) of the latest update
        self._lyap_cache = None      # ((ring base, update index), Lyapunov-like exponent)
        self._upto = 0               # global index (exclusive) of the sample being classified
        self._h = None
        self._last_class = "unknown"
        self._onset = math.nan
        self._grow_streak = 0
        self._decay_streak = 0
        self._sustain = 0
        self._held = 0
        self._grew_at = -10 ** 9      # cycle index of the last significant growth
        self._trend = (-10 ** 9, math.nan)  # (cycle index, rate 1/s) of the last significant trend
        self._g_up = 0.0             # 1/s, largest significant growth rate of the present growth episode
        self._lco_at = -10 ** 9      # cycle index of the last limit_cycle or forced report
        self._decays = []            # (t, -g 1/s) of the significant decays measured (step 5's reference)
        self._last_report_t = -math.inf
        self._bg = []                # (t, rms, T) of stationary background cycles
        self._bg_value = None        # their background level (None: to be computed)
        self._diverged_reason = ""
        self._settled = False
        self.reports = 0

    def _reset_trigger(self) -> None:
        self._ist = np.zeros(2, dtype=np.int64)
        self._fst = np.zeros(8)
        self._fst[2], self._fst[3] = -1e300, 1e300

    @property
    def noise(self) -> float:
        """Current measurement-noise estimate sigma_n, signal unit."""
        return self._sigma

    # -- input ----------------------------------------------------------------------------
    def update(self, samples: np.ndarray, t0: float | None = None,
               airspeed: float | np.ndarray | None = None,
               excitation: np.ndarray | None = None) -> list[CycleReport]:
        """Consume a block of samples; return the reports of the cycles completed in it.

        ``t0`` is the time (s) of ``samples[0]``; without it the block follows the previous
        one.  A ``t0`` later than expected by more than half a sample is a gap: the cycle
        in progress and the spectrum window are dropped and the envelope history kept.
        A ``t0`` earlier than expected raises ``ValueError`` (out-of-order block, ignored).
        ``airspeed`` (m/s) is a scalar or one value per sample.  ``excitation`` (any unit, one
        value per sample, or None) is the measured excitation, e.g. the gust probe's
        alpha_G: a periodic response locked to it is classified "forced" (module docstring,
        step 5); without it (or where it is NaN) that test is not made.
        """
        x = np.asarray(samples, dtype=float).ravel()
        if self.t_first is None:
            self.t_first = 0.0 if t0 is None else float(t0)
        elif t0 is not None:
            expected = self.t_first + self._k_in * self.dt
            if t0 < expected - 0.5 * self.dt:
                raise ValueError(f"{self.channel}: out-of-order block: starts at t = {t0:.6f} s, "
                                 f"expected {expected:.6f} s; block ignored")
            if t0 > expected + 0.5 * self.dt:
                self._gap(int(round((t0 - expected) / self.dt)))
        if x.size == 0:
            return []
        if airspeed is None:
            u = np.full(x.size, math.nan)
        else:
            u = np.array(np.broadcast_to(np.asarray(airspeed, dtype=float), x.shape))
        if excitation is None:
            e = np.full(x.size, math.nan)
        else:
            e = np.asarray(excitation, dtype=float).ravel()
            if e.shape != x.shape:
                raise ValueError(f"{self.channel}: excitation has {e.size} samples, the block {x.size}")
        reports: list[CycleReport] = []
        good = np.isfinite(x)
        if good.all():
            return self._consume(x, u, e)
        # finite runs are processed; each non-finite run is a divergence and breaks the cycles
        edges = np.flatnonzero(np.diff(good.astype(np.int8))) + 1
        for a, b in zip(np.r_[0, edges], np.r_[edges, x.size]):
            if good[a]:
                reports += self._consume(x[a:b], u[a:b], e[a:b])
            else:
                t_bad = self.t_first + self._k_in * self.dt
                rep = self._diverged_report(t_bad, float(u[a]), f"non-finite sample ({b - a} in a row)")
                if rep is not None:
                    reports.append(rep)
                self._gap(b - a)
        return reports

    def _gap(self, missing: int) -> None:
        """``missing`` samples absent: drop the cycle in progress and the spectrum window."""
        self._flush_init()
        self._k_in += missing
        self.k = self._k_in
        self._reset_trigger()
        self._ring.clear()
        self._ring_y.clear()
        self._ring_e.clear()
        self._ring_base = self.k
        self._spec_cache = self._lyap_cache = None

    def _flush_init(self) -> None:
        if self._zi is None and self._init_x:
            self._init_x, self._init_u, self._init_e = [], [], []
            self.k = self._k_in

    def _consume(self, x: np.ndarray, u: np.ndarray, e: np.ndarray) -> list[CycleReport]:
        out: list[CycleReport] = []
        self._k_in += x.size
        if self._zi is None:
            # hold samples until init_seconds are in: the filter starts at their mean
            self._init_x.append(x)
            self._init_u.append(u)
            self._init_e.append(e)
            held = sum(a.size for a in self._init_x)
            if held < self._n_init:
                return out
            x = np.concatenate(self._init_x)
            u = np.concatenate(self._init_u)
            e = np.concatenate(self._init_e)
            self._init_x, self._init_u, self._init_e = [], [], []
            if self._x0 is None:
                self._x0 = float(x[0])
            self._zi = signal.sosfilt_zi(self._sos) * float(x[: self._n_init].mean())
            self._ref_zi = signal.lfilter_zi(self._ref_b, self._ref_a) * float(x[: self._n_init].mean())
            self._sigma = noise_std(x[: self._n_init])
        # process in chunks that end at the noise-update instants (block-split invariant)
        pos = 0
        while pos < x.size:
            k_next = (self.k // self._noise_every + 1) * self._noise_every
            m = min(x.size - pos, k_next - self.k)
            out += self._chunk(x[pos:pos + m], u[pos:pos + m], e[pos:pos + m])
            pos += m
            if self.k % self._noise_every == 0:
                self._sigma = noise_std(self._ring.last(self._n_noise))
        return out

    def _hysteresis(self) -> float:
        th = self.th
        h = max(th.hysteresis_abs, th.hysteresis_noise * self._sigma)
        if self._cycles:
            recent = [c["amp"] for c in self._cycles[-5:]]
            h = max(h, th.hysteresis_rel * float(np.median(recent)))
        return h

    def _chunk(self, x: np.ndarray, u: np.ndarray, e: np.ndarray) -> list[CycleReport]:
        """Process samples up to (at most) the next noise-update instant.

        Everything that depends on the history (hysteresis, the windows of the spectrum and
        of the other tests, the order of divergence and cycle events) is taken at sample
        instants, not at chunk ends, so that the block split does not change a report.
        """
        th = self.th
        assert self.t_first is not None and self._zi is not None    # set before the first chunk (update, _consume)
        if self._h is None or self.k % self._noise_every == 0:
            self._h = self._hysteresis()
        y, self._zi = sosfilt_1d(self._sos, x, self._zi)
        self._ring.extend(x)
        self._ring_y.extend(y)
        self._ring_e.extend(e)
        k0 = self.k
        rows = np.empty((x.size // 2 + 2, 6))
        n = _scan(y, k0, self._h, self._max_len, self._ist, self._fst, rows)
        self.k += x.size
        reports: list[CycleReport] = []
        lim = th.stop_fraction * th.stop_amplitude
        ref, self._ref_zi = lfilter_1d(self._ref_b, self._ref_a, x, self._ref_zi)
        ay = np.maximum(np.abs(y), np.abs(x - ref))
        hits = np.flatnonzero((ay >= lim) | (np.abs(x - self._x0) > th.divergence_bound))
        ci = 0
        p = 0
        while True:
            k_cyc = rows[ci, 1] if ci < n else math.inf
            nh = None
            if hits.size and self._last_class != "diverged":
                j = int(np.searchsorted(hits, p))
                nh = int(hits[j]) if j < hits.size else None
            if nh is not None and k0 + nh < k_cyc:
                self._upto = k0 + nh + 1
                why = (f"deviation {ay[nh]:.4g} from the equilibrium reached {th.stop_fraction:g} x stop "
                       f"{th.stop_amplitude:.4g}"
                       if ay[nh] >= lim else
                       f"|x - x0| = {abs(x[nh] - self._x0):.4g} > divergence_bound {th.divergence_bound:.4g}")
                rep = self._diverged_report(self.t_first + (k0 + nh) * self.dt, float(u[nh]), why)
                if rep is not None:
                    reports.append(rep)
                p = nh + 1
            elif ci < n:
                i_end = min(x.size - 1, max(0, int(math.ceil(k_cyc)) - k0))
                self._upto = k0 + i_end + 1
                reports.append(self._on_cycle(rows[ci], float(u[i_end])))
                p = max(p, i_end + 1)
                ci += 1
            else:
                break
        self._upto = self.k
        if self.k % self._noise_every == 0:
            t_now = self.t_first + (self.k - 1) * self.dt
            quiet = max(th.quiet_seconds, 3 * self._cycles[-1]["T"] if self._cycles else 0.0)
            if t_now - self._last_report_t >= quiet and t_now - self.t_first >= quiet:
                reports.append(self._quiet_report(t_now, float(u[-1])))
        return reports

    def _win(self, ring: "_Ring", seconds: float) -> np.ndarray:
        """The last ``seconds`` of ``ring`` up to the sample being classified (a read-only view)."""
        return ring.window(self._upto - self._ring_base, int(round(seconds / self.dt)))

    # -- classification ------------------------------------------------------------------
    def _floor(self) -> float:
        th = self.th
        fl = max(th.amplitude_floor, th.snr_min * self._sigma)
        bg = self.background
        if math.isfinite(bg):
            fl = max(fl, th.background_factor * math.sqrt(2.0) * bg)
        return fl

    @property
    def background(self) -> float:
        """Median rms of the learnt background cycles (NaN until background_min_seconds)."""
        if self._bg_value is None:            # recomputed only when the learnt cycles change
            if not self._bg or sum(b[2] for b in self._bg) < self.th.background_min_seconds:
                self._bg_value = math.nan
            else:
                self._bg_value = float(np.median([b[1] for b in self._bg]))
        return self._bg_value

    def _on_cycle(self, row: np.ndarray, u: float) -> CycleReport:
        th = self.th
        ts = self.t_first + row[0] * self.dt
        te = self.t_first + row[1] * self.dt
        amp = 0.5 * (row[2] - row[3])
        cyc = dict(ts=ts, te=te, tm=0.5 * (ts + te), T=te - ts, amp=amp,
                   peak=max(row[2], -row[3]), ymax=row[2], rms=row[4], u=u)
        self._cycles.append(cyc)
        self._hist.append((ts, te, cyc["tm"], cyc["T"], amp, row[2]))
        self._n_cycles += 1
        keep = self._keep
        if len(self._cycles) > keep:
            del self._cycles[: len(self._cycles) - keep]
        if cyc["peak"] >= th.stop_fraction * th.stop_amplitude:
            return self._cycle_diverged(te, u, f"cycle peak |y| = {cyc['peak']:.4g} reached {th.stop_fraction:g} "
                                               f"x stop {th.stop_amplitude:.4g}")
        return self._classify(te, u)

    def _cycle_diverged(self, t: float, u: float, why: str) -> CycleReport:
        return self._report(t, "diverged", u, math.nan, (math.nan, math.nan),
                            np.array([1.0 / self._cycles[-1]["T"]]), 0, math.nan, why, self._floor())



def channel_for_config(cfg: dict) -> str:
    """The channel classified by default: the plunge RVDT in a plunge-only run (the pitch
    is locked there), else the pitch RVDT."""
    return "rvdt_plunge" if cfg["run"]["dof_mode"] == "plunge_only" else "rvdt_pitch"


def thresholds_for_config(cfg: dict, channel: str = "rvdt_pitch") -> dict:
    """Detector thresholds that follow a run configuration: the stops the rig has.

    For the pitch channel, ``stop_amplitude`` is ``rig.extra_physics.amplitude_stops_deg``
    (rad) when stops are fitted and infinite when none are (then only ``divergence_bound``
    and non-finite samples mean divergence).  Other channels keep the defaults.  The live
    ``lco_detector`` node uses this; an offline replay of its bag must too.
    """
    if channel != "rvdt_pitch":
        return {}
    stops = float(cfg["rig"]["extra_physics"]["amplitude_stops_deg"])
    return {"stop_amplitude": math.radians(stops) if stops > 0 else math.inf}


def excitation_for_config(cfg: dict, channel: str, excitation: str | None) -> str | None:
    """The sensor channel the detector takes as the measured excitation in a run: ``excitation``
    (e.g. ``gust_probe``) when the run records it and it is neither the classified channel nor
    the plunge RVDT (the flutter-margin partner), else None.  The live ``lco_detector`` node
    uses this; an offline replay of its bag must too."""
    sensors = cfg["sensors"]
    if not excitation or excitation not in sensors or not sensors[excitation]["enabled"]:
        return None
    return None if excitation in (channel, "rvdt_plunge") else excitation


def detect_record(x: np.ndarray, dt: float, t0: float = 0.0, airspeed: float | np.ndarray | None = None,
                  block: int = 4000, excitation: np.ndarray | None = None, **thresholds) -> list[CycleReport]:
    """All reports of :class:`LcoDetector` over a whole record (fed in blocks of ``block``);
    ``excitation``: the measured excitation, one value per sample (e.g. the gust probe), or None."""
    det = LcoDetector(dt, **thresholds)
    x = np.asarray(x, dtype=float).ravel()
    u = None if airspeed is None else np.broadcast_to(np.asarray(airspeed, dtype=float), x.shape)
    e = None if excitation is None else np.asarray(excitation, dtype=float).ravel()
    if e is not None and e.shape != x.shape:
        raise ValueError(f"excitation has {e.size} samples, the record {x.size}")
    out = []
    for i in range(0, x.size, block):
        out += det.update(x[i:i + block], t0 + i * dt if i == 0 else None,
                          None if u is None else u[i:i + block], None if e is None else e[i:i + block])
    return out


def classify_record(x: np.ndarray, dt: float, **kw) -> CycleReport:
    """Classification of a whole record: the last report of the streaming detector.

    ``kw``: ``t0``, ``airspeed``, ``channel`` and any :class:`LcoThresholds` field.  The
    record is fed through :class:`LcoDetector` exactly as the live node feeds its blocks,
    so the sweep and the node agree.  A record in which no report arose (too short) gives
    "unknown".
    """
    t0 = kw.pop("t0", 0.0)
    airspeed = kw.pop("airspeed", None)
    channel = kw.pop("channel", "rvdt_pitch")
    det = LcoDetector(dt, channel=channel, **kw)
    x = np.asarray(x, dtype=float).ravel()
    u = None if airspeed is None else np.broadcast_to(np.asarray(airspeed, dtype=float), x.shape)
    last = None
    for i in range(0, x.size, 4000):
        reps = det.update(x[i:i + 4000], t0 if i == 0 else None, None if u is None else u[i:i + 4000])
        if reps:
            last = reps[-1]
    if last is None:
        y = x - np.mean(x) if x.size else x
        last = CycleReport(t=float(t0 + max(x.size - 1, 0) * dt), classification="unknown",
                           amplitude_peak=float(np.max(np.abs(y))) if y.size else math.nan,
                           amplitude_rms=float(np.std(y)) if y.size else math.nan, frequencies=np.zeros(0),
                           growth_rate=math.nan, onset_time=math.nan, poincare=np.zeros((0, 2)),
                           airspeed=math.nan if u is None else float(u[-1]), reason="record too short")
    return last
