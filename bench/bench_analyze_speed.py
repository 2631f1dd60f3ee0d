"""Speed of ``store-rig analyze``: recorded seconds analysed per CPU second.

Bags are written from the offline pipeline with the project's bag writer (the recorder's
format; 40-sample blocks of every sensor channel, the run conditions).  Each bag is analysed
``--repeat`` times in this process after one warm-up (numba caches loaded); the best CPU time
(process time, so waiting for a busy CPU does not count) is reported, with and without the
LCO detector (store_rig.monitor.lco, another module that analyze runs beside the identifier, with the
flutter-margin monitor that comes with it).  The runs with and without it alternate, so that a
change of the machine's load affects both alike.

The committed reference bags (``bags/reference/``, recorded through the node suite with
the live identifier and detector, so analyze also decodes and compares their live results)
are timed the same way.  A last column gives the wall time of the whole command
``store-rig analyze <bag> --json FILE`` in a fresh process (interpreter start, imports,
loading the compiled kernels from numba's cache, reading, analysing, writing): the fixed
cost a user pays once per invocation, which the throughput columns exclude.

Usage: python bench/bench_analyze_speed.py [--repeat N] [--out FILE]
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from store_rig.ident.synthetic import write_bag  # noqa: E402
from store_rig.model.config import load_run  # noqa: E402
from store_rig.monitor.lco import detector as lco_module  # noqa: E402
from store_rig.offline.replay import analyze_bag  # noqa: E402

CASES = [("identification_lift", {}), ("identification_moment", {}), ("sweep_ck", {})]
REFERENCE = REPO / "bags" / "reference"


def fresh_process_wall(bag: Path, tmp: str, repeat: int = 3) -> float:
    """Best wall time of ``store-rig analyze <bag> --json FILE`` as a new process."""
    best = 1e9
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "store_rig.cli", "analyze", str(bag), "--json",
                        os.path.join(tmp, "a.json")], check=True, stdout=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - t0)
    return best


class DetectorClock:
    """Process time spent in LcoDetector.update (the detector's own share of an analyze run)."""

    def __init__(self):
        self.seconds = 0.0
        self._orig = lco_module.LcoDetector.update

    def __enter__(self):
        orig, clock = self._orig, self

        def timed(det, *a, **k):
            t0 = time.process_time()
            try:
                return orig(det, *a, **k)
            finally:
                clock.seconds += time.process_time() - t0

        lco_module.LcoDetector.update = timed
        return self

    def __exit__(self, *exc):
        lco_module.LcoDetector.update = self._orig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=str(REPO / "bench/results/analyze_speed.md"))
    args = ap.parse_args(argv)
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        bags = [(name, write_bag(Path(tmp) / name, load_run(str(REPO / f"config/runs/{name}.yaml"), over)))
                for name, over in CASES]
        bags += [(f"reference/{p.name}", p) for p in sorted(REFERENCE.iterdir()) if (p / "metadata.yaml").is_file()]
        for name, bag in bags:
            analyze_bag(bag)                                   # warm-up
            best = {True: 1e9, False: 1e9}
            wall = {True: 1e9, False: 1e9}
            out = {}
            # a bag with nothing for the identifier (a coupled run) is analysed with the detector only
            modes = (True, False) if analyze_bag(bag, lco=True).reports else (True,)
            for _ in range(args.repeat):
                for lco in modes:
                    t0, w0 = time.process_time(), time.perf_counter()
                    out[lco] = analyze_bag(bag, lco=lco)
                    best[lco] = min(best[lco], time.process_time() - t0)
                    wall[lco] = min(wall[lco], time.perf_counter() - w0)
            det = 1e9                                          # the detector alone, timed apart
            for _ in range(args.repeat):
                with DetectorClock() as clock:
                    analyze_bag(bag)
                det = min(det, clock.seconds)
            fresh = fresh_process_wall(bag, tmp)
            for lco in modes:
                a = out[lco]
                rows.append((name, lco, a.data_seconds, best[lco], wall[lco], len(a.reports), len(a.lco_reports),
                             det if lco else None, fresh if lco else None))
                print(f"{name:32s} lco={lco!s:5s} {a.data_seconds:6.1f} s of data: CPU {best[lco]:.3f} s "
                      f"({a.data_seconds / best[lco]:.0f}x), wall {wall[lco]:.3f} s ({a.data_seconds / wall[lco]:.0f}x)"
                      + (f", of which LcoDetector.update {det:.3f} s; fresh process {fresh:.2f} s" if lco else ""))
    load1 = os.getloadavg()[0]
    lines = ["# `store-rig analyze` speed", "",
             f"Command: `python bench/bench_analyze_speed.py {' '.join(argv if argv is not None else sys.argv[1:])}`".rstrip(),
             f"Date: {time.strftime('%Y-%m-%d %H:%M')}, host {platform.node()} ({os.cpu_count()} CPUs), "
             f"python {platform.python_version()}, load average {load0:.1f} at start, {load1:.1f} at end "
             "(the machine is shared; a loaded CPU also slows the process time through cache and SMT contention)",
             "", f"Best of {args.repeat} runs after a warm-up; speed = recorded seconds / CPU seconds "
             "(and / wall seconds).  "
             "'of which detector': CPU time inside LcoDetector.update (best of as many further runs); the rest of the "
             "difference to the run without is the flutter-margin monitor and the extra channel it reads.  "
             "'fresh process': wall time of the whole `store-rig analyze <bag> --json FILE` command started anew "
             "(best of 3), the once-per-invocation cost included.",
             "", "| bag | LCO detector | data, s | identification cycle reports | LCO reports | CPU, s | "
             "of which detector, s | speed (CPU) | wall, s | speed (wall) | fresh process, s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, lco, data, cpu, wall, nrep, nlco, det, fresh in rows:
        lines.append(f"| {name} | {'yes' if lco else 'no'} | {data:.1f} | {nrep} | {nlco} | {cpu:.3f} | "
                     f"{'' if det is None else f'{det:.3f}'} | {data / cpu:.0f}x | {wall:.3f} | {data / wall:.0f}x | "
                     f"{'' if fresh is None else f'{fresh:.2f}'} |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
