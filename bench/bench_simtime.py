"""Sim-time (lockstep) pipeline speed: gust_generator -> store_plant -> sensor_emulator as
separate processes (``store-rig launch``), with and without the recorder, and composed.

    source scripts/env.sh; python bench/bench_simtime.py [--duration 20] [--repeats 3]

The factor is simulated seconds / wall seconds from the first block to the last
acknowledgement, as the time master measures it (node start-up, a few seconds of imports,
excluded; the total wall time including it is reported too).  Writes
bench/results/simtime.md with this command line.  Target (issue 2): >= 10x real time.
"""
from __future__ import annotations

import argparse
import io
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from store_rig.suite import runner  # noqa: E402


def one(run_file: str, duration: float, record: bool, composed: bool, tmp: Path, tag: str) -> runner.RunResult:
    bag = tmp / f"bag_{tag}" if record else None
    plan = runner.plan_run(run_file, duration=duration, mode="sim_time", record=record,
                           bag=str(bag) if bag else None, composed=composed, run_dir=str(tmp / f"run_{tag}"))
    res = runner.launch(plan, progress=False, out=io.StringIO())
    if res.exit_code != 0:
        raise SystemExit(f"run {tag} failed (exit {res.exit_code}); logs in {res.run_dir}")
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-file", default=str(REPO / "config/runs/identification_lift.yaml"))
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "simtime.md"))
    a = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench_simtime_"))
    variants = [("processes, no recorder", False, False), ("processes + recorder", True, False),
                ("composed (one process), no recorder", False, True)]
    rows = []
    try:
        for name, record, composed in variants:
            factors, walls = [], []
            for i in range(a.repeats):
                r = one(a.run_file, a.duration, record, composed, tmp, f"{len(rows)}_{i}")
                if not r.run_wall_s:
                    raise SystemExit(f"{name}: the run's wall time was not reported; logs in {r.run_dir}")
                factors.append(a.duration / r.run_wall_s)
                walls.append(r.wall_s)
                print(f"{name}: {factors[-1]:.1f}x (total {walls[-1]:.1f} s)", flush=True)
            rows.append((name, factors, walls))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load1 = os.getloadavg()[0]
    cmd = "python " + " ".join([os.path.relpath(sys.argv[0], REPO)] + sys.argv[1:])
    lines = [
        "# Sim-time (lockstep) pipeline speed",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M:%S')}; host: {platform.node()}, {os.cpu_count()} CPUs (shared), "
        f"1-min load average {load0:.2f} at start, {load1:.2f} at end; ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}",
        "",
        f"Run: `{os.path.relpath(a.run_file, REPO)}`, {a.duration:g} s of samples at 800 Hz in blocks of 40 "
        f"({int(a.duration * 20)} blocks per stream), {a.repeats} runs per variant.  Factor = simulated s / wall s "
        "from the first block to the last acknowledgement (measured by the gust generator); total = wall time of "
        "the whole `store-rig launch` including node start-up and shutdown.  Target: >= 10x real time.",
        "",
        "| variant | x real time (median) | min | max | total wall s (median) |",
        "|---|---|---|---|---|",
    ]
    for name, f, w in rows:
        lines.append(f"| {name} | {np.median(f):.1f} | {min(f):.1f} | {max(f):.1f} | {np.median(w):.1f} |")
    ok = np.median(rows[0][1]) >= 10
    lines += ["", f"Result: the pipeline (processes, no recorder) {'meets' if ok else 'does NOT meet'} the 10x target "
              f"at the median; with the recorder {np.median(rows[1][1]):.1f}x."]
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
