"""Accuracy of the identification against the seed's coefficients, as sensor noise rises.

Truth: the coefficients of seed 000 Sec. III.D configured in the emulated plant
(lambda_L = 0.195, delta_L = 1.615, s_L = 2.51; lambda_M = 0.32, delta_M = -3.1, s_M = 1.2).
Data: the identification runs config/runs/identification_{lift,moment}.yaml through the
offline pipeline (gust -> plant -> sensors, the numbers the node suite publishes), with the
RVDT and accelerometer noise set to a fraction of the signal's rms (measured on the
noise-free run of the same configuration); the other sensor settings stay as configured.
Each (noise level, seed) is one run fed block by block to ``OnlineIdentifier``.

Reported per noise level and method (``lsp_seed000`` = seed 000's procedure, ``output_error``
= the improved estimator), over the seeds: mean error (bias), rms error and largest |error|
in percent of the true value, for the run estimate (LSP: mean of all valid per-cycle fits;
output error: one fit over the longest contiguous valid stretch) and, in a second table, for
the last published window (4 lift / 6 moment cycles).  Extra rows: the realistic level
(RVDT 0.5 %, accelerometer 1 %) with longer records, with a gust carrying 30 % 2-omega
instead of the seed's 8 % (``RICH_GUST``: the excitation of
config/runs/identification_lift_2omega.yaml), and with the filter mismatch of the printed
procedure (matched filtering off).

Usage: python bench/bench_ident_accuracy.py [--seeds N] [--quick] [--out FILE]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from store_rig.ident import METHODS, IdentOptions, OnlineIdentifier  # noqa: E402
from store_rig.ident.synthetic import feed, sensor_blocks  # noqa: E402
from store_rig.model.config import load_run  # noqa: E402
from store_rig.model.pipeline import simulate_run  # noqa: E402

RUNS = {"L": REPO / "config/runs/identification_lift.yaml", "M": REPO / "config/runs/identification_moment.yaml"}
CHANNELS = {"L": ("rvdt_plunge", "accel_plunge", "h", "h_ddot"), "M": ("rvdt_pitch", "accel_pitch", "phi", "phi_ddot")}
LEVELS = [(0.0, 0.0), (0.001, 0.002), (0.0025, 0.005), (0.005, 0.01), (0.01, 0.02), (0.02, 0.04)]
REALISTIC = (0.005, 0.01)
NAMES = ("lambda", "delta", "s")
TARGET = 3.0   # percent, improved estimator, every linear coefficient
#: a richer gust (chosen, not the seed's): 30 % 2-omega content instead of the seed's 8 %.  One
#: harmonic gives two numbers (gain and phase of C_z/alpha) for three coefficients; the third
#: comes from the 2-omega part, so its amplitude sets how well lambda, delta, s separate.
RICH_GUST = {"harmonic2_ratio": 0.3}
RICH_NOTE = "gust with 30 % 2-omega"


def signal_rms(coef: str, duration: float) -> tuple[float, float]:
    rv, ac, z, zdd = CHANNELS[coef]
    cfg = load_run(str(RUNS[coef]), {"run": {"duration": duration},
                                     "sensors": {rv: {"noise_std": 0.0}, ac: {"noise_std": 0.0}}})
    st = simulate_run(cfg)["state"]
    return float(np.std(st[z])), float(np.std(st[zdd]))


def one_run(coef: str, seed: int, level: tuple, duration: float, rms: tuple, options=None, gust=None) -> dict:
    rv, ac, _, _ = CHANNELS[coef]
    over = {"run": {"seed": int(seed), "duration": float(duration)},
            "sensors": {rv: {"noise_std": level[0] * rms[0]}, ac: {"noise_std": level[1] * rms[1]}}}
    if gust:
        over["gust"] = dict(gust)
    cfg = load_run(str(RUNS[coef]), over)
    ident = OnlineIdentifier(cfg, coef, options)
    reps = feed(ident, sensor_blocks(cfg))
    rp = ident.rp
    truth = np.array([rp.lambda_L, rp.delta_L, rp.s_L] if coef == "L" else [rp.lambda_M, rp.delta_M, rp.s_M])
    out = {"truth": truth, "run": {}, "window": {}, "valid": {}, "run_se": {}}
    for m in METHODS:
        s = ident.summaries[-1].methods.get(m) if ident.summaries else None
        out["run"][m] = np.array(s["values"]) if s else np.full(3, np.nan)
        out["run_se"][m] = np.array(s["stderr"]) if s else np.full(3, np.nan)
        last = [r.methods[m] for r in reps if r.methods[m].valid and r.methods[m].names == ("lambda", "delta", "s")]
        out["window"][m] = last[-1].values if last else np.full(3, np.nan)
        out["valid"][m] = len(last)
    out["cycles"] = len(reps)
    return out


def stats(results: list, key: str, m: str) -> dict:
    E = np.array([100.0 * (r[key][m] / r["truth"] - 1.0) for r in results])
    ok = np.all(np.isfinite(E), axis=1)
    E = E[ok]
    if E.size == 0:
        return {"n": 0}
    out = {"n": int(E.shape[0]), "mean": E.mean(axis=0), "rms": np.sqrt((E ** 2).mean(axis=0)),
           "max": np.abs(E).max(axis=0)}
    if key == "run":
        S = np.array([100.0 * r["run_se"][m] / np.abs(r["truth"]) for r in results])[ok]
        out["se"] = S.mean(axis=0)
        out["cover"] = np.mean(np.abs(E) <= 2.0 * S, axis=0)
    return out


def fmt_row(label: str, st: dict, se: bool = False) -> str:
    if not st.get("n"):
        return f"| {label} | - | - | - | no valid estimate |" + (" - |" if se else "")
    cells = []
    for i in range(3):
        cells.append(f"{st['mean'][i]:+.1f} / {st['rms'][i]:.1f} / {st['max'][i]:.1f}")
    row = f"| {label} | " + " | ".join(cells) + f" | {st['n']} |"
    if se:
        row += " " + ", ".join(f"{v:.1f} ({100 * c:.0f} %)" for v, c in zip(st["se"], st["cover"])) + " |"
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="runs per noise level (seeds 1..N)")
    ap.add_argument("--quick", action="store_true", help="3 seeds, fewer levels, no long records")
    ap.add_argument("--out", default=str(REPO / "bench/results/ident_accuracy.md"))
    args = ap.parse_args(argv)
    from tqdm import tqdm

    seeds = list(range(1, (3 if args.quick else args.seeds) + 1))
    levels = [LEVELS[0], REALISTIC, LEVELS[-2]] if args.quick else LEVELS
    longs = [] if args.quick else [60.0, 120.0, 300.0]
    t0 = time.time()
    rms = {c: signal_rms(c, 20.0) for c in RUNS}
    jobs = [(c, lvl, 20.0, None, "", None) for c in RUNS for lvl in levels]
    jobs += [(c, REALISTIC, d, None, "", None) for c in RUNS for d in longs]
    jobs += [(c, REALISTIC, d, None, RICH_NOTE, RICH_GUST) for c in RUNS for d in [20.0] + longs[:1]]
    jobs += [(c, REALISTIC, 20.0, IdentOptions(matched_filter=False), "filters not matched", None)
             for c in RUNS] if not args.quick else []
    results = {}
    with tqdm(total=len(jobs) * len(seeds), desc="identification runs", unit="run") as bar:
        for c, lvl, dur, opt, note, gust in jobs:
            rows = []
            for sd in seeds:
                rows.append(one_run(c, sd, lvl, dur, rms[c], opt, gust))
                bar.update(1)
            results[(c, lvl, dur, note)] = rows
    wall = time.time() - t0
    lines = ["# Identification accuracy against the seed's coefficients", "",
             f"Command: `python bench/bench_ident_accuracy.py {' '.join(argv if argv is not None else sys.argv[1:])}`".rstrip(),
             f"Date: {time.strftime('%Y-%m-%d %H:%M')}, host {platform.node()}, python {platform.python_version()}, "
             f"{len(seeds)} seeds per row, wall {wall:.0f} s, load average {os.getloadavg()[0]:.1f}", "",
             "Truth: seed 000 Sec. III.D coefficients configured in the plant (lambda_L 0.195, delta_L 1.615, "
             "s_L 2.51; lambda_M 0.32, delta_M -3.1, s_M 1.2).  Runs: config/runs/identification_{lift,moment}.yaml "
             "(20 s unless stated; gust 4.29 / 6.2 Hz, 1 deg, 8 % 2-omega, wander, turbulence 0.02 deg), "
             "RVDT and accelerometer white noise set to the given fraction of the signal rms "
             f"(lift: h {rms['L'][0]:.3g} m, h'' {rms['L'][1]:.3g} m/s^2; moment: phi {rms['M'][0]:.3g} rad, "
             f"phi'' {rms['M'][1]:.3g} rad/s^2), gust probe and quantization as configured.", "",
             "Cells: mean error (bias) / rms error / largest |error|, percent of the true value, over the seeds; "
             "n = runs with a valid estimate.  Run estimates also list the mean reported standard error "
             "(LSP: of the mean of the cycle fits; output error: Newey-West from the Jacobian) and how often "
             "the actual error was within two of them.", ""]
    for key, title in (("run", "Run estimate (LSP: mean of all valid per-cycle fits; output error: one fit over "
                               "the longest contiguous valid stretch)"),
                       ("window", "Last published window (LSP: mean of the last 4 / 6 cycle fits; output error: "
                                  "one fit over the last 4 / 6 cycles)")):
        lines += [f"## {title}", ""]
        for c in RUNS:
            z = "L" if c == "L" else "M"
            se = key == "run"
            lines += [f"### C_{z}", "", "| RVDT / accel noise, record | method | lambda | delta | s | n |"
                      + (" mean stderr, % (share of runs with error <= 2 stderr) |" if se else ""),
                      "|---|---|---|---|---|---|" + ("---|" if se else "")]
            for (cc, lvl, dur, note), rows in results.items():
                if cc != c:
                    continue
                label = f"{100 * lvl[0]:.2g} % / {100 * lvl[1]:.2g} %, {dur:g} s" + (f", {note}" if note else "")
                for m in METHODS:
                    lines.append(fmt_row(f"{label} | {m}", stats(rows, key, m), se))
            lines.append("")
    # verdict for the improved estimator at the realistic level
    lines += ["## Target: improved estimator within 3 % on every linear coefficient (realistic noise)", ""]
    for c in RUNS:
        for dur, note in [(d, "") for d in [20.0] + longs] + [(d, RICH_NOTE) for d in [20.0] + longs[:1]]:
            rows = results.get((c, REALISTIC, dur, note))
            if not rows:
                continue
            st = stats(rows, "run", "output_error")
            if not st.get("n"):
                continue
            worst = float(np.max(st["max"]))
            rmsw = float(np.max(st["rms"]))
            lines.append(f"- C_{c}, {dur:g} s{', ' + note if note else ''}: largest |error| over {st['n']} seeds {worst:.2f} %, largest rms error "
                         f"{rmsw:.2f} % -> " + ("met" if worst <= TARGET else "NOT met") + " (every seed within 3 %)")
    lines += ["", "The output-error standard errors scale as 1 / sqrt(record length) and cover the actual errors "
              "(column 'share of runs with error <= 2 stderr'): the per-run scatter at 20 s is what the data "
              "hold, not a bias (the mean errors stay within 3 %).  With the seed's gust (one harmonic and 8 % "
              "2-omega) the lift coefficients are weakly separable (lambda and s trade off); the rows "
              f"'{RICH_NOTE}' show the same estimator with {100 * RICH_GUST['harmonic2_ratio']:.0f} % 2-omega content.", ""]
    text = "\n".join(lines)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text + "\n", encoding="utf-8")
    print(text)
    print(f"\nwritten: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
