"""The next run: a gust program, and its length, that tells two candidate terms apart.

For candidate terms A (fitted value theta_A) and B on a gust program, the whitened,
nuisance-projected change of the nominal prediction that A makes, a = (a_f, a_h) on the fit
and held-out parts, and the columns of B's, b = (b_f, b_h), come from one prediction per
parameter (the finite differences of :mod:`.detect`).  When A is true and B is fitted in its
place (on the fit part, frozen on the held-out part, as the ranking does) the expected
difference of their rank scores is the non-centrality of the difference of their
predictions after projecting out the nuisances and B's parameters,

    lambda_{A|B} = |a_f - b_f c|^2 + |a_h - b_h c|^2,    c = argmin |a_f - b_f c|^2

(the Fisher informations I_AA = |a|^2, I_AB = a.b, I_BB = |b|^2: lambda = theta_A^2 (I_AA -
I_AB^2 / I_BB) on the fit part), and lambda_{B|A} likewise with B true at theta_B.  The
observed difference is Delta = lambda + 2 d.n with d the projected prediction difference and
n white noise: mean lambda, variance 4 lambda.  The run is decisive (Delta >= T = 2 ln 100 =
9.21, :mod:`.ambiguity`) with probability 95 % when lambda - 1.645 * 2 sqrt(lambda) >= T, i.e.

    lambda* = (1.645 + sqrt(1.645^2 + T))^2 = 26.0

whichever of the two is true: the program is judged on min(lambda_{A|B}, lambda_{B|A}).
Each program is simulated with the nominal model (:func:`store_rig.model.pipeline.simulate_run`, the
code the node suite runs) for :data:`DESIGN_S` seconds, with the recording's noise levels, at
:data:`REALIZATIONS` seeds of its random amplitude wander, and judged on the mean separation;
the information of a repeated program grows in proportion to its length, so the required
duration is DESIGN_S lambda* / lambda, rounded up to whole program cycles, and checked by
simulating that duration when it is at most :data:`CONFIRM_MAX_S` (lengthened while the
simulated separation falls short: a short run loses relatively more to the start transient
and the nuisance projection).

Programs are what the gust generator runs (``gust`` section: frequency, amplitude,
stepped ``sweep``, amplitude wander up to 50 %): the recorded gust as it was, one frequency
at a structural mode (a lightly damped mode of the linearisation near the natural frequency
of a moving degree of freedom), and eight 1 s steps over 0.80-1.12 x the mode (the diagnostic program
of ``docs/mismatch.md``), at 0.5, 1 and 2 deg with the wander at 50 % rms (1 s correlation):
amplitude-dependent terms are told from their linear equivalents by a varying amplitude.
"""
from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import detect as DL
from . import model as M
from . import rank as RK
from .fit import Problem
from .recording import from_run

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

    from .effects import Effect
    from .fit import FitResult

#: one-sided normal quantile of the 95 % probability of a decisive run
Z_DECISIVE = 1.645
#: s, length of the simulated record on which each program is judged
DESIGN_S = 8.0
#: s, longest required duration confirmed by simulating it (longer: extrapolated)
CONFIRM_MAX_S = 16.0
#: realizations of a program's random amplitude and phase wander averaged (seeds run seed + 1000 k):
#: with 50 % wander of 1 s correlation an 8 s run's separation scatters by a factor 3-4 between them
REALIZATIONS = 3
#: s, longest run proposed
MAX_DURATION_S = 600.0
AMPLITUDES_DEG = (0.5, 1.0, 2.0)
STEP_RATIOS = (0.97, 0.85, 1.03, 1.12, 0.92, 1.0, 1.07, 0.8)     # the suite's diagnostic steps
STEP_S = 1.0
WANDER, WANDER_TIME = 0.5, 1.0


def target_separation(threshold: float = RK.AMBIGUITY, z: float = Z_DECISIVE) -> float:
    """Expected chi^2 separation lambda* at which a run is decisive with probability Phi(z)."""
    return (z + math.sqrt(z * z + threshold)) ** 2


