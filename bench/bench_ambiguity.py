"""Calibration of the expected separation of two candidate terms (``store_rig.mismatch.design``).

The ambiguous run of ``tests/test_mismatch_ambiguity.py`` (pitch only, identification gust
6.2 Hz, 8 s, 4e-5 N m bearing friction) is made at several seeds by the code the node suite runs
(``pipeline.simulate_run``; the node suite's sim-time output equals it exactly), ranked, and
the observed score difference of friction over a damping error is set beside the separation the
design expects on that recording.  Then the program ``design`` proposes (from the first seed) is
run at the same seeds with the same friction: the observed separations against the one expected
for that seed's realization of the program (its amplitude wander is random), and how many runs
are decisive (difference >= 9.21; the design aims at 95 %).  With
Delta ~ N(lambda, 4 lambda), (Delta - lambda) / (2 sqrt(lambda)) should scatter about 0 with
unit spread.

    python bench/bench_ambiguity.py --seeds 8 --out bench/results/ambiguity
"""
from __future__ import annotations

import argparse
import copy
import math
import os
import sys
import tempfile
import time

import numpy as np
import yaml

from store_rig.mismatch import ambiguity as AMB
from store_rig.mismatch import design as D
from store_rig.mismatch import rank as RK
from store_rig.mismatch import suite as S
from store_rig.mismatch.recording import from_run
from store_rig.mismatch.simulate import simulate_nominal
from store_rig.model.config import load_run
from store_rig.model.pipeline import simulate_run

FRICTION = 4.0e-5
LEADER, RUNNER = "pitch_coulomb_friction@pitch", "damping_error@pitch"


def _truth(cfg: dict, seed: int) -> dict:
    c = copy.deepcopy(cfg)
    c["run"]["seed"] = seed
    c["rig"]["extra_physics"]["pitch_coulomb_friction"] = FRICTION
    return c


def _pair(cfg: dict, truth: dict):
    """(problem, nominal, friction candidate, damping candidate) of the run ``truth`` makes."""
    rec = from_run(simulate_run(truth))
    s1 = simulate_nominal(rec, cfg)
    r = RK.rank(s1.problem, s1.nominal)
    by = {c.key: c for c in r}
    return s1.problem, s1.nominal, by[LEADER], by[RUNNER]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--out", default="bench/results/ambiguity")
    args = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix="bench_ambiguity_")
    doc = S.model_yaml("pitch", 8.0, gust_program="identification", seed=42)
    model = os.path.join(tmp, "model.yaml")
    with open(model, "w") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    cfg = load_run(model)
    t0 = time.time()
    rows_one, rows_design, proposal = [], [], None
    seeds = [42 + 1000 * i for i in range(args.seeds)]
    for seed in seeds:
        pb, nom, a, b = _pair(cfg, _truth(cfg, seed))
        delta = AMB.evidence(a, b, pb.segments["fit"].whitener.dof).delta
        lam = D.separations(pb, nom, a, b)[0]
        rows_one.append((seed, delta, lam))
        if proposal is None:
            proposal = D.propose(pb, nom, cfg, a, b)
    run = D.write_run_config(model, proposal, os.path.join(tmp, "design.yaml"))
    dcfg = load_run(run)
    for seed in seeds:
        scfg = copy.deepcopy(dcfg)
        scfg["run"]["seed"] = seed
        pb, nom, a, b = _pair(scfg, _truth(dcfg, seed))
        # the wander is random: each seed's realization of the program has its own expectation
        lam = D.realization(pb, scfg, proposal.program, proposal.duration, a, b)[0]
        rows_design.append((seed, AMB.evidence(a, b, pb.segments["fit"].whitener.dof).delta, lam))
    wall = time.time() - t0

    def table(rows):
        out = ["| seed | observed difference | expected lambda (this realization) | (obs - exp) / (2 sqrt(lambda)) "
               "| decisive |",
               "|---|---|---|---|---|"]
        z = []
        for seed, d, lam in rows:
            z.append((d - lam) / (2 * math.sqrt(lam)))
            out.append(f"| {seed} | {d:.1f} | {lam:.1f} | {z[-1]:+.2f} | {'yes' if d >= RK.AMBIGUITY else 'no'} |")
        dec = sum(d >= RK.AMBIGUITY for _, d, _ in rows)
        out += ["", f"normalised deviation: mean {np.mean(z):+.2f}, rms {math.sqrt(np.mean(np.square(z))):.2f}; "
                f"decisive {dec}/{len(rows)}"]
        return out

    lines = ["# Expected separation of two candidate terms: calibration", "",
             f"Command: `python bench/bench_ambiguity.py --seeds {args.seeds} --out {args.out}` "
             f"({wall:.0f} s wall on {os.cpu_count()} cores)", "",
             f"Pitch only, 25.7 m/s, identification gust 6.2 Hz 1 deg 3 % wander, 8 s, bearing friction "
             f"{FRICTION:g} N m; {LEADER} against {RUNNER} (score difference = chi2 difference).", "",
             "## The one-frequency run", ""] + table(rows_one) + [
             "", f"## The proposed run: {proposal.phrase()}", ""] + table(rows_design) + [""]
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out + ".md", "w") as fh:
        fh.write("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
