"""Benchmark of the nonlinear response simulation and of the parallel sweep.

Targets (issue 4): the seed's 2600 s transient (800 Hz output) in under 20 s on one core; a
50-point sweep of 600 s each in under 2 minutes on 2 cores.  Also measures how the cost grows
with the simulated time and with the number of sweep points.  Results go to
bench/results_response.md together with the command that produced them.

    python bench/bench_response.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from store_rig.commands.flutter import load_analysis_config, rig_for  # noqa: E402
from store_rig.stability import response, sweep  # noqa: E402

CONFIG = os.path.join(HERE, "..", "config", "rig_flutter.yaml")


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def timed_cpu(fn):
    """(wall s, CPU s of this process, result): CPU time is what the point costs even when
    other processes share the cores."""
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t, time.process_time() - c, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="smaller sizes (smoke run)")
    ap.add_argument("--out", default=os.path.join(HERE, "results_response.md"))
    args = ap.parse_args()
    cfg = load_analysis_config(CONFIG)
    load0 = " ".join(f"{v:.1f}" for v in os.getloadavg())
    rp = rig_for(cfg, "unsteady", 10.0)
    lines = []
    say = lambda s="": (print(s), lines.append(s))  # noqa: E731

    # warm-up: numba compile/cache load, scipy imports
    response.simulate_point(rp, 25.4, response.ResponseSettings(duration=2.0, window=1.0))

    say("## Single point, one core (unsteady, theta0 = 10 deg, u = 25.4 m/s, 800 Hz, RK4 1 substep)")
    say()
    say("| simulated s | wall s | CPU s | x real time (CPU) | classification |")
    say("|---:|---:|---:|---:|---|")
    durations = [100.0, 650.0, 2600.0] if not args.quick else [100.0, 650.0]
    per_s = []
    for d in durations:
        s = response.ResponseSettings(duration=d, window=60.0, record_rate=10.0)
        w, c, r = timed_cpu(lambda: response.simulate_point(rp, 25.4, s))  # noqa: B023  (called within this iteration)
        per_s.append((d, c))
        say(f"| {d:.0f} | {w:.2f} | {c:.2f} | {d / c:.0f} | {r.classification} |")
    s_raw = response.ResponseSettings(duration=2600.0, window=60.0, record_rate=10.0, classify=False)
    w, c, _ = timed_cpu(lambda: response.simulate_point(rp, 25.4, s_raw))
    say(f"| 2600 (no classification) | {w:.2f} | {c:.2f} | {2600 / c:.0f} | - |")
    if len(per_s) >= 2:
        (d0, w0), (d1, w1) = per_s[0], per_s[-1]
        slope = (w1 - w0) / (d1 - d0)
        say()
        say(f"Cost against simulated time (CPU): {w0 - slope * d0:.2f} s + {slope * 1e3:.2f} ms per simulated s "
            f"(linear: the fixed part is the LCO detector and PSD on the 60 s window, the rest RK4 steps).")
    target = [w for d, w in per_s if d == 2600.0]
    if target:
        say(f"Seed transient 2600 s: {target[0]:.2f} s on one core (target < 20 s): "
            f"{'met' if target[0] < 20 else 'NOT met'}.")
    say()

    say("## Sweep of independent points, 600 s each (quasi-steady, theta0 = -5 deg), local pool")
    say()
    say("| points | workers | wall s | s per point | points/s |")
    say("|---:|---:|---:|---:|---:|")
    rq = rig_for(cfg, "quasi_steady", -5.0)
    s = response.ResponseSettings(duration=600.0, window=60.0)
    sizes = [(10, 1), (10, 2), (50, 2)] if not args.quick else [(4, 1), (4, 2)]
    res = {}
    for n, workers in sizes:
        speeds = np.linspace(30.0, 37.0, n)
        br = sweep.make_branches([rq], speeds, s, independent=True)
        w, _ = timed(lambda: sweep.run(br, workers=workers, progress=False))  # noqa: B023  (called within this iteration)
        res[(n, workers)] = w
        say(f"| {n} | {workers} | {w:.1f} | {w / n:.2f} | {n / w:.2f} |")
    if (50, 2) in res:
        say()
        say(f"50 points x 600 s on 2 cores: {res[(50, 2)]:.1f} s (target < 120 s): "
            f"{'met' if res[(50, 2)] < 120 else 'NOT met'}.")
    if (10, 1) in res and (10, 2) in res:
        say(f"Speed-up 1 -> 2 workers (10 points): {res[(10, 1)] / res[(10, 2)]:.2f}x; cost grows "
            "linearly with the number of points (sum of simulated time / workers, plus pool start-up "
            "of about a second).")
    say()
    say("A continuation branch (each point from the previous final state) is one sequential task: "
        "its cost is the same per point but it occupies one worker; parallelism comes from several "
        "branches (up/down, theta0 values, models).")

    head = ["# Benchmark: nonlinear response and sweeps", "",
            f"Command: `python bench/bench_response.py{' --quick' if args.quick else ''}`  ",
            f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M')}  ",
            f"Load average at start / end: {load0} / {' '.join(f'{v:.1f}' for v in os.getloadavg())} "
            "(other processes on the same 2 cores inflate the wall times; CPU times do not)", ""]
    with open(args.out, "w", encoding="utf-8") as fh:
        fh.write("\n".join(head + lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
