"""The concealed-effect suite: recordings with one missing-physics term each, and controls.

Each :class:`Case` names a run type (``plunge``: identification-lift conditions, plunge only
at 25.7 m/s; ``pitch``: identification-moment conditions, pitch only at 25.7 m/s;
``coupled``: flutter configuration at 20 m/s, theta0 = 0, below the flutter speed), the
effect present in the "real" rig and its true parameter, the integrator that makes the
recording and a seed.  :func:`generate` returns

- the :class:`~.recording.Recording` (sensor channels and run conditions only),
- the nominal model configuration (what ``--model`` gets: the rig file, the run conditions,
  the sensor defaults of ``config.py`` -- the effect is nowhere in it),
- the truth (kept by the suite, never given to the tool) and concealment figures: the RMS of
  the effect's contribution to every channel against the channel's noise RMS and against
  the signal.

Gust program of the diagnostic runs: the vanes step through eight frequencies around the
structural mode (0.8-1.12 f_n, seed 000's single-harmonic records one after another) with
the generator's slow amplitude wander raised to 50 % rms (1 s correlation time).  A single
frequency at a single amplitude cannot separate a nonlinear term from its describing-function
linear equivalent (a friction torque from extra viscous damping, a cubic spring from a stiffer
spring); docs/mismatch.md shows the confusion that results on the identification runs' gust.

Two paths make recordings: ``rk4`` (the plant's own integrator, :func:`store_rig.model.plant.simulate`)
and ``dop853`` (scipy ``solve_ivp`` with the adaptive 8th-order Dormand-Prince method on the
same right-hand side :func:`store_rig.model.plant.derivs`, gust by cubic Hermite interpolation of
the generator's samples, tolerance 1e-10, sampled at 800 Hz), so the tool is not tuned to its
own numerics.
"""
from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from numba import njit

from ..model import plant as PL
from ..model.airspeed import AirspeedSchedule
from ..model.config import load_run
from ..model.gust import GustGenerator
from ..model.noise import SmoothNoise, rng_for
from ..model.params import RigParams, rig_params
from ..model.pipeline import initial_state
from ..model.sensors import CHANNELS, SensorBank
from ..util import yamlio
from .recording import Recording

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

    from .diagnose import Diagnosis

REPO = os.environ.get("STORE_RIG_ROOT") or os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))))
CONFIG_DIR = os.path.join(REPO, "config")

SWEEP_RATIOS = (0.97, 0.85, 1.03, 1.12, 0.92, 1.0, 1.07, 0.8)
COUPLED_RATIOS = (0.92, 1.3, 1.0, 1.15, 0.85, 1.05, 1.35, 0.97)

BASE_RUNS: dict[str, dict[str, Any]] = {
    # run type: (run or rig file, mode, airspeed, structural frequency key, step duration)
    "plunge": {"file": "runs/identification_lift.yaml", "step": 3.0, "ratios": SWEEP_RATIOS},
    "pitch": {"file": "runs/identification_moment.yaml", "step": 3.0, "ratios": SWEEP_RATIOS},
    "coupled": {"file": "rig_flutter.yaml", "step": 4.0, "ratios": COUPLED_RATIOS},
}

#: primary parameter of each library effect (what the 25 % criterion is checked on)
PRIMARY = {
    "pitch_coulomb_friction": "friction_torque", "plunge_coulomb_friction": "friction_force",
    "pitch_freeplay": "half_width", "pitch_cubic_stiffness": "k3", "plunge_cubic_stiffness": "k3",
    "pitch_quadratic_damping": "c2", "amplitude_stops": "stop_angle", "sensor_delay": "delay",
    "sensor_gain": "gain_error", "gust_harmonic": "ratio", "turbulence": "psd",
    "stiffness_error": "relative_error", "damping_error": "relative_error",
    "aero_lag_state": "tau", "aero_added_mass": "delta_s",
}


@dataclass(frozen=True)
class Case:
    """One recording of the suite.  ``effect`` None: control; "out_of_library": a mismatch
    the library has no term for (an unmeasured narrow-band excitation)."""

    name: str
    run: str
    effect: str | None
    equation: str | None
    value: float
    integrator: str = "rk4"
    seed: int = 11
    options: tuple = ()          # (key, value) pairs: generation details

    @property
    def opts(self) -> dict:
        return dict(self.options)

    @property
    def primary(self) -> str | None:
        if self.effect is None or self.effect == "out_of_library":
            return None
        return PRIMARY[self.effect]


