"""Step 3: rank the candidate terms of :mod:`.effects` by how well each explains the residual.

Every applicable term is added to the current model on its own and its parameters are
estimated on the fit segment (:meth:`.fit.Problem.fit`); the stochastic ``turbulence`` term
is estimated by maximum likelihood on the residual spectrum.  Each gets

- ``d_fit``: drop of the whitened chi^2 (twice the log-likelihood gain) on the fit segment,
- ``d_held``: the same on the held-out segment with the parameters (and nuisance) frozen,

(The residual of every model also holds the probe noise seen through that model, so a term
that makes the model respond less to its gust input lowers chi^2 a little without explaining
anything; :meth:`.fit.Problem.noise_propagation` measures that errors-in-variables bias: the
probe noise as a whole is worth 10-30 in chi^2 on the plunge and pitch records and about 100
on the coupled ones, a term's change of it below 0.3, so it is not corrected for.)
- ``bic``: d_fit - k ln N (Bayesian information criterion gain, k parameters, N data).

A term is **significant** when its BIC gain is positive and its held-out gain exceeds
:data:`HELD_THRESHOLD` (on the benchmark's noise-only recordings no term passed both; the
largest values are in ``docs/mismatch.md``).  A term that does not act in the held-out part at all (amplitude
stops the held-out motion never reaches: its predicted change there is below
:data:`INACTIVE` in chi^2 units) cannot be judged there; it is significant when its BIC gain
exceeds :data:`STRONG_BIC` and the held-out part does not get worse.  Significant terms are ranked by ``d_fit + d_held``.  When nothing is
significant the answer is ``none``: no significant missing physics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Collection

import numpy as np
from scipy import optimize
from tqdm import tqdm

from . import effects as E
from .fit import FitResult, Problem

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from . import model as M
    from .fit import Evaluation

HELD_THRESHOLD = 16.0     # chi^2 drop on the held-out segment
INACTIVE = 4.0            # chi^2 size of a term's effect on the held-out prediction
STRONG_BIC = 50.0
#: odds below which the leader's naming over the runner-up is not decisive
AMBIGUITY_ODDS = 100.0
#: a runner-up within this much of the leader (in d_fit + d_held, a chi^2 difference: likelihood
#: ratio exp(Delta / 2)) makes the naming ambiguous: 2 ln 100 = 9.21 (:mod:`.ambiguity`)
AMBIGUITY = 2.0 * math.log(AMBIGUITY_ODDS)


@dataclass
class Candidate:
    effect: E.Effect
    result: FitResult
    d_fit: float
    d_held: float
    bic: float
    significant: bool
    held_power: float = math.inf

    @property
    def score(self) -> float:
        return self.d_fit + self.d_held

    @property
    def key(self) -> str:
        return self.effect.key


def _turbulence_stats(problem: Problem, name: str, ev: Evaluation):
    seg = problem.segments[name]
    wh = seg.whitener
    sel = structural_band(problem, wh.f)
    c = float(np.sum(seg.window ** 2)) / (2 * problem.dt)
    return wh.turbulence_terms(wh.spectra(ev.resid), sel, c)


def _gain(sw: float, bc: NDArray[np.float64], gc: NDArray[np.float64]) -> float:
    d = 1.0 + sw * bc
    return float(np.sum(sw * gc / d - np.log(d)))


def psd_fisher(sw: float, bc: NDArray[np.float64]) -> float:
    """Fisher information of the unmeasured-gust PSD S_w over the bins (beta_k = ``bc``)."""
    return float(np.sum((bc / (1 + sw * bc)) ** 2))


def _ml_search(bc: NDArray[np.float64], gc: NDArray[np.float64]) -> tuple[float, float]:
    """(S_w maximising :func:`_gain`, its scale 1 / median(beta)): bounded search on log S_w
    over 16 decades about the scale."""
    scale = 1.0 / max(float(np.median(bc)), 1e-300)
    res = optimize.minimize_scalar(lambda ls: -_gain(math.exp(ls) * scale, bc, gc),
                                   bounds=(math.log(1e-8), math.log(1e8)), method="bounded",
                                   options={"xatol": 1e-4})
    return math.exp(res.x) * scale, scale


def _ml_psd(bc: NDArray[np.float64], gc: NDArray[np.float64]) -> tuple[float, float, float]:
    """(S_w, stderr from the Fisher information, log-likelihood gain)."""
    sw, _ = _ml_search(bc, gc)
    g = _gain(sw, bc, gc)
    if g <= 0:
        return 0.0, math.inf, 0.0
    info = psd_fisher(sw, bc)
    return sw, (1.0 / math.sqrt(info) if info > 0 else math.inf), g


def turbulence_psd_all(problem: Problem, spec: M.ModelSpec) -> tuple[float, float]:
    """S_w and its stderr estimated on the whole record (the reported value: a variance
    parameter gives no prediction to hold out, and the estimate needs every modal cycle)."""
    keep = problem.s_w
    problem.set_turbulence(0.0)
    try:
        ev = problem.evaluate(spec, "all")
        sw, err, _ = _ml_psd(*_turbulence_stats(problem, "all", ev))
    finally:
        problem.set_turbulence(keep)
    return sw, err


def _turbulence(problem: Problem, base: FitResult) -> tuple[float, float, float, float, float]:
    """ML estimate of the unmeasured-gust PSD S_w (rad^2/Hz) on the fit segment, over the
    structural band (:func:`structural_band`), where it is taken as flat.

    With S_k = S0_k + s c g_k g_k^H (c = sum(w^2) / (2 dt)), beta_k = g^H S0^-1 g and
    gamma_k = |g^H S0^-1 R|^2, the log-likelihood gain is
    sum_k [s c gamma_k / (1 + s c beta_k) - log(1 + s c beta_k)] (complex Gaussian bins; over
    the bins whitened jointly near a narrow mode the same form holds per eigenvector of the
    whitened turbulence covariance, :meth:`.spectra.Whitener.turbulence_terms`).
    Returns (S_w, stderr, 2 dlogL fit, 2 dlogL held, s_scale).
    """
    out = []
    for name, ev in (("fit", base.fit), ("held", base.held)):
        out.append(_turbulence_stats(problem, name, ev))

    bc, gc = out[0]
    sw, scale = _ml_search(bc, gc)
    g_fit = _gain(sw, bc, gc)
    if g_fit <= 0:
        sw, g_fit = 0.0, 0.0
    info = psd_fisher(sw, bc)
    err = 1.0 / math.sqrt(info) if info > 0 else math.inf
    g_held = _gain(sw, *out[1]) if sw > 0 else 0.0
    return sw, err, 2 * g_fit, 2 * g_held, scale


#: the turbulence PSD is estimated where the structure responds: f_mode (1 -+ these) per mode
BAND_BELOW, BAND_ABOVE = 0.4, 0.6


def structural_band(problem: Problem, f: np.ndarray) -> np.ndarray:
    """Bins within [0.6, 1.6] x the frequency of each lightly damped mode (zeta < 0.3),
    where the unmeasured-gust PSD is taken as flat."""
    from .model import modes

    sel = np.zeros(f.shape, dtype=bool)
    for fm, zeta in modes(problem.lin):
        if fm > 0.2 and zeta < 0.3:
            sel |= (f >= (1 - BAND_BELOW) * fm) & (f <= (1 + BAND_ABOVE) * fm)
    return sel if np.any(sel) else np.ones(f.shape, dtype=bool)


def turbulence_candidate(problem: Problem, base: FitResult) -> Candidate:
    eff = next(e for e in E.LIBRARY if e.name == "turbulence")
    sw, err, d_fit, d_held, _ = _turbulence(problem, base)
    res = FitResult((eff,), np.array([sw]), np.array([[err ** 2]]), base.spec, base.fit, base.held,
                    1, True, "maximum likelihood on the residual spectrum", sw)
    n = problem.segments["fit"].whitener.dof
    bic = d_fit - math.log(n)
    return Candidate(eff, res, d_fit, d_held, bic, bic > 0 and d_held > HELD_THRESHOLD)


def rank(problem: Problem, base: FitResult, exclude: Collection[str] = (), progress: bool = False,
         prior_effects: tuple = ()) -> list[Candidate]:
    """All applicable candidates added to ``base`` (already holding ``prior_effects``), best first."""
    n = problem.segments["fit"].whitener.dof
    cands = []
    pool = [e for e in E.candidates(problem.spec0) if e.key not in exclude]
    it = tqdm(pool, desc="candidate terms", leave=False, disable=not progress)
    for e in it:
        if e.stochastic:
            if problem.s_w > 0:
                continue
            cands.append(turbulence_candidate(problem, base))
            continue
        effs = tuple(prior_effects) + (e,)
        if prior_effects:
            starts = [np.concatenate([base.values, s]) for s in
                      (e.starts(problem.context) if e.starts else [np.zeros(len(e.params))])]
            r = problem.fit(effs, starts=starts)
        else:
            r = problem.fit(effs)
        cands.append(judge(problem, base, e, r, n))
    cands.sort(key=lambda c: (not c.significant, -c.score))
    return cands


def held_power(problem: Problem, base: FitResult, r: FitResult) -> float:
    """Whitened size (chi^2 units) of the change a fitted term makes to the held-out prediction."""
    seg = problem.segments["held"]
    d = {c: (r.held.pred[c] - base.held.pred[c])[seg.k0:seg.k1] for c in problem.channels}
    z = seg.whitener(d)
    return float(z @ z)


def judge(problem: Problem, base: FitResult, e: E.Effect, r: FitResult, n: int | None = None) -> Candidate:
    """Gains of a fitted term over ``base`` and whether they are significant."""
    n = n or problem.segments["fit"].whitener.dof
    d_fit = base.fit.chi2 - r.fit.chi2
    d_held = base.held.chi2 - r.held.chi2
    bic = d_fit - len(e.params) * math.log(n)
    hp = held_power(problem, base, r)
    if hp < INACTIVE:
        sig = bic > STRONG_BIC and d_held > -INACTIVE
    else:
        sig = bic > 0 and d_held > HELD_THRESHOLD
    return Candidate(e, r, d_fit, d_held, bic, bool(sig), hp)
