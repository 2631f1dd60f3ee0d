"""The compound concealed-effect suite: recordings with two or three missing-physics terms at
once, beside the single-effect suite of :mod:`.suite` (whose generators make them).

A real rig is never right but for one term: the seed's own printed stiffnesses disagree with
m w_h^2 and J_e w_phi^2 by 0.07 % and 0.18 %, so a nominal model built from K_h, K_phi on a rig
that follows the frequencies carries a stiffness offset beside whatever else it leaves out.
Each :class:`CompoundCase` therefore pairs a non-linearity or a sensor term with small
nominal-parameter offsets (0.05-0.3 % stiffness, a few % damping).  The first component is the
suite case's own effect, the others ride in its ``also`` option (:func:`.suite._truth_config`
applies them one after another), so one recording carries them all.

:func:`score` asks of a diagnosis what a compound case needs: every true term named (as
``effect@equation``) and nothing else, each parameter of the joint fit within
:data:`K_SIGMA` standard errors of its true value, and the held-out fit of the final model at
the noise floor.  The floor is what the true model reaches on the same recording (every
component at its true value): a model is at it when its held-out whitened chi^2/dof is within
:data:`K_SIGMA` x sqrt(2/dof) of the true model's, sqrt(2/dof) being the scatter of a chi^2
variable with ``dof`` degrees of freedom.  The true model's own figure is 1 only to within the
noise model's calibration (0.98-1.05 on these recordings, as on the controls), which is why
the floor is measured and not taken as 1; the distance of the final model from 1 in units of
that scatter is reported beside it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import TYPE_CHECKING, Iterable

import numpy as np

from . import effects as E
from . import suite as SU

if TYPE_CHECKING:
    from .diagnose import Diagnosis
    from .fit import Evaluation, Problem

#: family-wise probability that a right answer fails one of a case's checks by chance; the
#: checks of a case (parameters and the held-out chi^2, at most four) share it (Bonferroni)
FAMILY_ALPHA = 1e-3
CHECKS_PER_CASE = 4
#: two-sided normal quantile of FAMILY_ALPHA / CHECKS_PER_CASE: 3.66
K_SIGMA = NormalDist().inv_cdf(1 - FAMILY_ALPHA / CHECKS_PER_CASE / 2)


@dataclass(frozen=True)
class CompoundCase:
    """Two or three effects in one recording: ``components`` are (effect, equation, value)
    triples as in :class:`.suite.Case`; an effect made in the gust must come first."""

    name: str
    run: str
    components: tuple
    integrator: str = "rk4"
    seed: int = 11
    options: tuple = ()

    @property
    def case(self) -> SU.Case:
        """The suite case that generates the recording (first effect, the rest in ``also``)."""
        (e0, q0, v0), rest = self.components[0], tuple(self.components[1:])
        if any(e in SU.GUST_BORNE for e, _, _ in rest):
            raise ValueError(f"{self.name}: a gust-borne effect must be the first component")
        opts = tuple(sorted(dict(self.options, also=rest).items()))
        return SU.Case(self.name, self.run, e0, q0, float(v0), self.integrator, self.seed, opts)

    @property
    def keys(self) -> list[str]:
        """The true terms as library keys ``effect@equation``."""
        return [f"{e}@{q}" for e, q, _ in self.components]


def variant(c: CompoundCase, seed: int | None = None, **opts) -> CompoundCase:
    """The same compound case with another seed and/or generation options (e.g. duration)."""
    o = dict(c.options)
    o.update(opts)
    suffix = "" if seed is None else f"_s{seed}"
    suffix += "".join(f"_{k}-{v}" for k, v in sorted(opts.items()))
    return CompoundCase(c.name + suffix, c.run, c.components, c.integrator,
                        c.seed if seed is None else seed, tuple(sorted(o.items())))


def _cc(name: str, run: str, components: Iterable[tuple[str, str, float]], integrator: str = "rk4", seed: int = 11,
        **opts) -> CompoundCase:
    comps = tuple((e, q, float(v)) for e, q, v in components)
    return CompoundCase(name, run, comps, integrator, seed, tuple(sorted(opts.items())))


COMPOUND = [
    # the example: pitch bearing friction beside the 0.18 % pitch stiffness offset
    _cc("pitch_friction+stiffness", "pitch",
        [("pitch_coulomb_friction", "pitch", 1.5e-4), ("stiffness_error", "pitch", 1.8e-3)], "dop853", 71),
    _cc("pitch_cubic+damping", "pitch",
        [("pitch_cubic_stiffness", "pitch", 250.0), ("damping_error", "pitch", 0.03)], "rk4", 72),
    _cc("pitch_friction+freeplay+stiffness", "pitch",
        [("pitch_coulomb_friction", "pitch", 1.0e-4), ("pitch_freeplay", "pitch", 1.2e-5),
         ("stiffness_error", "pitch", 1.0e-3)], "dop853", 73),
    # a sensor term beside a structural term
    _cc("pitch_rvdt_gain+friction", "pitch",
        [("sensor_gain", "sensor:rvdt_pitch", 0.02), ("pitch_coulomb_friction", "pitch", 1.5e-4)], "rk4", 74),
    _cc("pitch_accel_delay+damping", "pitch",
        [("sensor_delay", "sensor:accel_pitch", 1.25e-3), ("damping_error", "pitch", 0.04)], "dop853", 75),
    # plunge: the 0.07 % offset beside friction; a cubic spring beside a damping error
    _cc("plunge_friction+stiffness", "plunge",
        [("plunge_coulomb_friction", "plunge", 0.8e-4), ("stiffness_error", "plunge", 7.0e-4)], "dop853", 76),
    _cc("plunge_cubic+damping", "plunge",
        [("plunge_cubic_stiffness", "plunge", 2.5e6), ("damping_error", "plunge", 0.01)], "rk4", 77),
    # flutter configuration: pitch friction beside both stiffness offsets
    _cc("coupled_friction+stiffness", "coupled",
        [("pitch_coulomb_friction", "pitch", 6.0e-5), ("stiffness_error", "pitch", 1.8e-3),
         ("stiffness_error", "plunge", 7.0e-4)], "rk4", 78),
]


def compound_case(name: str) -> CompoundCase:
    for c in COMPOUND:
        if c.name == name:
            return c
    raise KeyError(name)


def generate(c: CompoundCase, workdir: str) -> SU.Generated:
    """The recording and nominal model of a compound case (:func:`.suite.generate`); the truth
    gets the list of components."""
    gen = SU.generate(c.case, workdir)
    gen.truth["components"] = [{"key": k, "effect": e, "equation": q, "parameter": SU.PRIMARY[e], "value": v}
                               for k, (e, q, v) in zip(c.keys, c.components)]
    return gen


def truth_held_chi2(problem: Problem, c: CompoundCase) -> Evaluation:
    """Held-out evaluation of the true model (every component at its true value, nominal
    parameters otherwise, offsets from the fit part as for any model) on the recording's
    problem: what a perfect model reaches on that noise realization."""
    effs = [E.by_key(k) for k in c.keys]
    spec = problem.build(effs, np.array([v for _, _, v in c.components]))
    return problem.evaluate_pair(spec)[1]


def score(c: CompoundCase, gen: SU.Generated, diag: Diagnosis) -> dict:
    """Named terms against the truth, parameters in standard errors of the joint fit, and the
    held-out chi^2/dof of the final model against the true model's, in units of its scatter."""
    pb = diag.problem
    named = [f"{f.effect.name}@{f.equation}" for f in diag.findings]
    by_key = {f"{f.effect.name}@{f.equation}": f for f in diag.findings}
    params = []
    for comp in gen.truth["components"]:
        f = by_key.get(comp["key"])
        row = {"key": comp["key"], "parameter": comp["parameter"], "true": comp["value"],
               "estimate": None, "stderr": None, "z": None, "relative_error": None}
        if f is not None and comp["parameter"] in f.parameters:
            v, e, _ = f.parameters[comp["parameter"]]
            row.update(estimate=v, stderr=e, z=(v - comp["value"]) / e if e > 0 else math.inf,
                       relative_error=abs(v - comp["value"]) / abs(comp["value"]))
        params.append(row)
    final = diag.final.result if diag.final is not None else diag.nominal
    held = final.held
    scatter = math.sqrt(2.0 / held.dof)
    truth_held = truth_held_chi2(pb, c)
    names_right = sorted(named) == sorted(c.keys)
    params_right = all(p["z"] is not None and abs(p["z"]) <= K_SIGMA for p in params)
    floor = abs(held.reduced - truth_held.reduced) <= K_SIGMA * scatter
    return {"case": c.name, "run": c.run, "seed": c.seed, "integrator": c.integrator,
            "truth": c.keys, "named": named, "status": diag.status, "verdict": diag.verdict,
            "names_right": bool(names_right), "parameters": params, "params_right": bool(params_right),
            "held_reduced_nominal": diag.nominal.held.reduced, "held_reduced_final": held.reduced,
            "held_reduced_truth": truth_held.reduced, "held_dof": held.dof, "held_scatter": scatter,
            "at_noise_floor": bool(floor), "contributions": contributions(diag),
            "concealment": gen.concealment,
            "concealed": all(x["ratio"] < 1.0 for x in gen.concealment.values()),
            "correct": bool(names_right and params_right and floor)}


def contributions(diag: Diagnosis) -> dict:
    """Each finding's chi^2 drop when it is removed from the joint model (fit, held out)."""
    return {f"{f.effect.name}@{f.equation}": list(f.contribution) for f in diag.findings
            if f.contribution is not None}


def run_case(c: CompoundCase, workdir: str, progress: bool = False) -> tuple[SU.Generated, Diagnosis, dict]:
    """Generate, diagnose (the recording and nominal model only), score."""
    from ..model.config import load_run
    from .diagnose import diagnose

    gen = generate(c, workdir)
    d = diagnose(gen.recording, load_run(gen.model_path), progress=progress)
    return gen, d, score(c, gen, d)
