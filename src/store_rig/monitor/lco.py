"""Limit-cycle (LCO) detection on a streamed response signal, cycle by cycle (ROS-free).

The detector reads one channel (by default the pitch RVDT, rad) block by block and, after
every oscillation cycle it finds, classifies the response as one of :data:`CLASSES`::

    unknown, decaying, growing, limit_cycle, quasi_periodic, chaotic, diverged, forced

following the response types of seed 000 Sec. V (single-harmonic LCO, LCO with harmonics
whose Poincare section has several clusters, quasi-periodic motion with 1.63 Hz and 2.2 Hz
components, chaotic-like motion at theta0 = 12.5 deg, divergence) and the protection of the
flutter test procedure of seed 003 (amplitude stops at +-10 deg about the equilibrium).

Method, in the order applied to every completed cycle (thresholds: :class:`LcoThresholds`)
-------------------------------------------------------------------------------------------
1. Baseline and cycles.  The static equilibrium moves with airspeed, so the signal x is
   high-passed (2nd-order Butterworth, ``highpass_hz``; the filter starts at the mean of the
   first ``init_seconds``) to y.  A cycle runs from one upward zero crossing of y to the
   next, with hysteresis h: after a crossing y must exceed +h and then fall below -h before
   the next crossing counts (a Schmitt trigger), with
   h = max(hysteresis_abs, hysteresis_noise * sigma_n, hysteresis_rel * A_median),
   sigma_n the measurement-noise estimate and A_median the median amplitude of the last
   five cycles.  Crossing times are interpolated linearly between samples.  Per cycle:
   amplitude A = (max y - min y) / 2, peak = max |y|, rms of y, period T.  (The extremes of
   noisy samples bias A up by about 2 sigma_n, so envelope rates flatten as A approaches
   the noise floor.)
2. Noise floor.  sigma_n = 1.4826 MAD(second difference of x) / sqrt(6) over the last
   ``noise_seconds`` (the second difference of white noise has variance 6 sigma^2; that of
   a smooth oscillation A (2 pi f dt)^2 is negligible at 800 Hz), updated once per second of
   data.  An oscillation is "above the noise floor" when A >= floor with
   floor = max(amplitude_floor, snr_min * sigma_n, background_factor * sqrt(2) * background),
   where background is the median rms of y over the cycles learnt, within the last
   ``background_seconds``, as the turbulence response of the stable model: cycles with no
   significant trend that are below the floor, or that are above it while the rms of y in
   the quarters of ``sustain_window`` varies (no steady attractor, see 6).  It counts once
   ``background_min_seconds`` of such cycles exist.  (A Rayleigh-distributed random
   envelope exceeds 4 sqrt(2) times the median cycle rms with probability ~1e-5.)
3. Divergence (checked on every sample, not only per cycle): a non-finite sample, a
   deviation max(|y|, |x - x_ref|) >= stop_fraction * stop_amplitude (the model reaches its
   amplitude stops; x_ref a first-order low-pass of x at ``stop_reference_hz``, the slowly
   moving equilibrium), or |x - x_0| > divergence_bound (a static divergence; x_0 the first
   sample).
4. Envelope growth.  Ordinary least squares of ln A_k on the cycle mid-times t_k over the
   last ``growth_cycles`` cycles: slope g (1/s), standard error s_g from the residuals,
   two-sided confidence interval g +- t_{1-a/2, dof} s_g at level ``confidence``.  The
   residuals of successive cycles are correlated when the envelope is randomly modulated
   (turbulence response), which would make the plain s_g optimistic: s_g is inflated by
   sqrt((1 + r1)/(1 - r1)) and dof = n_eff - 2 with n_eff = N (1 - r1)/(1 + r1), r1 the
   lag-1 autocorrelation of the residuals (:func:`envelope_growth`); the growth must also
   persist for ``confirm_cycles`` consecutive cycles, ``confirm_cycles_cold`` while no
   background is known (a stable model in turbulence has phases of envelope growth at
   about its modal decay rate; without a learnt background level only persistence tells
   them from flutter).  "growing" when the interval lies above zero,
   g >= growth_rate_min and the last amplitude is above the floor; "decaying" when the
   interval lies below zero and g <= -growth_rate_min.
5. Limit cycle.  With no significant trend, the amplitudes are tested for periodicity:
   for p = 1 .. max_period_multiple, the cycles of each residue class modulo p over the
   last p K cycles must all lie within +-tol of their mean, and so must the periods
   (tol = steady_tolerance, widened to 2 sigma_n / A for small A but at most doubled;
   K = ``steady_cycles`` when the detector saw significant growth within the last 3 N
   cycles or holds a limit cycle, else ``steady_cycles_entry``: a slowly decaying, lightly
   damped mode is steady over a few cycles too).  p = 1 is the single-harmonic LCO, p > 1
   the LCO whose Poincare section has p clusters (seed Fig. 13).
   Not rejecting growth is not enough: an equivalence test (two one-sided tests, TOST) must
   show the envelope neither decaying nor growing at the resolution the record allows: the
   ``steady_confidence`` interval [lo, hi] of the slope g_w of the log p-cycle mean
   amplitudes over an evidence window of duration D must lie within +-delta, and the
   ln-amplitude scatter is taken as at least the measurement noise sigma_n / (sqrt(2 p) A)
   (:func:`envelope_growth`; a few cycles that happen to line up give no narrow interval).
   Envelope wander (entry case).  Close to the flutter speed the response of the stable model
   in turbulence is a narrow-band random process: the complex amplitude z of the least-damped
   mode (decay rate r) is an Ornstein-Uhlenbeck process, dz = -r z dt + sqrt(Q) dW (Rice 1944;
   Stratonovich 1963), whose envelope A = |z| has a correlation time of order 1 / r (330 s
   at 0.995 u_f), longer than any evidence window here.  Over the window, ln A is the decay
   -r t plus a random walk of relative diffusion d = Q / (2 A^2), which can hold a decaying
   envelope flat for the whole window while its cycle-to-cycle residuals stay at the RVDT
   noise (so the residual-based s_g does not see it).  The least-squares slope of a random
   walk has variance d sum_u (t_u - t_{u-1}) (sum_{k>=u} w_k)^2 ~ 6 d / (5 D) (w_k the OLS
   weights; :func:`random_walk_slope_var`), which is added to s_g^2 with d measured from the
   variogram of the window's residuals (:func:`envelope_wander`).  Fluctuation-dissipation
   gives the scale: the stationary turbulence response has E A^2 = Q / (2 r), so at that
   level d ~ r, the rate to be resolved, and the interval cannot exclude it; a limit cycle
   of amplitude A_L in the same turbulence has d ~ r (A_bg / A_L)^2 << r (its amplitude is set
   by the nonlinearity far above the turbulence level A_bg, and its amplitude fluctuations
   relax at the cycle's own rate), so the term costs it nothing.  The term enters only the
   equivalence claim: the decay and growth claims of the entry case below keep the interval
   without it, each claim being tested with the variance under the hypothesis it rejects (a
   steady envelope, which does not wander).  (Monte Carlo, 90 s of
   cycles, d = 3e-4 1/s: the 90 % interval covers a zero trend in 80 % of records with the
   estimated d, 21 % without it; tests/test_lco_near_flutter.py.)
   Three cases (:meth:`LcoDetector._steady_trend`):
   * entry (no significant growth within the last 3 N cycles, no limit cycle called in
     them): the window is every cycle of the last ``equivalence_seconds`` (at least p K
     cycles), delta = min(tol_0 / D, steady_rate_max, kappa r) with tol_0 the nominal
     ``steady_tolerance`` (the measurement noise is in the interval), kappa =
     ``equivalence_fraction``, r the reference decay rate: the smaller of |``linear_rate``|
     (the linearised least-damped mode when the model is known: the sweep gives it) and the
     median of the decays reported in the last ``background_seconds`` (the sub-critical
     steps), else ``reference_rate`` (the rate at 0.9975 u_f of the flutter configuration).
     A significant slope (interval clear of zero) that would move the amplitude by more
     than tol_0 / 2 over D is a measured rate, not a steady envelope: with lo < hi < 0 the class
     is "decaying" with g_w and its interval as the reported rate.  Cold start: while no
     background is known, the window must span ``equivalence_seconds_cold``; until it does
     the class stays "unknown" and the reason says so ("cold start ...");
   * after growth: the last p K cycles, delta = min(tol / D, steady_rate_max, kappa g_up),
     g_up the largest significant growth rate of that growth: the growth has stopped, not
     merely slowed;
   * held (a limit cycle called within the last 3 N cycles): the last p K cycles, delta =
     min(tol / D, steady_rate_max) without the noise scatter floor; when that fails, the
     entry test decides.
   Error rates: each one-sided test has size alpha = (1 - steady_confidence) / 2 = 5 %: an
   envelope trending at exactly +-delta passes with probability <= 5 % (normal errors, the
   interval inflated for correlated residuals).  Passing needs the half-width q s_g < delta,
   so an envelope decaying at the reference rate r = delta / kappa = 2 delta passes only if
   g_w - g > delta + q s_g > 2 q s_g: probability <= Phi(-2 q) = 5e-4 per test (q = 1.645).
   Successive tests share most of their cycles, so they are not independent; over a run of
   T s there are about T / D independent ones (bench/bench_lco.py part 4 counts the reports).
   The power is bought with evidence: a true limit cycle passes once q s_g < delta, i.e.
   D^1.5 > q sigma_lnA sqrt(12 T_c) / delta (T_c the period); for 0.25 deg at the RVDT's noise
   (sigma_lnA ~ 0.03, T_c = 0.66 s) and delta = 7.5e-4 1/s that is about 35 s.  In all cases, when step 4's
   regression over N cycles has a significant slope, that slope, or the last significant
   one within the last N cycles, must lie outside the interval when it would move the
   amplitude by more than tol / 2 over D.  This check precedes the growth test of step 4, so
   that an LCO reached by growth is called as soon as its last cycles are steady.
   The amplitude must be above the floor and above ``lco_snr_min`` sigma_n (the +-tol
   amplitude tests need that signal-to-noise ratio).
   Forced or self-excited.  A stable model driven by a periodic gust (the identification
   runs of seed 000, 4.29 and 6.2 Hz) also settles on a steady periodic response; it is not
   an LCO.  When the measured excitation is given (``excitation``: the gust probe's
   alpha_G), the share of its variance at the mean frequency f of those p K cycles,
   2 |E(f)|^2 / (N^2 var e) over their samples (1 for a sinusoid at f, near 0 for a gust at
   another frequency or for broadband turbulence), decides: at or above ``forced_share`` the
   class is "forced" (not an alarm), else "limit_cycle" (self-excited; the share is in the
   reason).  An LCO that the gust entrains to its own frequency is reported "forced" too: from
   the response alone the two cannot be told apart (switch the gust off, or step it off the
   LCO frequency).  Without an excitation signal the test is not made.
6. Sustained but not periodic (amplitude above the floor, no trend): spectrum and dynamics.
   Welch PSD (Hann, ``spectrum_segment`` s segments, 50 % overlap, over the last
   ``spectrum_window`` s), peaks above ``peak_rel_power`` of the strongest between
   ``f_min`` and ``f_max`` (on block means of r samples, r dt <= 1/(4 f_max)), refined by
   parabolic interpolation of log PSD, strongest first.
   Two peaks are commensurate when f2/f1 is within ``ratio_tolerance_bins`` bins of a ratio
   p/q with q <= ``max_ratio_denominator``; a peak is a line when its half-power width in
   a Welch PSD of ``width_segment`` s segments (averaged, so random periodogram spikes do
   not count) is at most ``line_width_bins`` bins (:func:`line_widths`; a Hann line is 1.44
   bins wide, the turbulence-driven resonance of a damped mode broader); the two lines of a
   quasi-periodic motion must also lie ``qp_separation_bins`` bins apart (a randomly
   modulated resonance shows close pairs).  The largest-Lyapunov-like exponent lambda is
   estimated by Rosenstein's method (delay embedding of y, dimension ``embed_dim``, delay a
   quarter period, nearest neighbours outside one period, slope of the mean log distance
   from 0.5 to ``lyapunov_horizon`` cycles).  "chaotic" when lambda / f1 >=
   ``lyapunov_min`` per cycle; otherwise "quasi_periodic" when two strong incommensurate
   lines exist; otherwise "unknown".  These classes also need the amplitude above
   ``lco_snr_min`` sigma_n, ``sustain_cycles`` consecutive cycles in this step and a steady
   rms over the four quarters of ``sustain_window`` (within 1 + ``sustain_tolerance``).
   The turbulence response of a stable model is rejected by the learnt background (2),
   the rms test, the line-width test and the Lyapunov threshold; close to the flutter speed,
   where its envelope correlation time (1 / modal decay rate) exceeds the windows, these
   tests lose their power (see bench/results/lco.md): its Lyapunov-like estimate there is
   0.02-0.12 per cycle, about ``lyapunov_min``.  A cycle whose last p K cycles passed the
   periodicity test of step 5 (steady amplitude and period) but not its trend test is
   therefore not classed "chaotic" or "quasi_periodic" (those are motions that are not
   periodic; a slowly modulated resonance is periodic on the scale of cycles): "unknown".
   The spectrum (peaks, line widths) and lambda are not recomputed at every cycle but once
   per ``spectrum_update`` s of data: over the windows ending at the latest update instant
   at or before the cycle's end (the sample indices k that are multiples of
   spectrum_update / dt, counted from the first sample), held until the next; the
   frequencies reported for the other classes come from the same spectrum.  A 60-s window
   moves little in a second, and the per-cycle recomputation dominated the cost
   (spectrum_update <= dt restores it).
   An established limit_cycle, quasi_periodic or chaotic class is held over up to
   ``release_cycles`` cycles that confirm nothing else (turbulence jitter of an LCO).
7. Quiet: when no cycle completes within max(``quiet_seconds``, 3 T) a report is still
   issued: "decaying" if the response had decayed into the noise (a decay was reported and
   nothing but "unknown" since), else "unknown".

Poincare section: the return map of successive cycle maxima (y_max,n, y_max,n+1) of the last
``poincare_cycles`` cycles, a section of the flow at y' = 0, y > 0 (seed Fig. 15b uses
theta' = 0): one point for a single-harmonic LCO, p clusters for a period-p LCO, a closed
curve for quasi-periodic motion, a scattered set for chaotic motion.

The classification at a cycle depends only on the samples up to its end, and the block
boundaries do not matter (the same samples in other blocks give the same reports; the
spectrum updates are at sample indices, not at block ends); the offline sweep
(:func:`classify_record`) and the live node therefore agree exactly.

Cost: apart from the spectrum updates of step 6, the numerics are written to give the same
numbers, to the last bit, as the numpy/scipy expressions they replace, without their
per-call overhead: the Welch PSDs (:func:`welch_psd` = scipy.signal.welch), block means
(:func:`block_means` = ``reshape(-1, r).mean(axis=1)``), the filters (:func:`sosfilt_1d`,
:func:`lfilter_1d`: scipy's own compiled routines), the noise medians, the periodicity test
and the Rosenstein neighbour search (:func:`_nearest_far`: the neighbours of a cKDTree
query).  With ``spectrum_update`` <= dt the reports are those of the per-cycle method.
"""
from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, fields