@dataclass(frozen=True)
class Program:
    """A gust program: one frequency (``steps`` empty) or steps cycled for the whole run."""

    name: str
    frequency: float            # Hz (the first step's when stepped)
    amplitude_deg: float
    steps: tuple = ()           # Hz, each STEP_S long, cycled
    wander_amplitude: float = WANDER
    wander_time: float = WANDER_TIME

    @property
    def cycle(self) -> float:
        """s, the program's period (a stepped program's steps once)."""
        return STEP_S * len(self.steps) if self.steps else 1.0

    def gust(self, duration: float) -> dict:
        """The ``gust`` entries of a run of ``duration`` s."""
        g = {"frequency": round(float(self.frequency), 4), "amplitude_deg": float(self.amplitude_deg),
             "wander_amplitude": float(self.wander_amplitude), "wander_time": float(self.wander_time),
             "sweep": []}
        if self.steps:
            n = int(math.ceil(duration / self.cycle))
            g["sweep"] = [{"frequency": round(float(f), 4), "duration": STEP_S} for f in self.steps] * n
        return g

    def describe(self) -> str:
        if self.steps:
            return (f"{len(self.steps)} steps of {STEP_S:g} s over {min(self.steps):.2f}-{max(self.steps):.2f} Hz, "
                    f"{self.amplitude_deg:g} deg, amplitude wander {100 * self.wander_amplitude:.0f} % rms")
        return (f"{self.frequency:.2f} Hz, {self.amplitude_deg:g} deg, amplitude wander "
                f"{100 * self.wander_amplitude:.0f} % rms")


def structural_modes(pb: Problem) -> list[float]:
    """Hz, the lightly damped (zeta < 0.3) modes of the linearisation within a factor 2 of the
    natural frequency of a moving degree of freedom (not the aerodynamic or filter states)."""
    rp = pb.spec0.rp
    nat = {"plunge_only": (rp.f_h,), "pitch_only": (rp.f_phi,), "coupled": (rp.f_h, rp.f_phi)}[pb.dof_mode]
    return [float(fm) for fm, zeta in M.modes(pb.lin) if zeta < 0.3 and any(0.5 * f < fm < 2 * f for f in nat)]


def programs(cfg: dict, pb: Problem) -> list[Program]:
    """The recorded program and the searched ones about each structural mode."""
    g = cfg["gust"]
    out = [Program("as recorded", g["frequency"], g["amplitude_deg"],
                   tuple(s["frequency"] for s in g["sweep"]), g["wander_amplitude"], g["wander_time"])]
    for fm in structural_modes(pb):
        for a in AMPLITUDES_DEG:
            out.append(Program(f"mode {fm:.2f} Hz", fm, a))
            out.append(Program(f"steps about {fm:.2f} Hz", fm * STEP_RATIOS[0], a,
                               tuple(fm * r for r in STEP_RATIOS)))
    return out


# -- expected separation ------------------------------------------------------------------------

def _change(pb: Problem, base: FitResult, e: Effect, values: npt.ArrayLike) -> np.ndarray:
    """Whitened, nuisance-projected change (fit part, then held-out part) the term makes."""
    spec = e.apply(base.spec, np.asarray(values, dtype=float))
    pred = pb.predict(spec)
    ef = pb.evaluate(spec, "fit", pred=pred)
    eh = pb.evaluate(spec, "held", beta=base.fit.beta, pred=pred)
    return np.concatenate((base.fit.z - ef.z, base.held.z - eh.z))


def _columns(pb: Problem, base: FitResult, e: Effect, values: NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray]:
    """(change at ``values``, one column per parameter): for one parameter the same vector."""
    full = _change(pb, base, e, values)
    if len(values) == 1:
        return full, full[:, None]
    cols = []
    for j, p in enumerate(e.params):
        v = np.zeros(len(values))
        v[j] = values[j] if values[j] != 0 else DL.STEP * p.scale
        cols.append(_change(pb, base, e, v))
    return full, np.stack(cols, axis=1)


def _lambda(truth: np.ndarray, basis: np.ndarray, n_fit: int) -> float:
    """|truth - basis c|^2 with c fitted on the first ``n_fit`` entries (the fit part)."""
    c, *_ = np.linalg.lstsq(basis[:n_fit], truth[:n_fit], rcond=None)
    r = truth - basis @ c
    return float(r @ r)


