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

**Further terms on a limit cycle (drift calibration).**  The phase drift is one random walk
per record: its residual is correlated over the whole record, a few independent numbers, so a
term that bends the model's phase or amplitude a little absorbs a large part of it (on the
reduced suite's record a plunge-RVDT gain drops the held-out chi^2 by 1.5e6) and the
stationary rule (:func:`.rank.judge`: BIC gain > 0, held-out drop > 16) -- or that rule with
the drops divided by chi^2/dof, which assumes independent samples -- lets it through.  What a
term has to beat is how much chi^2 the drift alone moves: the same re-fits as the scatter
(the chosen terms, the model driven by the measured gust plus a synthetic probe-noise draw)
give the right model's chi^2 on the fit and held-out parts under :data:`DRAWS` other drift
realisations, and their standard deviations (sd_fit, sd_held, :func:`drift_scale`) are the
chi^2 size of one drift realisation.  A further term on top of a self-excited model is
significant when it passes the stationary rule and both its drops exceed :data:`Z_DRIFT` = 4
of those standard deviations (:func:`significant`; 4 as in the held-out rule's 16 = 4^2).
When no further term passes, the excess left is the drift's and the status is *found*
(:mod:`.diagnose`).
"""
from __future__ import annotations

import copy
import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from . import model as M
from . import rank as RK
from .fit import FinalModel, Problem

if TYPE_CHECKING:
    from .fit import FitResult

#: synthetic probe-noise draws of the scatter (its standard error is ~ 1/sqrt(2 DRAWS) relative)
DRAWS = 8
#: standard deviations of the drift's chi^2 a further term's drops must exceed
Z_DRIFT = 4.0


def self_excited(spec: M.ModelSpec, u: float) -> bool:
    """True when the model's equilibrium at airspeed ``u`` (m/s) is unstable (above its
    flutter speed): the motion the model describes there is self-excited."""
    try:
        lin = M.linearisation(spec, u)
    except (RuntimeError, ZeroDivisionError, np.linalg.LinAlgError):
        return False
    return bool(np.max(np.linalg.eigvals(lin.A).real) > 0.0)


def _refits(problem: Problem, result: FitResult, draws: int) -> list:
    """``result``'s terms re-fitted with the model driven by the measured gust plus each of
    ``draws`` synthetic probe-noise draws (:meth:`.fit.Problem._synthetic_noise_drives`)."""
    out = []
    for drv in problem._synthetic_noise_drives(draws):
        pb = copy.copy(problem)
        pb.drive = drv
        out.append(pb.fit(result.effects, starts=[result.values]))
    return out


def drift_scale(problem: Problem, base: FitResult) -> tuple[float, float] | None:
    """(sd_fit, sd_held): standard deviations of the chi^2 of ``base``'s terms re-fitted with
    the model driven by the measured gust plus :data:`DRAWS` synthetic probe-noise draws, when
    ``base`` holds terms and is self-excited at the record's airspeed; else None.  Cached on
    the problem per set of terms."""
    if not base.effects or not self_excited(base.spec, float(np.median(problem.drive.u))):
        return None
    cache = problem.__dict__.setdefault("_drift_scale", {})
    key = tuple(e.key for e in base.effects)
    if key not in cache:
        chi = [(r.fit.chi2, r.held.chi2) for r in _refits(problem, base, DRAWS)]
        sd = np.std(np.asarray(chi), axis=0, ddof=1)
        cache[key] = (float(sd[0]), float(sd[1]))
    return cache[key]


def significant(cand: RK.Candidate, scale: tuple[float, float] | None) -> bool:
    """:func:`.rank.judge`'s rule, and on a limit cycle (``scale`` from :func:`drift_scale`)
    both chi^2 drops above :data:`Z_DRIFT` times the drift's chi^2 scatter."""
    if scale is None or not cand.significant:
        return cand.significant
    return bool(cand.d_fit > Z_DRIFT * scale[0] and cand.d_held > Z_DRIFT * scale[1])


def probe_noise_scatter(problem: Problem, result: FitResult, draws: int = DRAWS) -> np.ndarray:
    """Covariance (value units) of the estimates of ``result.effects`` over re-fits with the
    model driven by the measured gust plus a synthetic probe-noise draw: to first order the
    spread the recording's own probe noise gives the estimate."""
    est = [r.values for r in _refits(problem, result, draws)]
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