@dataclass
class Generated:
    case: Case
    recording: Recording
    model_cfg: dict              # validated nominal configuration
    model_yaml: dict             # the same as the YAML text the tool is given
    truth: dict                  # {"effect", "equation", "parameter", "value", ...}
    concealment: dict            # channel -> {"contribution_rms", "noise_std", "signal_rms", "ratio"}
    model_path: str = ""         # the nominal model file written for the tool


def blind_name(c: "Case") -> str:
    """A file name for a case's recording and model that says nothing about the effect."""
    import hashlib

    return "rec_" + hashlib.sha1(f"{c.name}/{c.seed}".encode()).hexdigest()[:10]


# -- configurations ------------------------------------------------------------------------------

def model_yaml(run: str, duration: float | None = None, aero_model: str = "unsteady", seed: int = 11,
               gust_program: str = "diagnostic") -> dict:
    """The nominal run configuration of a run type, as a YAML-ready mapping (rig by path).

    ``gust_program``: "diagnostic" (stepped frequencies, 50 % amplitude wander) or
    "identification" (the run file's own single-frequency gust, 20 s)."""
    b = BASE_RUNS[run]
    path = os.path.join(CONFIG_DIR, b["file"])
    if run == "coupled":
        rig = path
        runsec = {"name": "diagnose_coupled", "dof_mode": "coupled", "airspeed": 20.0, "theta0_deg": 0.0}
        fn = yamlio.safe_load(open(rig))["published"]["structure"]["f_h"]
        gust: dict[str, Any] = {"amplitude_deg": 1.0, "harmonic2_ratio": 0.08, "harmonic2_phase_deg": 40.0,
                "wander_phase_deg": 3.0, "turbulence_deg": 0.02}
    else:
        with open(path) as fh:
            raw = yamlio.safe_load(fh)
        rig = os.path.normpath(os.path.join(os.path.dirname(path), raw["rig"]))
        runsec = {k: v for k, v in raw["run"].items() if k in ("dof_mode", "airspeed", "theta0_deg")}
        runsec["name"] = "diagnose_" + run
        key = "f_h" if run == "plunge" else "f_phi"
        fn = yamlio.safe_load(open(rig))["published"]["structure"][key]
        gust = dict(raw["gust"])
    if gust_program == "identification":
        if run == "coupled":
            gust["frequency"] = round(fn, 4)
        runsec["duration"] = float(duration or 20.0)
    else:
        gust.update({"wander_amplitude": 0.5, "wander_time": 1.0,
                     "sweep": [{"frequency": round(fn * r, 4), "duration": b["step"]} for r in b["ratios"]]})
        gust["frequency"] = round(fn, 4)
        runsec["duration"] = float(duration or b["step"] * len(b["ratios"]))
    runsec["seed"] = int(seed)
    runsec["aero_model"] = aero_model
    return {"rig": rig, "run": runsec, "gust": gust}


def load_yaml_config(doc: dict, where: str) -> dict:
    """Validate a YAML mapping as a run file (written to ``where``)."""
    os.makedirs(os.path.dirname(os.path.abspath(where)), exist_ok=True)
    with open(where, "w") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    return load_run(where)


# -- the "real" rig --------------------------------------------------------------------------------

