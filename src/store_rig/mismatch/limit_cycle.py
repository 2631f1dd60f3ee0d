"""Self-excited records (a limit cycle above the flutter speed): the parameter uncertainty the
per-bin noise model cannot give there.

The residual covariance of :mod:`.spectra` is that of a stationary response of the model's
linearisation about its equilibrium to the probe noise.  In a limit cycle the motion is far
from that equilibrium, which the model itself finds unstable.  Linearising about the limit
cycle instead gives a periodic Jacobian (Floquet) with a neutral multiplier along the orbit:
the probe noise the model is driven with diffuses the oscillation's phase, a random walk whose
variance grows with time, so the residual of a right model is not stationary and no per-bin
covariance describes it (on the reduced suite's 8 s theta0 = 12.5 deg record the right model
leaves chi^2/dof = 6.9 on the fit part and 15.4 on the held-out part).  The tool therefore keeps the
equilibrium linearisation's covariance as a fixed weighting of the residual (the estimates stay
the weighted least-squares ones) and measures the uncertainty by Monte Carlo: the chosen terms
are re-fitted with the model driven by the measured gust plus synthetic probe noise of the
recording's level (:meth:`.fit.Problem._synthetic_noise_drives`), and the scatter of those
estimates is added to the Fisher covariance.
"""
from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np

from . import model as M
from .fit import FinalModel, Problem

#: synthetic probe-noise draws of the scatter (its standard error is ~ 1/sqrt(2 DRAWS) relative)
DRAWS = 8


def self_excited(spec: M.ModelSpec, u: float) -> bool:
    """True when the model's equilibrium at airspeed ``u`` (m/s) is unstable (above its
    flutter speed): the motion the model describes there is self-excited."""
    try:
        lin = M.linearisation(spec, u)
    except (RuntimeError, ZeroDivisionError, np.linalg.LinAlgError):
        return False
    return bool(np.max(np.linalg.eigvals(lin.A).real) > 0.0)


def probe_noise_scatter(problem: Problem, result, draws: int = DRAWS) -> np.ndarray:
    """Covariance (value units) of the estimates of ``result.effects`` over re-fits with the
    model driven by the measured gust plus a synthetic probe-noise draw: to first order the
    spread the recording's own probe noise gives the estimate."""
    est = []
    for drv in problem._synthetic_noise_drives(draws):
        pb = copy.copy(problem)
        pb.drive = drv
        est.append(pb.fit(result.effects, starts=[result.values]).values)
    d = np.asarray(est) - np.asarray(result.values)[None, :]
    return d.T @ d / len(d)


def widen(problem: Problem, final: FinalModel | None) -> FinalModel | None:
    """The final model with the probe-noise scatter added to its covariance when the fitted
    model is self-excited at the record's airspeed; otherwise unchanged."""
    if final is None or not final.result.effects:
        return final
    u = float(np.median(problem.drive.u))
    if not self_excited(final.result.spec, u):
        return final
    cov_s = probe_noise_scatter(problem, final.result)
    fisher = np.sqrt(np.clip(np.diag(final.result.cov), 0, None))
    scatter = np.sqrt(np.clip(np.diag(cov_s), 0, None))
    ratio = float(np.nanmax(scatter / np.where(fisher > 0, fisher, math.nan))) if fisher.size else math.nan
    note = (f"{final.note}; limit cycle (the fitted model is unstable at {u:.2f} m/s): standard errors "
            f"include the scatter over {DRAWS} re-fits with synthetic probe noise (up to {ratio:.0f} x the "
            f"Fisher bound)")
    return replace(final, result=replace(final.result, cov=final.result.cov + cov_s), note=note)
