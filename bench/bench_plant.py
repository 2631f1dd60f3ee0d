"""Plant alone (no ROS): how many times faster than real time the RK4 integration of the
store model (seed 000 Eqs. 1-2, 7-10) runs, block by block as the store_plant node calls it.

    python bench/bench_plant.py [--seconds 600] [--block 40]

Writes bench/results/plant.md (with this command line).  Target (issue 2): >= 200x.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from store_rig.model.config import load_run  # noqa: E402
from store_rig.model.params import rig_params  # noqa: E402
from store_rig.model.pipeline import initial_state  # noqa: E402
from store_rig.model.plant import Plant  # noqa: E402


def case(run_file: str, over: dict, seconds: float, block: int, repeats: int) -> dict:
    cfg = load_run(str(REPO / run_file), over)
    rp = rig_params(cfg)
    fs = cfg["run"]["sample_rate"]
    n = int(seconds * fs)
    t = np.arange(n) / fs
    ag = math.radians(1.0) * np.sin(2 * math.pi * 4.29 * t)
    agd = math.radians(1.0) * 2 * math.pi * 4.29 * np.cos(2 * math.pi * 4.29 * t)
    u = np.full(n, cfg["run"]["airspeed"])
    Plant(rp, 1 / fs, cfg["plant"]["substeps"], initial_state(cfg, rp)).step_block(ag[:80], agd[:80], u[:80])  # compile
    walls = []
    for _ in range(repeats):
        plant = Plant(rp, 1 / fs, cfg["plant"]["substeps"], initial_state(cfg, rp))
        t0 = time.perf_counter()
        for k in range(0, n, block):
            plant.step_block(ag[k:k + block], agd[k:k + block], u[k:k + block])
        walls.append(time.perf_counter() - t0)
    best = min(walls)
    return {"dof": cfg["run"]["dof_mode"], "aero": cfg["run"]["aero_model"], "substeps": cfg["plant"]["substeps"],
            "seconds": seconds, "block": block, "wall_best": best, "wall_median": float(np.median(walls)),
            "factor_best": seconds / best, "factor_median": seconds / float(np.median(walls))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=600.0, help="simulated seconds per case")
    ap.add_argument("--block", type=int, default=40, help="samples per step_block call (the node's block)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "plant.md"))
    a = ap.parse_args()
    cases = [
        ("config/runs/identification_lift.yaml", {}),
        ("config/runs/identification_lift.yaml", {"run": {"dof_mode": "coupled"}}),
        ("config/runs/identification_lift.yaml", {"run": {"dof_mode": "coupled", "aero_model": "quasi_steady"}}),
        ("config/runs/identification_lift.yaml", {"run": {"dof_mode": "coupled"}, "plant": {"substeps": 4}}),
    ]
    load0 = os.getloadavg()[0]
    rows = [case(f, o, a.seconds, a.block, a.repeats) for f, o in cases]
    cmd = "python " + " ".join([os.path.relpath(sys.argv[0], REPO)] + sys.argv[1:])
    lines = [
        "# Plant alone (no ROS): integration speed",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M:%S')}; host: {platform.node()}, {os.cpu_count()} CPUs, "
        f"1-min load average at start: {load0:.2f}; Python {platform.python_version()}",
        "",
        "`store_rig.model.plant.Plant.step_block` over blocks of the node's size, 800 Hz output, RK4 with the "
        "given substeps, a 4.29 Hz 1 deg gust; factor = simulated time / wall time (best and median of "
        f"{a.repeats} repeats). Target: >= 200x real time.",
        "",
        "| DOF | aerodynamics | substeps | block | simulated s | wall s (best) | x real time (best) | x real time (median) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['dof']} | {r['aero']} | {r['substeps']} | {r['block']} | {r['seconds']:g} | "
                     f"{r['wall_best']:.3f} | {r['factor_best']:.0f} | {r['factor_median']:.0f} |")
    ok = all(r["factor_median"] >= 200 for r in rows)
    lines += ["", f"Result: {'met' if ok else 'NOT met'} (every case >= 200x at the median)."]
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
