"""When two answers fit equally: the evidence between the leading candidate terms.

Each candidate of the first ranking step (:mod:`.rank`) is the nominal model with one term
fitted on the fit part and judged on the held-out part; its score d_fit + d_held is the
drop of the whitened chi^2 over the whole record.  For the leader A and the best other
significant deterministic term B the score difference

    Delta = score_A - score_B - (k_A - k_B) ln N_fit      = chi2_B - chi2_A (BIC-penalised)

is -2 ln of the likelihood ratio L_B / L_A of the two fitted models (Gaussian whitened
residual; the penalty is zero when both have one parameter), so A is favoured by odds
LR = exp(Delta / 2).  The naming is *decisive* when LR >= :data:`~.rank.AMBIGUITY_ODDS`
(100:1), i.e. Delta >= 2 ln 100 = 9.21 (:data:`~.rank.AMBIGUITY`); below that the
verdict is ``ambiguous`` and names both, with their evidence, and :mod:`.design` proposes
the gust program that separates them.

On a single-frequency gust an amplitude-dependent term and its describing-function linear
equivalent (Coulomb friction and a damping error, a cubic spring and a stiffness error)
predict nearly the same response; their scores differ by 0.3-5 % (``docs/mismatch.md``),
which near the detection limit is a few units of chi^2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from . import rank as RK

if TYPE_CHECKING:
    from .design import Proposal


@dataclass
class Ambiguity:
    """Two candidate terms the recording does not tell apart."""

    leader: RK.Candidate
    runner: RK.Candidate
    delta: float                 # chi^2 difference (BIC-penalised), leader better by this
    threshold: float = RK.AMBIGUITY
    odds: float = RK.AMBIGUITY_ODDS
    proposal: Proposal | None = None  # filled in by diagnose

    @property
    def log10_likelihood_ratio(self) -> float:
        """log10 of L_leader / L_runner = Delta / (2 ln 10)."""
        return self.delta / (2.0 * math.log(10.0))

    @property
    def likelihood_ratio(self) -> float:
        return math.exp(min(self.delta, 1400.0) / 2.0)


def _values(c: RK.Candidate):
    return c.result.params_of(len(c.result.effects) - 1)


def evidence(leader: RK.Candidate, runner: RK.Candidate, n_fit: int) -> Ambiguity:
    """The chi^2 difference (BIC-penalised) between two candidates of one ranking."""
    delta = leader.score - runner.score - (len(leader.effect.params) - len(runner.effect.params)) * math.log(n_fit)
    return Ambiguity(leader, runner, float(delta))


def assess(ranking: list, taken: set, n_fit: int) -> Ambiguity | None:
    """The ambiguity between the leader (the best candidate of the first ``ranking`` among the
    deterministic terms ``taken`` into the final model, keys) and the best significant
    deterministic candidate not taken, or None when decisive.  Two terms both in the final
    model are not alternatives: each was kept because removing it is significant."""
    leader = next((c for c in ranking if c.key in taken and not c.effect.stochastic), None)
    if leader is None:
        return None
    runner = next((c for c in ranking if c.significant and not c.effect.stochastic and c.key not in taken), None)
    if runner is None:
        return None
    amb = evidence(leader, runner, n_fit)
    return amb if amb.delta < RK.AMBIGUITY else None


def candidate_json(c: RK.Candidate) -> dict:
    vals, cov = _values(c)
    return {"effect": c.effect.name, "equation": c.effect.equation, "d_fit": float(c.d_fit),
            "d_held": float(c.d_held), "score": float(c.score),
            "parameters": {k: {"value": float(v), "stderr": float(e) if math.isfinite(e) else None, "unit": u}
                           for k, (v, e, u) in c.effect.reported(vals, cov).items()}}


def to_json(a: Ambiguity) -> dict:
    out = {"candidates": [candidate_json(a.leader), candidate_json(a.runner)],
           "chi2_difference": a.delta, "likelihood_ratio": a.likelihood_ratio,
           "log10_likelihood_ratio": a.log10_likelihood_ratio,
           "threshold_chi2_difference": a.threshold, "threshold_odds": a.odds}
    if a.proposal is not None:
        out["proposed_test"] = a.proposal.to_json()
    return out


def verdict(a: Ambiguity) -> str:
    """``ambiguous: A (eq) or B (eq); chi2 difference ..., likelihood ratio ... (< 100:1)``."""
    s = (f"ambiguous: {a.leader.effect.name} ({a.leader.effect.equation}) or {a.runner.effect.name} "
         f"({a.runner.effect.equation}); chi2 difference {a.delta:.1f}, likelihood ratio {a.likelihood_ratio:.3g} "
         f"(decisive from {a.odds:.0f}:1, a difference of {a.threshold:.2f})")
    if a.proposal is not None:
        s += f"; to separate them: {a.proposal.phrase()}"
    return s


def summary_lines(a: Ambiguity, fmt_pm: Callable[[float, float, str], str]) -> list[str]:
    """The candidates with their evidence and the proposed test, for the ten-second summary."""
    lines = [f"Ambiguous: the recording does not decide between two terms (likelihood ratio "
             f"{a.likelihood_ratio:.3g} < {a.odds:.0f}:1, chi2 difference {a.delta:.1f} < {a.threshold:.2f}):"]
    for c in (a.leader, a.runner):
        vals, cov = _values(c)
        pname, (v, e, u) = next(iter(c.effect.reported(vals, cov).items()))
        lines.append(f"  {c.key}: {pname} {fmt_pm(v, e, u)}; chi2 drop {c.d_fit:.1f} fit + {c.d_held:.1f} held out")
    if a.proposal is not None:
        lines.append("Next run to separate them: " + a.proposal.phrase())
    return lines
