"""``OnlineIdentifier``: sensor blocks in, one identification result per gust cycle out.

The same object runs inside the ``online_identifier`` node and in ``store-rig analyze``
(offline, over a bag), so both give the same numbers for the same blocks.

Pipeline (all indices are absolute sample numbers of the run, ``first_sample`` of the
stream messages):

1. per channel (``rvdt_*``, ``accel_*``, ``gust_probe``): alignment by sample index (a gap
   becomes NaN samples, an out-of-order or repeated block is dropped; both are recorded as
   :class:`~store_rig.ident.excitation.DataEvent`), then the causal matched conditioning of
   :mod:`.conditioning` (restarted after non-finite samples, with a settling stretch);
2. gust cycles: upward zero crossings of the conditioned probe signal (hysteresis on a
   running amplitude), detected as the samples arrive;
3. once a cycle's samples and a margin after it are in on every channel, the cycle is
   processed: run conditions at its samples (``set_conditions``), data events, the force
   coefficient of Eqs. (5)-(6) (:mod:`.force_coefficients`), the excitation checks
   (:mod:`.excitation`), then
   * ``lsp_seed000``: seed 000's LSP on this cycle (step 1 in the linear range, step 2 where
     the cycle reaches Delta C_z != 0), averaged over the last N valid cycles (4 lift, 6
     moment);
   * ``output_error``: Eqs. (7)-(9) fitted over the window of the last N contiguous valid
     cycles, using the fused (RVDT + accelerometer) acceleration; scatter from one-step
     per-cycle estimates in the window;
   * the hysteresis loop of the window (alpha, C_z measured, C_z re-simulated with the
     method's coefficients), as seed 000 Figs. 4c, 5c, 7;
4. frequency response: runs of cycles at one excitation frequency (a step of a gust sweep)
   give one C(k) point each (:mod:`.freqresp`) when the run ends;
5. :meth:`OnlineIdentifier.finalize` processes what is left and returns per condition
   segment a summary over all its valid cycles (LSP mean, output-error fit over the longest
   contiguous stretch).

When no gust cycle is found for ``no_cycle_timeout`` s, one report without coefficients says
why (gust off / at the noise floor).

Choices the seed leaves open
----------------------------
* Step 2 (stall, theta0 != 0) needs the linear coefficients of step 1: ``linear_reference``
  if given, else the last linear output-error estimate of this identifier (a theta0 = 0 run
  earlier in the same session), else the rig file's published values (seed 000 Sec. III.D).
* The static curves C_z0(alpha) (Eq. 10, seed Sec. III.B: measured in a static test before
  the gust runs) and the slopes a_z are the rig file's; so are m, C, K of the structure and
  the probe calibration.
* C(k): the apparent-mass term subtracted from C_z uses ``added_mass_s`` if given, else the
  rig file's s_z (seed 001 takes this term from theory, not from the same measurement).
* Timing: samples are processed as they arrive; a cycle is processed once the fusion margin
  (about 0.3 s) after its end is in on every channel, so a RunConditions message arriving
  within that margin is applied exactly at its sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from ..model.params import rig_params
from ..model.plant import U_MIN
from . import excitation as ex
from . import freqresp as fr
from . import lsp
from . import output_error as oe
from .conditioning import ConditioningChain, Element, Fusion, channel_elements, d1, matched_chains
from .excitation import DataEvent, ExcitationLimits
from .force_coefficients import CHANNELS, COEFFICIENT_FOR_DOF, DOF_FOR, DofModel

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

METHOD_LSP = "lsp_seed000"
METHOD_OE = "output_error"
METHODS = (METHOD_LSP, METHOD_OE)


# -- options and records ------------------------------------------------------------------
@dataclass(frozen=True)
class IdentOptions:
    """Settings of the identifier (node parameters of the same names)."""

    cycles_lift: int = 4                 # seed 000 Sec. III.D.1
    cycles_moment: int = 6               # seed 000 Sec. III.D.2
    lowpass_ratio: float = 2.5           # identification low-pass cut-off / f_n
    lowpass_order: int = 4
    matched_filter: bool = True          # False: filter mismatch as printed (study only)
    fusion: bool = True                  # output error uses the fused acceleration
    hac_lag_factor: float = 2.0          # Newey-West lags = factor * fs / f_lowpass
    limits: ExcitationLimits = ExcitationLimits()
    frequency_response: bool = True
    ck_min_cycles: int = 12
    ck_frequency_tolerance: float = 0.04
    added_mass_s: float | None = None    # s_z subtracted for C(k); None: configured value
    linear_reference: tuple | None = None  # (lambda, delta, s) for step 2; None: see docs
    retention: float = 120.0             # s of samples kept for C(k) and run summaries
    warmup: float = 0.25                 # s before a window for the re-simulated loop


@dataclass(frozen=True)
class Conditions:
    """Run conditions from sample ``k_from`` on (RunConditions message)."""

    k_from: int
    airspeed: float
    theta0: float
    rho: float
    dof_mode: str
    airspeed_rate: float = 0.0

    def same_as(self, other: "Conditions") -> bool:
        return (self.airspeed == other.airspeed and self.theta0 == other.theta0 and self.rho == other.rho
                and self.dof_mode == other.dof_mode and self.airspeed_rate == other.airspeed_rate)


@dataclass
class MethodResult:
    """One estimator's result for one cycle (one AeroCoefficients message)."""

    method: str
    valid: bool
    reason: str = ""
    step: str = "linear"                   # "linear" (lambda, delta, s) or "nonlinear" (w, d, e)
    names: tuple = ()
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stderr: np.ndarray = field(default_factory=lambda: np.zeros(0))
    scatter: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cycles: int = 0
    condition_number: float = math.nan
    cycle_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cycle_stderr: np.ndarray = field(default_factory=lambda: np.zeros(0))
    loop_alpha: np.ndarray = field(default_factory=lambda: np.zeros(0))
    loop_measured: np.ndarray = field(default_factory=lambda: np.zeros(0))
    loop_simulated: np.ndarray = field(default_factory=lambda: np.zeros(0))
    extra: dict = field(default_factory=dict)


