"""``store-rig sweep``: LCO amplitude and frequency against airspeed, no gust.

Continuation sweeps by default: the airspeed is stepped up through ``--u`` and each point
starts from the previous point's final state; ``--down`` adds the sweep downward from the
top speed (jumps and hysteresis show as a difference between the two).  ``--independent``
starts every point from the perturbed static equilibrium instead.  Tasks run in parallel
on the local cores, or on a running Dask cluster with ``--scheduler``.  Writes sweep.csv,
sweep.json and lco_*.png to ``--out``.
"""
from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

from .flutter import MODELS, check_airspeeds, check_theta0, check_workers, load_analysis_config, parse_range, rig_for

if TYPE_CHECKING:
    import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="nonlinear response (LCO) against airspeed, swept up/down",
                       description=__doc__)
    p.add_argument("config", help="rig file (e.g. config/rig_flutter.yaml) or run file")
    p.add_argument("--u", required=True, metavar="START:STOP:STEP", help="airspeeds, m/s")
    p.add_argument("--theta0", type=float, nargs="+", metavar="DEG",
                   help="initial pitch angles, deg (default: the config's run.theta0_deg)")
    p.add_argument("--model", choices=MODELS + ("both",), default=None,
                   help="aerodynamic model (default: the config's run.aero_model)")
    p.add_argument("--down", action="store_true", help="also sweep down from the top speed")
    p.add_argument("--independent", action="store_true",
                   help="every point from the perturbed equilibrium (no continuation)")
    p.add_argument("--duration", type=float, default=600.0, help="simulated time per point, s")
    p.add_argument("--window", type=float, default=60.0, help="analysed final window, s")
    p.add_argument("--perturb", type=float, default=1.0, metavar="DEG",
                   help="pitch perturbation of a start from equilibrium, deg")
    p.add_argument("--sample-rate", type=float, default=800.0, help="output rate, Hz")
    p.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    p.add_argument("--out", default="sweep_out", metavar="DIR", help="output folder")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..stability import response, sweep

    cfg = load_analysis_config(args.config)
    speeds = parse_range(args.u, "--u", max_points=sweep.MAX_POINTS)
    check_airspeeds(speeds)
    check_workers(args.workers)
    models = MODELS if args.model == "both" else (args.model or cfg["run"]["aero_model"],)
    thetas = args.theta0 if args.theta0 else [cfg["run"]["theta0_deg"]]
    check_theta0(thetas)
    settings = response.ResponseSettings(
        duration=args.duration, dt=1.0 / args.sample_rate if args.sample_rate else math.inf, window=args.window,
        perturb_phi_deg=args.perturb, substeps=cfg["plant"]["substeps"])
    sweep.check_settings(settings, n_points=len(speeds) * len(models) * len(thetas) * (2 if args.down else 1))
    rps = [rig_for(cfg, m, t) for m in models for t in thetas]
    branches = sweep.make_branches(rps, speeds, settings, down=args.down,
                                   independent=args.independent)
    results = sweep.run(branches, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.no_progress)
    meta = {"config": os.path.abspath(args.config), "u": args.u, "theta0_deg": thetas,
            "models": list(models), "duration_s": args.duration, "window_s": args.window,
            "sample_rate_hz": args.sample_rate, "perturb_deg": args.perturb,
            "mode": "independent" if args.independent else ("up+down" if args.down else "up")}
    paths = sweep.write_results(branches, results, args.out, meta)
    table = sweep.rows(branches, results)
    print(f"{'model':<13}{'theta0':>7} {'dir':<5}{'u':>7} {'class':<16}{'peak':>8}{'rms':>8}"
          f"{'f, Hz':>8}{'growth':>9}")
    for r in table:
        print(f"{r['aero_model']:<13}{r['theta0_deg']:>7g} {r['direction'][:4]:<5}{r['u']:7.2f} "
              f"{str(r['classification']):<16}{r['amplitude_peak_deg']:8.3f}{r['amplitude_rms_deg']:8.3f}"
              f"{r['frequency_hz']:8.3f}{r['growth_rate']:9.4f}")
    print("wrote " + ", ".join(sorted(paths.values())))
    return 0
