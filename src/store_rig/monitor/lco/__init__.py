"""Limit-cycle (LCO) detection on a streamed response signal, cycle by cycle (ROS-free).

The detector reads one channel (by default the pitch RVDT, rad) block by block and, after
every oscillation cycle it finds, classifies the response as one of :data:`CLASSES`::

    unknown, decaying, growing, limit_cycle, quasi_periodic, chaotic, diverged, forced

following the response types of seed 000 Sec. V (single-harmonic LCO, LCO with harmonics
whose Poincare section has several clusters, quasi-periodic motion with 1.63 Hz and 2.2 Hz
components, chaotic-like motion at theta0 = 12.5 deg, divergence) and the protection of the
flutter test procedure of seed 003 (amplitude stops at +-10 deg about the equilibrium).

Modules: :mod:`.classes` (the classes, :class:`LcoThresholds`, :class:`CycleReport`),
:mod:`.cycles` (cycle tracking: the segmentation kernel, block means, filters, ring buffers),
:mod:`.features` (noise, envelope growth and wander, spectra, Lyapunov exponent, period
multiples), :mod:`.classify` (steps 4-7 at each cycle's end) and :mod:`.detector`
(:class:`LcoDetector`: samples in, reports out; steps 1-3; whole records).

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
from .classes import ALARM_CLASSES, CLASS_CODES, CLASSES, CycleReport, LcoThresholds
from .detector import (
    LcoDetector,
    channel_for_config,
    classify_record,
    detect_record,
    excitation_for_config,
    thresholds_for_config,
)

__all__ = ["ALARM_CLASSES", "CLASSES", "CLASS_CODES", "CycleReport", "LcoDetector", "LcoThresholds",
           "channel_for_config", "classify_record", "detect_record", "excitation_for_config",
           "thresholds_for_config"]