@dataclass
class CycleReport:
    """Everything the identifier says about one gust cycle (or one timeout without cycle)."""

    coefficient: str
    index: int
    k0: int
    k1: int
    dt: float
    frequency: float          # Hz (NaN for a timeout report)
    airspeed: float
    theta0: float
    snr: float
    reason: str               # common reason ("" when the data and excitation are fine)
    methods: dict             # method -> MethodResult

    @property
    def t_start(self) -> float:
        return self.k0 * self.dt

    @property
    def t_end(self) -> float:
        return self.k1 * self.dt


@dataclass
class SegmentSummary:
    """All valid cycles of one condition segment (one identification run)."""

    coefficient: str
    k0: int
    k1: int
    airspeed: float
    theta0: float
    frequency: float
    step: str
    methods: dict             # method -> dict(names, values, stderr, scatter, cycles, ...)


# -- buffers ------------------------------------------------------------------------------
class Buffer:
    """Samples by absolute index; old samples can be dropped (``trim``)."""

    def __init__(self, dtype: npt.DTypeLike = float):
        self.dtype = dtype
        self.start = 0
        self.data = np.empty(8192, dtype=dtype)
        self.n = 0

    @property
    def end(self) -> int:
        return self.start + self.n

    def append(self, x: npt.ArrayLike) -> None:
        x = np.asarray(x, dtype=self.dtype)
        need = self.n + x.size
        if need > self.data.size:
            new = np.empty(max(2 * self.data.size, need), dtype=self.dtype)
            new[:self.n] = self.data[:self.n]
            self.data = new
        self.data[self.n:need] = x
        self.n = need

    def get(self, a: int, b: int) -> np.ndarray:
        if a < self.start or b > self.end or b < a:
            raise IndexError(f"samples [{a}, {b}) not held (have [{self.start}, {self.end}))")
        return self.data[a - self.start:b - self.start]

    def trim(self, keep_from: int) -> None:
        drop = keep_from - self.start
        if drop <= 0:
            return
        drop = min(drop, self.n)
        self.data[:self.n - drop] = self.data[drop:self.n]
        self.n -= drop
        self.start += drop


class _Channel:
    sigma: float                     # effective noise (channel unit), set when the identifier sets up

    def __init__(self, name: str, chain: ConditioningChain):
        self.name = name
        self.chain = chain
        self.raw = Buffer()
        self.cond = Buffer()
        self.ok = Buffer(bool)
        self.next_k = 0
        self.noise_std: float | None = None
        self.quantization = 0.0


# -- cycle detection ----------------------------------------------------------------------
@njit(cache=True)
def _crossings(x: NDArray[np.float64], ok: NDArray[np.bool_], state: NDArray[np.float64], k0: int,
               out: NDArray[np.int64]) -> int:
    """Upward zero crossings of x - running mean, with hysteresis on a running amplitude.

    state = [mean, amplitude, armed, initialised, alpha_ema, floor, last_boundary, min_period,
             previous value, previous valid]
    Returns the number of boundaries written to ``out`` (absolute indices).
    """
    mean, amp, armed, init, a_ema, floor, last, min_period = (state[0], state[1], state[2], state[3],
                                                              state[4], state[5], state[6], state[7])
    n_out = 0
    prev = state[8]
    have_prev = state[9] == 1.0
    for i in range(x.size):
        if not ok[i]:
            armed = 0.0
            have_prev = False
            continue
        v = x[i]
        if init == 0.0:
            mean = v
            amp = 0.0
            init = 1.0
        mean += a_ema * (v - mean)
        d = v - mean
        amp += a_ema * (abs(d) * 1.5707963267948966 - amp)
        thr = 0.25 * amp
        if thr < floor:
            thr = floor
        if d < -thr:
            armed = 1.0
        if have_prev and armed == 1.0 and prev < 0.0 and d >= 0.0:
            k = k0 + i
            if last < 0 or k - last >= min_period:
                out[n_out] = k
                n_out += 1
                last = k
            armed = 0.0
        prev = d
        have_prev = True
    state[0], state[1], state[2], state[3], state[6] = mean, amp, armed, init, last
    state[8] = prev
    state[9] = 1.0 if have_prev else 0.0
    return n_out


class CycleDetector:
    """Gust-cycle boundaries from the conditioned probe signal (Pa).

    ``floor`` (Pa): smallest hysteresis, 4 x the conditioned probe noise, so that noise alone
    (gust off) gives no cycles; ``f_max``: shortest accepted period 1 / f_max.
    """

    def __init__(self, fs: float, floor: float = 0.0, f_max: float = 50.0, tau: float = 1.0):
        self.state = np.array([0.0, 0.0, 0.0, 0.0, 1.0 / (tau * fs), float(floor), -1.0, fs / f_max, 0.0, 0.0])
        self.boundaries: list[int] = []

    def set_floor(self, floor: float) -> None:
        self.state[5] = float(floor)

    def process(self, k0: int, x: np.ndarray, ok: np.ndarray) -> list[int]:
        out = np.empty(x.size + 1, dtype=np.int64)
        n = _crossings(np.ascontiguousarray(x, float), np.ascontiguousarray(ok, np.bool_), self.state, int(k0), out)
        new = [int(v) for v in out[:n]]
        self.boundaries.extend(new)
        return new