import numpy as np
import scipy.fft
from numba import njit
from scipy import signal, special

try:    # the routines scipy.signal.sosfilt and lfilter end in, without their per-call checks
    from scipy.signal._sigtools import _linear_filter
    from scipy.signal._sosfilt import _sosfilt
except ImportError:                          # pragma: no cover - another scipy layout
    _linear_filter = _sosfilt = None

CLASSES = ("unknown", "decaying", "growing", "limit_cycle", "quasi_periodic", "chaotic", "diverged", "forced")
#: codes of store_rig_msgs/LcoStatus
CLASS_CODES = {name: i for i, name in enumerate(CLASSES)}
#: classes that mean "the model oscillates on its own or departs": stop the airspeed ramp
ALARM_CLASSES = ("growing", "limit_cycle", "quasi_periodic", "chaotic", "diverged")


@dataclass
class LcoThresholds:
    """Thresholds and windows of :class:`LcoDetector` (units in brackets; signal unit = channel).

    Defaults suit the pitch RVDT (rad) of the flutter configuration (1.5-2.2 Hz modes,
    800 Hz); see the module docstring for where each enters.
    """

    highpass_hz: float = 0.3            # [Hz] baseline removal, 2nd-order Butterworth
    init_seconds: float = 2.0           # [s] mean of this start initialises the high-pass
    hysteresis_abs: float = 1.0e-5      # [unit] smallest hysteresis of the crossing trigger
    hysteresis_noise: float = 4.0       # [1] hysteresis in noise standard deviations
    hysteresis_rel: float = 0.2         # [1] hysteresis relative to the recent amplitude
    max_period: float = 5.0             # [s] a cycle longer than this is dropped
    noise_seconds: float = 4.0          # [s] window of the noise estimate
    amplitude_floor: float = 0.0        # [unit] absolute floor of an oscillation
    snr_min: float = 10.0               # [1] floor in noise standard deviations
    lco_snr_min: float = 20.0           # [1] a limit cycle needs this many (its amplitude tests need it)
    background_factor: float = 4.0      # [1] floor in background amplitudes (turbulence response)
    background_seconds: float = 300.0   # [s] memory of the background
    background_min_seconds: float = 30.0  # [s] learnt cycles needed before it counts
    min_cycles: int = 4                 # cycles before any classification
    growth_cycles: int = 10             # N, cycles of the envelope regression
    confidence: float = 0.99            # level of the growth-rate interval
    growth_rate_min: float = 0.004      # [1/s] smallest rate called growing/decaying
    confirm_cycles: int = 2             # consecutive significant cycles before "growing"
    confirm_cycles_cold: int = 20       # the same while no background has been learnt
    steady_cycles: int = 4              # K, cycles per residue class of the periodicity test, after growth
    steady_cycles_entry: int = 8        # the same when the oscillation was not seen growing
    sustain_cycles: int = 16            # cycles a non-periodic oscillation must persist
    sustain_window: float = 40.0        # [s] the rms of its 4 quarters must agree ...
    sustain_tolerance: float = 0.25     # [1] ... within max/min <= 1 + this
    steady_tolerance: float = 0.05      # [1] +- relative band of a steady amplitude/period
    steady_confidence: float = 0.90     # level of the interval of the equivalence test
    steady_rate_max: float = 0.05       # [1/s] largest trend bound of the equivalence test
    equivalence_fraction: float = 0.5   # [1] kappa: the trend bound is at most kappa x the reference rate
    equivalence_seconds: float = 90.0   # [s] longest evidence of a limit cycle entered without growth
    equivalence_seconds_cold: float = 45.0  # [s] shortest such evidence while no background is known
    reference_rate: float = 0.0015      # [1/s] reference decay rate when none is known or measured
    linear_rate: float = math.nan       # [1/s] real part of the least-damped mode here (flutter analysis); NaN: unknown
    release_cycles: int = 3             # cycles an LCO/QP/chaotic class is held while unconfirmed
    max_period_multiple: int = 4        # largest p of a period-p limit cycle
    stop_amplitude: float = math.radians(10.0)  # [unit] amplitude stops about the equilibrium (inf: none)
    stop_fraction: float = 0.95         # [1] a deviation >= this * stop_amplitude is diverged
    stop_reference_hz: float = 0.02     # [Hz] low-pass giving the equilibrium the stops are about
    divergence_bound: float = math.radians(30.0)  # [unit] |x - x_0| beyond this is diverged
    spectrum_window: float = 60.0       # [s] Welch input
    spectrum_segment: float = 40.0      # [s] Welch segment (bin width 1/segment)
    spectrum_update: float = 1.0        # [s] step 6's spectrum and Lyapunov estimate renewed this often (<= dt: per cycle)
    ratio_tolerance_bins: float = 0.25  # [bins] peak-frequency uncertainty in the ratio test
    line_width_bins: float = 2.5        # [bins] half-power width of a spectral line (QP needs two) ...
    width_segment: float = 15.0         # [s] ... in a Welch PSD of this segment length
    qp_separation_bins: float = 4.0     # [bins of that PSD] least spacing of the two QP lines
    f_min: float = 0.3                  # [Hz] peak search band
    f_max: float = 20.0                 # [Hz]
    peak_rel_power: float = 0.02        # [1] peaks above this fraction of the strongest
    max_peaks: int = 4                  # frequencies reported
    max_ratio_denominator: int = 4      # q of the commensurability test
    lyapunov_window: float = 60.0       # [s] data for the Lyapunov-like estimate
    lyapunov_horizon: float = 6.0       # [cycles] divergence followed over
    lyapunov_min: float = 0.07          # [1/cycle] lambda / f1 at or above this is chaotic
    embed_dim: int = 4                  # delay-embedding dimension
    poincare_cycles: int = 64           # cycles kept for the Poincare section
    quiet_seconds: float = 2.0          # [s] report interval without cycles
    forced_share: float = 0.5           # [1] share of the excitation's variance at the response frequency
                                        #     above which a periodic response is "forced"

    @classmethod
    def from_kw(cls, **kw) -> "LcoThresholds":
        """Thresholds with some fields replaced; an unknown name raises ``TypeError``."""
        names = {f.name for f in fields(cls)}
        bad = sorted(set(kw) - names)
        if bad:
            raise TypeError(f"unknown LCO threshold(s): {', '.join(bad)} (known: {', '.join(sorted(names))})")
        th = cls(**kw)
        th.validate()
        return th

    def validate(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or \
                    (math.isnan(v) and f.name != "linear_rate") or \
                    (math.isinf(v) and f.name != "stop_amplitude"):
                raise ValueError(f"LCO threshold {f.name} must be a finite number, got {v!r}")
        for name in ("highpass_hz", "init_seconds", "max_period", "noise_seconds", "spectrum_window",
                     "spectrum_segment", "stop_amplitude", "divergence_bound", "lyapunov_window",
                     "lyapunov_horizon", "quiet_seconds", "background_seconds", "stop_reference_hz",
                     "width_segment", "sustain_window", "line_width_bins", "steady_tolerance", "spectrum_update",
                     "equivalence_seconds", "reference_rate"):
            if getattr(self, name) <= 0:
                raise ValueError(f"LCO threshold {name} must be > 0, got {getattr(self, name)!r}")
        if self.spectrum_update > self.spectrum_window:
            raise ValueError(f"LCO threshold spectrum_update ({self.spectrum_update!r}) must not exceed "
                             f"spectrum_window ({self.spectrum_window!r})")
        if not 0.0 < self.equivalence_fraction <= 1.0:
            raise ValueError(f"LCO threshold equivalence_fraction must be in (0, 1], got {self.equivalence_fraction!r}")
        if not 0.0 <= self.equivalence_seconds_cold <= self.equivalence_seconds:
            raise ValueError(f"LCO threshold equivalence_seconds_cold must be in [0, equivalence_seconds], "
                             f"got {self.equivalence_seconds_cold!r}")
        if not 0.0 < self.forced_share <= 1.0:
            raise ValueError(f"LCO threshold forced_share must be in (0, 1], got {self.forced_share!r}")
        if not 0.5 < self.confidence < 1:
            raise ValueError(f"LCO threshold confidence must be in (0.5, 1), got {self.confidence!r}")
        for name, lo in (("min_cycles", 3), ("growth_cycles", 4), ("steady_cycles", 2), ("steady_cycles_entry", 2),
                         ("sustain_cycles", 1), ("release_cycles", 0), ("confirm_cycles_cold", 1),
                         ("max_period_multiple", 1), ("confirm_cycles", 1), ("embed_dim", 2),
                         ("poincare_cycles", 2), ("max_peaks", 1), ("max_ratio_denominator", 1)):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < lo:
                raise ValueError(f"LCO threshold {name} must be an integer >= {lo}, got {getattr(self, name)!r}")


@dataclass
class CycleReport:
    """Classification after one cycle (or a quiet interval) of the response.

    t: s, end of the cycle (upward crossing) or of the quiet interval;
    classification: one of :data:`CLASSES`;
    amplitude_peak: signal unit, max |y| over the cycle (zero-to-peak about the baseline);
    amplitude_rms: signal unit, rms of y over the cycle;
    frequencies: Hz, dominant spectral peaks, strongest first (1/T when the window is short);
    growth_rate: 1/s, envelope slope g of step 4 (NaN with too few cycles);
    onset_time: s, first report of the present run of this classification (NaN: unknown);
    poincare: (n, 2) return-map points of successive cycle maxima, signal unit;
    airspeed: m/s at the end of the cycle (NaN when not given).
    The remaining fields carry the statistics behind the decision.
    """

    t: float
    classification: str
    amplitude_peak: float
    amplitude_rms: float
    frequencies: np.ndarray
    growth_rate: float
    onset_time: float
    poincare: np.ndarray
    airspeed: float
    growth_rate_ci: tuple = (math.nan, math.nan)   # 1/s, confidence interval of g
    amplitude: float = math.nan                    # signal unit, (max - min) / 2 of the cycle
    period: float = math.nan                       # s
    cycle: int = -1                                # index of the cycle since the start
    noise_std: float = math.nan                    # signal unit, sigma_n
    floor: float = math.nan                        # signal unit, oscillation floor
    period_multiple: int = 0                       # p of a period-p limit cycle, else 0
    lyapunov: float = math.nan                     # 1/s, largest-Lyapunov-like estimate
    reason: str = ""                               # what decided the classification

    @property
    def code(self) -> int:
        return CLASS_CODES[self.classification]

    @property
    def alarm(self) -> bool:
        return self.classification in ALARM_CLASSES

    def to_dict(self) -> dict:
        d = asdict(self)
        d["frequencies"] = [float(v) for v in np.asarray(self.frequencies).ravel()]
        d["poincare"] = np.asarray(self.poincare, dtype=float).reshape(-1, 2).tolist()
        d["growth_rate_ci"] = [float(v) for v in self.growth_rate_ci]
        return d


# -- cycle segmentation (compiled: one pass per sample) -----------------------------------
# integer state: [phase, have_start]; phase 0 wait for y < -h, 1 armed (wait for the upward
# zero crossing), 2 wait for y > +h
# float state: [y_prev, t_start, ymax, ymin, sumsq, count, k_max, k_prev_valid]
@njit(cache=True)
def _scan(y, k0, h, max_len, ist, fst, out):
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
def _pairwise_sum(a, s, n, step=1):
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
def _block_means_kernel(y, start, m, r):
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


def sosfilt_1d(sos: np.ndarray, x: np.ndarray, zi: np.ndarray):
    """``scipy.signal.sosfilt(sos, x, zi=zi)`` for a 1-D float64 x: ``(y, zf)``, computed by
    the same compiled routine (so identically), without the wrapper's validation."""
    if _sosfilt is None:
        return signal.sosfilt(sos, x, zi=zi)
    y = np.array(x, dtype=float, order="C").reshape(1, -1)
    z = np.array(zi, dtype=float, order="C").reshape(1, -1, 2)
    _sosfilt(sos, y, z)
    return y.reshape(-1), z.reshape(-1, 2)


def lfilter_1d(b: np.ndarray, a: np.ndarray, x: np.ndarray, zi: np.ndarray):
    """``scipy.signal.lfilter(b, a, x, zi=zi)`` for 1-D float64 b, a (len(a) > 1), x:
    ``(y, zf)`` by the same compiled routine."""
    if _linear_filter is None or len(a) < 2:
        return signal.lfilter(b, a, x, zi=zi)
    return _linear_filter(b, a, np.asarray(x, dtype=float), -1, zi)


# -- statistics -----------------------------------------------------------------------------
@njit(cache=True)
def _noise_std_kernel(x):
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
                    wander: float = 0.0):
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
def _welch_plan(nper: int, fs: float):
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


