"""``store-rig design-test <bag> --model <config>``: the next run that tells two answers apart.

Simulates the recording against the nominal model and ranks the library's terms, as
``diagnose`` does; takes the two best significant deterministic candidates, states the
evidence between them (chi^2 difference, likelihood ratio), searches the gust programs the
rig runs for the one that separates them soonest (:mod:`store_rig.mismatch.design`), prints
the program, the required duration and the expected chi^2 separation, and writes a run file
of it (``--out``) that ``store-rig launch`` runs as it is.

Exit status: 0 done, 2 unusable input or nothing to separate (fewer than two significant terms).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "design-test", help="propose the gust program and duration that separate the two best candidate terms",
        description="Rank the candidate terms of a recording against the nominal model; for the two best, "
                    "search the gust programs for the shortest run whose expected chi2 separation makes the "
                    "naming decisive, and write its run configuration.")
    p.add_argument("bag", help="bag folder (or .mcap) with /sensors/* streams")
    p.add_argument("--model", required=True, metavar="CONFIG", help="nominal model: a run configuration")
    p.add_argument("--out", default="design_test.yaml", metavar="RUN.yaml",
                   help="run configuration of the proposed test (default design_test.yaml)")
    p.add_argument("--json", metavar="OUT.json", help="write the candidates and the proposal as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import math
    import os

    from ..errors import UserError
    from ..mismatch import ambiguity as AMB
    from ..mismatch import design
    from ..mismatch import rank as RK
    from ..mismatch.bagio import read_recording
    from ..mismatch.simulate import simulate_nominal
    from ..model.config import load_run
    from ..offline.diagnose_bag import check_samples, note_integrity

    if not os.path.exists(args.bag):
        raise UserError(f"{args.bag}: no such bag")
    cfg = load_run(args.model)
    rec = read_recording(args.bag)
    check_samples(rec, args.bag)
    note_integrity(args.bag, rec)
    step1 = simulate_nominal(rec, cfg)
    pb, nom = step1.problem, step1.nominal
    ranking = RK.rank(pb, nom, progress=not args.quiet)
    sig = [c for c in ranking if c.significant and not c.effect.stochastic]
    if len(sig) < 2:
        raise UserError(f"{args.bag}: {len(sig)} significant deterministic term(s) against this model: "
                        "nothing to tell apart")
    a, b = sig[0], sig[1]
    n_fit = pb.segments["fit"].whitener.dof
    amb = AMB.evidence(a, b, n_fit)
    amb.proposal = design.propose(pb, nom, cfg, a, b, progress=not args.quiet)
    p = amb.proposal
    state = "ambiguous" if amb.delta < amb.threshold else "decisive already"
    print(f"candidates: {a.key} (score {a.score:.1f}) and {b.key} (score {b.score:.1f}): chi2 difference "
          f"{amb.delta:.1f}, likelihood ratio {amb.likelihood_ratio:.3g} ({state}; decisive from "
          f"{amb.odds:.0f}:1 = {amb.threshold:.2f})")
    print(f"expected separation on this recording: {p.on_recording[0]:.1f} if {a.key} is true, "
          f"{p.on_recording[1]:.1f} if {b.key} is true")
    print(f"{'program':<72}{'sep. ' + str(int(design.DESIGN_S)) + ' s':>10}{'duration':>10}")
    for o in p.options:
        dur = f"{o.duration:.0f} s" if math.isfinite(o.duration) else "-"
        print(f"{o.program.describe():<72}{o.lam_min:>10.1f}{dur:>10}")
    print(f"proposed: {p.phrase()}" + ("" if p.confirmed else " (extrapolated from the design length)"))
    path = design.write_run_config(args.model, p, args.out)
    print(f"run configuration: {path}  (store-rig launch {path})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(AMB.to_json(amb), fh, indent=2)
            fh.write("\n")
        print(f"JSON: {args.json}")
    return 0
