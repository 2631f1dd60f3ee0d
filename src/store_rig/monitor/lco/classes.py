"""What the LCO detector reports: the response classes (:data:`CLASSES`, the alarm ones), its
settings (:class:`LcoThresholds`, with units) and one cycle's report (:class:`CycleReport`).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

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
