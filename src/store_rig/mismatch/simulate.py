"""Step 1: the nominal model driven by the measured gust, started from the measured state,
aligned with the recording.

- The run conditions the recording carries (airspeed, theta0, DOF mode, sample rate) must
  agree with the model configuration; a locked DOF must show no motion beyond its noise.
  Any disagreement is an error naming both values (nothing is guessed).
- The gust comes from the probe (:func:`.model.make_drive`); the airspeed from the model's
  conditions, or the recording's own airspeed series when it changes during the run (then
  the run's initial airspeed is the one checked against the model).
- A run let go from a held deflection (:func:`.model.measured_release`) starts every model
  from the measured displacement instead of its equilibrium.
- Alignment: offsets of every channel and the small correction of the initial state
  (equilibrium + measured perturbation) are fitted as nuisance with every model
  (:class:`.fit.Problem`).  A time shift between the probe and the structural channels is
  estimated by cross-correlating the measured and simulated displacements; a shift larger
  than :data:`LAG_LIMIT` is a time-base error and is removed (the probe record is moved),
  a smaller one is left to the library (``sensor_delay``, ``aero_lag_state``), since
  millisecond lags are physical.  The shift is only read off when the nominal simulation
  follows the measured motion (peak correlation at least :data:`LAG_MIN_CORRELATION`): in a
  limit cycle the motion is self-excited, not the gust's response, and the correlation of
  two different oscillations says nothing about the time base.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import UserError
from . import model as M
from . import signals
from .fit import FitResult, Problem
from .recording import DOF_CHANNELS, LOCKED_CHANNELS, PROBE, Recording

LAG_LIMIT = 0.010          # s
#: mean correlation (over the displacement channels) of measured and nominal motion below
#: which no time shift is estimated (the suite's records: 0.997-1.000; a limit cycle against
#: a linear nominal: far lower)
LAG_MIN_CORRELATION = 0.9
MIN_DURATION = 4.0         # s: the fit / held-out split needs a few structural periods
AIRSPEED_TOL = 0.02        # relative
THETA0_TOL = math.radians(0.1)


class ConditionMismatch(UserError):
    """The recording and the model configuration describe different runs."""


def check_conditions(rec: Recording, cfg: dict, source: str = "model") -> None:
    """Raise :class:`ConditionMismatch` when the recording contradicts the configuration."""
    run = cfg["run"]
    where = rec.source
    dt_cfg = 1.0 / run["sample_rate"]
    if abs(rec.dt / dt_cfg - 1) > 1e-3:
        raise ConditionMismatch(f"{where}: sample period {rec.dt:.6g} s, but the model's run.sample_rate "
                                f"= {run['sample_rate']:g} Hz ({dt_cfg:.6g} s)")
    c = rec.conditions
    if c.get("dof_mode") not in (None, "") and c["dof_mode"] != run["dof_mode"]:
        raise ConditionMismatch(f"{where}: recorded in dof_mode {c['dof_mode']}, but the model's "
                                f"run.dof_mode is {run['dof_mode']}")
    if c.get("airspeed") is not None or rec.airspeed is not None:
        ua = float(rec.airspeed[0]) if rec.airspeed is not None else float(c["airspeed"])
        um = float(run["airspeed"])
        if abs(ua - um) > AIRSPEED_TOL * max(um, 1.0):
            raise ConditionMismatch(f"{where}: recorded at airspeed {ua:g} m/s, but the model's run.airspeed "
                                    f"is {um:g} m/s (tolerance {AIRSPEED_TOL:.0%})")
    if c.get("theta0") is not None:
        ta, tm = float(c["theta0"]), math.radians(run["theta0_deg"])
        if abs(ta - tm) > THETA0_TOL:
            raise ConditionMismatch(f"{where}: recorded at theta0 {math.degrees(ta):.3g} deg, but the model's "
                                    f"run.theta0_deg is {run['theta0_deg']:g} deg")
    if rec.duration < MIN_DURATION:
        raise ConditionMismatch(f"{where}: {rec.duration:.2f} s recorded; diagnosis needs at least "
                                f"{MIN_DURATION:g} s (fit on one part, judge on another)")
    rec.require((PROBE,) + tuple(c for c in DOF_CHANNELS[run["dof_mode"]] if c.startswith("rvdt")))
    for ch in LOCKED_CHANNELS[run["dof_mode"]]:
        if ch not in rec.channels:
            continue
        y = rec.channels[ch]
        noise = signals.white_noise_std(y, rec.dt)
        lf = signals.lowpass_zero_phase(y - np.mean(y), rec.dt, 30.0)
        expected = noise * math.sqrt(2 * 30.0 * rec.dt)
        if np.std(lf) > 6 * max(expected, 1e-30) and np.std(lf) > 3 * noise:
            raise ConditionMismatch(
                f"{where}: channel {ch} moves (low-frequency rms {np.std(lf):.3g}, noise {noise:.3g}), "
                f"but the model locks that DOF (run.dof_mode = {run['dof_mode']})")


@dataclass
class NominalRun:
    """Result of step 1."""

    problem: Problem
    nominal: FitResult
    alignment: dict


def estimate_lag(problem: Problem, max_lag: float = 0.2) -> tuple[float, float]:
    """Shift (s) of the measured displacements behind the simulated ones (cross-correlation,
    parabolic peak interpolation, displacement channels weighted by their SNR) and the peak's
    mean correlation coefficient over those channels."""
    pred = problem.predict(problem.spec0)
    k = int(round(max_lag / problem.dt))
    total, used = None, 0
    for c in problem.channels:
        if not c.startswith("rvdt"):
            continue
        y = problem.y[c] - np.mean(problem.y[c])
        p = pred[c] - np.mean(pred[c])
        if np.std(p) <= 0:
            continue
        n = len(y)
        fy, fp = np.fft.rfft(y, 2 * n), np.fft.rfft(p, 2 * n)
        xc = np.fft.irfft(fy * np.conj(fp), 2 * n)
        xc = np.concatenate((xc[-k:], xc[:k + 1])) / (np.std(y) * np.std(p) * n)
        total = xc if total is None else total + xc
        used += 1
    if total is None:
        return 0.0, 0.0
    i = int(np.argmax(total))
    off = 0.0
    if 0 < i < len(total) - 1:
        a, b, c = total[i - 1], total[i], total[i + 1]
        den = a - 2 * b + c
        off = 0.5 * (a - c) / den if den != 0 else 0.0
    return float((i - k + off) * problem.dt), float(total[i] / used)


def simulate_nominal(rec: Recording, cfg: dict, fit_share: float | None = None) -> NominalRun:
    """Step 1 for a recording and a validated nominal configuration."""
    check_conditions(rec, cfg)
    spec = M.nominal_spec(cfg)
    u0 = float(rec.airspeed[0]) if rec.airspeed is not None else float(cfg["run"]["airspeed"])
    spec = spec.with_(release=M.measured_release(rec, spec, u0))
    kw: dict[str, Any] = {} if fit_share is None else {"fit_share": fit_share}
    pb = Problem(rec, spec, **kw)
    lag, corr = estimate_lag(pb)
    applied = 0.0
    if abs(lag) > LAG_LIMIT and corr >= LAG_MIN_CORRELATION:
        applied = lag
        pb = Problem(rec, spec, probe_shift=lag, **kw)
    nominal = pb.nominal()
    if not math.isfinite(nominal.fit.chi2 + nominal.held.chi2):
        raise ConditionMismatch(f"{rec.source}: the nominal model diverges on this recording (its simulation "
                                f"driven by the measured gust is not finite); a model that stays bounded "
                                f"is needed to compare with")
    C = len(pb.channels)
    beta = nominal.fit.beta
    offsets = {c: float(beta[i]) for i, c in enumerate(pb.channels)}
    names = {"plunge_only": ("dh0", "dh_dot0"), "pitch_only": ("dphi0", "dphi_dot0"),
             "coupled": ("dh0", "dh_dot0", "dphi0", "dphi_dot0")}[pb.dof_mode]
    x0corr = {nm: float(b) for nm, b in zip(names, beta[C:])}
    alignment = {"lag_estimated_s": lag, "lag_applied_s": applied, "lag_limit_s": LAG_LIMIT,
                 "lag_correlation": corr,
                 "offsets": offsets, "initial_state_correction": x0corr,
                 "noise_std": dict(pb.levels.sigma), "gust_noise_std_rad": pb.levels.sigma_alpha,
                 "declared_noise_std": {c: rec.declared_noise.get(c) for c in pb.channels}}
    return NominalRun(pb, nominal, alignment)
