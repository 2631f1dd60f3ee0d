"""``store-rig diagnose <bag> --model <config>``: find the physics a recording has and the model lacks.

Reads only the bag's sensor streams and run conditions (not the configuration it may carry)
and the nominal model configuration; runs the six steps of :mod:`store_rig.mismatch`:
simulate with the measured gust, locate the residual, rank the library's candidate terms,
fit the chosen ones, show held-out NRMSE / information criterion / whiteness, and print the
ten-second summary.  ``--json`` writes the findings in the fixed schema, ``--report`` a folder
with report.md, the figures and the same JSON.

Several bags (or a folder of bags, or a quoted glob) are diagnosed as a campaign
(:mod:`.diagnose_many`): in parallel on ``--jobs`` local processes or on a Dask cluster
(``--scheduler``), with one summary table, one combined JSON and one HTML index.

Exit status: 0 when the diagnosis ran (whatever it found), 2 for unusable input (bag,
configuration, or recording and configuration describing different runs; in a campaign:
any bag that could not be diagnosed, the others still are).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from ..offline.diagnose_bag import diagnose_bag

if TYPE_CHECKING:
    import argparse



def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "diagnose", help="locate and name the physics missing from the model of a recording",
        description="Compare a recording with the nominal model driven by the measured gust, locate the "
                    "residual (equation, frequency, time, state), name the missing physics from a library "
                    "of terms, estimate it with uncertainty and show the held-out fit improve.")
    p.add_argument("bag", nargs="+",
                   help="bag folder (or .mcap) with /sensors/* streams; several bags, a folder of bags or a "
                        "quoted glob diagnose them all (a campaign: one summary table and one report)")
    p.add_argument("--model", required=True, metavar="CONFIG",
                   help="nominal model: a run configuration (e.g. config/runs/identification_moment.yaml)")
    p.add_argument("--json", metavar="OUT.json", help="write the findings as JSON")
    p.add_argument("--report", metavar="DIR", help="write report.md, figures and diagnosis.json to DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--jobs", type=int, default=None, help="campaign: local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDR", help="campaign: Dask scheduler address (tcp://host:port)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os

    from ..mismatch import report
    from ..offline import batch

    bags = batch.expand(args.bag)
    if len(bags) > 1 or args.scheduler:
        from . import diagnose_many

        return diagnose_many.run(bags, args)
    args.bag = bags[0]
    d = diagnose_bag(args.bag, args.model, progress=not args.quiet)
    print(d.summary)
    print(f"verdict: {d.verdict}")
    if args.json:
        report.write_json(d, args.json)
        print(f"JSON: {args.json}")
    if args.report:
        files = report.write_report(d, args.report)
        print(f"report: {os.path.join(args.report, 'report.md')} ({len(files)} files)")
    return 0