def _truth_config(case: Case, nominal: dict) -> dict:
    """The configuration of the rig that makes the recording: nominal + the concealed effect."""
    t = copy.deepcopy(nominal)
    e, v = case.effect, case.value
    xp = t["rig"]["extra_physics"]
    st = t["rig"]["published"]["structure"]
    dof = case.equation
    if e in ("pitch_coulomb_friction", "plunge_coulomb_friction", "pitch_cubic_stiffness",
             "plunge_cubic_stiffness", "pitch_quadratic_damping"):
        xp[e] = v
    elif e == "pitch_freeplay":
        xp["pitch_freeplay_deg"] = math.degrees(v)
    elif e == "amplitude_stops":
        xp["amplitude_stops_deg"] = math.degrees(v)
    elif e == "stiffness_error":
        f, z = ("f_phi", "zeta_phi") if dof == "pitch" else ("f_h", "zeta_h")
        st[f] *= math.sqrt(1 + v)
        st[z] /= math.sqrt(1 + v)
        st["K_phi" if dof == "pitch" else "K_h"] = None
    elif e == "damping_error":
        st["zeta_phi" if dof == "pitch" else "zeta_h"] *= 1 + v
    elif e == "aero_added_mass":
        t["rig"]["published"]["aero"]["s_M" if dof == "pitch" else "s_L"] += v
    elif e == "aero_lag_state":
        t["run"]["aero_model"] = "unsteady"
        ae = t["rig"]["published"]["aero"]
        lam = st["l"] / t["run"]["airspeed"] / v
        ae.update({"lambda_L": lam, "lambda_M": lam, "delta_L": 0.0, "delta_M": 0.0, "s_L": 0.0, "s_M": 0.0})
    elif e == "sensor_delay":
        t["sensors"][dof.split(":", 1)[1]]["delay"] = v  # type: ignore[union-attr]  # "sensor:<channel>"
    elif e == "sensor_gain":
        t["sensors"][dof.split(":", 1)[1]]["gain"] = 1.0 + v  # type: ignore[union-attr]  # "sensor:<channel>"
    elif e in ("gust_harmonic", "turbulence", "out_of_library", None):
        pass
    else:
        raise ValueError(f"suite: no generator for effect {e!r}")
    if e == "aero_lag_state":
        dt = 1.0 / t["run"]["sample_rate"]
        t["plant"]["substeps"] = max(t["plant"]["substeps"], int(math.ceil(2 * dt / v)))
    for eff, eq, val in case.opts.get("also", ()):
        # further effects of a compound case (:mod:`.suite_compound`), applied the same way
        if eff in GUST_BORNE:
            raise ValueError(f"suite: {eff} enters through the gust; only a case's first effect can")
        t = _truth_config(Case(case.name, case.run, eff, eq, float(val)), t)
    return t


#: effects made in the gust the model sees (:func:`_gusts`), not in the rig configuration
GUST_BORNE = ("gust_harmonic", "turbulence", "out_of_library")


def _gusts(case: Case, cfg: dict, n: int, dt: float):
    """(at the probe, at the model): gust angle and rate; they differ by the unmeasured part."""
    seed = cfg["run"]["seed"]
    probe = GustGenerator(cfg["gust"], dt, seed).block(n)
    ag_p, agd_p = probe["alpha_g"], probe["alpha_g_dot"]
    ag_m, agd_m = ag_p.copy(), agd_p.copy()
    if case.effect == "gust_harmonic":
        g = copy.deepcopy(cfg["gust"])
        g["harmonic2_ratio"] += case.value
        model = GustGenerator(g, dt, seed).block(n)
        ag_m, agd_m = model["alpha_g"], model["alpha_g_dot"]
    elif case.effect == "turbulence":
        tau = case.opts.get("tau", 0.01)
        std = wake_std(case.value, tau, dt, case.opts.get("f_ref", 5.0))
        x, xd = SmoothNoise(std, tau, dt, rng_for(seed, "suite.wake")).block(n)
        ag_m, agd_m = ag_m + x, agd_m + xd
    elif case.effect == "out_of_library":
        fv, amp = case.opts["frequency"], case.value
        t = np.arange(n) * dt
        ag_m = ag_m + amp * np.sin(2 * math.pi * fv * t)
        agd_m = agd_m + amp * 2 * math.pi * fv * np.cos(2 * math.pi * fv * t)
    return (ag_p, agd_p), (ag_m, agd_m)


def smooth_noise_psd(std: float, tau: float, dt: float, f: float) -> float:
    """One-sided PSD (unit^2/Hz) at ``f`` of :class:`store_rig.model.noise.SmoothNoise` (two equal
    discrete first-order lags driven by white noise)."""
    a = math.exp(-dt / tau)
    b1 = std * math.sqrt(2.0) * math.sqrt(1 - a * a)
    z = np.exp(-2j * math.pi * f * dt)
    h = b1 * (1 - a) / (1 - a * z) ** 2
    return float(2 * dt * abs(h) ** 2)


