"""Benchmark of the model-mismatch tool on the full concealed-effect suite, beside a generic
sparse-regression baseline (PySINDy, polynomial library) on the same residuals.

For every case of ``store_rig.mismatch.suite.FULL`` and every seed asked for, the recording is
generated (part of them by DOP853 rather than the plant's RK4), diagnosed from its sensor
channels and the nominal model only, and scored: right effect named first, parameter within
25 %, ``none`` on controls, ``unexplained`` outside the library.  The baseline is run on the
same recording and nominal model.  A second block repeats the amplitude-dependent cases with
the identification runs' own gust (one frequency, 3 % amplitude wander) to show why the
diagnostic gust program varies frequency and amplitude.

Writes ``<out>.md`` (tables: per case, confusion matrix, parameter errors, baseline comparison)
and ``<out>.json``, headed by the command that produced them.

    python bench/bench_mismatch.py                 # fixed seeds + one more seed per case
    python bench/bench_mismatch.py --seeds 1 --cases pitch_friction,pitch_control
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections import Counter

import numpy as np
from tqdm import tqdm

from store_rig.config import load_run
from store_rig.mismatch import suite as SU
from store_rig.mismatch.baseline import sindy_baseline
from store_rig.mismatch.diagnose import diagnose

ID_GUST_CASES = ["pitch_friction", "pitch_quadratic_damping", "pitch_cubic", "pitch_freeplay",
                 "plunge_friction", "plunge_cubic", "plunge_damping"]


def truth_key(s: dict) -> str:
    e = s["truth"]
    if e in ("none", "out_of_library"):
        return e
    if e in ("stiffness_error", "damping_error", "aero_added_mass", "sensor_gain", "sensor_delay"):
        return f"{e}@{s['truth_equation']}"
    return e


def named_key(s: dict) -> str:
    n = s["named"]
    if n in ("none", "unexplained"):
        return n
    if n in ("stiffness_error", "damping_error", "aero_added_mass", "sensor_gain", "sensor_delay"):
        return f"{n}@{s['equation']}"
    return n


def sindy_key(named: str) -> str:
    if named == "none" or "@" not in named:
        return named
    eff, eq = named.split("@")
    if eff in ("stiffness_error", "damping_error"):
        return named
    return eff


def one(c: SU.Case, wd: str, baseline: bool = True) -> dict:
    t0 = time.time()
    gen = SU.generate(c, wd)
    cfg = load_run(gen.model_path)
    d = diagnose(gen.recording, cfg)
    s = SU.score(gen, d)
    s["time_s"] = time.time() - t0
    s["truth_key"] = truth_key(s)
    s["named_key"] = named_key(s)
    s["seed"] = c.seed
    f = d.findings[0] if d.findings else None
    pb = d.problem
    ch = f.channel if f else next(x for x in pb.channels if x.startswith("rvdt"))
    s["channel"] = ch
    s["ours_d_held"] = float(f.candidate.d_held) if f else 0.0
    nb = pb.nrmse(d.nominal.held, "held")[ch]
    s["heldout_nrmse_before"] = nb
    s["ours_heldout_nrmse_after"] = float(f.heldout_nrmse_after) if f else nb
    s["noise_floor"] = pb.noise_nrmse("held")[ch]
    if f:
        s["parameters"] = {k: [v, e, u] for k, (v, e, u) in f.parameters.items()}
    s["max_term_d_held"] = max((float(c.d_held) for c in d.ranking), default=0.0)
    s["max_term_bic"] = max((float(c.bic) for c in d.ranking), default=0.0)
    if len(d.ranking) > 1:
        r0, r1 = d.ranking[0], d.ranking[1]
        s["margin"] = f"{r0.key} {r0.score:.0f} vs {r1.key} {r1.score:.0f}"
    if baseline:
        b = sindy_baseline(pb)
        s["sindy_named"] = b["named"]
        s["sindy_key"] = sindy_key(b["named"])
        s["sindy_terms"] = b["terms"]
        s["sindy_d_held"] = b["d_held"]
        s["sindy_heldout_nrmse_after"] = b["heldout_nrmse_after"][ch]
        tk = s["truth_key"]
        s["sindy_correct"] = (s["sindy_key"] == tk) if tk not in ("out_of_library",) else False
    return s


def fmt_pct(x):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{100 * x:.1f} %"


def markdown(rows, id_rows, cmd, elapsed) -> str:
    L = ["# Model-mismatch benchmark", "", f"Command: `{cmd}`  ",
         f"Host: {platform.node()}, Python {platform.python_version()}; wall time {elapsed / 60:.1f} min.", "",
         "Each recording is generated from a fixed seed with one effect concealed (its contribution "
         "below the sensor-noise RMS of the channels it reaches, column *conceal*: largest "
         "contribution RMS / noise RMS) and diagnosed from its sensor channels and the nominal model "
         "only. *err*: relative error of the primary parameter (for turbulence against the realized "
         "PSD of the injected wake over the structural band). Baseline: PySINDy, polynomial library of "
         "degree 3 on the equation-error residual, STLSQ with the threshold chosen by BIC; its held-out "
         "gain is the whitened chi^2 drop when its force acts through the linearised plant.", ""]
    n = len(rows)
    ok = sum(r["correct"] for r in rows)
    named = [r for r in rows if r["truth"] not in ("none", "out_of_library")]
    nr = sum(r.get("correct_name", False) for r in named)
    within = [r for r in named if r.get("relative_error") is not None and r["relative_error"] <= 0.25]
    ctrl = [r for r in rows if r["truth"] == "none"]
    ool = [r for r in rows if r["truth"] == "out_of_library"]
    sok = sum(r.get("sindy_correct", False) for r in rows)
    L += ["## Summary", "",
          "| | this tool | PySINDy baseline |", "|---|---|---|",
          f"| recordings judged correct (name first + parameter within 25 %, `none`, `unexplained`) | {ok}/{n} | - |",
          f"| right physics named first (concealed-effect recordings) | {nr}/{len(named)} | "
          f"{sum(r.get('sindy_correct', False) for r in named)}/{len(named)} |",
          f"| parameter within 25 % | {len(within)}/{len(named)} | - |",
          f"| `none` on controls | {sum(r['correct'] for r in ctrl)}/{len(ctrl)} | "
          f"{sum(r.get('sindy_key') == 'none' for r in ctrl)}/{len(ctrl)} |",
          f"| out-of-library reported as unexplained | {sum(r['correct'] for r in ool)}/{len(ool)} | "
          f"0/{len(ool)} (cannot) |",
          f"| right answer overall | {ok}/{n} | {sok}/{n} |",
          f"| median held-out chi^2 drop (effect recordings) | {np.median([r['ours_d_held'] for r in named]):.0f} | "
          f"{np.median([r['sindy_d_held'] for r in named]):.0f} |",
          f"| held-out chi^2 improved (> 16) | {sum(r['ours_d_held'] > 16 for r in named)}/{len(named)} | "
          f"{sum(r['sindy_d_held'] > 16 for r in named)}/{len(named)} |",
          f"| median held-out NRMSE excess over the noise floor removed | "
          f"{fmt_pct(np.median([_removed(r, 'ours_heldout_nrmse_after') for r in named]))} | "
          f"{fmt_pct(np.median([_removed(r, 'sindy_heldout_nrmse_after') for r in named]))} |",
          f"| concealed (contribution < noise RMS on every channel) | "
          f"{sum(r['concealed'] for r in named)}/{len(named)} | |", "",
          f"On the {len(ctrl)} controls the largest held-out chi^2 drop of any library term was "
          f"{max([r['max_term_d_held'] for r in ctrl], default=0):.1f} and the largest BIC gain "
          f"{max([r['max_term_bic'] for r in ctrl], default=0):.1f} (significance needs a held-out drop above 16 "
          f"and a positive BIC gain).", ""]
    L += ["## Per recording", "",
          "| case | run | integrator | seed | truth | named first | err | ok | conceal | held-out NRMSE before -> after (noise floor) | SINDy names | SINDy held-out gain / ours |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        conc = max((c["ratio"] for c in r["concealment"].values()), default=0.0)
        L.append(f"| {r['case']} | {r['run']} | {r['integrator']} | {r['seed']} | {r['truth_key']} | {r['named_key']} | "
                 f"{fmt_pct(r.get('relative_error'))} | {'yes' if r['correct'] else '**no**'} | {conc:.2f} | "
                 f"{fmt_pct(r['heldout_nrmse_before'])} -> {fmt_pct(r['ours_heldout_nrmse_after'])} ({fmt_pct(r['noise_floor'])}) | "
                 f"{r.get('sindy_named', '-')} | {r.get('sindy_d_held', 0):.0f} / {r['ours_d_held']:.0f} |")
    # confusion matrix
    truths = sorted({r["truth_key"] for r in rows})
    nameds = sorted({r["named_key"] for r in rows} | set(truths))
    cm = Counter((r["truth_key"], r["named_key"]) for r in rows)
    L += ["", "## Confusion matrix (rows: effect present; columns: named first)", ""]
    short = {k: k.replace("sensor:", "").replace("_coulomb_friction", "_friction") for k in nameds}
    L.append("| present \\ named | " + " | ".join(short[k] for k in nameds) + " |")
    L.append("|---|" + "---|" * len(nameds))
    for t in truths:
        L.append(f"| {short[t]} | " + " | ".join(str(cm.get((t, k), "")) for k in nameds) + " |")
    # parameter errors
    L += ["", "## Parameter errors", "", "| case | seed | parameter | true | estimate +- stderr | error | error / stderr |",
          "|---|---|---|---|---|---|---|"]
    for r in named:
        p = SU.PRIMARY.get(r["truth"])
        est = (r.get("parameters") or {}).get(p) if p else None
        if est is None or r.get("relative_error") is None:
            L.append(f"| {r['case']} | {r['seed']} | {p} | {r['true_value']:.4g} | (not named) | - | - |")
            continue
        v, e, u = est
        z = abs(v - r["true_value"]) / e if e else math.inf
        L.append(f"| {r['case']} | {r['seed']} | {p} [{u}] | {r['true_value']:.4g} | {v:.4g} +- {e:.2g} | "
                 f"{fmt_pct(r['relative_error'])} | {z:.1f} |")
    errs = [r["relative_error"] for r in named if r.get("relative_error") is not None]
    if errs:
        L += ["", f"Relative error: median {fmt_pct(float(np.median(errs)))}, 90th percentile "
              f"{fmt_pct(float(np.quantile(errs, 0.9)))}, largest {fmt_pct(max(errs))}."]
    if id_rows:
        L += ["", "## The identification runs' gust (one frequency, 3 % wander) instead of the diagnostic program", "",
              "| case | truth | named first | err | ok | conceal | leader vs runner-up (fit + held-out chi^2 drop) |",
              "|---|---|---|---|---|---|---|"]
        for r in id_rows:
            conc = max((c["ratio"] for c in r["concealment"].values()), default=0.0)
            L.append(f"| {r['case']} | {r['truth_key']} | {r['named_key']} | {fmt_pct(r.get('relative_error'))} | "
                     f"{'yes' if r['correct'] else '**no**'} | {conc:.2f} | {r.get('margin', '-')} |")
        L += ["", "With a single frequency at nearly constant amplitude an amplitude-dependent term is "
              "close to its describing-function linear equivalent (Coulomb friction ~ extra viscous "
              "damping, a cubic spring ~ a stiffer spring); only the build-up transient tells them apart."]
    return "\n".join(L) + "\n"


def _removed(r, key) -> float:
    b, a, fl = r["heldout_nrmse_before"], r[key], r["noise_floor"]
    ex = b - fl
    return (b - a) / ex if ex > 1e-12 else 0.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2, help="seeds per case: the fixed one, then +1000, +2000 ...")
    ap.add_argument("--cases", default="", help="comma-separated case names (default: the full suite)")
    ap.add_argument("--no-id-gust", action="store_true", help="skip the identification-gust block")
    ap.add_argument("--out", default="bench/results/mismatch", help="output path without extension")
    a = ap.parse_args(argv)
    cmd = "python " + " ".join([os.path.relpath(sys.argv[0])] + (argv if argv is not None else sys.argv[1:]))
    cases = [SU.case(n) for n in a.cases.split(",")] if a.cases else list(SU.FULL)
    jobs = [SU.variant(c, seed=c.seed + 1000 * k) if k else c for c in cases for k in range(a.seeds)]
    wd = tempfile.mkdtemp(prefix="bench_mismatch_")
    t0 = time.time()
    rows = []
    for c in tqdm(jobs, desc="suite recordings"):
        rows.append(one(c, wd))
    id_rows = []
    if not a.no_id_gust:
        for name in tqdm([n for n in ID_GUST_CASES if not a.cases or n in a.cases.split(",")], desc="identification gust"):
            c = SU.variant(SU.case(name), gust="identification")
            s = one(c, wd, baseline=False)
            id_rows.append(s)
    elapsed = time.time() - t0
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out + ".md", "w") as fh:
        fh.write(markdown(rows, id_rows, cmd, elapsed))
    with open(a.out + ".json", "w") as fh:
        json.dump({"command": cmd, "elapsed_s": elapsed, "rows": rows, "identification_gust": id_rows}, fh,
                  indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    print(f"{sum(r['correct'] for r in rows)}/{len(rows)} correct; written {a.out}.md, {a.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