def separations(pb: Problem, base: FitResult, a: RK.Candidate, b: RK.Candidate) -> tuple[float, float]:
    """(lambda_{A|B}, lambda_{B|A}) on ``pb`` about ``base`` for candidates ``a``, ``b``."""
    va = a.result.params_of(len(a.result.effects) - 1)[0]
    vb = b.result.params_of(len(b.result.effects) - 1)[0]
    ta, ca = _columns(pb, base, a.effect, va)
    tb, cb = _columns(pb, base, b.effect, vb)
    n_fit = len(base.fit.z)
    return _lambda(ta, cb, n_fit), _lambda(tb, ca, n_fit)


def program_config(cfg: dict, program: Program, duration: float) -> dict:
    """The validated configuration of the nominal model run with ``program``."""
    from ..model.config import validate

    c = copy.deepcopy(cfg)
    src = c.pop("source", None)
    c["gust"].update(program.gust(duration))
    c["run"]["duration"] = float(duration)
    out = validate(c, source=(src or {}).get("run_file"))
    out["source"] = src
    return out


def realization(pb: Problem, cfg: dict, program: Program, duration: float, a: RK.Candidate,
                b: RK.Candidate) -> tuple[float, float]:
    """(lambda_{A|B}, lambda_{B|A}) on the run of ``program`` for ``duration`` s at the seed of ``cfg``."""
    from ..model.pipeline import simulate_run

    c = program_config(cfg, program, duration)
    rec = from_run(simulate_run(c), source=f"design run ({program.describe()})")
    sim = Problem(rec, M.nominal_spec(c), fit_share=pb.fit_share, levels=pb.levels)
    return separations(sim, sim.nominal(), a, b)


def expected(pb: Problem, cfg: dict, program: Program, duration: float, a: RK.Candidate, b: RK.Candidate,
             realizations: int = REALIZATIONS) -> tuple[tuple, list]:
    """(mean (lambda_{A|B}, lambda_{B|A}) over the wander's realizations, each realization's);
    the first realization is the run at the seed of ``cfg`` (what the written run file does)."""
    lams = []
    for k in range(realizations):
        c = copy.deepcopy(cfg)
        c["run"]["seed"] = int(cfg["run"]["seed"]) + 1000 * k
        lams.append(realization(pb, c, program, duration, a, b))
    return tuple(float(v) for v in np.mean(lams, axis=0)), lams


@dataclass
class Option:
    program: Program
    lam_design: tuple           # (A|B, B|A) at DESIGN_S
    duration: float             # required, s (inf: beyond MAX_DURATION_S)

    @property
    def lam_min(self) -> float:
        return min(self.lam_design)


@dataclass
class Proposal:
    """The proposed run and what it is expected to give."""

    leader: str
    runner: str
    program: Program
    duration: float             # s
    expected: tuple             # (lambda_{A|B}, lambda_{B|A}) at that duration
    confirmed: bool             # expected simulated at that duration (else extrapolated)
    target: float
    on_recording: tuple         # (lambda_{A|B}, lambda_{B|A}) expected on the recording itself
    options: list
    realizations: list | None = None   # [(lambda_{A|B}, lambda_{B|A})] per wander realization (first: the run file's seed)

    @property
    def separation(self) -> float:
        return min(self.expected)

    def phrase(self) -> str:
        if not math.isfinite(self.duration):
            return f"no program searched separates them within {MAX_DURATION_S:.0f} s"
        enough = (f">= {self.target:.0f}: decisive at 100:1 with 95 % probability" if self.separation >= self.target
                  else f"short of the {self.target:.0f} that makes it decisive at 100:1 with 95 % probability")
        return (f"gust {self.program.describe()}, {self.duration:.0f} s: expected chi2 separation "
                f"{self.separation:.0f} ({enough})")

    def to_json(self) -> dict:
        fin = math.isfinite(self.duration)
        return {"candidates": [self.leader, self.runner], "program": self.program.describe(),
                "gust": self.program.gust(self.duration) if fin else None,
                "duration_s": self.duration if fin else None,
                "expected_separation": {"leader_true": self.expected[0], "runner_true": self.expected[1]},
                "expected_separation_realizations": [{"leader_true": x, "runner_true": y}
                                                     for x, y in (self.realizations or [])],
                "target_separation": self.target, "confirmed_by_simulation": self.confirmed,
                "expected_on_this_recording": {"leader_true": self.on_recording[0],
                                               "runner_true": self.on_recording[1]},
                "options": [{"program": o.program.describe(), "name": o.program.name,
                             "expected_separation_design_s": o.lam_min, "design_s": DESIGN_S,
                             "required_duration_s": o.duration if math.isfinite(o.duration) else None}
                            for o in self.options]}