def realized_psd(x: np.ndarray, dt: float, f_lo: float, f_hi: float) -> float:
    """Mean one-sided periodogram (Hann window) of ``x`` over [f_lo, f_hi] Hz, unit^2/Hz."""
    n = len(x)
    w = np.hanning(n)
    X = np.fft.rfft((x - np.mean(x)) * w)
    f = np.fft.rfftfreq(n, dt)
    p = np.abs(X) ** 2 * 2 * dt / np.sum(w ** 2)
    sel = (f >= f_lo) & (f <= f_hi)
    return float(np.mean(p[sel]))


def wake_std(psd: float, tau: float, dt: float, f_ref: float) -> float:
    """SmoothNoise std whose PSD at ``f_ref`` is ``psd``."""
    return math.sqrt(psd / smooth_noise_psd(1.0, tau, dt, f_ref))


@njit(cache=True)
def _rhs_sampled(t: float, x: NDArray[np.float64], ag: NDArray[np.float64], agd: NDArray[np.float64],
                 u: NDArray[np.float64], dt: float, p: NDArray[np.float64]) -> NDArray[np.float64]:
    """derivs() with the gust and airspeed interpolated between samples (cubic Hermite in
    alpha_G, linear in u), as the plant's own integrator interpolates them."""
    k = int(t / dt)
    if k > ag.shape[0] - 2:
        k = ag.shape[0] - 2
    if k < 0:
        k = 0
    s = (t - k * dt) / dt
    a, ad = PL._hermite(ag[k], agd[k], ag[k + 1], agd[k + 1], s, dt)
    uu = u[k] + (u[k + 1] - u[k]) * s
    xd = np.empty(PL.N_STATE)
    aux = np.empty(6)
    PL.derivs(x, a, ad, uu, p, xd, aux)
    return xd


