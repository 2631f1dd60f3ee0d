"""Speed of ``store-rig analyze``: recorded seconds analysed per CPU second.

Bags are written from the offline pipeline with the project's bag writer (the recorder's
format; 40-sample blocks of every sensor channel, the run conditions).  Each bag is analysed
``--repeat`` times in this process after one warm-up (numba caches loaded); the best CPU time
(process time, so waiting for a busy CPU does not count) is reported, with and without the
LCO detector (store_rig.lco, another module that analyze runs beside the identifier).

Usage: python bench/bench_analyze_speed.py [--repeat N] [--out FILE]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from store_rig.config import load_run  # noqa: E402
from store_rig.ident.replay import analyze_bag  # noqa: E402
from store_rig.ident.synthetic import write_bag  # noqa: E402

CASES = [("identification_lift", {}), ("identification_moment", {}), ("sweep_ck", {})]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(REPO / "bench/results/analyze_speed.md"))
    args = ap.parse_args(argv)
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for name, over in CASES:
            cfg = load_run(str(REPO / f"config/runs/{name}.yaml"), over)
            bag = write_bag(Path(tmp) / name, cfg)
            analyze_bag(bag)                                   # warm-up
            for lco in (True, False):
                best, wall = 1e9, 1e9
                for _ in range(args.repeat):
                    t0, w0 = time.process_time(), time.perf_counter()
                    a = analyze_bag(bag, lco=lco)
                    best = min(best, time.process_time() - t0)
                    wall = min(wall, time.perf_counter() - w0)
                rows.append((name, lco, a.data_seconds, best, wall, len(a.reports)))
                print(f"{name:24s} lco={lco!s:5s} {a.data_seconds:6.1f} s of data: CPU {best:.3f} s "
                      f"({a.data_seconds / best:.0f}x), wall {wall:.3f} s ({a.data_seconds / wall:.0f}x)")
    load1 = os.getloadavg()[0]
    lines = ["# `store-rig analyze` speed", "",
             f"Command: `python bench/bench_analyze_speed.py {' '.join(argv if argv is not None else sys.argv[1:])}`".rstrip(),
             f"Date: {time.strftime('%Y-%m-%d %H:%M')}, host {platform.node()} ({os.cpu_count()} CPUs), "
             f"python {platform.python_version()}, load average {load0:.1f} at start, {load1:.1f} at end "
             "(the machine is shared; a loaded CPU also slows the process time through cache and SMT contention)",
             "", f"Best of {args.repeat} runs after a warm-up; speed = recorded seconds / CPU seconds (and / wall seconds).",
             "", "| bag | LCO detector | data, s | cycle reports | CPU, s | speed (CPU) | wall, s | speed (wall) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, lco, data, cpu, wall, nrep in rows:
        lines.append(f"| {name} | {'yes' if lco else 'no'} | {data:.1f} | {nrep} | {cpu:.3f} | {data / cpu:.0f}x | "
                     f"{wall:.3f} | {data / wall:.0f}x |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
