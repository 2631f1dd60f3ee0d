"""``diagnose``: steps 1-6 in order for one recording and one nominal model.

Selection of terms (forward, at most :data:`MAX_TERMS`): the ranked significant candidates
(:mod:`.rank`) are tried best first; a candidate is *adequate* when, with it added, the
residual shows no significant channel, band or time window any more (:mod:`.locate`).  The
first adequate candidate is taken; if none is, the best one is taken when it explains at
least :data:`MIN_SHARE` of the residual's excess chi^2 and the search continues for a second
term on top of it.  A residual that no term explains that well is reported as *unexplained*,
with where it lives, instead of being given a wrong name.

Compound mismatches (:func:`complete`): an adequate residual is not proof that nothing is
left -- the locate tests look at whole channels, bands and windows, a fitted term at one
direction -- so after the forward search every deterministic candidate is fitted again on
top of the chosen terms and the best still significant one is added (while
fewer than ``max_terms`` are chosen); after each addition every chosen term is removed from
the joint model in turn and one whose removal is not significant by the same rule is dropped
(backward elimination: a describing-function equivalent taken first gives way to the term it
stood in for).  A term's *contribution* is the chi^2 drop (fit, held out) it makes in the joint model;
the findings are ranked by it.

Limit cycles (:mod:`.limit_cycle`): on top of a self-excited model, further terms are judged
only when their chi^2 drops also exceed 4 times the chi^2 scatter the probe-noise phase drift
alone makes (:func:`.limit_cycle.significant`), and when none passes the excess left is the
drift's: the status is *found* (:func:`_drift_only`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from . import ambiguity as AMB
from . import detect as DL
from . import effects as E
from . import limit_cycle as LC
from . import locate as L
from . import rank as RK
from .fit import FinalModel, FitResult, Problem, final_fit
from .recording import Recording
from .simulate import NominalRun, simulate_nominal

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from .fit import Evaluation

MAX_TERMS = 3
MIN_SHARE = 0.5
TRY_ADEQUATE = 4         # significant candidates examined for adequacy at each step

PRIMARY_CHANNEL = {"plunge": "rvdt_plunge", "pitch": "rvdt_pitch"}


@dataclass
class Finding:
    effect: E.Effect
    equation: str
    candidate: RK.Candidate
    parameters: dict = field(default_factory=dict)     # name -> (value, stderr, unit)
    evidence: str = ""
    channel: str = ""
    nrmse_before: float = math.nan
    nrmse_after: float = math.nan
    heldout_nrmse_before: float = math.nan
    heldout_nrmse_after: float = math.nan
    phrase: str = ""
    contribution: tuple | None = None    # (fit, held-out) chi^2 drop the term makes in the joint model


@dataclass
class Diagnosis:
    recording: Recording
    step1: NominalRun
    location: L.Location                 # nominal residual
    ranking: list                        # initial ranking (Candidate)
    findings: list                       # Finding, most significant first
    final: FinalModel | None
    final_location: L.Location | None
    verdict: str
    status: str                          # "none", "found", "unexplained", "found+unexplained"
    summary: str = ""
    steps: list = field(default_factory=list)
    limits: list = field(default_factory=list)   # detect.Limit of the terms not found
    ambiguity: AMB.Ambiguity | None = None       # the first term and a runner-up fitting as well

    @property
    def problem(self) -> Problem:
        return self.step1.problem

    @property
    def nominal(self) -> FitResult:
        return self.step1.nominal


def equation_of(effect: E.Effect, problem: Problem, before: FitResult | None = None,
                after: FitResult | None = None) -> str:
    """The equation a term is reported in; the aerodynamic lag enters both equations and is
    reported in the one whose channels it improves most."""
    if effect.equation != "aero":
        return effect.equation
    if problem.dof_mode == "plunge_only":
        return "plunge"
    if problem.dof_mode == "pitch_only" or before is None or after is None:
        return "pitch"
    gain = {}
    for eq, chans in (("plunge", ("rvdt_plunge", "accel_plunge")), ("pitch", ("rvdt_pitch", "accel_pitch"))):
        b = problem.nrmse(before.held, "held")
        a = problem.nrmse(after.held, "held")
        gain[eq] = sum((b[c] - a[c]) / max(b[c], 1e-300) for c in chans if c in b)
    return max(gain, key=cast("Callable[[str], float]", gain.get))


def _excess(ev: Evaluation) -> float:
    return ev.chi2 - ev.dof


def _adequate(problem: Problem, cand: RK.Candidate, base_s_w: float) -> tuple[bool, L.Location]:
    if cand.effect.stochastic:
        problem.set_turbulence(float(cand.result.values[0]))
        ev = problem.evaluate(cand.result.spec, "all")
        loc = L.locate(problem, ev, detail=False)
        problem.set_turbulence(base_s_w)
    else:
        ev = problem.evaluate(cand.result.spec, "all")
        loc = L.locate(problem, ev, detail=False)
    return (not loc.significant), loc


def diagnose(rec: Recording, cfg: dict, progress: bool = False, max_terms: int = MAX_TERMS) -> Diagnosis:
    """Run steps 1-6 on ``rec`` against the validated nominal configuration ``cfg``."""
    step1 = simulate_nominal(rec, cfg)
    pb, nom = step1.problem, step1.nominal
    loc0 = L.locate(pb, pb.evaluate(pb.spec0, "all"))
    ranking = RK.rank(pb, nom, progress=progress)
    sel = _select(pb, nom, ranking, loc0, max_terms, progress)
    accepted, base, steps = sel.accepted, sel.base, sel.steps
    adequate_reached, last_loc = sel.adequate, sel.last_loc
    status = "none"
    drift = None

    joint = None
    if accepted and accepted[-1].effect.stochastic:
        joint, alt_loc = _deterministic_alternative(pb, accepted[:-1], ranking, max_terms, progress)
        if joint is not None:
            last_loc, adequate_reached = alt_loc, True
    elif accepted:
        joint = complete(pb, accepted, base, ranking, max_terms, progress)
    if joint is not None:
        accepted, base = joint.accepted, joint.base
        steps += joint.steps

    findings = []
    final = None
    final_loc = None
    if accepted:
        det = [a for a in accepted if not a.effect.stochastic]
        values: np.ndarray | list = _joint_values(base, det) if det else []
        final = final_fit(pb, [a.effect for a in det], cast("np.ndarray", values)) if det else None
        final = LC.widen(pb, final)         # a limit cycle: probe-noise scatter in the errors
        spec_f = final.result.spec if final else base.spec
        final_loc = L.locate(pb, pb.evaluate(spec_f, "all"), spec=spec_f)
        findings = _findings(pb, nom, accepted, final, ranking, loc0, joint)
        drift = _drift_only(pb, joint, accepted, max_terms)
        status = "found" if adequate_reached or drift else "found+unexplained"
    elif loc0.significant or any(c.significant for c in ranking):
        status = "unexplained"
    verdict = _verdict(status, findings, loc0 if not accepted else (final_loc or last_loc), pb, nom, ranking)
    if accepted and drift:
        verdict += (f"; the remaining excess (chi2/dof {drift[0]:.1f} fit, {drift[1]:.1f} held out) is the limit "
                    f"cycle's probe-noise phase drift: no further term's chi2 drop exceeds {LC.Z_DRIFT:g} x the "
                    f"drift's chi2 scatter ({drift[2]:.3g} fit, {drift[3]:.3g} held out)")
    limits = DL.detection_limits(pb, final.result if final else base, exclude={a.key for a in accepted})
    d = Diagnosis(rec, step1, loc0, ranking, findings, final, final_loc, verdict, status, steps=steps,
                  limits=limits)
    _check_ambiguity(d, cfg, accepted, progress)
    d.summary = summary(d)
    return d


@dataclass
class _Selection:
    """Step 4's state: the terms accepted so far, the fit they give, the rankings made, whether
    an adequate model was reached, and the location of the last residual."""

    accepted: list
    base: Any
    steps: list
    adequate: bool
    last_loc: Any


def _select(pb: Problem, nom: FitResult, ranking: list[RK.Candidate], loc0: L.Location, max_terms: int,
            progress: bool) -> _Selection:
    """Step 4, forward selection: take the first significant candidate that is adequate (else
    the best deterministic one that explains at least MIN_SHARE of the excess), re-rank the
    library with it included, until a model is adequate or no term is significant."""
    sel = _Selection([], nom, [ranking], not loc0.significant, loc0)
    cur = ranking
    for _step in range(max_terms):
        phi = LC.drift_scale(pb, sel.base) if sel.accepted else None    # a limit cycle: the drift's chi^2 size
        sig = [c for c in cur if LC.significant(c, phi)]
        if not sig:
            break
        chosen, chosen_loc, ok = None, None, False
        for c in sig[:TRY_ADEQUATE]:
            good, loc = _adequate(pb, c, pb.s_w)
            if good:
                chosen, chosen_loc, ok = c, loc, True
                break
            # a variance term can always absorb part of any excess: it must be adequate
            if chosen is None and not c.effect.stochastic:
                chosen, chosen_loc = c, loc
        if chosen is None:
            break
        share = (chosen.d_fit + chosen.d_held) / max(_excess(sel.base.fit) + _excess(sel.base.held), 1.0)
        if not ok and share < MIN_SHARE:
            break               # no library term explains this residual: leave it unexplained
        sel.accepted.append(chosen)
        sel.last_loc = chosen_loc
        if chosen.effect.stochastic:
            pb.set_turbulence(float(chosen.result.values[0]))
            earlier = sel.accepted[:-1]
            sel.base = pb.nominal(chosen.result.spec) if not earlier else _refit_base(pb, earlier, sel.base)
        else:
            sel.base = chosen.result
        if ok:
            sel.adequate = True
            break
        prior = tuple(a.effect for a in sel.accepted if not a.effect.stochastic)
        cur = RK.rank(pb, sel.base, exclude={a.key for a in sel.accepted}, progress=progress, prior_effects=prior)
        sel.steps.append(cur)
    return sel


def _drift_only(pb: Problem, joint: Joint | None, accepted: list[RK.Candidate],
                max_terms: int) -> tuple[float, float, float, float] | None:
    """(chi2/dof fit, held out, drift scatter fit, held out) of a self-excited joint model
    when the completion stopped because no further term beat the drift
    (:func:`.limit_cycle.significant`), so that its residual excess is the phase drift's;
    None otherwise."""
    if joint is None or len(accepted) >= max_terms:
        return None
    sc = LC.drift_scale(pb, joint.base)
    return None if sc is None else (joint.base.fit.reduced, joint.base.held.reduced) + sc


def _check_ambiguity(d: Diagnosis, cfg: dict, accepted: list, progress: bool) -> None:
    """When the first term taken and a runner-up fit equally (:mod:`.ambiguity`), the verdict
    names both, with the run that would separate them (:mod:`.design`)."""
    from . import design

    taken = {a.key for a in accepted if not a.effect.stochastic}
    amb = AMB.assess(d.ranking, taken, d.problem.segments["fit"].whitener.dof)
    if amb is None:
        return
    amb.proposal = design.propose(d.problem, d.nominal, cfg, amb.leader, amb.runner, progress=progress)
    d.ambiguity = amb
    rest = d.verdict.split("; unexplained residual remains: ", 1)
    d.verdict = AMB.verdict(amb) + ("; unexplained residual remains: " + rest[1] if len(rest) == 2 else "")


def _refit_base(pb: Problem, prior: list[RK.Candidate], base: FitResult) -> FitResult:
    effs = tuple(a.effect for a in prior if not a.effect.stochastic)
    if not effs:
        return pb.nominal()
    return pb.fit(effs, starts=[base.values])


# -- compound mismatches: forward completion, backward elimination, contributions -----------------

@dataclass
class Joint:
    """The chosen deterministic terms after :func:`complete`, ranked by contribution."""

    accepted: list                        # Candidate, largest contribution first
    base: FitResult                       # the terms fitted jointly (nominal parameters)
    without: dict                         # key -> FitResult of the joint model without that term
    contribution: dict                    # key -> (d_fit, d_held) when the term is removed
    steps: list = field(default_factory=list)


def _joint_values(base: FitResult, det: list[RK.Candidate]) -> np.ndarray:
    """The jointly fitted values of ``det`` (in that order) out of ``base``."""
    i = {e.key: k for k, e in enumerate(base.effects)}
    return np.concatenate([base.params_of(i[a.key])[0] for a in det])


def _removals(pb: Problem, accepted: list[RK.Candidate], base: FitResult, nom: FitResult) -> tuple[dict, dict]:
    """Each term of the joint model ``base`` judged by removing it: (key -> model without it,
    key -> Candidate of its re-addition, whose gains are its contribution)."""
    without, judged = {}, {}
    for a in accepted:
        rest = [b for b in accepted if b.key != a.key]
        if rest:
            r = pb.fit(tuple(b.effect for b in rest), starts=[_joint_values(base, rest)])
        else:
            r = nom
        without[a.key] = r
        judged[a.key] = RK.judge(pb, r, a.effect, base)
    return without, judged


def complete(pb: Problem, accepted: list[RK.Candidate], base: FitResult, ranking: list[RK.Candidate],
             max_terms: int = MAX_TERMS, progress: bool = False) -> Joint:
    """Stepwise completion of the chosen terms: drop a term whose removal from the joint model
    is not significant (:func:`.rank.judge`, the rule of the ranking; it is not taken again),
    else add the best candidate still significant on top of the others (up to ``max_terms``),
    until neither happens; the terms left are ranked by their contribution d_fit + d_held.
    Every deterministic candidate is tried at each step, not only those significant on the
    nominal model: a term can be masked there by another of the opposite sign (a stiffness
    offset beside freeplay) or by a larger one (a weak cubic spring beside a damping error)."""
    nom = pb.nominal()
    accepted = list(accepted)
    stochastic = {c.key for c in ranking if c.effect.stochastic}
    dropped, steps = set(), []
    while True:
        without, judged = _removals(pb, accepted, base, nom)
        phi = LC.drift_scale(pb, base)
        weak = [a for a in accepted if not LC.significant(judged[a.key], phi)]
        if weak and len(accepted) > 1:
            drop = min(weak, key=lambda a: judged[a.key].score)
            dropped.add(drop.key)
            accepted = [a for a in accepted if a.key != drop.key]
            base = without[drop.key]
            continue
        if len(accepted) >= max_terms:
            break
        cur = RK.rank(pb, base, exclude={a.key for a in accepted} | dropped | stochastic, progress=progress,
                      prior_effects=tuple(a.effect for a in accepted))
        steps.append(cur)
        nxt = next((c for c in cur if LC.significant(c, phi)), None)
        if nxt is None:
            break
        accepted.append(nxt)
        base = nxt.result
    accepted.sort(key=lambda a: -judged[a.key].score)
    contrib = {k: (c.d_fit, c.d_held) for k, c in judged.items()}
    return Joint(accepted, base, without, contrib, steps)


def _deterministic_alternative(pb: Problem, det: list[RK.Candidate], ranking: list[RK.Candidate], max_terms: int,
                               progress: bool) -> tuple[Joint | None, L.Location | None]:
    """When the unmeasured-gust variance was taken (last): the deterministic
    terms chosen before it (or else the best significant one) completed by :func:`complete`,
    adopted -- (Joint, its location) -- when they leave an adequate residual (without the
    variance term, which absorbs part of any excess: two deterministic terms leave each
    other's share to it).  (None, None) otherwise, with the variance term's covariance
    restored."""
    start = list(det) or [c for c in ranking if c.significant and not c.effect.stochastic][:1]
    if not start:
        return None, None
    s_w = pb.s_w
    if s_w:
        pb.set_turbulence(0.0)
    # the last deterministic candidate was fitted jointly with those before it, without S_w
    joint = complete(pb, start, start[-1].result, ranking, max_terms, progress)
    spec = joint.base.spec
    loc = L.locate(pb, pb.evaluate(spec, "all"), detail=False)
    if loc.significant:
        if s_w:
            pb.set_turbulence(s_w)
        return None, None
    return joint, loc


# -- findings, verdict, summary -------------------------------------------------------------------

PHRASES = {
    "pitch_coulomb_friction": "Coulomb friction in the pitch bearing",
    "plunge_coulomb_friction": "Coulomb friction in the plunge supports",
    "pitch_freeplay": "freeplay in the pitch spring",
    "pitch_cubic_stiffness": "cubic (non-linear) pitch spring",
    "plunge_cubic_stiffness": "cubic (non-linear) plunge spring",
    "pitch_quadratic_damping": "quadratic (velocity-squared) pitch damping",
    "amplitude_stops": "mechanical pitch amplitude stops",
    "sensor_delay": "extra transport delay of the channel",
    "sensor_gain": "calibration gain error of the channel",
    "gust_harmonic": "2-omega gust component at the model not seen by the probe",
    "turbulence": "unmeasured broadband gust at the model (turbulent wake)",
    "stiffness_error": "stiffness different from the nominal",
    "damping_error": "structural damping different from the nominal",
    "aero_added_mass": "apparent-mass term of the aerodynamics larger than modelled",
    "aero_lag_state": "aerodynamic lag state missing from the quasi-steady model",
    "lift_stall": "lift stall (Eq. 10 static curve with its Eq. 9 lag) different from the model's",
    "moment_stall": "moment stall (Eq. 10 static curve with its Eq. 9 lag) different from the model's",
}

PATTERN_WORDS = {
    "sign": "switches sign with {dof} rate",
    "velocity": "in phase with {dof} rate",
    "velocity*|velocity|": "grows with the square of {dof} rate",
    "displacement": "in phase with {dof} displacement",
    "displacement^3": "grows with the cube of {dof} displacement",
    "sign(displacement)": "concentrated near zero {dof} displacement",
    "large |displacement|": "at large {dof} amplitude only",
    "acceleration": "in phase with {dof} acceleration",
}


#: the state pattern each term's missing force is expected to follow
EXPECTED_PATTERN = {
    "pitch_coulomb_friction": "sign(", "plunge_coulomb_friction": "sign(",
    "pitch_quadratic_damping": "velocity*|velocity|", "damping_error": "velocity",
    "stiffness_error": "displacement", "pitch_cubic_stiffness": "displacement^3",
    "plunge_cubic_stiffness": "displacement^3", "pitch_freeplay": "sign(displacement)",
    "amplitude_stops": "large |displacement|",
}


def _pattern_phrase(loc: L.Location, eq: str, effect: str | None = None) -> str:
    """What the located missing force looks like: the term's own pattern when it is among
    the three strongest (|t| >= 3), else the strongest pattern."""
    pats = loc.patterns.get(eq)
    if not pats:
        return ""
    ranked = sorted(pats.items(), key=lambda kv: -abs(kv[1]))
    name, t = ranked[0]
    want = EXPECTED_PATTERN.get(effect or "")
    if want:
        for nm, tv in ranked[:3]:
            if (nm.startswith(want) if want == "sign(" else nm == want) and abs(tv) >= 3:
                name, t = nm, tv
                break
    if abs(t) < 4:
        return ""
    key = "sign" if name.startswith("sign(") and name.endswith("')") else name
    word = PATTERN_WORDS.get(key, name)
    return "residual " + word.format(dof=eq)


def _location_phrase(f: Finding, loc: L.Location, pb: Problem) -> str:
    e = f.effect
    if f.equation.startswith("sensor:"):
        return f"residual in channel {f.equation.split(':', 1)[1]} only"
    if e.name == "gust_harmonic":
        return "residual at twice the gust frequency"
    if e.name == "turbulence":
        return "broadband residual at the structural mode, not coherent with the measured gust"
    p = _pattern_phrase(loc, f.equation, e.name)
    return p or "residual in the " + f.equation + " equation"


def _fmt_pm(v: float, e: float, unit: str) -> str:
    if not math.isfinite(e) or e <= 0:
        return f"{v:.3g} {unit}"
    exp = int(math.floor(math.log10(abs(v)))) if v != 0 else int(math.floor(math.log10(e)))
    if -2 <= exp <= 3:
        dec = max(0, min(6, -int(math.floor(math.log10(e))) + 1))
        return f"{v:.{dec}f} {unit} +- {e:.{dec}f}".replace(" 1 ", " ").rstrip()
    m, me = v / 10 ** exp, e / 10 ** exp
    dec = max(1, min(4, -int(math.floor(math.log10(me))) + 1)) if me > 0 else 2
    return f"{m:.{dec}f}e{exp} {unit} +- {me:.{dec}f}e{exp}"


def _fmt_size(v: float, unit: str) -> str:
    """A detection limit to two significant digits (no uncertainty: it is a design figure)."""
    return f"{v:.2g} {unit}" if unit != "1" else f"{100 * v:.2g} %"


def _primary_channel(pb: Problem, eq: str) -> str:
    if eq.startswith("sensor:"):
        return eq.split(":", 1)[1]
    if eq in PRIMARY_CHANNEL and PRIMARY_CHANNEL[eq] in pb.channels:
        return PRIMARY_CHANNEL[eq]
    # gust or aero: the displacement channel that improved most is filled in by the caller
    return next(c for c in pb.channels if c.startswith("rvdt"))


def _findings(pb: Problem, nom: FitResult, accepted: list[RK.Candidate], final: FinalModel | None,
              ranking: list[RK.Candidate], loc0: L.Location, joint: Joint | None = None) -> list[Finding]:
    """One :class:`Finding` per chosen term.  With ``joint`` (several deterministic terms) a
    term's NRMSE before/after are of the joint model without and with it."""
    out = []
    det = [a for a in accepted if not a.effect.stochastic]
    offsets = {}
    o = 0
    for a in det:
        offsets[a.key] = o
        o += len(a.effect.params)
    before = nom
    for i, a in enumerate(accepted):
        e = a.effect
        eq = equation_of(e, pb, before, a.result)
        if e.stochastic:
            sw, err = RK.turbulence_psd_all(pb, before.spec)
            vals, cov = np.array([sw]), np.array([[err ** 2]])
            after = before
        else:
            assert final is not None        # a deterministic term: final_fit was made (det holds it)
            k0 = offsets[a.key]
            k = len(e.params)
            res = final.result
            vals = res.values[k0:k0 + k]
            cov = res.cov[k0:k0 + k, k0:k0 + k]
            after = final.result if (i == len(accepted) - 1 or all(b.effect.stochastic for b in accepted[i + 1:])) else a.result
            if joint is not None and len(accepted) > 1:
                before, after = joint.without[a.key], final.result
        params = e.reported(vals, cov)
        if eq in ("gust",) or e.equation == "aero":
            ch = _best_channel(pb, before, after)
        else:
            ch = _primary_channel(pb, eq)
        nb, na = pb.nrmse(before.fit, "fit")[ch], pb.nrmse(after.fit, "fit")[ch]
        hb, ha = pb.nrmse(before.held, "held")[ch], pb.nrmse(after.held, "held")[ch]
        taken = {b.key for b in accepted}
        runner = next((c for c in ranking if c.key not in taken), None) if len(accepted) == 1 else None
        ev = (f"chi2 drop {a.d_fit:.0f} on the fit part (BIC gain {a.bic:.0f}), {a.d_held:.0f} on the held-out part")
        if a.held_power < RK.INACTIVE:
            ev += " (the term does not act in the held-out part)"
        if runner is not None and i == 0:
            margin = a.score - runner.score
            ev += f"; next best {runner.key} (drops {runner.d_fit:.0f} / {runner.d_held:.0f}, {margin:.0f} less)"
            if margin < RK.AMBIGUITY:
                ev += " -- ambiguous"
        where = loc0
        if joint is not None and len(accepted) > 1 and eq in ("pitch", "plunge"):
            # what the others leave: the joint model's residual without this term
            spec_w = joint.without[a.key].spec
            where = L.locate(pb, pb.evaluate(spec_w, "all"), spec=spec_w)
        pat = _pattern_phrase(where, eq, e.name) if eq in ("pitch", "plunge") else ""
        if pat:
            ev += f"; {pat}"
        contrib = joint.contribution.get(a.key) if joint is not None else None
        if contrib is not None and len(accepted) > 1:
            ev += (f"; in the joint model of {len(accepted)} terms its removal costs chi2 {contrib[0]:.0f} "
                   f"(fit) and {contrib[1]:.0f} (held out)")
        if final is not None and not e.stochastic:
            ev += f"; {final.note}"
        f = Finding(e, eq, a, params, ev, ch, nb, na, hb, ha, contribution=contrib)
        f.phrase = _location_phrase(f, where, pb)
        out.append(f)
        before = after
    return out


def _best_channel(pb: Problem, before: FitResult, after: FitResult) -> str:
    gains = {}
    for c in pb.channels:
        b = pb.nrmse(before.held, "held")[c]
        a = pb.nrmse(after.held, "held")[c]
        gains[c] = (b - a) / max(b, 1e-300)
    return max(gains, key=cast("Callable[[str], float]", gains.get))


def _line_kind(fp: float, lines: list[float], modes: Sequence[tuple[float, float]]) -> str:
    for fl in lines:
        for n in range(1, 6):
            if abs(fp - n * fl) < 0.03 * fl:
                return "the gust frequency" if n == 1 else f"{n} x the gust frequency {fl:.2f} Hz"
    for fm, z in modes:
        if z < 0.3 and abs(fp - fm) < max(3 * z * fm, 0.05):
            return f"the structural mode {fm:.2f} Hz"
    return "not a gust harmonic or structural mode"


def _where(loc: L.Location, lines: list[float] | None = None, modes: Sequence[tuple[float, float]] = ()) -> str:
    parts = []
    hit = [c for c, sg in loc.channel_excess_sigma.items() if sg > 5]
    if hit:
        quiet = [c for c in loc.channel_excess_sigma if c not in hit]
        parts.append("channel" + ("s " if len(hit) > 1 else " ") + ", ".join(hit)
                     + (f" ({', '.join(quiet)} within noise)" if quiet else ""))
    bands = sorted(loc.significant_bands(), key=lambda b: -b.excess)
    if bands:
        parts.append("; ".join(f"{b.kind} band {b.label}" for b in bands[:3]))
    if loc.peaks and lines is not None:
        descr = []
        for fp, _ in loc.peaks[:2]:
            what = _line_kind(fp, lines, modes)
            descr.append(f"a line at {fp:.2f} Hz ({what})")
        parts.append(", ".join(descr))
    sw = [w for w in loc.windows if w[5]]
    if sw:
        parts.append(f"{len(sw)} of {len(loc.windows)} one-second windows ({sw[0][0]:.0f}-{sw[-1][1]:.0f} s)")
    return "; ".join(parts) if parts else "no single band or window"


def _verdict(status: str, findings: list[Finding], loc: L.Location, pb: Problem, nom: FitResult,
             ranking: list[RK.Candidate]) -> str:
    if status == "none":
        return (f"none: no significant missing physics (residual consistent with sensor noise; "
                f"whitened chi2/dof {nom.fit.reduced:.3f} fit, {nom.held.reduced:.3f} held out)")
    lines = L.excitation_lines(pb.drive.alpha_g, pb.dt)
    modes = L.M.modes(pb.lin)
    if status == "unexplained":
        best = next((c for c in ranking if not c.effect.stochastic), None)
        extra = ""
        if best is not None:
            share = (best.d_fit + best.d_held) / max(_excess(nom.fit) + _excess(nom.held), 1.0)
            extra = f"; no library term explains it (best: {best.key}, {100 * max(share, 0):.0f} % of the excess)"
        return f"unexplained residual: {_where(loc, lines, modes)}{extra}"
    names = ", ".join(f"{f.effect.name} ({f.equation})" for f in findings)
    v = f"missing physics: {names}"
    if status == "found+unexplained":
        v += f"; unexplained residual remains: {_where(loc, lines, modes)}"
    return v


def summary(d: Diagnosis) -> str:
    """The ten-second summary."""
    if d.status == "none":
        rest = d.verdict.split(": ", 1)[1]
        out = rest[:1].upper() + rest[1:]
        lim = DL.summary_line(d.limits, _fmt_size)
        if lim:
            out += "\nSmallest terms this recording reveals (found about half the time at that size): " + lim
        return out
    if d.status == "unexplained":
        return "Unexplained residual (outside the library): " + d.verdict.split(": ", 1)[1]
    lines = []
    for f in d.findings:
        eqw = {"pitch": "Pitch equation", "plunge": "Plunge equation", "gust": "Gust"}.get(
            f.equation, f"Channel {f.equation.split(':', 1)[-1]}")
        pname = next(iter(f.parameters))
        v, e, u = f.parameters[pname]
        chw = f.channel.replace("rvdt_", "").replace("accel_", "acceleration ")
        lines.append(f"{eqw}: {f.phrase}; {PHRASES[f.effect.name]}, {pname} {_fmt_pm(v, e, u)}; "
                     f"held-out {chw} NRMSE {100 * f.heldout_nrmse_before:.2f} % -> {100 * f.heldout_nrmse_after:.2f} % "
                     f"(noise floor {100 * d.problem.noise_nrmse('held')[f.channel]:.2f} %)")
    if d.status == "found+unexplained":
        lines.append("Unexplained residual remains: " + d.verdict.split("remains: ", 1)[1])
    if d.ambiguity is not None:
        lines += AMB.summary_lines(d.ambiguity, _fmt_pm)
    return "\n".join(lines)
