"""``store-rig diagnose`` over many bags: one task per bag, a summary table, one report.

Each bag is diagnosed on its own (:func:`.diagnose.diagnose_bag`) in a worker process (or on
a Dask worker); the summary has one row per bag: run, verdict, parameters with standard
errors, and the held-out gain (whitened held-out chi^2 drop from the nominal to the final
model, and the held-out NRMSE of the first finding's channel before -> after).  A bag that
cannot be diagnosed gets its one-line error in the table and the exit status is 2; the
others are still done.  ``--json`` writes ``{"runs": [...]}`` (per bag its diagnosis JSON or
its error), ``--report DIR`` a report folder per bag under DIR and ``DIR/index.html``
with the summary table.
"""
from __future__ import annotations

import functools
import json
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse


def run_name(bag: str) -> str:
    """A bag's run name: its folder (or file) name."""
    return os.path.basename(os.path.normpath(bag)) or bag


def row(bag: str, model: str, report_root: str | None = None) -> dict:
    """Diagnose one bag; the summary row and the diagnosis JSON (worker side, picklable)."""
    from ..mismatch import report
    from ..offline.diagnose_bag import diagnose_bag

    d = diagnose_bag(bag, model)
    ic = report.information(d)
    doc = report.to_json(d)
    first = d.findings[0] if d.findings else None
    params = "; ".join(f"{k} {v:.4g} +- {e:.2g} {u}" for f in d.findings for k, (v, e, u) in f.parameters.items())
    out = {"bag": bag, "run": run_name(bag), "verdict": d.verdict, "status": d.status,
           "parameters": params or "-", "heldout_chi2_drop": ic["chi2_held_nominal"] - ic["chi2_held_final"],
           "heldout_nrmse": ([first.channel, first.heldout_nrmse_before, first.heldout_nrmse_after]
                             if first else None),
           "diagnosis": doc}
    if report_root:
        folder = os.path.join(report_root, out["run"])
        report.write_report(d, folder)
        out["report"] = os.path.join(out["run"], "index.html")
    return out


def _gain(r: dict) -> str:
    g = f"chi2 -{r['heldout_chi2_drop']:.0f}"
    if r["heldout_nrmse"]:
        c, b, a = r["heldout_nrmse"]
        g += f", {c} NRMSE {100 * b:.2f} -> {100 * a:.2f} %"
    return g


def table(bags: list, results: list) -> list[list[str]]:
    """[run, verdict, parameters, held-out gain] per bag; an error in the verdict column."""
    rows = []
    for bag, (r, err) in zip(bags, results):
        if err is not None:
            rows.append([run_name(bag), f"error: {err}", "-", "-"])
        else:
            rows.append([r["run"], r["verdict"], r["parameters"], _gain(r)])
    return rows


def _short(text: str, n: int) -> str:
    return text if len(text) <= n else text[:n - 3] + "..."


def print_table(rows: list) -> None:
    print(f"{'run':<28} {'verdict':<60} {'parameters':<44} held-out gain")
    for run, verdict, params, gain in rows:
        if verdict.startswith("error: "):
            print(f"{_short(run, 28):<28} {verdict}")
            continue
        print(f"{_short(run, 28):<28} {_short(verdict, 60):<60} {_short(params, 44):<44} {gain}")


def write_index(folder: str, bags: list, results: list, rows: list) -> str:
    from ..util.htmlreport import Report

    rep = Report(folder, f"Diagnosis campaign: {len(bags)} recordings")
    rep.table(["run", "verdict", "parameters", "held-out gain", "report"],
              [r + [res[0]["report"] if res[0] and "report" in res[0] else "-"] for r, res in zip(rows, results)])
    return rep.write()


def run(bags: list, args: argparse.Namespace) -> int:
    from ..offline import batch

    batch.check_jobs(args.jobs)
    report_root = os.path.abspath(args.report) if args.report else None
    task = functools.partial(row, model=os.path.abspath(args.model), report_root=report_root)
    results = batch.run_all(task, [os.path.abspath(b) for b in bags], jobs=args.jobs, scheduler=args.scheduler,
                            progress=not args.quiet, desc="diagnose")
    rows = table(bags, results)
    print_table(rows)
    if args.json:
        doc = {"runs": [{**r, "bag": b} if r else {"bag": b, "error": e} for b, (r, e) in zip(bags, results)]}
        with open(args.json, "w") as fh:
            json.dump(doc, fh, indent=2)
            fh.write("\n")
        print(f"JSON: {args.json}")
    if report_root:
        print(f"report: {write_index(report_root, bags, results, rows)}")
    failed = sum(1 for _, e in results if e is not None)
    if failed:
        print(f"store-rig diagnose: {failed} of {len(bags)} bag(s) could not be diagnosed", file=sys.stderr)
        return 2
    return 0