def integrate_dop853(rp: RigParams, ag: npt.ArrayLike, agd: npt.ArrayLike, u: npt.ArrayLike, dt: float,
                     x0: npt.ArrayLike, rtol: float = 1e-10) -> np.ndarray:
    """Plant rows (OUTPUT_FIELDS) by the adaptive 8th-order Dormand-Prince method (Hairer's
    DOP853 through scipy.integrate.ode) on :func:`store_rig.model.plant.derivs`, stopped at every
    sample time.  Only the integration scheme differs from the plant's RK4."""
    from scipy.integrate import ode

    ag = np.ascontiguousarray(ag, dtype=float)
    agd = np.ascontiguousarray(agd, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    p = rp.vector()
    n = len(ag)
    solver = ode(lambda t, x: _rhs_sampled(t, x, ag, agd, u, dt, p))
    solver.set_integrator("dop853", rtol=rtol, atol=1e-13, nsteps=10 ** 7, max_step=dt)
    solver.set_initial_value(np.array(x0, dtype=float), 0.0)
    rows = np.empty((n, PL.N_OUT))
    xd = np.empty(PL.N_STATE)
    aux = np.empty(6)
    x = np.array(x0, dtype=float)
    PL._output_row(x, ag[0], agd[0], u[0], p, rows[0], xd, aux)
    for k in range(1, n):
        x = solver.integrate(k * dt)
        if not solver.successful():
            raise RuntimeError(f"DOP853 failed at t = {k * dt:.4f} s")
        PL._output_row(np.array(x), ag[k], agd[k], u[k], p, rows[k], xd, aux)
    return rows


def _plant_rows(cfg: dict, ag: NDArray[np.float64], agd: NDArray[np.float64], u: NDArray[np.float64], dt: float,
                integrator: str) -> tuple[np.ndarray, RigParams]:
    """Plant rows of the run from its start (equilibrium + run.initial_perturbation)."""
    rp = rig_params(cfg)
    x_eq = PL.static_equilibrium(rp, cfg["run"]["airspeed"])
    rp = rp.with_(phi_stop_center=float(x_eq[PL.X_PHI]))
    x0 = initial_state(cfg, rp)
    if integrator == "dop853":
        return integrate_dop853(rp, ag, agd, u, dt, x0), rp
    return PL.simulate(rp, ag, agd, u, dt, cfg["plant"]["substeps"], x0), rp


def _sensors(cfg: dict, rows: np.ndarray, ag_probe: np.ndarray, u: np.ndarray, dt: float, rp: RigParams,
             noiseless: bool = False) -> dict:
    sc = copy.deepcopy(cfg["sensors"])
    if noiseless:
        for c in sc.values():
            c["noise_std"] = 0.0
            c["quantization"] = 0.0
    bank = SensorBank(sc, dt, cfg["run"]["seed"], rp.probe_gain, rp.rho, channels=list(CHANNELS))
    block = {name: rows[:, i] for i, name in enumerate(PL.OUTPUT_FIELDS)}
    block["alpha_g"] = ag_probe
    block["airspeed"] = u
    return bank.process(block)


def generate(case: Case, workdir: str) -> Generated:
    """Make the recording of ``case``; the nominal model YAML goes to ``workdir``."""
    nominal_doc = model_yaml(case.run, case.opts.get("duration"),
                             "quasi_steady" if case.effect == "aero_lag_state" else "unsteady", case.seed,
                             case.opts.get("gust", "diagnostic"))
    model_path = os.path.join(workdir, f"{blind_name(case)}.model.yaml")
    nominal = load_yaml_config(nominal_doc, model_path)
    dt = 1.0 / nominal["run"]["sample_rate"]
    n = int(round(nominal["run"]["duration"] / dt))
    u = AirspeedSchedule(nominal["run"]["airspeed"], dt, nominal["run"]["airspeed_schedule"]).block(n)
    (ag_p, agd_p), (ag_m, agd_m) = _gusts(case, nominal, n, dt)
    # the same run without the effect (for the concealment figures, and the stop angle)
    clean_rows, rp0 = _plant_rows(nominal, ag_p, agd_p, u, dt, "rk4")
    if case.effect == "amplitude_stops" and case.value == 0.0:
        # just below the largest excursion of the run: touched in a few cycles only
        peak = float(np.max(np.abs(clean_rows[:, 3] - rp0.phi_stop_center)))
        case = Case(case.name, case.run, case.effect, case.equation, case.opts["stop_share"] * peak,
                    case.integrator, case.seed, case.options)
    truth = _truth_config(case, nominal)
    rows, rp = _plant_rows(truth, ag_m, agd_m, u, dt, case.integrator)
    meas = _sensors(truth, rows, ag_p, u, dt, rp)
    s_eff = _sensors(truth, rows, ag_p, u, dt, rp, noiseless=True)
    s_nom = _sensors(nominal, clean_rows, ag_p, u, dt, rp0, noiseless=True)
    conceal = {}
    for c in ("rvdt_plunge", "rvdt_pitch", "accel_plunge", "accel_pitch"):
        d = s_eff[c] - s_nom[c]
        ns = nominal["sensors"][c]["noise_std"]
        sig = float(np.std(s_nom[c]))
        if sig < 10 * ns and float(np.std(d)) < 1e-3 * ns:
            continue            # a locked DOF's channel: noise only
        rng = float(np.ptp(s_nom[c])) or 1.0
        conceal[c] = {"contribution_rms": float(np.std(d)), "noise_std": ns, "signal_rms": sig,
                      "ratio": float(np.std(d)) / ns if ns > 0 else math.inf,
                      "peak_share": float(np.max(np.abs(d))) / rng}
    cond = {"airspeed": float(truth["run"]["airspeed"]), "theta0": math.radians(truth["run"]["theta0_deg"]),
            "dof_mode": truth["run"]["dof_mode"]}
    noise = {c: truth["sensors"][c]["noise_std"] for c in CHANNELS}
    rec = Recording(dt, meas, cond, noise, source=f"suite recording {blind_name(case)}")
    tr = {"effect": case.effect or "none", "equation": case.equation, "parameter": case.primary,
          "value": case.value, "integrator": case.integrator}
    if case.effect == "turbulence":
        # a variance: what one finite record holds is the realized PSD of the wake, which
        # scatters about the ensemble value (tens of % near a lightly damped mode); the
        # truth is that realized value over the structural band, the ensemble one is kept
        f_ref = case.opts.get("f_ref", 5.0)
        tr["f_ref"] = f_ref
        tr["value_ensemble"] = case.value
        tr["value"] = realized_psd(ag_m - ag_p, dt, 0.6 * f_ref, 1.6 * f_ref)
    return Generated(case, rec, nominal, nominal_doc, tr, conceal, model_path)


# -- the suites ------------------------------------------------------------------------------------

def _c(name: str, run: str, effect: str | None, equation: str | None, value: float, integrator: str = "rk4",
       seed: int = 11, **opts) -> Case:
    return Case(name, run, effect, equation, float(value), integrator, seed, tuple(sorted(opts.items())))


FULL = [
    # plunge only (identification-lift conditions)
    _c("plunge_control", "plunge", None, None, 0.0, "dop853", 21),
    _c("plunge_friction", "plunge", "plunge_coulomb_friction", "plunge", 0.8e-4, "dop853", 22),
    _c("plunge_cubic", "plunge", "plunge_cubic_stiffness", "plunge", 0.85e6, "rk4", 23),
    _c("plunge_damping", "plunge", "damping_error", "plunge", 0.008, "rk4", 24),
    _c("plunge_stiffness", "plunge", "stiffness_error", "plunge", 1.7e-4, "dop853", 25),
    _c("plunge_added_mass", "plunge", "aero_added_mass", "plunge", 0.05, "rk4", 26),
    _c("plunge_gust_harmonic", "plunge", "gust_harmonic", "gust", 0.03, "dop853", 27),
    _c("plunge_turbulence", "plunge", "turbulence", "gust", 1.0e-8, "rk4", 28, f_ref=4.34, duration=48.0),
    _c("plunge_accel_gain", "plunge", "sensor_gain", "sensor:accel_plunge", 0.015, "rk4", 29),
    _c("plunge_aero_lag", "plunge", "aero_lag_state", "plunge", 2.0e-4, "dop853", 30),
    _c("plunge_vibration", "plunge", "out_of_library", "plunge", 3.0e-3, "rk4", 31, frequency=2.9),
    # pitch only (identification-moment conditions)
    _c("pitch_control", "pitch", None, None, 0.0, "rk4", 41),
    _c("pitch_friction", "pitch", "pitch_coulomb_friction", "pitch", 1.5e-4, "dop853", 42),
    _c("pitch_freeplay", "pitch", "pitch_freeplay", "pitch", 1.2e-5, "dop853", 43),
    _c("pitch_cubic", "pitch", "pitch_cubic_stiffness", "pitch", 250.0, "rk4", 44),
    _c("pitch_quadratic_damping", "pitch", "pitch_quadratic_damping", "pitch", 2.5e-3, "dop853", 45),
    _c("pitch_stops", "pitch", "amplitude_stops", "pitch", 0.0, "dop853", 46, stop_share=0.997),
    _c("pitch_accel_delay", "pitch", "sensor_delay", "sensor:accel_pitch", 1.25e-3, "rk4", 47),
    _c("pitch_rvdt_gain", "pitch", "sensor_gain", "sensor:rvdt_pitch", 0.03, "dop853", 48),
    _c("pitch_added_mass", "pitch", "aero_added_mass", "pitch", 0.2, "rk4", 49),
    _c("pitch_stiffness", "pitch", "stiffness_error", "pitch", 2.0e-3, "rk4", 50),
    _c("pitch_damping", "pitch", "damping_error", "pitch", 0.04, "dop853", 51),
    _c("pitch_gust_harmonic", "pitch", "gust_harmonic", "gust", 0.04, "rk4", 52),
    _c("pitch_turbulence", "pitch", "turbulence", "gust", 1.5e-7, "dop853", 53, f_ref=6.13, duration=48.0),
    # coupled (flutter configuration, 20 m/s, theta0 = 0)
    _c("coupled_control", "coupled", None, None, 0.0, "dop853", 61),
    _c("coupled_pitch_friction", "coupled", "pitch_coulomb_friction", "pitch", 6.0e-5, "rk4", 62),
    # plunge friction in the coupled run: at any size below the noise RMS it is under the
    # recording's detection limit (1.8e-5 N, contribution 1.1-1.2 x noise RMS: the probe noise
    # the lightly damped 1.5 Hz plunge mode amplifies), so here it is put in at twice the
    # limit, still invisible in an overlay (0.2 % of the motion); the concealed size is
    # BELOW_LIMIT's case
    _c("coupled_plunge_friction", "coupled", "plunge_coulomb_friction", "plunge", 3.7e-5, "dop853", 63),
    _c("coupled_pitch_cubic", "coupled", "pitch_cubic_stiffness", "pitch", 30.0, "dop853", 64),
    _c("coupled_rvdt_gain", "coupled", "sensor_gain", "sensor:rvdt_pitch", 0.02, "rk4", 65),
    _c("coupled_damping", "coupled", "damping_error", "pitch", 0.08, "rk4", 66),
]

#: concealed below the noise RMS and below the recording's detection limit (:mod:`.detect`):
#: found less than half the time; otherwise the answer is ``none`` with the limit it reports
#: above the true size (reported beside the suite, not scored)
BELOW_LIMIT = [
    _c("coupled_plunge_friction_below_limit", "coupled", "plunge_coulomb_friction", "plunge", 1.5e-5, "dop853", 63),
]


def case(name: str) -> Case:
    for c in FULL + BELOW_LIMIT:
        if c.name == name:
            return c
    raise KeyError(name)


# -- scoring ---------------------------------------------------------------------------------------

def score(gen: Generated, diag: Diagnosis) -> dict:
    """Did the diagnosis name the right effect first, estimate its parameter within 25 %,
    say ``none`` on a control and ``unexplained`` outside the library?"""
    t = gen.truth
    first = diag.findings[0] if diag.findings else None
    named = first.effect.name if first else ("none" if diag.status == "none" else "unexplained")
    eq = first.equation if first else None
    out = {"case": gen.case.name, "run": gen.case.run, "integrator": gen.case.integrator,
           "truth": t["effect"], "truth_equation": t["equation"], "named": named, "equation": eq,
           "status": diag.status, "verdict": diag.verdict, "concealment": gen.concealment}
    if t["effect"] == "none":
        out["correct"] = diag.status == "none"
    elif t["effect"] == "out_of_library":
        out["correct"] = diag.status == "unexplained"
    else:
        right = named == t["effect"] and (t["equation"] in (None, eq) or t["effect"] == "aero_lag_state")
        out["correct_name"] = bool(right)
        est = None
        if first is not None and t["parameter"] in first.parameters:
            v, e, _ = first.parameters[t["parameter"]]
            est = (v, e)
        out["estimate"] = est
        out["true_value"] = t["value"]
        if est is not None and right:
            out["relative_error"] = abs(est[0] - t["value"]) / abs(t["value"])
        else:
            out["relative_error"] = None
        out["correct"] = bool(right and out["relative_error"] is not None and out["relative_error"] <= 0.25)
    out["concealed"] = all(c["ratio"] < 1.0 for c in gen.concealment.values()) if gen.concealment else True
    return out


def run_case(c: Case, workdir: str, progress: bool = False) -> tuple[Generated, object, dict]:
    """Generate, diagnose (reading only the recording and the nominal model), score."""
    from .diagnose import diagnose

    gen = generate(c, workdir)
    cfg = load_run(gen.model_path)
    d = diagnose(gen.recording, cfg, progress=progress)
    return gen, d, score(gen, d)


def write_case(c: Case, folder: str) -> tuple[str, str, Generated]:
    """Generate a case and write it as ``<folder>/<name>`` (bag: sensor streams and run
    conditions only) and ``<folder>/<name>.model.yaml`` (the nominal model).  The truth is
    returned, not written beside the bag."""
    from .bagio import write_recording

    os.makedirs(folder, exist_ok=True)
    gen = generate(c, folder)
    bag = os.path.join(folder, blind_name(c))
    write_recording(bag, gen.recording, run_name=f"suite:{c.run}", overwrite=True)
    return bag, gen.model_path, gen


def variant(c: Case, seed: int | None = None, **opts) -> Case:
    """The same case with another seed and/or generation options (e.g. gust="identification")."""
    o = dict(c.options)
    o.update(opts)
    suffix = "" if seed is None else f"_s{seed}"
    suffix += "".join(f"_{k}-{v}" for k, v in sorted(opts.items()))
    return Case(c.name + suffix, c.run, c.effect, c.equation, c.value, c.integrator,
                c.seed if seed is None else seed, tuple(sorted(o.items())))