def _required(lam: float, target: float, cycle: float) -> float:
    if lam <= 0:
        return math.inf
    t = max(DESIGN_S * target / lam, 4.0)
    t = math.ceil(t / cycle - 1e-9) * cycle
    return float(t) if t <= MAX_DURATION_S else math.inf


def propose(pb: Problem, base: FitResult, cfg: dict, a: RK.Candidate, b: RK.Candidate,
            progress: bool = False) -> Proposal:
    """Search :func:`programs` for the shortest run that separates candidates ``a`` and ``b``."""
    from tqdm import tqdm

    target = target_separation()
    opts = []
    for prog in tqdm(programs(cfg, pb), desc="test design", leave=False, disable=not progress):
        lam, _ = expected(pb, cfg, prog, DESIGN_S, a, b)
        opts.append(Option(prog, lam, _required(min(lam), target, prog.cycle)))
    opts.sort(key=lambda o: (o.duration, -o.lam_min))
    best = opts[0]
    dur, lam, each, confirmed = _confirm(pb, cfg, best, target, a, b)
    return Proposal(a.key, b.key, best.program, dur, lam, confirmed, target, separations(pb, base, a, b), opts,
                    each)


def _confirm(pb: Problem, cfg: dict, best: Option, target: float, a: RK.Candidate, b: RK.Candidate, tries: int = 3):
    """(duration, expected separations, simulated?) of the chosen option: a duration up to
    CONFIRM_MAX_S is simulated and lengthened (whole cycles) while the separation falls short;
    a longer one is extrapolated in proportion to its length."""
    dur, cycle = best.duration, best.program.cycle
    for _ in range(tries):
        if not (math.isfinite(dur) and dur <= CONFIRM_MAX_S):
            break
        lam, each = expected(pb, cfg, best.program, dur, a, b)
        if min(lam) >= target:
            return dur, lam, each, True
        longer = max(dur + cycle, math.ceil(dur * target / max(min(lam), 1e-12) / cycle - 1e-9) * cycle)
        dur = float(longer) if longer <= MAX_DURATION_S else math.inf
    if not math.isfinite(dur):
        return dur, best.lam_design, [], False
    if dur <= CONFIRM_MAX_S:
        return (dur, *expected(pb, cfg, best.program, dur, a, b), True)
    return dur, tuple(v * dur / DESIGN_S for v in best.lam_design), [], False


def write_run_config(model_path: str, proposal: Proposal, out_path: str) -> str:
    """A run file of the proposed program: the model file with its gust, duration and name
    replaced (sim time; rig path made absolute), ready for ``store-rig launch``."""
    import yaml

    from ..errors import UserError
    from ..util import yamlio

    if not math.isfinite(proposal.duration):
        raise UserError(f"no gust program separates {proposal.leader} from {proposal.runner} within "
                        f"{MAX_DURATION_S:.0f} s: no run configuration written")
    with open(model_path) as fh:
        doc = yamlio.safe_load(fh)
    rig = doc.get("rig")
    if isinstance(rig, str) and not os.path.isabs(rig):
        doc["rig"] = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(model_path)), rig))
    doc.setdefault("run", {})
    doc["run"].update({"name": "design_test", "duration": float(proposal.duration), "mode": "sim_time"})
    doc.setdefault("gust", {}).update(proposal.program.gust(proposal.duration))
    head = (f"# Proposed test run: tells {proposal.leader} from {proposal.runner}\n"
            f"# {proposal.phrase()}\n"
            f"# (expected chi2 separation {proposal.expected[0]:.1f} if {proposal.leader} is true, "
            f"{proposal.expected[1]:.1f} if {proposal.runner} is true)\n")
    os.makedirs(os.path.dirname(os.path.abspath(out_path)) or ".", exist_ok=True)
    with open(out_path, "w") as fh:
        fh.write(head + yaml.safe_dump(doc, sort_keys=False))
    return out_path
