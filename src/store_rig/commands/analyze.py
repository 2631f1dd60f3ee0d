"""``store-rig analyze <bag> [--json]``: re-run identification and LCO detection on a bag.

No DDS: the bag is read directly (:mod:`store_rig.bag`) and the recorded sensor blocks are
fed, in their recorded order, to the same :class:`store_rig.ident.OnlineIdentifier` and
:class:`store_rig.monitor.lco.LcoDetector` the nodes run; the results are compared with the ones
the nodes published live into the bag.  The JSON document is specified in
``docs/analyze-json.md`` (schema ``store_rig.analyze/1``).

Several bags (or a folder of bags, or a quoted glob) are analysed in one command, each a task
on ``--jobs`` local processes or a Dask cluster (``--scheduler``): one line per bag (live =
offline, coefficients), ``--json``: ``{"runs": [document or {"bag", "error"}]}``; a bag that
cannot be analysed gets its one-line error and exit 2, the others are still done.

Exit codes: 0 done; 1 with ``--require-live-equal`` when the live results in the bag differ
from the offline ones by more than ``--live-tolerance`` (or are absent); 2 the bag cannot be analysed (unreadable, no run
configuration, none of the needed topics).
"""
from __future__ import annotations

import json
import math
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

    from ..ident.live_tolerance import LiveTolerance
    from ..offline.analysis import Analysis


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "analyze", help="identification and LCO detection over a recorded bag, offline",
        description="Feed the recorded sensor streams of a bag to the live identifier and LCO detector "
                    "(no DDS), print or write the coefficients (per method, with standard errors), the C(k) "
                    "points of a gust sweep, the LCO events and the comparison with the results published "
                    "live in the bag.")
    p.add_argument("bag", nargs="+", help="bag folder, its metadata.yaml, or the .mcap file; several bags, a "
                   "folder of bags or a quoted glob analyse them all (one table; --json: {\"runs\": [...]})")
    p.add_argument("--jobs", type=int, default=None, help="several bags: local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDR", help="several bags: Dask scheduler address (tcp://host:port)")
    p.add_argument("--json", nargs="?", const="-", metavar="FILE",
                   help="write the JSON document (docs/analyze-json.md) to FILE, or to stdout without FILE")
    p.add_argument("--cycles", action="store_true", help="include the per-cycle results in the JSON")
    p.add_argument("--no-lco", action="store_true", help="skip the LCO detector")
    p.add_argument("--excitation", default="gust_probe", metavar="CHANNEL",
                   help="sensor channel the LCO detector takes as the measured excitation: a periodic response "
                        "locked to it is 'forced', not a limit cycle (the lco_detector node's excitation_channel; "
                        "'none' for no such test; default gust_probe)")
    p.add_argument("--live-tolerance", default="auto", metavar="auto|exact|cross-machine|REL",
                   help="how closely the live results must equal the offline ones: exact (bit-identical, "
                        "what holds on the machine that recorded the bag), cross-machine (bounds derived from "
                        "the estimators' numerics, docs/analyze-json.md), a relative bound REL for every "
                        "field, or auto (default): exact if the bag's recording host is like this machine, "
                        "else cross-machine")
    p.add_argument("--require-live-equal", action="store_true",
                   help="exit 1 unless the bag's live identification results equal the offline ones "
                        "within --live-tolerance")
    p.add_argument("--bode", metavar="PNG", help="write the Bode plot of the C(k) points here")
    p.add_argument("--loops", metavar="PNG", help="write the hysteresis loops of the last valid cycle here")
    p.set_defaults(func=run)


def _progress():
    try:
        from tqdm import tqdm
    except ImportError:       # pragma: no cover
        return None, None
    bar = tqdm(desc="analyze", unit=" msg", file=sys.stderr, mininterval=0.5, leave=False)
    state = {"n": 0}

    def step(n: int) -> None:
        bar.update(n - state["n"])
        state["n"] = n

    return step, bar