def welch_psd(y: np.ndarray, fs: float, nper: int):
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


def spectral_peaks(y: np.ndarray, dt: float, segment: float, f_min: float, f_max: float,
                   rel_power: float, max_peaks: int, with_widths: bool = False):
    """Welch PSD peaks of ``y``: ``(freqs Hz, powers, bin width Hz[, half-power widths Hz])``,
    strongest first.

    Hann segments of ``segment`` s (at most the record), 50 % overlap, mean removed;
    local maxima above ``rel_power`` times the strongest one in [f_min, f_max], refined by
    a parabola through the log PSD of the three bins around each.
    """
    y = np.asarray(y, dtype=float)
    nper = int(min(y.size, round(segment / dt)))
    if nper < 16:
        return (np.zeros(0), np.zeros(0), math.nan) + ((np.zeros(0),) if with_widths else ())
    f, p = welch_psd(y, 1.0 / dt, nper)
    df = f[1] - f[0]
    band = (f >= f_min) & (f <= f_max)
    if not band.any() or p[band].max() <= 0:
        return (np.zeros(0), np.zeros(0), df) + ((np.zeros(0),) if with_widths else ())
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


def line_widths(y: np.ndarray, dt: float, segment: float, freqs) -> np.ndarray:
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
def _sq_dist(u, v, t, dim):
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
def _nearest_far(z, dim, tau, nref, step, theiler):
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
def _pair_distances(z, i_ref, j_ref, dim, tau, kmax):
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
def _class_steady(x, s, step, k, tol):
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
def _periodic_multiple(amp, per, k, pmax, tol):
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


