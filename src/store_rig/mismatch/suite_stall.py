"""The dynamic-stall suite: limit-cycle recordings of the flutter configuration (seed 000 Sec. V).

Each :class:`StallCase` is a coupled run of the flutter configuration (``config/rig_flutter.yaml``,
unsteady ONERA aerodynamics with the non-linear part, Eqs. 9-10) at theta0 = 10 or 12.5 deg
above its critical speed, released from a held pitch deflection so that the limit cycle is
reached within the record (from a small perturbation the seed's transient lasts 50-2600 s),
with the coupled run's stepped gust program (:func:`.suite.model_yaml`) and optionally an
airspeed schedule (steps or a ramp) the bag's conditions topic carries.  The tool gets the
bag and a **nominal** model whose stall is wrong:

- ``linear``: the stall removed (k_stall = 0 for lift and moment: linear aerodynamics, Eq. 9
  never excited),
- ``off``: the stall curve moved (alpha_s, k_stall of the lift and/or the moment),

and must name ``lift_stall`` (and possibly ``moment_stall``), estimate the curve, and its
fitted model must reproduce the recorded limit cycle.  The limit cycle is compared two ways
(:func:`lco_table`): on the record itself (the last :data:`LCO_WINDOW` s of pitch: the model
driven by the measured gust from the measured start, against the measurement), and as the
steady gust-free limit cycle of the model (:func:`steady_lco`, :func:`store_rig.stability.response.simulate_point`)
against the rig's own (the "real" configuration, which the tool never sees).

Generators, sensors and integrators are those of :mod:`.suite`; only the nominal rig file
differs from the one that makes the recording.
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from ..model.airspeed import AirspeedSchedule
from ..model.config import load_run
from ..model.params import rig_params
from ..model.sensors import CHANNELS
from ..stability.response import ResponseSettings, measure_window, simulate_point
from . import suite as S
from .recording import Recording

if TYPE_CHECKING:
    from ..model.params import RigParams
    from .diagnose import Diagnosis, Finding

RIG = os.path.join(S.CONFIG_DIR, "rig_flutter.yaml")
#: s of the record's end on which the recorded and predicted limit cycles are measured
LCO_WINDOW = 4.0
#: gust-free steady limit cycle: simulated time, analysed window (s), release (deg)
STEADY_DURATION, STEADY_WINDOW = 120.0, 20.0


@dataclass(frozen=True)
class StallCase:
    """One limit-cycle recording.  ``nominal``: "linear" (stall removed) or "off" (the stall
    curve changed by ``curve``: ((coefficient "L"/"M", alpha_s_deg, k_stall), ...));
    ``schedule``: run.airspeed_schedule entries ((t, target, rate), ...) of the run;
    ``extra``: a second effect of the rig beside the stall, ((extra_physics key, value), ...),
    absent from the nominal too."""

    name: str
    theta0_deg: float
    airspeed: float
    nominal: str = "linear"
    curve: tuple = ()
    release_deg: float = 12.0
    duration: float = 12.0
    schedule: tuple = ()
    integrator: str = "rk4"
    seed: int = 71
    extra: tuple = ()


def _rig_doc(curve: dict) -> dict:
    """The flutter rig file with the stall curves replaced per coefficient (L, M)."""
    with open(RIG) as fh:
        doc = yaml.safe_load(fh)
    for coef, (alpha_s_deg, k) in curve.items():
        st = doc["chosen"]["stall_lift" if coef == "L" else "stall_moment"]
        st["alpha_s_deg"], st["k_stall"] = float(alpha_s_deg), float(k)
    return doc


def _nominal_curve(c: StallCase) -> dict:
    if c.nominal == "linear":
        rp = rig_params(load_run_rig())
        return {"L": (math.degrees(rp.stall_L.alpha_s), 0.0), "M": (math.degrees(rp.stall_M.alpha_s), 0.0)}
    return {coef: (a, k) for coef, a, k in c.curve}


def load_run_rig() -> dict:
    """The flutter rig as a run configuration (for its published and chosen values)."""
    from ..model.config import load_config

    return load_config(RIG)


def _run_doc(c: StallCase, rig_path: str, truth: bool) -> dict:
    doc = S.model_yaml("coupled", c.duration, "unsteady", c.seed)
    doc["rig"] = rig_path
    doc["run"].update({"name": "diagnose_lco", "airspeed": float(c.airspeed), "theta0_deg": float(c.theta0_deg)})
    if truth:
        doc["run"]["initial_perturbation"] = {"phi_deg": float(c.release_deg)}
        doc["run"]["airspeed_schedule"] = [{"t": t, "target": u, "rate": r} for t, u, r in c.schedule]
    return doc


@dataclass
class StallGenerated:
    case: StallCase
    recording: Recording
    model_cfg: dict
    truth_cfg: dict
    model_path: str
    truth: dict               # {"L": (alpha_s rad, k_stall), "M": ...} of the rig and of the nominal


def generate(c: StallCase, workdir: str) -> StallGenerated:
    """Make the recording of ``c``; the nominal model (and its rig file) go to ``workdir``."""
    os.makedirs(workdir, exist_ok=True)
    tag = S.blind_name(S.Case(c.name, "coupled", None, None, 0.0, c.integrator, c.seed))
    rig_path = os.path.join(workdir, f"{tag}.rig.yaml")
    with open(rig_path, "w") as fh:
        yaml.safe_dump(_rig_doc(_nominal_curve(c)), fh, sort_keys=False)
    model_path = os.path.join(workdir, f"{tag}.model.yaml")
    nominal = S.load_yaml_config(_run_doc(c, rig_path, False), model_path)
    with tempfile.TemporaryDirectory() as td:      # the truth is kept, not written beside the bag
        truth = S.load_yaml_config(_run_doc(c, RIG, True), os.path.join(td, "truth.yaml"))
    truth["rig"]["extra_physics"].update(dict(c.extra))
    dt = 1.0 / truth["run"]["sample_rate"]
    n = int(round(truth["run"]["duration"] / dt))
    u = AirspeedSchedule(truth["run"]["airspeed"], dt, truth["run"]["airspeed_schedule"]).block(n)
    (ag_p, agd_p), _ = S._gusts(S.Case(c.name, "coupled", None, None, 0.0), truth, n, dt)
    rows, rp = S._plant_rows(truth, ag_p, agd_p, u, dt, c.integrator)
    meas = S._sensors(truth, rows, ag_p, u, dt, rp)
    cond = {"airspeed": float(u[0]), "theta0": math.radians(c.theta0_deg), "dof_mode": "coupled"}
    noise = {ch: truth["sensors"][ch]["noise_std"] for ch in CHANNELS}
    rec = Recording(dt, meas, cond, noise, source=f"stall suite recording {tag}",
                    airspeed=u if c.schedule else None)
    rp_n = rig_params(nominal)
    tr = {"rig": {"L": (rp.stall_L.alpha_s, rp.stall_L.k_stall), "M": (rp.stall_M.alpha_s, rp.stall_M.k_stall)},
          "nominal": {"L": (rp_n.stall_L.alpha_s, rp_n.stall_L.k_stall), "M": (rp_n.stall_M.alpha_s, rp_n.stall_M.k_stall)}}
    return StallGenerated(c, rec, nominal, truth, model_path, tr)


# -- limit cycles ----------------------------------------------------------------------------------

def cycle_frequency(x: np.ndarray, dt: float) -> float:
    """Hz from the mean period between upward mean crossings (linear interpolation): on a few
    seconds of a limit cycle much finer than the Welch peak of :func:`store_rig.stability.response.measure_window`."""
    y = np.asarray(x, dtype=float) - np.mean(x)
    k = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    if len(k) < 2:
        return math.nan
    t = (k - y[k] / (y[k + 1] - y[k])) * dt
    return float((len(t) - 1) / (t[-1] - t[0]))


def window_lco(phi: np.ndarray, dt: float) -> dict:
    """Pitch limit cycle of the last :data:`LCO_WINDOW` s of ``phi`` (rad): amplitude (half
    peak-to-peak, deg) and frequency (Hz)."""
    w = np.degrees(np.asarray(phi)[-int(round(LCO_WINDOW / dt)):])
    m = measure_window(w, dt)
    return {"amplitude_deg": m["amplitude_peak_deg"], "frequency_hz": cycle_frequency(w, dt)}


def steady_lco(rp: RigParams, u: float, release_deg: float) -> dict:
    """The model's own gust-free limit cycle at airspeed ``u`` (m/s) after a release of
    ``release_deg``: amplitude (half peak-to-peak, deg), frequency (Hz), classification."""
    s = ResponseSettings(duration=STEADY_DURATION, window=STEADY_WINDOW, perturb_phi_deg=release_deg)
    r = simulate_point(rp, u, s)
    m = r.metrics
    return {"amplitude_deg": float(m.get("amplitude_peak_deg", math.nan)) if not r.diverged else math.inf,
            "frequency_hz": cycle_frequency(r.window_phi_deg, s.dt) if not r.diverged else math.nan,
            "classification": r.classification}


def lco_table(gen: StallGenerated, diag: Diagnosis) -> dict:
    """Nominal / fitted / recorded limit cycles, on the record and steady (gust off)."""
    pb = diag.problem
    dt = pb.dt
    out: dict[str, Any] = {"record": {"recorded": window_lco(gen.recording.channels["rvdt_pitch"], dt)}}
    specs = {"nominal": pb.spec0, "fitted": diag.final.result.spec if diag.final else pb.spec0}
    for name, spec in specs.items():
        ef, _ = pb.evaluate_pair(spec)
        out["record"][name] = window_lco(pb.predict(spec)["rvdt_pitch"] + ef.beta[pb.channels.index("rvdt_pitch")], dt)
    u_end = float(pb.drive.u[-1])
    rp_truth = rig_params(gen.truth_cfg)
    out["steady"] = {"airspeed": u_end,
                     "recorded": steady_lco(rp_truth, u_end, gen.case.release_deg),
                     **{name: steady_lco(spec.rp, u_end, gen.case.release_deg) for name, spec in specs.items()}}
    return out


# -- cases and scoring -----------------------------------------------------------------------------

FULL = [
    StallCase("lco10_linear", 10.0, 28.5, "linear", seed=71),
    StallCase("lco12p5_linear", 12.5, 26.6, "linear", seed=72, integrator="dop853"),
    StallCase("lco10_lift_off", 10.0, 28.5, "off", (("L", 9.5, 15.0), ("M", 8.5, 0.25)), seed=73),
    StallCase("lco12p5_ramp_lift_off", 12.5, 26.3, "off", (("L", 8.0, 28.0), ("M", 8.5, 0.25)),
              schedule=((4.0, 27.3, 0.25),), seed=74),
]

#: the reduced suite of ``make test``: short records
REDUCED = [
    StallCase("lco12p5_ramp_short", 12.5, 26.3, "linear", duration=8.0, schedule=((3.0, 27.0, 0.25),), seed=81),
]


def stall_parameters(gen: StallGenerated, finding: Finding) -> dict:
    """Absolute (alpha_s rad, k_stall 1/rad^2) +- stderr of a stall finding: the nominal curve
    plus the estimated changes."""
    coef = "L" if finding.effect.name == "lift_stall" else "M"
    a0, k0 = gen.truth["nominal"][coef]
    dk, ek, _ = finding.parameters["k_stall_change"]
    da, ea, _ = finding.parameters["alpha_s_change"]
    return {"coef": coef, "k_stall": (k0 + dk, ek), "alpha_s": (a0 + da, ea),
            "truth_k_stall": gen.truth["rig"][coef][1], "truth_alpha_s": gen.truth["rig"][coef][0]}


def score(gen: StallGenerated, diag: Diagnosis) -> dict:
    """Named first ``lift_stall`` (the stall the records' limit cycle hangs on; k_M = 0.25 is
    weak), its k_stall within 25 % of the rig's; the limit cycles."""
    first = diag.findings[0] if diag.findings else None
    named = first.effect.name if first else diag.status
    out: dict[str, Any] = {"case": gen.case.name, "named": named, "status": diag.status, "verdict": diag.verdict,
           "findings": [f.effect.key for f in diag.findings], "parameters": []}
    for f in diag.findings:
        if f.effect.name in ("lift_stall", "moment_stall"):
            out["parameters"].append(stall_parameters(gen, f))
    lift = next((p for p in out["parameters"] if p["coef"] == "L"), None)
    out["k_error"] = abs(lift["k_stall"][0] / lift["truth_k_stall"] - 1) if lift else None
    out["correct"] = bool(named == "lift_stall" and out["k_error"] is not None and out["k_error"] <= 0.25)
    return out


def run_case(c: StallCase, workdir: str, progress: bool = False) -> tuple:
    """Generate, diagnose (reading only the recording and the nominal model), score, LCO table."""
    from .diagnose import diagnose

    gen = generate(c, workdir)
    d = diagnose(gen.recording, load_run(gen.model_path), progress=progress)
    sc = score(gen, d)
    sc["lco"] = lco_table(gen, d)
    return gen, d, sc


def write_case(c: StallCase, folder: str) -> tuple[str, str, StallGenerated]:
    """The case as a bag (sensor streams + conditions, airspeed steps/ramps included) and its
    nominal model file in ``folder``."""
    from .bagio import write_recording

    gen = generate(c, folder)
    bag = os.path.join(folder, os.path.basename(gen.model_path).replace(".model.yaml", ""))
    write_recording(bag, gen.recording, run_name="suite:lco", overwrite=True)
    return bag, gen.model_path, gen
