"""Detection limits: the smallest size of each library term a recording can reveal.

A ``none`` verdict says the residual is consistent with noise; it does not say that a term
is absent, only that it is smaller than what this recording and this test can see.  This
module puts a number on "smaller": for every term not already in the model, the parameter
size at which the term's *expected* gains reach the significance rule of :mod:`.rank`
(positive BIC gain on the fit part, held-out chi^2 drop above
:data:`~.rank.HELD_THRESHOLD`).  At that size a term is found about half the time; twice
that size it is found almost always (``bench/bench_mismatch.py`` checks both).

For a deterministic term with parameter theta entering the prediction y(theta), near
theta = 0 the whitened, nuisance-projected prediction change on a segment is
theta * dz/dtheta, so the expected chi^2 drops are (Gaussian linear model, least squares)

    E[d_fit]  = theta^2 I_fit + k                  (k fitted parameters also fit noise)
    E[d_held] = theta^2 I_held - tr(I_held I_fit^-1)   (the fit's estimation error costs)

with the Fisher informations I = |dz/dtheta|^2 (1/unit^2) of the fit and held-out parts,
from one finite-difference prediction per term.  The limit is the smallest |theta| with
E[d_fit] - k ln N > 0 and E[d_held] > HELD_THRESHOLD.  Terms with two parameters
(the 2-omega gust: cosine and sine parts) are judged on their amplitude at a random phase
(information tr(I) / 2).  For the stochastic ``turbulence`` term the same rule is solved on
the expected likelihood gain of an unmeasured-gust PSD S_w,
2 sum_k [S_w beta_k - ln(1 + S_w beta_k)] (:mod:`.rank`, beta_k the whitened gust-direction
power per bin).  Amplitude stops act only where the motion reaches them: their entry is the
largest measured pitch amplitude, beyond which a stop cannot show.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Collection

import numpy as np
from scipy import optimize

from . import effects as E
from . import rank as RK
from .fit import FitResult, Problem

#: finite-difference step of each parameter, in units of the parameter's scale
STEP = 0.1


@dataclass(frozen=True)
class Limit:
    """Detection limit of one term on one recording."""

    key: str                 # effect key, e.g. "plunge_coulomb_friction@plunge"
    effect: str
    equation: str
    parameter: str
    value: float             # smallest |parameter| found significant about half the time
    unit: str
    info_fit: float          # Fisher information on the fit part, 1/unit^2
    info_held: float         # on the held-out part
    kind: str = "detection"  # "detection", or "reach" (stops: the largest measured amplitude)

    @property
    def meaning(self) -> str:
        if self.kind == "reach":
            return "stops farther out than this do not act in the recording"
        return "smallest size found significant about half the time (expected gains at the threshold)"


def _solve_limit(info_fit: float, info_held: float, k: int, n_fit: int) -> float:
    """Smallest |theta| meeting both expected-gain conditions (module docstring)."""
    if not (info_fit > 0 and info_held > 0):
        return math.inf
    t_bic = math.sqrt(max(k * (math.log(n_fit) - 1.0), 0.0) / info_fit)
    t_held = math.sqrt((RK.HELD_THRESHOLD + k * info_held / info_fit) / info_held)
    return max(t_bic, t_held)


def _sensitivity(problem: Problem, base: FitResult, e: E.Effect) -> tuple[float, float]:
    """(I_fit, I_held) of the term's amplitude about zero on top of ``base``, 1/unit^2."""
    k = len(e.params)
    fit_info, held_info = [], []
    for j in range(k):
        v = np.zeros(k)
        v[j] = STEP * e.params[j].scale
        spec = e.apply(base.spec, v)
        pred = problem.predict(spec)
        ef = problem.evaluate(spec, "fit", pred=pred)
        eh = problem.evaluate(spec, "held", beta=base.fit.beta, pred=pred)
        fit_info.append(float(np.sum((ef.z - base.fit.z) ** 2)) / v[j] ** 2)
        held_info.append(float(np.sum((eh.z - base.held.z) ** 2)) / v[j] ** 2)
    return float(np.mean(fit_info)), float(np.mean(held_info))


