"""The classification of the LCO detector at each cycle's end (steps 4-7 of the method in
:mod:`store_rig.monitor.lco`): a mixin of :class:`.detector.LcoDetector`, whose state it
reads and updates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .classes import CycleReport
from .cycles import block_means
from .features import (
    commensurate,
    envelope_growth,
    envelope_wander,
    line_widths,
    lyapunov_rosenstein,
    periodic_multiple,
    spectral_peaks,
)

if TYPE_CHECKING:
    from .classes import LcoThresholds
    from .cycles import _CycleHistory, _Ring


@dataclass
class _Verdict:
    """One cycle's class while it is made: the class and why, the envelope growth rate g (1/s)
    with its standard error and interval (lo, hi), the frequencies (Hz), the largest Lyapunov
    exponent, the limit cycle's period multiple (0: none), whether step 6 was taken and
    whether a significant growth above the floor was seen."""

    freqs: np.ndarray
    cls: str = "unknown"
    reason: str = ""
    g: float = math.nan
    se: float = math.nan
    lo: float = math.nan
    hi: float = math.nan
    lyap: float = math.nan
    pmult: int = 0
    sustained: bool = False
    sig_up_seen: bool = False


@dataclass
class _Trend:
    """Step 4: significant growth / decay of the envelope; last and mean amplitude (signal units)."""

    sig_up: bool
    sig_dn: bool
    amp_last: float
    amp_ref: float


@dataclass
class _Steady:
    """Step 5: cycles per test K, the amplitude tolerance, the period multiple the periodicity
    test alone found (0: none), why the envelope is (not) steady, and the decay the trend
    evidence showed instead ((g, lo, hi) or None)."""

    K: int
    tol: float
    periodic: int
    why: str
    decay_ev: tuple[float, float, float] | None


class _Classification:
    """The classification steps of :class:`.detector.LcoDetector`, on its state (a mixin)."""

    # the detector's state these steps read and update (set in LcoDetector.__init__ and reset)
    th: LcoThresholds
    dt: float                       # s, sample period
    reports: int                    # reports issued
    _sigma: float                   # signal unit, measurement-noise estimate sigma_n
    _cycles: list[dict[str, float]]     # the latest completed cycles: ts, te, tm, T (s), amp, peak, ymax, rms, u (m/s)
    _hist: _CycleHistory            # the same cycles' values as arrays
    _n_cycles: int                  # cycles completed since the start
    _ring_y: _Ring                  # the high-passed signal y
    _ring_e: _Ring                  # the excitation (NaN where none was given)
    _ring_base: int                 # global index of the first sample in the rings
    _upto: int                      # global index (exclusive) of the sample being classified
    _n_update: int                  # samples per spectrum update
    # ((ring base, update index), (freqs Hz, powers, bin width Hz, line widths bins)) of the latest update
    _spec_cache: tuple[tuple[int, int], tuple[np.ndarray, np.ndarray, float, np.ndarray]] | None
    _lyap_cache: tuple[tuple[int, int], float] | None   # ((ring base, update index), exponent 1/s)
    _last_class: str
    _onset: float                   # s, first report of the present class (NaN: unknown)
    _grow_streak: int
    _decay_streak: int
    _sustain: int
    _held: int
    _grew_at: int                   # cycle index of the last significant growth
    _trend: tuple[int, float]       # (cycle index, rate 1/s) of the last significant trend
    _g_up: float                    # 1/s, largest significant growth rate of the present growth episode
    _lco_at: int                    # cycle index of the last limit_cycle or forced report
    _decays: list[tuple[float, float]]          # (t s, -g 1/s) of the significant decays measured
    _last_report_t: float           # s
    _bg: list[tuple[float, float, float]]       # (t s, rms signal unit, T s) of stationary background cycles
    _bg_value: float | None         # signal unit, their background level (None: to be computed)
    _diverged_reason: str
    _settled: bool

    if TYPE_CHECKING:               # the detector's members these steps call
        @property
        def background(self) -> float: ...

        def _floor(self) -> float: ...

        def _win(self, ring: _Ring, seconds: float) -> np.ndarray: ...

    def _classify(self, t: float, u: float) -> CycleReport:
        """The class at the end of the latest cycle: steps 4 (envelope trend), 5 (steadiness),
        the decision between them and step 6, then what the class leaves for the next cycle."""
        th = self.th
        cy = self._cycles
        last = cy[-1]
        floor = self._floor()
        ncyc = len(cy)
        v = _Verdict(freqs=np.array([1.0 / last["T"]]))
        if ncyc < th.min_cycles:
            v.reason = f"{ncyc} cycle(s), {th.min_cycles} needed"
        else:
            tr = self._envelope_trend(v, t, last, floor)
            st = self._steadiness(v, last, floor, ncyc)
            self._decide(v, tr, st, last, floor)
        self._carry_over(v, last, floor, ncyc)
        return self._report(t, v.cls, u, v.g, (v.lo, v.hi), v.freqs, v.pmult, v.lyap, v.reason, floor)

    def _envelope_trend(self, v: _Verdict, t: float, last: dict[str, float], floor: float) -> _Trend:
        """Step 4: the envelope's growth rate g (1/s) over the last ``growth_cycles`` with its
        interval, whether it is significant either way, and the streaks that confirm it."""
        th = self.th
        hist = self._hist
        amp_w = hist.last("amp", th.growth_cycles)
        v.g, v.se, v.lo, v.hi = envelope_growth(hist.last("tm", th.growth_cycles), amp_w, th.confidence)
        g, lo, hi = v.g, v.lo, v.hi
        amp_last = last["amp"]
        amp_ref = float(np.add.reduce(amp_w)) / amp_w.size     # = np.mean
        sig_up = math.isfinite(lo) and lo > 0 and g >= th.growth_rate_min
        sig_dn = math.isfinite(hi) and hi < 0 and g <= -th.growth_rate_min
        if sig_up or sig_dn:
            self._trend = (self._n_cycles, g)
        self._grow_streak = self._grow_streak + 1 if (sig_up and amp_last >= floor) else 0
        v.sig_up_seen = sig_up and amp_last >= floor
        self._decay_streak = self._decay_streak + 1 if sig_dn else 0
        self._note_decay(t, g, sig_dn and amp_last >= floor)
        if self._last_class in ("limit_cycle", "forced", "quasi_periodic", "chaotic") and \
                self._decay_streak < th.confirm_cycles:
            sig_dn = False      # an established oscillation: one dip is not a decay
        return _Trend(sig_up, sig_dn, amp_last, amp_ref)

    def _steadiness(self, v: _Verdict, last: dict[str, float], floor: float, ncyc: int) -> _Steady:
        """Step 5: the period-multiple test of the cycle amplitudes and periods, then the trend
        evidence a limit cycle needs (limit cycle first: the last cycles are steady even if the
        longer window still holds the growth that led to it)."""
        th = self.th
        hist = self._hist
        amp_last = last["amp"]
        amps = hist.last("amp", ncyc)
        pers = hist.last("T", ncyc)
        tol = th.steady_tolerance * min(2.0, max(1.0, 2.0 * self._sigma / max(amp_last * th.steady_tolerance, 1e-300)))
        grew = self._n_cycles - self._grew_at <= 3 * th.growth_cycles
        in_lco = self._n_cycles - self._lco_at <= 3 * th.growth_cycles
        K = th.steady_cycles if (grew or in_lco) else th.steady_cycles_entry
        v.pmult = periodic_multiple(amps, pers, K, th.max_period_multiple, tol)
        steady_why, decay_ev = "", None
        periodic = v.pmult       # the periodicity test alone (before the trend evidence)
        if v.pmult:
            mode = "held" if in_lco else ("growth" if grew else "entry")
            v.pmult, steady_why, decay_ev = self._limit_cycle_evidence(v.pmult, K, tol, amps, floor, mode)
        return _Steady(K, tol, periodic, steady_why, decay_ev)

    def _decide(self, v: _Verdict, tr: _Trend, st: _Steady, last: dict[str, float], floor: float) -> None:
        """The class from steps 4 and 5, in order: limit cycle (or forced), confirmed growth,
        decay, decay shown by the trend evidence, unconfirmed growth, quiet, else step 6."""
        th = self.th
        g, lo, hi = v.g, v.lo, v.hi
        confirm = th.confirm_cycles if math.isfinite(self.background) else th.confirm_cycles_cold
        if v.pmult:
            self._limit_cycle_class(v, st)
        elif tr.sig_up and tr.amp_last >= floor and self._grow_streak >= confirm:
            v.cls = "growing"
            v.reason = f"g = {g:.4g} 1/s, {100 * th.confidence:g}% interval [{lo:.3g}, {hi:.3g}] > 0"
        elif tr.sig_dn:
            v.cls = "decaying"
            v.reason = f"g = {g:.4g} 1/s, {100 * th.confidence:g}% interval [{lo:.3g}, {hi:.3g}] < 0"
        elif st.decay_ev is not None:
            v.cls = "decaying"
            v.g, v.lo, v.hi = st.decay_ev
            v.reason = f"steady over {st.K} cycles, not a limit cycle: {st.why}"
        elif tr.sig_up:
            v.cls = self._last_class if self._last_class == "growing" else "unknown"
            v.reason = (f"growth g = {g:.4g} 1/s significant but amplitude {tr.amp_last:.3g} below floor "
                        f"{floor:.3g}" if tr.amp_last < floor else
                        f"growth g = {g:.4g} 1/s significant, confirming ({self._grow_streak}/{confirm})")
        elif tr.amp_ref < floor:
            v.cls = "unknown"
            v.reason = f"no significant trend; mean amplitude {tr.amp_ref:.3g} below floor {floor:.3g}"
            self._add_background(last)
        else:
            self._sustained_class(v, tr, st, last, floor)

    def _limit_cycle_class(self, v: _Verdict, st: _Steady) -> None:
        """A steady envelope: limit cycle, or forced when locked to the measured excitation."""
        th = self.th
        pmult, K = v.pmult, st.K
        v.cls = "limit_cycle"
        v.reason = (f"amplitude steady within +-{100 * st.tol:.3g}% over {pmult * K} cycles"
                    + (f", period {pmult} cycles" if pmult > 1 else "") + f"; {st.why}")
        share, f_c = self._excitation_share(pmult * K)
        if share >= th.forced_share:
            v.cls = "forced"
            v.reason += (f"; locked to the excitation: {100 * share:.0f}% of its variance is at the response "
                         f"frequency {f_c:.4g} Hz (a forced response, not self-excited)")
        elif math.isfinite(share):
            v.reason += f"; {100 * share:.0f}% of the excitation's variance at {f_c:.4g} Hz (self-excited)"

    def _sustained_class(self, v: _Verdict, tr: _Trend, st: _Steady, last: dict[str, float], floor: float) -> None:
        """Step 6: an oscillation above the floor with no trend and no limit cycle, classed by
        its spectrum and dynamics once sustained with a steady rms."""
        th = self.th
        v.sustained = True
        self._sustain += 1
        steady_rms = self._rms_steady()
        tent = self._sustained(v.freqs)
        lco_floor = max(floor, th.lco_snr_min * self._sigma)
        if self._sustain >= th.sustain_cycles and steady_rms[0] and tr.amp_ref >= lco_floor:
            v.cls, v.reason, v.freqs, v.lyap = tent
            if v.cls in ("chaotic", "quasi_periodic") and st.periodic:
                # step 6 is for motion that is not periodic: cycles steady in amplitude and
                # period over p K cycles are neither (a slowly modulated resonance is)
                v.cls, v.reason = "unknown", (f"not {tent[0]}: steady over {st.periodic * st.K} cycles "
                                              f"({tent[1]})")
            if v.cls == "unknown" and st.why:
                v.reason += f"; no limit cycle: {st.why}"
        else:
            v.cls = "unknown"
            v.lyap = tent[3]
            v.reason = (f"oscillation above the floor, no limit cycle ({st.why or 'amplitudes vary'}), "
                        f"sustained {self._sustain}/{th.sustain_cycles} cycles; {steady_rms[1]}; "
                        f"tests so far: {tent[0]}")
        # the background learns the oscillation whose rms varies (not a steady
        # attractor): the turbulence response of a stable model (not while the rms test
        # cannot be made yet or sees a monotonic transient)
        if steady_rms[0] is False and v.cls == "unknown":
            self._add_background(last)

    def _carry_over(self, v: _Verdict, last: dict[str, float], floor: float, ncyc: int) -> None:
        """What the class leaves for the next cycles (the sustain count, when a limit cycle or a
        growth was last seen, the hold of an established class) and the frequencies it reports."""
        th = self.th
        if not v.sustained:
            self._sustain = 0
        if v.cls in ("limit_cycle", "forced"):
            self._lco_at = self._n_cycles
        if v.cls == "growing" or v.sig_up_seen:
            if self._n_cycles - self._grew_at > 3 * th.growth_cycles:
                self._g_up = 0.0            # a new growth episode
            self._g_up = max(self._g_up, v.g)
            self._grew_at = self._n_cycles
        # hold an established oscillation class over a few unconfirmed cycles
        held = ("limit_cycle", "forced", "quasi_periodic", "chaotic")
        if v.cls == "unknown" and self._last_class in held and ncyc >= th.min_cycles and \
                last["amp"] >= floor and self._held < th.release_cycles:
            self._held += 1
            v.cls = self._last_class
            v.reason = f"held ({self._held}/{th.release_cycles}): {v.reason}"
        elif v.cls != "unknown":
            self._held = 0
        if v.cls in ("limit_cycle", "forced", "growing", "decaying") or (v.cls == "unknown" and ncyc >= th.min_cycles):
            f = self._spectrum()[0]
            if f.size:
                v.freqs = f

    def _excitation_share(self, n: int) -> tuple[float, float]:
        """(share, f): the fraction of the excitation's variance at the mean frequency f (Hz)
        of the last ``n`` cycles, over the samples of those cycles: 2 |E(f)|^2 / (N^2 var e)
        with E the DFT of the mean-free excitation at f (1 for a sinusoid at f, about 0 for
        one at another frequency or for broadband turbulence).  NaN without an excitation."""
        cy = self._cycles
        dur = cy[-1]["te"] - cy[-n]["ts"]
        f = n / dur
        e = self._win(self._ring_e, dur)
        if e.size < 8 or not np.isfinite(e).all():
            return math.nan, f
        e = e - e.mean()
        var = float(e @ e) / e.size
        if not var > 0:
            return math.nan, f
        ph = (2.0 * math.pi * f * self.dt) * np.arange(e.size)
        E = complex(e @ np.cos(ph), -(e @ np.sin(ph)))
        return 2.0 * abs(E) ** 2 / (e.size ** 2 * var), f

    def _update_key(self) -> tuple[int, int]:
        """(ring base, global index of the latest spectrum update at or before the sample being
        classified): the update instants are the multiples of ``spectrum_update`` s of samples."""
        return self._ring_base, (self._upto // self._n_update) * self._n_update

    def _spectrum(self) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Spectral peaks of step 6: ``(freqs, powers, bin width, line widths)`` over the
        ``spectrum_window`` ending at the latest spectrum update; computed once per update and
        held until the next."""
        key = self._update_key()
        if self._spec_cache is None or self._spec_cache[0] != key:
            self._spec_cache = (key, self._spectrum_at(key[1]))
        return self._spec_cache[1]

    def _lyapunov(self) -> float:
        """Lyapunov-like exponent of step 6 (1/s) over the ``lyapunov_window`` ending at the
        latest spectrum update, at the strongest frequency of that update's spectrum; once per
        update."""
        key = self._update_key()
        if self._lyap_cache is None or self._lyap_cache[0] != key:
            th = self.th
            f = self._spectrum()[0]
            y = self._ring_y.window(key[1] - self._ring_base, int(round(th.lyapunov_window / self.dt)))
            lyap = lyapunov_rosenstein(y, self.dt, f[0], th.embed_dim, th.lyapunov_horizon) if f.size else math.nan
            self._lyap_cache = (key, lyap)
        return self._lyap_cache[1]

    def _spectrum_at(self, end: int) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """:meth:`_spectrum` over the window ending at global sample index ``end`` (exclusive)."""
        th = self.th
        y = self._ring_y.window(end - self._ring_base, int(round(th.spectrum_window / self.dt)))
        if y.size * self.dt < 2.0 / th.f_min:
            return np.zeros(0), np.zeros(0), math.nan, np.zeros(0)
        # block means over r samples (r dt <= 1 / (4 f_max)): same peaks, a tenth of the work
        r = max(1, int(1.0 / (4.0 * th.f_max * self.dt)))
        z = block_means(y, r, align_end=True)
        f, pw, df = spectral_peaks(z, r * self.dt, th.spectrum_segment, th.f_min, th.f_max, th.peak_rel_power,
                                   th.max_peaks)
        return f, pw, df, line_widths(z, r * self.dt, th.width_segment, f)

    def _limit_cycle_evidence(self, p: int, K: int, tol: float, amps: np.ndarray, floor: float,
                              mode: str) -> tuple[int, str, tuple[float, float, float] | None]:
        """Step 5 after the periodicity test found p: ``(p or 0, why, decay)`` from the
        equivalence test (:meth:`_steady_trend`, in ``mode``; a held limit cycle that fails
        its short test may still pass the entry test) and the LCO floor."""
        th = self.th
        recent = self._n_cycles - self._trend[0] <= th.growth_cycles
        g_rec = self._trend[1] if recent else None
        ok, why, decay = self._steady_trend(p, K, tol, g_rec, mode)
        if mode == "held" and not ok:
            ok, why_entry, decay = self._steady_trend(p, K, tol, g_rec, "entry")
            why = why_entry if ok else f"{why}; {why_entry}"
        a_steady = float(np.add.reduce(amps[-p * K:])) / (p * K)
        lco_floor = max(floor, th.lco_snr_min * self._sigma)
        if ok and a_steady < lco_floor:
            return 0, f"steady amplitude {a_steady:.3g} below the LCO floor {lco_floor:.3g}", decay
        return (p if ok else 0), why, decay

    def _steady_trend(self, p: int, K: int, tol: float, g_long: float | None = None,
                      mode: str = "held") -> tuple[bool, str, tuple[float, float, float] | None]:
        """Equivalence test of step 5: the envelope trend is shown to be small.

        Returns ``(ok, why, decay)``; decay is ``(g, lo, hi)`` when the evidence shows a
        significant decay instead (the class is then "decaying" with that rate), else None.
        Means of groups of p consecutive cycles over the evidence window are regressed in log
        against time (:func:`envelope_growth`); steady when the ``steady_confidence`` interval
        of the slope lies within +-delta (:meth:`_trend_bound`).  ``mode``: "held" (a limit
        cycle called within the last 3 N cycles: the last p K cycles, delta from the band
        alone), "growth" (significant growth within 3 N cycles: the last p K cycles) or
        "entry" (neither: :meth:`_entry_window`; tol is the nominal ``steady_tolerance``, not
        widened for noise, which the interval holds; the interval must not exclude zero either
        when its rate would move the amplitude by more than tol / 2 over the window: a
        significant trend is a measured rate, not a steady envelope).  Except when held, the
        ln-amplitude scatter is taken as at least the measurement noise sigma_n / (sqrt(2 p) A).
        When the longer envelope regression (step 4)
        shows a significant trend g_long that would move the amplitude by more than tol / 2
        over the window, the interval must also exclude g_long: the growth (or decay) has
        stopped, it is not merely slow.
        """
        th = self.th
        entry = mode == "entry"
        n, why = self._entry_window(p, K) if entry else (p * K, "")
        if not n:
            return False, why, None
        if entry:       # the drift over the window: the nominal band (the noise is in the interval)
            tol = th.steady_tolerance
        a = block_means(self._hist.last("amp", n), p)
        tm = block_means(self._hist.last("tm", n), p)
        dur = self._cycles[-1]["te"] - self._cycles[-n]["ts"]
        floor = 0.0 if mode == "held" else self._sigma / (math.sqrt(2.0 * p) * float(np.add.reduce(a)) / a.size)
        # each claim is tested with the variance under the hypothesis it rejects: a decay or growth
        # against a steady envelope (a limit cycle: no wander), a steady envelope against the
        # lightly damped mode in turbulence (whose envelope wanders)
        g, se, lo0, hi0 = envelope_growth(tm, a, th.steady_confidence, floor)
        wander = envelope_wander(tm, a) if entry else 0.0
        lo, hi = lo0, hi0
        if wander > 0:
            g, se, lo, hi = envelope_growth(tm, a, th.steady_confidence, floor, wander)
        lim, src = self._trend_bound(tol, dur, mode)
        over = f"over {dur:.0f} s"
        if not math.isfinite(lo):
            return False, f"no trend interval {over}", None
        moves = abs(g) * dur > 0.5 * tol         # the trend would move the amplitude by over tol / 2
        if entry and moves and hi0 < 0:
            return False, f"envelope decays {over}: g = {g:.3g} 1/s, interval [{lo0:.3g}, {hi0:.3g}] < 0", \
                (g, lo0, hi0)
        if entry and moves and lo0 > 0:
            return False, f"envelope grows {over}: g = {g:.3g} 1/s, interval [{lo0:.3g}, {hi0:.3g}] > 0", None
        if wander > 0:
            over += f" (with the envelope's wander d = {wander:.2g} 1/s)"
        if not (-lim <= lo and hi <= lim):
            return False, f"trend interval [{lo:.3g}, {hi:.3g}] 1/s {over} not within +-{lim:.3g} 1/s ({src})", None
        if g_long is not None and abs(g_long) * dur > 0.5 * tol and lo <= g_long <= hi:
            return False, (f"trend interval [{lo:.3g}, {hi:.3g}] 1/s holds the {th.growth_cycles}-cycle rate "
                           f"{g_long:.3g} 1/s"), None
        return True, f"trend interval [{lo:.3g}, {hi:.3g}] 1/s {over} within +-{lim:.3g} 1/s ({src})", None

    def _entry_window(self, p: int, K: int) -> tuple[int, str]:
        """Cycles of the evidence of a limit cycle entered without growth: those that start
        within the last ``equivalence_seconds`` (a multiple of p, at least p K).  While no
        background is known they must span ``equivalence_seconds_cold``, else ``(0, why)``."""
        th = self.th
        m = self._hist.size
        ts = self._hist.last("ts", m)
        n = int(np.count_nonzero(ts >= self._cycles[-1]["te"] - th.equivalence_seconds))
        n = min(p * (m // p), max(p * K, p * (n // p)))
        need = 0.0 if math.isfinite(self.background) else th.equivalence_seconds_cold
        span = self._cycles[-1]["te"] - ts[-n]
        if span < need:
            return 0, (f"cold start, no turbulence background learnt yet: a limit cycle needs {need:g} s of "
                       f"evidence, {span:.0f} s so far")
        return n, ""

    def _trend_bound(self, tol: float, dur: float, mode: str) -> tuple[float, str]:
        """delta (1/s) of the equivalence test over ``dur`` s of cycles, and what set it:
        min(tol / dur, steady_rate_max, kappa r), kappa = ``equivalence_fraction``, r the
        largest growth rate of the growth just seen ("growth") or :meth:`_reference_rate`
        ("entry"); tol / dur and steady_rate_max alone when "held"."""
        th = self.th
        lim, src = min(tol / dur, th.steady_rate_max), "band"
        if mode == "held":
            return lim, src
        ref, what = (self._g_up, "the growth rate seen") if mode == "growth" else self._reference_rate()
        if ref > 0 and th.equivalence_fraction * ref < lim:
            lim, src = th.equivalence_fraction * ref, f"{th.equivalence_fraction:g} x {what} {ref:.3g} 1/s"
        return lim, src

    def _reference_rate(self) -> tuple[float, str]:
        """Decay rate (1/s, > 0) the equivalence test of an entered limit cycle must tell apart:
        the smaller of |``linear_rate``| (the linearised least-damped mode, when the model is
        known) and the median of the significant decays measured within ``background_seconds``
        (the sub-critical responses); ``reference_rate`` when neither is known."""
        th = self.th
        cand = []
        if math.isfinite(th.linear_rate) and th.linear_rate != 0:
            cand.append((abs(th.linear_rate), "the linearised rate"))
        if self._decays:
            cand.append((float(np.median([d[1] for d in self._decays])),
                         f"the median of {len(self._decays)} measured decay rates"))
        return min(cand) if cand else (th.reference_rate, "reference_rate")

    def _note_decay(self, t: float, g: float, decaying: bool) -> None:
        """Keep a decay of step 4 (significant, g <= -``growth_rate_min``, last amplitude above
        the floor) as a measured decay rate for :meth:`_reference_rate`."""
        th = self.th
        if decaying:
            self._decays.append((t, -g))
        t_min = t - th.background_seconds
        while self._decays and self._decays[0][0] < t_min:
            self._decays.pop(0)

    def _rms_steady(self) -> tuple[bool | None, str]:
        """Whether the rms of y in the four quarters of ``sustain_window`` agree (step 6).

        Returns ``(ok, why)``; ok is None while less than ``sustain_window`` of data exists
        and when the quarter rms values rise or fall monotonically (a transient, neither a
        steady attractor nor the stationary turbulence response).
        """
        th = self.th
        n = int(round(th.sustain_window / self.dt))
        y = self._win(self._ring_y, th.sustain_window)
        if y.size < n:
            return None, f"{y.size * self.dt:.0f} of {th.sustain_window:g} s of data for the rms test"
        q = np.sqrt(np.mean(y[: 4 * (n // 4)].reshape(4, -1) ** 2, axis=1))
        ratio = q.max() / max(q.min(), 1e-300)
        ok = bool(ratio <= 1 + th.sustain_tolerance)
        why = f"quarter-window rms max/min = {ratio:.3g} ({'<=' if ok else '>'} {1 + th.sustain_tolerance:g})"
        if not ok and (np.all(np.diff(q) > 0) or np.all(np.diff(q) < 0)):
            return None, why + ", monotonic (a transient)"
        return ok, why

    def _sustained(self, freqs: np.ndarray) -> tuple[str, str, np.ndarray, float]:
        """Step 6: sustained, not periodic: chaotic, quasi-periodic or unknown."""
        th = self.th
        f, pw, df, wd = self._spectrum()
        if f.size == 0:
            return "unknown", "no spectral peak", freqs, math.nan
        lyap = self._lyapunov()
        per_cycle = lyap / f[0] if math.isfinite(lyap) else math.nan
        incomm = []
        sharp = wd <= th.line_width_bins
        sep = th.qp_separation_bins / th.width_segment
        for j in range(1, f.size):
            if sharp[0] and sharp[j] and abs(f[j] - f[0]) >= sep and \
                    commensurate(f[0], f[j], th.ratio_tolerance_bins * df, th.max_ratio_denominator) is None:
                incomm.append(f[j])
        if math.isfinite(per_cycle) and per_cycle >= th.lyapunov_min:
            return "chaotic", (f"largest Lyapunov-like exponent {lyap:.3g} 1/s = {per_cycle:.3g} per cycle "
                               f">= {th.lyapunov_min:g}"), f, lyap
        if incomm:
            return "quasi_periodic", (f"incommensurate peaks {f[0]:.4g} Hz and {incomm[0]:.4g} Hz "
                                      f"(ratio {incomm[0] / f[0]:.4g}); Lyapunov-like {per_cycle:.3g} per cycle"), f, lyap
        why = ("commensurate peaks" if sharp[: min(2, f.size)].all() else
               f"peaks broader than {th.line_width_bins:g} bins (a resonance, not a line)")
        return "unknown", (f"sustained, modulated, {why}; Lyapunov-like {per_cycle:.3g} per cycle"), f, lyap

    def _add_background(self, cyc: dict[str, float]) -> None:
        self._bg.append((cyc["te"], cyc["rms"], cyc["T"]))
        self._bg_value = None
        t_min = cyc["te"] - self.th.background_seconds
        while self._bg and self._bg[0][0] < t_min:
            self._bg.pop(0)

    def _poincare(self) -> np.ndarray:
        ym = self._hist.last("ymax", self.th.poincare_cycles + 1)
        if ym.size < 2:
            return np.zeros((0, 2))
        out = np.empty((ym.size - 1, 2))        # = np.column_stack((ym[:-1], ym[1:]))
        out[:, 0] = ym[:-1]
        out[:, 1] = ym[1:]
        return out

    def _report(self, t: float, cls: str, u: float, g: float, ci: tuple[float, float], freqs: np.ndarray, pmult: int,
                lyap: float, reason: str, floor: float) -> CycleReport:
        if cls != self._last_class:
            self._onset = t if cls != "unknown" else math.nan
        self._last_class = cls
        if cls == "decaying":
            self._settled = True
        elif cls != "unknown":
            self._settled = False
        self._last_report_t = t
        self.reports += 1
        last = self._cycles[-1]
        return CycleReport(
            t=float(t), classification=cls, amplitude_peak=float(last["peak"]), amplitude_rms=float(last["rms"]),
            frequencies=np.asarray(freqs, dtype=float), growth_rate=float(g), onset_time=float(self._onset),
            poincare=self._poincare(), airspeed=float(u), growth_rate_ci=(float(ci[0]), float(ci[1])),
            amplitude=float(last["amp"]), period=float(last["T"]), cycle=self._n_cycles - 1,
            noise_std=float(self._sigma), floor=float(floor), period_multiple=int(pmult),
            lyapunov=float(lyap), reason=reason)

    def _quiet_report(self, t: float, u: float) -> CycleReport:
        cls = "decaying" if self._settled else "unknown"
        reason = ("decayed into the noise: no cycle above the hysteresis" if cls == "decaying"
                  else "no cycle above the hysteresis")
        y = self._win(self._ring_y, self.th.quiet_seconds)
        rms = float(np.sqrt(np.mean(y * y))) if y.size else math.nan
        peak = float(np.max(np.abs(y))) if y.size else math.nan
        if cls != self._last_class:
            self._onset = t if cls != "unknown" else math.nan
        self._last_class = cls
        self._last_report_t = t
        self.reports += 1
        return CycleReport(t=float(t), classification=cls, amplitude_peak=peak, amplitude_rms=rms,
                           frequencies=np.zeros(0), growth_rate=math.nan, onset_time=float(self._onset),
                           poincare=self._poincare(), airspeed=float(u), noise_std=float(self._sigma),
                           floor=float(self._floor()), reason=reason)

    def _diverged_report(self, t: float, u: float, why: str) -> CycleReport | None:
        """One report when divergence starts, then at most one per quiet interval."""
        if self._last_class == "diverged" and t - self._last_report_t < self.th.quiet_seconds:
            return None
        if self._last_class != "diverged":
            self._onset = t
        self._last_class = "diverged"
        self._diverged_reason = why
        self._last_report_t = t
        self.reports += 1
        last = self._cycles[-1] if self._cycles else None
        y = self._win(self._ring_y, 2.0)
        peak = float(np.max(np.abs(y))) if y.size else math.nan
        return CycleReport(t=float(t), classification="diverged", amplitude_peak=peak,
                           amplitude_rms=float(np.sqrt(np.mean(y * y))) if y.size else math.nan,
                           frequencies=np.array([1.0 / last["T"]]) if last else np.zeros(0),
                           growth_rate=math.nan, onset_time=float(self._onset), poincare=self._poincare(),
                           airspeed=float(u), amplitude=float(last["amp"]) if last else math.nan,
                           noise_std=float(self._sigma), floor=float(self._floor()), reason=why)