def _json_not_a_bag(args: argparse.Namespace) -> None:
    """``--json`` takes an optional FILE, so in ``--json run_a run_b`` argparse reads run_a as
    FILE.  A bag (a folder, .mcap, .db3 or metadata.yaml) is never a JSON destination -- writing
    there would overwrite a recording -- so it is handed back to the bags and JSON goes to stdout."""
    j = args.json
    if j and j != "-" and (os.path.isdir(j) or j.endswith((".mcap", ".db3", ".yaml", ".zstd"))):
        args.bag = [j, *args.bag]
        args.json = "-"


def run(args: argparse.Namespace) -> int:
    from ..errors import UserError
    from ..ident import live_tolerance
    from ..model.sensors import CHANNELS
    from ..offline.replay import analyze_bag

    try:
        tolerance = live_tolerance.parse(args.live_tolerance)
    except ValueError as exc:
        raise UserError(f"--live-tolerance: {exc}") from None

    if args.excitation not in ("", "none") and args.excitation not in CHANNELS:
        raise UserError(f"--excitation: unknown channel {args.excitation!r} (known: {', '.join(CHANNELS)}, or none)")
    from ..offline import batch

    _json_not_a_bag(args)
    bags = batch.expand(args.bag)
    if len(bags) > 1 or args.scheduler:
        return run_many(bags, args, tolerance)
    args.bag = bags[0]
    step, bar = _progress() if sys.stderr.isatty() else (None, None)
    try:
        a = analyze_bag(args.bag, lco=not args.no_lco, tolerance=tolerance, progress=step,
                        excitation=None if args.excitation in ("", "none") else args.excitation)
    finally:
        if bar is not None:
            bar.close()
    doc = a.to_json(per_cycle=args.cycles)
    if args.json:
        text = json.dumps(doc, indent=2, allow_nan=False, default=_default)
        if args.json == "-":
            print(text)
        else:
            with open(args.json, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
    if not args.json or args.json != "-":
        print(format_text(doc))
    if args.bode:
        _bode(a, args.bode)
    if args.loops:
        _loops(a, args.loops)
    if args.require_live_equal:
        cmp = doc["live_comparison"]["identification"]
        if not cmp or not cmp.get("equal"):
            print("store-rig analyze: live identification results absent or different from the offline ones"
                  + (f" ({_policy(cmp)})" if cmp else ""), file=sys.stderr)
            return 1
    return 0


def analyze_doc(bag: str, lco: bool, tolerance: LiveTolerance | str, excitation: str | None,
                per_cycle: bool = False) -> dict:
    """The analysis document of one bag (worker side of a campaign)."""
    from ..offline.replay import analyze_bag

    return analyze_bag(bag, lco=lco, tolerance=tolerance, excitation=excitation).to_json(per_cycle=per_cycle)


def _coefficients(doc: dict) -> str:
    """The coefficients of the first method of every identified run, with standard errors."""
    out = []
    for r in (doc["identification"] or {}).get("runs", []):
        blk = next(iter((r["lift" if r["coefficient"] == "L" else "moment"] or {}).values()), None)
        if blk:
            out.append(", ".join(f"{n} {_fmt(v['value'])} +- {_fmt(v['stderr'], '.2g')}"
                                 for n, v in blk["coefficients"].items()))
    return "; ".join(out) or "-"


def run_many(bags: list, args: argparse.Namespace, tolerance: LiveTolerance | str) -> int:
    """Every bag analysed as one task (local processes or Dask); one table, one JSON."""
    import functools
    import os

    from ..errors import UserError
    from ..offline import batch

    batch.check_jobs(args.jobs)
    if args.bode or args.loops:
        raise UserError("--bode and --loops plot one bag; give one bag, or leave them out")
    task = functools.partial(analyze_doc, lco=not args.no_lco, tolerance=tolerance, per_cycle=args.cycles,
                             excitation=None if args.excitation in ("", "none") else args.excitation)
    results = batch.run_all(task, [os.path.abspath(b) for b in bags], jobs=args.jobs, scheduler=args.scheduler,
                            desc="analyze")
    print(f"{'run':<28} {'live = offline':<15} coefficients")
    for b, (doc, err) in zip(bags, results):
        name = os.path.basename(os.path.normpath(b))
        if err is not None:
            print(f"{name:<28} error: {err}")
            continue
        cmp = doc["live_comparison"]["identification"]
        live = "-" if not cmp else ("equal" if cmp["equal"] else "DIFFERENT")
        print(f"{name:<28} {live:<15} {_coefficients(doc)}")
    if args.json:
        runs = [doc if err is None else {"bag": b, "error": err} for b, (doc, err) in zip(bags, results)]
        text = json.dumps({"runs": runs}, indent=2, allow_nan=False, default=_default)
        if args.json == "-":
            print(text)
        else:
            with open(args.json, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
    failed = sum(1 for _, e in results if e is not None)
    if failed:
        print(f"store-rig analyze: {failed} of {len(bags)} bag(s) could not be analysed", file=sys.stderr)
        return 2
    if args.require_live_equal:
        differ = [os.path.basename(os.path.normpath(b)) for b, (doc, _) in zip(bags, results)
                  if not (doc["live_comparison"]["identification"] or {}).get("equal")]
        if differ:
            print(f"store-rig analyze: live identification results absent or different from the offline ones in "
                  f"{', '.join(differ)}", file=sys.stderr)
            return 1
    return 0


def _policy(cmp: dict | None) -> str:
    """'tolerance NAME: reason' of a comparison block."""
    p = (cmp or {}).get("tolerance_policy") or {}
    return f"tolerance {p.get('name', '?')}: {p.get('reason') or 'as given'}"


def _default(o: object):
    import numpy as np

    if isinstance(o, np.generic):
        v = o.item()
        return v if not isinstance(v, float) or math.isfinite(v) else None
    if isinstance(o, np.ndarray):
        return [_default(v) for v in o.tolist()]
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _fmt(v: float | None, spec: str = ".4g") -> str:
    return "-" if v is None else format(v, spec)


def format_text(doc: dict) -> str:
    """Human-readable summary of the analysis document."""
    lines = [f"bag: {doc['bag']}", f"run: {doc['run']['name']} ({doc['run']['dof_mode']}, "
             f"u = {doc['run']['airspeed']:g} m/s, theta0 = {doc['run']['theta0_deg']:g} deg, "
             f"gust {doc['run']['gust_frequency_hz']:g} Hz)"]
    for p in doc["problems"]:
        lines.append(f"note: {p}")
    idn = doc["identification"]
    if idn:
        c = idn["cycles"]
        lines.append(f"identification of C_{idn['coefficient']}: {c['reports']} cycle reports, valid: "
                     + ", ".join(f"{m} {n}" for m, n in c["valid"].items()))
        for reason, n in sorted(c["invalid_reasons"].items(), key=lambda x: -x[1])[:6]:
            lines.append(f"  not identified ({n}x): {reason}")
        for r in idn["runs"]:
            z = "lift" if r["coefficient"] == "L" else "moment"
            lines.append(f"  run {r['t_start']:.2f}-{r['t_end']:.2f} s, {r['frequency_hz']:.3g} Hz, "
                         f"u = {r['airspeed']:g} m/s, theta0 = {r['theta0_deg']:g} deg ({r['step']}):")
            for m, blk in (r[z] or {}).items():
                vals = ", ".join(f"{n} = {_fmt(v['value'])} +- {_fmt(v['stderr'], '.2g')}"
                                 for n, v in blk["coefficients"].items())
                lines.append(f"    {m:13s} {vals}   [{blk['cycles']} cycles; {blk['how']}]")
    if doc["ck"]:
        lines.append("C(k) (3 sigma):            k     gain            phase, deg       Theodorsen gain/phase")
        for p in doc["ck"]:
            lines.append(f"  C_{p['coefficient']} {p['frequency_hz']:7.3f} Hz  {p['k']:.4f}  {p['gain']:.4f} +- "
                         f"{3 * p['gain_sigma']:.4f}  {p['phase_deg']:8.2f} +- {3 * p['phase_sigma_deg']:.2f}"
                         f"   {p['theodorsen']['gain']:.4f} / {p['theodorsen']['phase_deg']:.2f}")
    lco = doc["lco"]
    if lco:
        lines.append(f"LCO detector on {lco['channel']}: {lco['reports']} reports, "
                     + ", ".join(f"{k} {v}" for k, v in lco["counts"].items()))
        for e in lco["events"][-8:]:
            lines.append(f"  t = {e['t']:.2f} s: {e['class']}, amplitude {_fmt(e['amplitude_peak'])}, "
                         f"f = {_fmt(e['frequency_hz'])} Hz, u = {_fmt(e['airspeed'])} m/s")
    fl = doc["flutter_speed"]
    if fl and fl.get("value") is not None:
        off = fl.get("offline") or {}
        steps = f", {off['steps']} sub-critical steps" if fl["source"] == "offline" else ""
        lines.append(f"predicted flutter speed (Zimmerman-Weissenburger): {fl['value']:.4g} +- "
                     f"{_fmt(fl['stderr'], '.2g')} m/s ({fl['source']}{steps})")
    elif fl and fl.get("offline"):
        lines.append(f"predicted flutter speed: none ({fl['offline']['steps']} sub-critical steps identified, "
                     "two are needed)")
    cmp = doc["live_comparison"]["identification"]
    if cmp:
        lines.append(f"live vs offline identification: {cmp['matched']}/{cmp['messages_live']} messages matched, "
                     f"max relative difference {cmp['max_rel_diff']:.3g} -> "
                     + ("EQUAL" if cmp["equal"] else f"DIFFERENT ({len(cmp['mismatches'])} mismatches)")
                     + f" ({_policy(cmp)})")
    else:
        lines.append("live vs offline identification: no live results in the bag")
    lc = doc["live_comparison"]["lco"]
    if lc:
        lines.append(f"live vs offline LCO: {lc['matched']}/{lc['messages_live']} matched, max relative difference "
                     f"{lc['max_rel_diff']:.3g} -> " + ("EQUAL" if lc["equal"] else "DIFFERENT"))
    t = doc["timing"]
    if t["speed_x_real_time"]:
        lines.append(f"analysed {t['data_seconds']:.1f} s of data in {t['cpu_seconds']:.2f} s CPU "
                     f"({t['speed_x_real_time']:.0f}x real time, counting the one-off loading of the compiled "
                     "kernels in a new process; throughput without it: bench/results/analyze_speed.md)")
    return "\n".join(lines)


def _bode(a: Analysis, path: str) -> None:
    from ..ident.freqresp import bode_plot, onera_ck
    from ..model.params import rig_params

    if not a.ck:
        print(f"no C(k) points: {path} not written", file=sys.stderr)
        return
    rp = rig_params(a.cfg)
    z = a.ck[0].coefficient
    lam, dl, slope = (rp.lambda_L, rp.delta_L, rp.a_L) if z == "L" else (rp.lambda_M, rp.delta_M, rp.a_M)
    bode_plot(a.ck, path, {"ONERA Eq. (8), configured": lambda k: onera_ck(k, lam, dl, slope)},
              title=f"C(k) of C_{z}, {a.cfg['run']['name']}")
    print(f"Bode plot: {path}")


def _loops(a: Analysis, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    last = {}
    for rep in a.reports:
        for m, r in rep.methods.items():
            if r.valid and r.loop_alpha.size:
                last[m] = (rep, r)
    if not last:
        print(f"no valid cycle: {path} not written", file=sys.stderr)
        return
    fig, axes = plt.subplots(1, len(last), figsize=(5.5 * len(last), 4.2), squeeze=False)
    for ax, (m, (rep, r)) in zip(axes[0], sorted(last.items())):
        ax.plot(np.degrees(r.loop_alpha), r.loop_measured, "--", lw=1, label="measured")
        ax.plot(np.degrees(r.loop_alpha), r.loop_simulated, "-", lw=1.2, label="re-simulated")
        ax.set_xlabel("alpha, deg")
        ax.set_ylabel(f"C_{rep.coefficient}")
        ax.set_title(f"{m}, {rep.t_start:.2f}-{rep.t_end:.2f} s ({r.cycles} cycles)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"hysteresis loops: {path}")