def _expected_gain(s: float, beta: np.ndarray) -> float:
    """2 dlogL of :func:`.rank._gain` at S_w = s when the data hold that PSD: the expected
    gamma_k is beta_k + s beta_k^2, which gives 2 sum_k [s beta_k - ln(1 + s beta_k)]."""
    return 2.0 * RK._gain(s, beta, beta + s * beta ** 2)


def _turbulence_limit(problem: Problem, base: FitResult, n_fit: int) -> Limit:
    eff = next(e for e in E.LIBRARY if e.name == "turbulence")
    b_fit, _ = RK._turbulence_stats(problem, "fit", base.fit)
    b_held, _ = RK._turbulence_stats(problem, "held", base.held)
    scale = 1.0 / max(float(np.median(b_fit)), 1e-300)

    def first(cond: Callable[[float], float]) -> float:
        lo, hi = math.log(scale * 1e-8), math.log(scale * 1e8)
        if cond(math.exp(hi)) <= 0:
            return math.inf
        if cond(math.exp(lo)) > 0:
            return math.exp(lo)
        return math.exp(optimize.brentq(lambda ls: cond(math.exp(ls)), lo, hi, xtol=1e-6))

    s_bic = first(lambda s: _expected_gain(s, b_fit) + 1.0 - math.log(n_fit))
    s_held = first(lambda s: _expected_gain(s, b_held) - RK.psd_fisher(s, b_held) / max(RK.psd_fisher(s, b_fit), 1e-300)
                   - RK.HELD_THRESHOLD)
    p = eff.params[0]
    return Limit(eff.key, eff.name, eff.equation, p.name, max(s_bic, s_held), p.unit,
                 RK.psd_fisher(0.0, b_fit), RK.psd_fisher(0.0, b_held))


def detection_limits(problem: Problem, base: FitResult, exclude: Collection[str] = ()) -> list[Limit]:
    """Detection limit of every applicable library term not in ``exclude`` (keys), on top
    of the model ``base`` (the nominal model, or the model with the terms already found)."""
    n_fit = problem.segments["fit"].whitener.dof
    out = []
    for e in E.candidates(problem.spec0):
        if e.key in exclude:
            continue
        if e.stochastic:
            if problem.s_w == 0.0:
                out.append(_turbulence_limit(problem, base, n_fit))
            continue
        if e.name == "amplitude_stops":
            p = e.params[0]
            out.append(Limit(e.key, e.name, e.equation, p.name, float(problem.context.phi_amp), p.unit,
                             math.nan, math.nan, kind="reach"))
            continue
        i_fit, i_held = _sensitivity(problem, base, e)
        k = len(e.params)
        name, unit = (e.params[0].name, e.params[0].unit) if k == 1 else ("ratio", "1")
        out.append(Limit(e.key, e.name, e.equation, name, _solve_limit(i_fit, i_held, k, n_fit), unit,
                         i_fit, i_held))
    return out


#: the terms the ten-second summary of a ``none`` verdict quotes, in this order
SUMMARY_TERMS = ("pitch_coulomb_friction", "plunge_coulomb_friction", "pitch_freeplay",
                 "damping_error", "pitch_cubic_stiffness", "plunge_cubic_stiffness")


def summary_line(limits: list[Limit], fmt: Callable[[float, str], str]) -> str:
    """'plunge_coulomb_friction 1.8e-05 N, ...' for the terms of :data:`SUMMARY_TERMS`."""
    order = {n: i for i, n in enumerate(SUMMARY_TERMS)}
    pick = sorted((l for l in limits if l.effect in order and l.kind == "detection" and math.isfinite(l.value)),
                  key=lambda l: (order[l.effect], l.equation))
    names = [l.effect if l.effect.startswith(("pitch_", "plunge_")) else f"{l.effect} ({l.equation})"
             for l in pick]
    return ", ".join(f"{n} {fmt(l.value, l.unit)}" for n, l in zip(names, pick))