# -- the identifier -----------------------------------------------------------------------
class OnlineIdentifier:
    """Identify lift (plunge-only runs) or moment (pitch-only runs) coefficients per cycle.

    Parameters
    ----------
    cfg : dict
        Validated run configuration (:func:`store_rig.model.config.load_run`); its structure,
        static aerodynamic slopes/curves, probe calibration and sensor conditioning are used,
        its run section gives the initial conditions.
    coefficient : "L", "M" or None
        None: from ``run.dof_mode`` (plunge_only -> L, pitch_only -> M, coupled -> idle).
    options : IdentOptions
    """

    def __init__(self, cfg: dict, coefficient: str | None = None, options: IdentOptions | None = None):
        self.cfg = cfg
        self.opt = options or IdentOptions()
        self.rp = rig_params(cfg)
        self.fs = float(cfg["run"]["sample_rate"])
        self.dt = 1.0 / self.fs
        if coefficient is None:
            coefficient = COEFFICIENT_FOR_DOF.get(cfg["run"]["dof_mode"])
        self.coefficient: str = coefficient  # type: ignore[assignment]  # None only when idle: nothing else runs
        self.conditions: list[Conditions] = [Conditions(0, float(cfg["run"]["airspeed"]), self.rp.theta0,
                                                        self.rp.rho, cfg["run"]["dof_mode"], 0.0)]
        self.events: list[DataEvent] = []
        self.reports_made = 0
        self.ck_points: list[fr.CkPoint] = []
        self.summaries: list[SegmentSummary] = []
        self.idle = coefficient is None
        if self.idle:
            self.channels = {}
            return
        assert coefficient is not None      # not idle
        self.model = DofModel.from_params(self.rp, coefficient)
        self.f_n = self.model.natural_frequency
        self.n_avg = self.opt.cycles_lift if coefficient == "L" else self.opt.cycles_moment
        self.z_ch, self.acc_ch, self.probe_ch = CHANNELS[coefficient]
        sensors = cfg["sensors"]
        own = {ch: channel_elements(sensors[ch], self.dt) for ch in CHANNELS[coefficient]}
        f_lp = self.opt.lowpass_ratio * self.f_n
        self.f_lowpass = min(f_lp, 0.45 * self.fs)
        ident = Element("butter", self.f_lowpass, int(self.opt.lowpass_order))
        if self.opt.matched_filter:
            chains = matched_chains(own, ident, self.fs)
        else:
            chains = {ch: ConditioningChain([ident], self.fs) for ch in own}
            chains["*"] = ConditioningChain([ident], self.fs)
        self.full_chain = chains["*"]
        self.channels = {ch: _Channel(ch, chains[ch]) for ch in CHANNELS[coefficient]}
        self.settle = max(c.chain.settle for c in self.channels.values())
        self.detector = CycleDetector(self.fs, 0.0, f_max=min(50.0, 0.4 * self.fs))
        self.lags = int(math.ceil(self.opt.hac_lag_factor * self.fs / self.f_lowpass))
        self.fusion: Fusion | None = None
        self.noise_gain: dict = {}
        self.pad = 0                  # margin on each side of a derived window (set with fusion)
        self.warm = int(round(self.opt.warmup * self.fs))
        self._setup_done = False
        # cycle bookkeeping
        self.pending: list[int] = []          # boundaries not yet used as a cycle end
        self.det_pos = 0                      # next probe sample for the cycle detector
        self.last_boundary: int | None = None
        self.timeout_from = 0
        self.history: list[dict] = []         # cycles of the current condition segment
        self.segment_key: Conditions | None = None
        self.segment_start = 0
        self.lam_prev: float | None = None
        self.linear_identified: tuple | None = None
        self.ck_run: list[dict] = []          # cycles of the current constant-frequency run
        self._segment_log: list[dict] = []

    # ------------------------------------------------------------------ inputs
    def set_conditions(self, k_from: int, airspeed: float, theta0: float, rho: float | None = None,
                       dof_mode: str | None = None, airspeed_rate: float = 0.0) -> None:
        """Run conditions valid from sample ``k_from`` on (a RunConditions message)."""
        last = self.conditions[-1]
        c = Conditions(int(max(k_from, 0)), float(airspeed), float(theta0),
                       float(rho) if rho is not None else last.rho,
                       dof_mode or last.dof_mode, float(airspeed_rate))
        if c.same_as(last):
            return
        if c.k_from <= last.k_from:
            # a newer message for the same or an earlier sample replaces the later entries
            self.conditions = [x for x in self.conditions if x.k_from < c.k_from] or [replace(c, k_from=0)]
            if self.conditions[-1].k_from != c.k_from:
                self.conditions.append(c)
            return
        self.conditions.append(c)

    def conditions_at(self, k: int) -> Conditions:
        cur = self.conditions[0]
        for c in self.conditions:
            if c.k_from <= k:
                cur = c
            else:
                break
        return cur

    def _conditions_in(self, a: int, b: int) -> list[Conditions]:
        """Conditions at sample a, then every change within (a, b)."""
        a = max(a, 0)
        out = [self.conditions_at(a)]
        out += [c for c in self.conditions if a < c.k_from < b]
        return out

    def feed(self, channel: str, first_sample: int, samples: npt.ArrayLike, noise_std: float | None = None,
             quantization: float | None = None) -> list[CycleReport]:
        """One block of one sensor channel; returns the cycle reports it completed."""
        if self.idle or channel not in self.channels:
            return []
        ch = self.channels[channel]
        if noise_std is not None:
            ch.noise_std = float(noise_std)
        if quantization is not None:
            ch.quantization = float(quantization)
        x = np.asarray(samples, dtype=float)
        k0 = int(first_sample)
        if k0 < ch.next_k:
            overlap = ch.next_k - k0
            if overlap >= x.size:
                self._event(DataEvent(channel, k0, k0 + x.size, "out_of_order"))
                return self._process_ready()
            self._event(DataEvent(channel, k0, ch.next_k, "out_of_order"))
            x = x[overlap:]
            k0 = ch.next_k
        bad = ~np.isfinite(x)
        if bad.any():
            idx = np.nonzero(bad)[0]
            for r in np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1):
                self._event(DataEvent(channel, k0 + int(r[0]), k0 + int(r[-1]) + 1, "nan"))
        if k0 > ch.next_k:
            gap = k0 - ch.next_k
            self._event(DataEvent(channel, ch.next_k, k0, "gap"))
            x = np.concatenate((np.full(gap, np.nan), x))
            k0 = ch.next_k
        starts_before = ch.chain.starts
        y, settled = ch.chain.process(x)
        ok = np.isfinite(y) & settled
        if ch.chain.starts > 1 and not settled.all():
            # settling after a restart (not the start of the run) is a data event too
            idx = np.nonzero(np.isfinite(y) & ~settled)[0]
            if idx.size and (ch.chain.starts > starts_before or starts_before > 1):
                for r in np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1):
                    self._event(DataEvent(channel, k0 + int(r[0]), k0 + int(r[-1]) + 1, "settling"))
        ch.raw.append(x)
        ch.cond.append(y)
        ch.ok.append(ok)
        ch.next_k = k0 + x.size
        return self._process_ready()

    def _event(self, e: DataEvent) -> None:
        """Record a data event, merging it with the previous one of its kind if contiguous."""
        for i in range(len(self.events) - 1, max(len(self.events) - 8, -1), -1):
            p = self.events[i]
            if p.channel == e.channel and p.cause == e.cause and p.k1 == e.k0:
                self.events[i] = DataEvent(p.channel, p.k0, e.k1, p.cause)
                return
        self.events.append(e)

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        """Noise levels (declared or estimated), fusion filter, noise gains; once."""
        if self._setup_done:
            return
        for ch in self.channels.values():
            # the stream declares its noise (SensorSamples.noise_std, quantization_step; 0 means
            # none); only a stream that never declared it gets an estimate from its samples
            if ch.noise_std is not None:
                ch.sigma = ex.effective_noise(ch.noise_std, ch.quantization)
            else:
                raw = ch.raw.data[:ch.raw.n]
                est = ex.noise_from_data(raw[:int(2 * self.fs)])
                ch.sigma = est if np.isfinite(est) else 0.0
        zc, ac, pc = (self.channels[c] for c in (self.z_ch, self.acc_ch, self.probe_ch))
        self.fusion = Fusion(self.model.inertia, self.model.stiffness, zc.sigma, ac.sigma, self.fs)
        self.pad = self.fusion.M + 4
        # noise gains (per unit white noise of each channel, q = 1) of the direct and fused C_z
        L = 2 * self.pad + self.settle + 64
        for name in (self.z_ch, self.acc_ch):
            ir = self.channels[name].chain.impulse_response(L)
            y = np.zeros(L + 2 * self.pad)
            a = np.zeros(L + 2 * self.pad)
            (y if name == self.z_ch else a)[self.pad:self.pad + L] = ir
            zd = d1(y, self.dt)
            direct = self.model.force_coefficient(y, zd, a, 1.0)
            af = self.fusion.acceleration(y, a, self.dt)
            fused = self.model.force_coefficient(y, zd, af, 1.0)
            self.noise_gain[name] = (float(np.sqrt(np.nansum(direct ** 2))), float(np.sqrt(np.nansum(fused ** 2))))
        probe_ir = pc.chain.impulse_response(L)
        # hysteresis floor: above the conditioned probe noise, and 0.7 x the smallest gust
        # amplitude accepted (in Pa at the configured airspeed), so turbulence alone (vanes
        # off) makes no cycles
        q_cfg = 0.5 * self.rp.rho * float(self.cfg["run"]["airspeed"]) ** 2
        gust_floor = 0.7 * math.radians(self.opt.limits.min_gust_deg) * self.rp.probe_gain * q_cfg
        self.detector.set_floor(max(4.0 * pc.sigma * float(np.sqrt(np.sum(probe_ir ** 2))), gust_floor))
        # the no-cycle clock starts once the filters have settled after the start
        self.timeout_from = max(self.timeout_from, self.settle + self.pad)
        self._setup_done = True

    def _noise_rms(self, q: float) -> tuple[float, float]:
        v_d = v_f = 0.0
        for name in (self.z_ch, self.acc_ch):
            s = self.channels[name].sigma
            gd, gf = self.noise_gain[name]
            v_d += (s * gd) ** 2
            v_f += (s * gf) ** 2
        return math.sqrt(v_d) / q, math.sqrt(v_f) / q

    # ------------------------------------------------------------------ derived signals
    def _ready_end(self) -> int:
        return min(ch.cond.end for ch in self.channels.values())

    def _derive(self, a: int, b: int, cond: Conditions, delta_c: bool = False) -> dict:
        """Force coefficient and angle of attack over samples [a, b) (Eqs. 5-6)."""
        P = self.pad
        y = self.channels[self.z_ch].cond.get(a - P, b + P)
        acc = self.channels[self.acc_ch].cond.get(a - P, b + P)
        dp = self.channels[self.probe_ch].cond.get(a - P, b + P)
        u, th0 = cond.airspeed, cond.theta0
        q = 0.5 * cond.rho * u * u
        ag = self.model.gust_angle(dp, q)
        zd = d1(y, self.dt)
        agd = d1(ag, self.dt)
        out = {
            "alpha_g": ag,
            "alpha": self.model.angle_of_attack(y, zd, ag, u, th0),
            "c": self.model.force_coefficient(y, zd, acc, q),
            "alpha_dot": self.model.alpha_rate(zd, acc, agd, u),
        }
        if self.opt.fusion:
            af = self.fusion.acceleration(y, acc, self.dt)  # type: ignore[union-attr]  # set up with the fusion option
            out["c_fused"] = self.model.force_coefficient(y, zd, af, q)
            out["alpha_dot_fused"] = self.model.alpha_rate(zd, af, agd, u)
        else:
            out["c_fused"] = out["c"]
            out["alpha_dot_fused"] = out["alpha_dot"]
        sl = slice(P, P + (b - a))
        out = {k: v[sl] for k, v in out.items()}
        if delta_c:
            out["delta_c"] = self._delta_c(a, b, cond)
        return out

    def _delta_c(self, a: int, b: int, cond: Conditions) -> np.ndarray:
        """Delta C_z(alpha) of Eq. (10) on the raw alpha, then conditioned like the signals."""
        S = self.full_chain.settle + 2
        lo = max(a - S, self.channels[self.z_ch].raw.start + 1)
        y = self.channels[self.z_ch].raw.get(lo - 1, b + 1)
        dp = self.channels[self.probe_ch].raw.get(lo - 1, b + 1)
        q = 0.5 * cond.rho * cond.airspeed ** 2
        zd = d1(y, self.dt)
        alpha = self.model.angle_of_attack(y, zd, self.model.gust_angle(dp, q), cond.airspeed, cond.theta0)
        alpha = alpha[1:-1]
        dc = fr.stall_increment(self.rp, self.coefficient, np.nan_to_num(alpha))
        return self.full_chain.apply_offline(dc)[a - lo:]

    def _hard_reason(self, k0: int, k1: int) -> str:
        """Reasons that stop a cycle for every use: conditions and missing data."""
        conds = self._conditions_in(k0 - self.pad, k1 + self.pad)
        c = conds[0]
        name = {"L": "lift", "M": "moment"}[self.coefficient]
        if c.dof_mode != DOF_FOR[self.coefficient]:
            return (f"DOF mode {c.dof_mode}: the {name} is identified with {DOF_FOR[self.coefficient]} "
                    "(seed 000 Eqs. 5-6 with the other DOF locked)")
        if len(conds) > 1:
            return f"run conditions change within the cycle (at t = {conds[1].k_from * self.dt:.3f} s)"
        if c.airspeed_rate != 0.0:
            return f"airspeed ramp in progress ({c.airspeed_rate:g} m/s^2)"
        if not c.airspeed > U_MIN:
            return "no airstream (airspeed 0)"
        r = ex.events_reason(self.events, k0 - self.pad, k1 + self.pad, self.dt)
        if r:
            return r
        for ch in self.channels.values():
            okw = ch.ok.get(k0 - self.pad, k1 + self.pad)
            if not okw.all():
                bad = int(np.count_nonzero(~okw))
                return f"missing data: {bad} unusable samples on {ch.name} (filter start) in the cycle"
        return ""

    # ------------------------------------------------------------------ processing
    def _process_ready(self) -> list[CycleReport]:
        reports: list[CycleReport] = []
        end = self._ready_end()
        if end <= 0:
            return reports
        if not self._setup_done:
            if end < min(int(2 * self.fs), 4 * self.settle + 1):
                return reports
            self._setup()
        P = self.pad
        probe = self.channels[self.probe_ch]
        if probe.cond.end > self.det_pos:
            a = max(self.det_pos, probe.cond.start)
            self.pending.extend(self.detector.process(a, probe.cond.get(a, probe.cond.end),
                                                      probe.ok.get(a, probe.cond.end)))
            self.det_pos = probe.cond.end
        while self.pending and self.pending[0] + P <= end:
            k1 = self.pending.pop(0)
            if self.last_boundary is None or k1 - self.last_boundary > int(self.opt.limits.no_cycle_timeout * self.fs):
                self.last_boundary = k1
                self.timeout_from = k1
                continue
            k0 = self.last_boundary
            self.last_boundary = k1
            self.timeout_from = k1
            reports.append(self._process_cycle(k0, k1))
        # no cycle for a while: say why
        tmo = int(round(self.opt.limits.no_cycle_timeout * self.fs))
        while end - P - self.timeout_from >= tmo and (not self.pending or self.pending[0] - self.timeout_from > tmo):
            a = self.timeout_from
            b = a + tmo
            reports.append(self._timeout_report(a, b))
            self.timeout_from = b
            self.last_boundary = None
        self._trim()
        return reports

    def _timeout_report(self, a: int, b: int) -> CycleReport:
        cond = self.conditions_at(a)
        reason = self._hard_reason(a, b)
        snr = math.nan
        if not reason:
            d = self._derive(a, b, cond)
            r = ex.gust_reason(d["alpha_g"], self.opt.limits)
            q = 0.5 * cond.rho * cond.airspeed ** 2
            snr = ex.snr(d["c"], self._noise_rms(q)[0])
            reason = "no gust cycle detected for %.3g s: %s" % (
                (b - a) * self.dt, r or ex.snr_reason(snr, self.coefficient, self.opt.limits)
                or "alpha_G has no regular zero crossings")
        self._break_segment_runs()
        return self._invalid_report(a, b, math.nan, cond, snr, reason)

    def _invalid_report(self, k0: int, k1: int, f: float, cond: Conditions, snr: float, reason: str) -> CycleReport:
        methods = {m: MethodResult(m, False, reason) for m in METHODS}
        rep = CycleReport(self.coefficient, self.reports_made, k0, k1, self.dt, f, cond.airspeed, cond.theta0,
                          snr, reason, methods)
        self.reports_made += 1
        return rep

    def _break_segment_runs(self) -> None:
        """Invalid stretch: the output-error window and the C(k) run must restart."""
        if self.history:
            self.history[-1]["contiguous_end"] = True
        self._close_ck_run()

    def _process_cycle(self, k0: int, k1: int) -> CycleReport:
        f = self.fs / (k1 - k0)
        cond = self.conditions_at(k0)
        if self.segment_key is None or not cond.same_as(self.segment_key):
            self._close_segment()
            self.segment_key = cond
            self.segment_start = k0
            self.history = []
            self.lam_prev = None
        if k0 - self.pad < self._held_from() - self.pad or k0 - self.pad < 0:
            self._break_segment_runs()
            return self._invalid_report(k0, k1, f, cond, math.nan,
                                        "missing data: the cycle starts too close to the first sample held")
        reason = self._hard_reason(k0, k1)
        if reason:
            self._break_segment_runs()
            return self._invalid_report(k0, k1, f, cond, math.nan, reason)
        q = 0.5 * cond.rho * cond.airspeed ** 2
        entry: dict[str, Any] = {"k0": k0, "k1": k1, "f": f, "lsp": None, "oe_cycle": None, "contiguous_end": False}
        # window of contiguous valid cycles for the output error
        win = [entry]
        for h in reversed(self.history):
            if h["contiguous_end"] or len(win) >= self.n_avg:
                break
            win.insert(0, h)
        kw0 = win[0]["k0"]
        lo = max(kw0 - self.warm, self._held_from())
        dw = self._derive(lo, k1, cond)
        off = kw0 - lo
        cyc = slice(k0 - lo, k1 - lo)
        gust = ex.gust_reason(dw["alpha_g"][cyc], self.opt.limits)
        if gust:
            self._break_segment_runs()
            return self._invalid_report(k0, k1, f, cond, math.nan, gust)
        self._ck_add(k0, k1, f, cond)
        nd, nf = self._noise_rms(q)
        snr_d = ex.snr(dw["c"][cyc], nd)
        reason = ex.frequency_reason(f, self.f_n, self.opt.limits) or ex.snr_reason(snr_d, self.coefficient,
                                                                                    self.opt.limits)
        if reason:
            if self.history:
                self.history[-1]["contiguous_end"] = True
            return self._invalid_report(k0, k1, f, cond, snr_d, reason)
        step_nl = self._stalled(dw["alpha"][off:])
        if step_nl:
            dw["delta_c"] = self._delta_c(lo, k1, cond)
        methods = {}
        methods[METHOD_LSP] = self._lsp(entry, dw, off, k0 - lo, k1 - lo, cond, step_nl)
        methods[METHOD_OE] = self._oe(entry, win, dw, off, k0 - lo, cond, step_nl)
        self.history.append(entry)
        rep = CycleReport(self.coefficient, self.reports_made, k0, k1, self.dt, f, cond.airspeed, cond.theta0,
                          snr_d, "", methods)
        self.reports_made += 1
        return rep

    def _held_from(self) -> int:
        return max(ch.cond.start for ch in self.channels.values()) + self.pad

    def _stalled(self, alpha: np.ndarray) -> bool:
        """Does alpha leave the linear range (|alpha| > alpha_s, Eq. 10)?"""
        st = self.rp.stall_L if self.coefficient == "L" else self.rp.stall_M
        return bool(st.k_stall != 0.0 and np.any(np.abs(alpha) > st.alpha_s))

    def _t_tau(self, cond: Conditions) -> float:
        return self.rp.l / cond.airspeed

    def _linear_reference(self) -> tuple:
        if self.opt.linear_reference is not None:
            return tuple(self.opt.linear_reference)
        if self.linear_identified is not None:
            return self.linear_identified
        rp = self.rp
        return (rp.lambda_L, rp.delta_L, rp.s_L) if self.coefficient == "L" else (rp.lambda_M, rp.delta_M, rp.s_M)

    def _lsp(self, entry: dict, dw: dict, off: int, c0: int, c1: int, cond: Conditions, step_nl: bool) -> MethodResult:
        t_tau = self._t_tau(cond)
        rows = np.arange(c0 + 2, c1 - 2, 3)
        if step_nl:
            fit = lsp.fit_nonlinear(dw["c"], dw["alpha"], dw["alpha_dot"], dw["delta_c"], self.model.slope,
                                    self._linear_reference(), t_tau, self.dt, rows)
        else:
            fit = lsp.fit_linear(dw["c"], dw["alpha"], dw["alpha_dot"], self.model.slope, t_tau, self.dt, rows)
        step = "nonlinear" if step_nl else "linear"
        if fit.valid:
            r = ex.condition_reason(fit.condition_number, self.opt.limits.cond_max_lsp)
            if r:
                fit.valid, fit.reason = False, r
        entry["lsp"] = fit
        res = MethodResult(METHOD_LSP, fit.valid, fit.reason, step, fit.names, condition_number=fit.condition_number,
                           cycle_values=fit.values, cycle_stderr=fit.stderr, extra=dict(fit.extra))
        if not fit.valid:
            return res
        fits = [h["lsp"] for h in self.history if h["lsp"] is not None and h["lsp"].names == fit.names] + [fit]
        agg = lsp.aggregate([x for x in fits if x.valid][-self.n_avg:])
        assert agg is not None           # fit is valid
        res.values, res.stderr, res.scatter, res.cycles = agg.mean, agg.stderr, agg.scatter, agg.cycles
        res.loop_alpha, res.loop_measured, res.loop_simulated = self._loop(dw, off, agg.mean, step_nl, cond,
                                                                           fused=False)
        return res

    def _oe(self, entry: dict, win: list[dict], dw: dict, off: int, c0: int, cond: Conditions,
            step_nl: bool) -> MethodResult:
        t_tau = self._t_tau(cond)
        sl = slice(off, None)
        c = dw["c_fused"]
        ad = dw["alpha_dot_fused"]
        step = "nonlinear" if step_nl else "linear"
        if step_nl:
            fit = oe.fit_nonlinear(c, dw["alpha"], ad, dw["delta_c"], self.model.slope, self._linear_reference(),
                                   t_tau, self.dt, sl, self.lags, x0=self._nl_start())
            one = None
        else:
            fit, aux = oe.fit_linear(c[sl], dw["alpha"][sl], ad[sl], self.model.slope, t_tau, self.dt, self.lags,
                                     lam0=self.lam_prev)
            one = aux
        if fit.valid:
            r = ex.condition_reason(fit.condition_number, self.opt.limits.cond_max_oe)
            if r:
                fit.valid, fit.reason = False, r
        res = MethodResult(METHOD_OE, fit.valid, fit.reason, step, fit.names, condition_number=fit.condition_number,
                           cycle_values=fit.values, cycle_stderr=fit.stderr, extra=dict(fit.extra))
        if not fit.valid:
            return res
        # per-cycle estimate of this cycle (one Gauss-Newton step from the window solution on its
        # samples); the scatter is over those of the cycles in the window
        per = [h["oe_cycle"] for h in win[:-1] if h.get("oe_cycle") is not None]
        if one is not None:
            a, b = entry["k0"] - win[0]["k0"], entry["k1"] - win[0]["k0"]
            entry["oe_cycle"] = oe.one_step(one["J"], one["r"], one["theta"], slice(a, b))
            per.append(entry["oe_cycle"])
        if not step_nl:
            self.lam_prev = float(fit.values[0])
            self.linear_identified = tuple(float(v) for v in fit.values)
        else:
            self._nl_prev = fit.values.copy()
        scatter = np.array(per).std(axis=0, ddof=1) if len(per) > 1 else np.full(3, np.nan)
        res.values, res.stderr, res.scatter, res.cycles = fit.values, fit.stderr, scatter, len(win)
        res.loop_alpha, res.loop_measured, res.loop_simulated = self._loop(dw, off, fit.values, step_nl, cond,
                                                                           fused=True)
        return res

    def _nl_start(self):
        return getattr(self, "_nl_prev", None)

    def _loop(self, dw: dict, off: int, values: NDArray[np.float64], step_nl: bool, cond: Conditions, fused: bool):
        """Hysteresis loop over the window: alpha, C_z measured, C_z re-simulated."""
        t_tau = self._t_tau(cond)
        a = self.model.slope
        ad = dw["alpha_dot_fused"] if fused else dw["alpha_dot"]
        c = dw["c_fused"] if fused else dw["c"]
        if step_nl:
            lam, dlt, s = self._linear_reference()
            w, dd, e = values
            c1 = lsp.simulate_c1(dw["alpha"], a, lam, dlt, t_tau, self.dt)
            c2 = oe.stall_model(dw["delta_c"], w, dd, e, t_tau, self.dt)
            sim = c1 + c2 + s * t_tau * ad
        else:
            lam, dlt, s = values
            sim = oe.linear_model(dw["alpha"], ad, a, lam, dlt, s, t_tau, self.dt)
        return dw["alpha"][off:].copy(), c[off:].copy(), sim[off:].copy()

    # ------------------------------------------------------------------ C(k)
    def _ck_add(self, k0: int, k1: int, f: float, cond: Conditions) -> None:
        if not self.opt.frequency_response:
            return
        run = self.ck_run
        if run:
            last = run[-1]
            fm = float(np.median([r["f"] for r in run]))
            if (last["k1"] != k0 or not cond.same_as(last["cond"])
                    or abs(f / fm - 1.0) > self.opt.ck_frequency_tolerance
                    or (k1 - run[0]["k0"]) * self.dt > self.opt.retention * 0.9):
                self._close_ck_run()
        self.ck_run.append({"k0": k0, "k1": k1, "f": f, "cond": cond})

    def _close_ck_run(self) -> None:
        run, self.ck_run = self.ck_run, []
        if len(run) < self.opt.ck_min_cycles or not self._setup_done:
            return
        a, b = run[0]["k0"], run[-1]["k1"]
        if a - self.pad < self._held_from() - self.pad:
            return
        cond = run[0]["cond"]
        d = self._derive(a, b, cond)
        s_ref = self.opt.added_mass_s
        if s_ref is None:
            s_ref = self.rp.s_L if self.coefficient == "L" else self.rp.s_M
        t_tau = self._t_tau(cond)
        c_us = d["c_fused"] - s_ref * t_tau * d["alpha_dot_fused"]
        c_qs = fr.static_curve(self.rp, self.coefficient, d["alpha"])
        tf = fr.transfer_function(c_us, c_qs, self.fs)
        if tf is None:
            return
        f = tf["frequency"]
        k = math.pi * f * self.rp.l / cond.airspeed
        v = tf["value"]
        self.ck_points.append(fr.CkPoint(self.coefficient, f, k, float(v.real), float(v.imag), tf["gain"],
                                         tf["phase"], tf["gain_sigma"], tf["phase_sigma"], tf["gain_sigma_trim"],
                                         tf["phase_sigma_trim"], tf["cycles"], cond.airspeed, a * self.dt,
                                         b * self.dt))

    # ------------------------------------------------------------------ segments
    def _close_segment(self) -> None:
        """Summary of the finished condition segment over all its valid cycles."""
        hist, cond = self.history, self.segment_key
        if not hist or cond is None:
            return
        step = "linear"
        methods = {}
        fits = [h["lsp"] for h in hist if h["lsp"] is not None and h["lsp"].valid]
        if fits:
            names = fits[-1].names
            agg = lsp.aggregate([x for x in fits if x.names == names])
            assert agg is not None       # fits[-1] is valid
            step = "linear" if names == lsp.LINEAR_NAMES else "nonlinear"
            methods[METHOD_LSP] = {"names": list(agg.names), "values": agg.mean.tolist(),
                                   "stderr": agg.stderr.tolist(), "scatter": agg.scatter.tolist(),
                                   "cycles": agg.cycles, "how": "mean of per-cycle fits"}
        # longest contiguous stretch for one output-error fit
        runs, cur = [], []
        for h in hist:
            cur.append(h)
            if h["contiguous_end"]:
                runs.append(cur)
                cur = []
        if cur:
            runs.append(cur)
        held = self._held_from() + self.warm
        runs = [[h for h in r if h["k0"] >= held] for r in runs]
        runs = [r for r in runs if r]
        if runs:
            best = max(runs, key=lambda r: r[-1]["k1"] - r[0]["k0"])
            a, b = best[0]["k0"], best[-1]["k1"]
            lo = max(a - self.warm, self._held_from())
            d = self._derive(lo, b, cond)
            off = a - lo
            nl = self._stalled(d["alpha"][off:])
            if nl:
                d["delta_c"] = self._delta_c(lo, b, cond)
            t_tau = self._t_tau(cond)
            if nl:
                fit = oe.fit_nonlinear(d["c_fused"], d["alpha"], d["alpha_dot_fused"], d["delta_c"],
                                       self.model.slope, self._linear_reference(), t_tau, self.dt,
                                       slice(off, None), self.lags, x0=self._nl_start())
            else:
                fit, _ = oe.fit_linear(d["c_fused"][off:], d["alpha"][off:], d["alpha_dot_fused"][off:],
                                       self.model.slope, t_tau, self.dt, self.lags, lam0=self.lam_prev)
            if fit.valid:
                methods[METHOD_OE] = {"names": list(fit.names), "values": fit.values.tolist(),
                                      "stderr": fit.stderr.tolist(), "scatter": [math.nan] * 3,
                                      "cycles": len(best), "condition_number": fit.condition_number,
                                      "how": "one fit over the longest contiguous valid stretch",
                                      "t_start": a * self.dt, "t_end": b * self.dt}
        freqs = [h["f"] for h in hist]
        self.summaries.append(SegmentSummary(self.coefficient, hist[0]["k0"], hist[-1]["k1"], cond.airspeed,
                                             cond.theta0, float(np.median(freqs)), step, methods))

    def _trim(self) -> None:
        keep = self._ready_end()
        cands = [keep - int(self.opt.retention * self.fs)]
        keep_need = self.segment_start if self.history else (self.last_boundary or 0)
        if self.ck_run:
            keep_need = min(keep_need, self.ck_run[0]["k0"])
        if self.last_boundary is not None:
            keep_need = min(keep_need, self.last_boundary)
        keep_need = min(keep_need, self.timeout_from)
        keep_from = max(min(keep_need - self.warm - self.pad - self.full_chain.settle - 8, keep), cands[0])
        if keep_from <= 0:
            return
        for ch in self.channels.values():
            if keep_from - ch.raw.start > 4 * int(self.fs):       # trim in large steps only
                ch.raw.trim(keep_from)
                ch.cond.trim(keep_from)
                ch.ok.trim(keep_from)
        if len(self.events) > 1000:
            self.events = [e for e in self.events if e.k1 > keep_from]

    # ------------------------------------------------------------------ end
    def finalize(self) -> list[CycleReport]:
        """End of data: close the open C(k) run and the segment summary."""
        if self.idle:
            return []
        reports = self._process_ready()
        self._close_ck_run()
        self._close_segment()
        self.history = []
        self.segment_key = None
        return reports