def _periodic_multiple_np(amp, per, k, pmax, tol) -> int:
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

    def append(self, values) -> None:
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


class LcoDetector:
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

    def _on_cycle(self, row, u: float) -> CycleReport:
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

    def _classify(self, t: float, u: float) -> CycleReport:
        th = self.th
        cy = self._cycles
        last = cy[-1]
        floor = self._floor()
        ncyc = len(cy)
        freqs = np.array([1.0 / last["T"]])
        lyap = math.nan
        pmult = 0
        g = se = lo = hi = math.nan
        reason = ""
        cls = "unknown"
        sustained_branch = False
        sig_up_seen = False
        if ncyc < th.min_cycles:
            reason = f"{ncyc} cycle(s), {th.min_cycles} needed"
        else:
            hist = self._hist
            amp_w = hist.last("amp", th.growth_cycles)
            g, se, lo, hi = envelope_growth(hist.last("tm", th.growth_cycles), amp_w, th.confidence)
            amp_last = last["amp"]
            amp_ref = float(np.add.reduce(amp_w)) / amp_w.size     # = np.mean
            sig_up = math.isfinite(lo) and lo > 0 and g >= th.growth_rate_min
            sig_dn = math.isfinite(hi) and hi < 0 and g <= -th.growth_rate_min
            if sig_up or sig_dn:
                self._trend = (self._n_cycles, g)
            self._grow_streak = self._grow_streak + 1 if (sig_up and amp_last >= floor) else 0
            sig_up_seen = sig_up and amp_last >= floor
            self._decay_streak = self._decay_streak + 1 if sig_dn else 0
            self._note_decay(t, g, sig_dn and amp_last >= floor)
            if self._last_class in ("limit_cycle", "forced", "quasi_periodic", "chaotic") and \
                    self._decay_streak < th.confirm_cycles:
                sig_dn = False      # an established oscillation: one dip is not a decay
            # limit cycle first: the last cycles are steady even if the longer window still
            # holds the growth that led to it
            amps = hist.last("amp", ncyc)
            pers = hist.last("T", ncyc)
            tol = th.steady_tolerance * min(2.0, max(1.0, 2.0 * self._sigma / max(amp_last * th.steady_tolerance, 1e-300)))
            grew = self._n_cycles - self._grew_at <= 3 * th.growth_cycles
            in_lco = self._n_cycles - self._lco_at <= 3 * th.growth_cycles
            K = th.steady_cycles if (grew or in_lco) else th.steady_cycles_entry
            pmult = periodic_multiple(amps, pers, K, th.max_period_multiple, tol)
            steady_why, decay_ev = "", None
            periodic = pmult       # the periodicity test alone (before the trend evidence)
            if pmult:
                mode = "held" if in_lco else ("growth" if grew else "entry")
                pmult, steady_why, decay_ev = self._limit_cycle_evidence(pmult, K, tol, amps, floor, mode)
            confirm = th.confirm_cycles if math.isfinite(self.background) else th.confirm_cycles_cold
            if pmult:
                cls = "limit_cycle"
                reason = (f"amplitude steady within +-{100 * tol:.3g}% over {pmult * K} cycles"
                          + (f", period {pmult} cycles" if pmult > 1 else "") + f"; {steady_why}")
                share, f_c = self._excitation_share(pmult * K)
                if share >= th.forced_share:
                    cls = "forced"
                    reason += (f"; locked to the excitation: {100 * share:.0f}% of its variance is at the response "
                               f"frequency {f_c:.4g} Hz (a forced response, not self-excited)")
                elif math.isfinite(share):
                    reason += f"; {100 * share:.0f}% of the excitation's variance at {f_c:.4g} Hz (self-excited)"
            elif sig_up and amp_last >= floor and self._grow_streak >= confirm:
                cls = "growing"
                reason = f"g = {g:.4g} 1/s, {100 * th.confidence:g}% interval [{lo:.3g}, {hi:.3g}] > 0"
            elif sig_dn:
                cls = "decaying"
                reason = f"g = {g:.4g} 1/s, {100 * th.confidence:g}% interval [{lo:.3g}, {hi:.3g}] < 0"
            elif decay_ev is not None:
                cls = "decaying"
                g, lo, hi = decay_ev
                reason = f"steady over {K} cycles, not a limit cycle: {steady_why}"
            elif sig_up:
                cls = self._last_class if self._last_class == "growing" else "unknown"
                reason = (f"growth g = {g:.4g} 1/s significant but amplitude {amp_last:.3g} below floor "
                          f"{floor:.3g}" if amp_last < floor else
                          f"growth g = {g:.4g} 1/s significant, confirming ({self._grow_streak}/{confirm})")
            elif amp_ref < floor:
                cls = "unknown"
                reason = f"no significant trend; mean amplitude {amp_ref:.3g} below floor {floor:.3g}"
                self._add_background(last)
            else:
                sustained_branch = True
                self._sustain += 1
                steady_rms = self._rms_steady()
                tent = self._sustained(freqs)
                lco_floor = max(floor, th.lco_snr_min * self._sigma)
                if self._sustain >= th.sustain_cycles and steady_rms[0] and amp_ref >= lco_floor:
                    cls, reason, freqs, lyap = tent
                    if cls in ("chaotic", "quasi_periodic") and periodic:
                        # step 6 is for motion that is not periodic: cycles steady in amplitude and
                        # period over p K cycles are neither (a slowly modulated resonance is)
                        cls, reason = "unknown", (f"not {tent[0]}: steady over {periodic * K} cycles "
                                                  f"({tent[1]})")
                    if cls == "unknown" and steady_why:
                        reason += f"; no limit cycle: {steady_why}"
                else:
                    cls = "unknown"
                    lyap = tent[3]
                    reason = (f"oscillation above the floor, no limit cycle ({steady_why or 'amplitudes vary'}), "
                              f"sustained {self._sustain}/{th.sustain_cycles} cycles; {steady_rms[1]}; "
                              f"tests so far: {tent[0]}")
                # the background learns the oscillation whose rms varies (not a steady
                # attractor): the turbulence response of a stable model (not while the rms test
                # cannot be made yet or sees a monotonic transient)
                if steady_rms[0] is False and cls == "unknown":
                    self._add_background(last)
        if not sustained_branch:
            self._sustain = 0
        if cls in ("limit_cycle", "forced"):
            self._lco_at = self._n_cycles
        if cls == "growing" or sig_up_seen:
            if self._n_cycles - self._grew_at > 3 * th.growth_cycles:
                self._g_up = 0.0            # a new growth episode
            self._g_up = max(self._g_up, g)
            self._grew_at = self._n_cycles
        # hold an established oscillation class over a few unconfirmed cycles
        held = ("limit_cycle", "forced", "quasi_periodic", "chaotic")
        if cls == "unknown" and self._last_class in held and ncyc >= th.min_cycles and \
                last["amp"] >= floor and self._held < th.release_cycles:
            self._held += 1
            cls = self._last_class
            reason = f"held ({self._held}/{th.release_cycles}): {reason}"
        elif cls != "unknown":
            self._held = 0
        if cls in ("limit_cycle", "forced", "growing", "decaying") or (cls == "unknown" and ncyc >= th.min_cycles):
            f = self._spectrum()[0]
            if f.size:
                freqs = f
        return self._report(t, cls, u, g, (lo, hi), freqs, pmult, lyap, reason, floor)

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

    def _update_key(self):
        """(ring base, global index of the latest spectrum update at or before the sample being
        classified): the update instants are the multiples of ``spectrum_update`` s of samples."""
        return self._ring_base, (self._upto // self._n_update) * self._n_update

    def _spectrum(self):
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

    def _spectrum_at(self, end: int):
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

    def _limit_cycle_evidence(self, p: int, K: int, tol: float, amps: np.ndarray, floor: float, mode: str):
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

    def _steady_trend(self, p: int, K: int, tol: float, g_long: float | None = None, mode: str = "held"):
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

    def _rms_steady(self):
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

    def _sustained(self, freqs):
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

    def _add_background(self, cyc) -> None:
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

    def _report(self, t, cls, u, g, ci, freqs, pmult, lyap, reason, floor) -> CycleReport:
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


def detect_record(x: np.ndarray, dt: float, t0: float = 0.0, airspeed=None, block: int = 4000,
                  excitation=None, **thresholds) -> list[CycleReport]:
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
