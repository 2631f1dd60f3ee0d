"""Benchmark of the model-mismatch tool on the full concealed-effect suite, beside a generic
sparse-regression baseline (PySINDy, polynomial library) on the same residuals.

For every case of ``store_rig.mismatch.suite.FULL`` and every seed asked for, the recording is
generated (part of them by DOP853 rather than the plant's RK4), diagnosed from its sensor
channels and the nominal model only, and scored: right effect named first, parameter within
25 %, ``none`` on controls, ``unexplained`` outside the library.  The baseline is run on the
same recording and nominal model.  A second block repeats the amplitude-dependent cases with
the identification runs' own gust (one frequency, 3 % amplitude wander) to show why the
diagnostic gust program varies frequency and amplitude.

A third block checks the detection limits ``diagnose`` reports (``store_rig.mismatch.detect``):
on the control recording of a seed the limit of a term is read off, the term is then put into
the same recording (same seed, noise and gust) at 0.5, 1 and 2 times that size, and how often
it comes out significant and named first is counted.

Writes ``<out>.md`` (tables: per case, confusion matrix, parameter errors, baseline comparison)
and ``<out>.json``, headed by the command that produced them.

``--compound`` runs the compound suite instead (``store_rig.mismatch.suite_compound``: two or
three terms per recording, small nominal offsets beside a non-linearity or a sensor term) and
writes its section at the end of ``<out>.md`` (replacing an earlier compound section, keeping
the single-effect part) and ``<out>_compound.json``.

    python bench/bench_mismatch.py                 # fixed seeds + one more seed per case
    python bench/bench_mismatch.py --seeds 1 --cases pitch_friction,pitch_control
    python bench/bench_mismatch.py --compound      # the compound suite, two seeds per case
"""
from __future__ import annotations

import argparse
import dataclasses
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

from store_rig.mismatch import suite as SU
from store_rig.mismatch import suite_compound as SC
from store_rig.mismatch.baseline import sindy_baseline
from store_rig.mismatch.detect import detection_limits
from store_rig.mismatch.diagnose import diagnose
from store_rig.mismatch.simulate import simulate_nominal
from store_rig.model.config import load_run

#: (control case, term, equation): the detection-limit calibration block
CALIBRATION = [("pitch_control", "pitch_coulomb_friction", "pitch"), ("pitch_control", "pitch_freeplay", "pitch"),
               ("plunge_control", "damping_error", "plunge"),
               ("coupled_control", "plunge_coulomb_friction", "plunge")]
CALIBRATION_LEVELS = (0.5, 1.0, 2.0)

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


def limit_of(limits, effect: str, equation: str | None):
    """The detection limit of a term among ``limits`` (gust and aerodynamic terms by name)."""
    for l in limits:
        if l.effect == effect and (l.equation == equation or l.equation in ("gust", "aero")):
            return l
    return None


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
    if s["truth"] not in ("none", "out_of_library"):
        lim = limit_of(detection_limits(pb, d.nominal), s["truth"], s["truth_equation"])
        s["limit"] = lim.value if lim is not None and lim.kind == "detection" else None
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


def below_limit_markdown(rows) -> list[str]:
    L = ["", "## Concealed below the detection limit (not scored)", "",
         "The same term at a size below the noise RMS, which on these recordings is also below the "
         "detection limit `diagnose` reports (*limit*, on the recording's own nominal residual). Below "
         "the limit a term is found less than half the time; when it is not found the summary quotes the "
         "limit, above the true size.", "",
         "| case | seed | truth | value | conceal | limit | truth / limit | answer | err |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['case']} | {r['seed']} | {r['truth_key']} | {r['true_value']:.3g} | {_conceal(r):.2f} | "
                 f"{r['limit']:.3g} | {_ratio(r)} | {r['named_key']} | {fmt_pct(r.get('relative_error'))} |")
    return L


def markdown(rows, id_rows, cmd, elapsed, calib=(), below=()) -> str:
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
          "*truth / limit*: the concealed value over the detection limit of its term on the same "
          "recording's nominal residual (below 1: found less than half the time).", "",
          "| case | run | integrator | seed | truth | named first | err | ok | conceal | truth / limit | held-out NRMSE before -> after (noise floor) | SINDy names | SINDy held-out gain / ours |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['case']} | {r['run']} | {r['integrator']} | {r['seed']} | {r['truth_key']} | {r['named_key']} | "
                 f"{fmt_pct(r.get('relative_error'))} | {'yes' if r['correct'] else '**no**'} | {_conceal(r):.2f} | "
                 f"{_ratio(r)} | {fmt_pct(r['heldout_nrmse_before'])} -> {fmt_pct(r['ours_heldout_nrmse_after'])} ({fmt_pct(r['noise_floor'])}) | "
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
            L.append(f"| {r['case']} | {r['truth_key']} | {r['named_key']} | {fmt_pct(r.get('relative_error'))} | "
                     f"{'yes' if r['correct'] else '**no**'} | {_conceal(r):.2f} | {r.get('margin', '-')} |")
        L += ["", "With a single frequency at nearly constant amplitude an amplitude-dependent term is "
              "close to its describing-function linear equivalent (Coulomb friction ~ extra viscous "
              "damping, a cubic spring ~ a stiffer spring); only the build-up transient tells them apart."]
    if below:
        L += below_limit_markdown(below)
    if calib:
        L += calibration_markdown(calib)
    return "\n".join(L) + "\n"


def _conceal(r) -> float:
    """Largest contribution RMS / noise RMS over the channels of a recording."""
    return max((c["ratio"] for c in r["concealment"].values()), default=0.0)


def _ratio(r) -> str:
    lim = r.get("limit")
    if not lim or r["truth"] in ("none", "out_of_library"):
        return "-"
    return f"{abs(r['true_value']) / lim:.2f}"


def calibration(wd: str, seeds: int) -> list[dict]:
    """Detection rate of terms put into control recordings at multiples of their limit."""
    rows = []
    jobs = [(ctrl, eff, eq, k) for ctrl, eff, eq in CALIBRATION for k in range(seeds)]
    for ctrl, eff, eq, k in tqdm(jobs, desc="detection-limit calibration"):
        c0 = SU.case(ctrl)
        c0 = SU.variant(c0, seed=c0.seed + 1000 * k) if k else c0
        gen = SU.generate(c0, wd)
        s1 = simulate_nominal(gen.recording, load_run(gen.model_path))
        lim = limit_of(detection_limits(s1.problem, s1.nominal), eff, eq)
        for level in CALIBRATION_LEVELS:
            c = dataclasses.replace(c0, name=f"{c0.name}+{eff}x{level:g}", effect=eff, equation=eq,
                                    value=level * lim.value)
            g = SU.generate(c, wd)
            d = diagnose(g.recording, load_run(g.model_path))
            sc = SU.score(g, d)
            cand = next(x for x in d.ranking if x.effect.name == eff and x.effect.equation == eq)
            rows.append({"control": c0.name, "seed": c0.seed, "effect": eff, "equation": eq, "level": level,
                         "limit": lim.value, "unit": lim.unit, "value": c.value, "significant": bool(cand.significant),
                         "d_held": float(cand.d_held), "bic": float(cand.bic),
                         "named_first": bool(sc.get("correct_name")), "relative_error": sc.get("relative_error")})
    return rows


def calibration_markdown(rows) -> list[str]:
    L = ["", "## Detection limits: calibration", "",
         "On the control recording of each seed the limit `diagnose` reports for a term (the size at which "
         "its expected held-out chi^2 drop reaches 16 and its expected BIC gain 0) is read; the term is then "
         "put into the same recording (same seed: same noise and gust) at 0.5, 1 and 2 times that size and "
         "diagnosed. *significant*: the term passes the significance rule in the ranking; *named first*: "
         "it is the first finding, in the right equation.", "",
         "| term | run | limits over the seeds | size / limit | significant | named first | median error when named |",
         "|---|---|---|---|---|---|---|"]
    groups = {}
    for r in rows:
        groups.setdefault((r["effect"], r["equation"], r["control"].split("_")[0], r["level"]), []).append(r)
    for (eff, eq, run, level), g in groups.items():
        errs = [r["relative_error"] for r in g if r["relative_error"] is not None]
        lims = ", ".join(f"{r['limit']:.2g}" for r in g)
        L.append(f"| {eff}@{eq} | {run} | {lims} {g[0]['unit']} | {level:g} | {sum(r['significant'] for r in g)}/{len(g)} | "
                 f"{sum(r['named_first'] for r in g)}/{len(g)} | {fmt_pct(float(np.median(errs))) if errs else '-'} |")
    return L


def _removed(r, key) -> float:
    b, a, fl = r["heldout_nrmse_before"], r[key], r["noise_floor"]
    ex = b - fl
    return (b - a) / ex if ex > 1e-12 else 0.0


# -- the compound suite ---------------------------------------------------------------------------

COMPOUND_HEADING = "## Compound mismatches"


def one_compound(c: SC.CompoundCase, wd: str) -> dict:
    t0 = time.time()
    gen, d, s = SC.run_case(c, wd)
    s["time_s"] = time.time() - t0
    return s


def _fmt_param(p) -> str:
    if p["estimate"] is None:
        return f"{p['key']}: not found (true {p['true']:.3g})"
    return (f"{p['key']} {p['parameter']} {p['estimate']:.4g} +- {p['stderr']:.2g} "
            f"(true {p['true']:.3g}, {p['z']:+.1f} se, {100 * p['relative_error']:.1f} %)")


def compound_markdown(rows, cmd, elapsed) -> str:
    """The compound section: per recording, per-term confusion, parameter errors in standard errors."""
    n = len(rows)
    L = [COMPOUND_HEADING, "", f"Command: `{cmd}`  ",
         f"Host: {platform.node()}, Python {platform.python_version()}; wall time {elapsed / 60:.1f} min.", "",
         "Each recording carries two or three terms at once. *names*: every true term named and nothing "
         "else; *params*: every parameter of the joint fit within K = "
         f"{SC.K_SIGMA:.2f} standard errors of its truth; *floor*: held-out whitened chi^2/dof of the final "
         "model within K sqrt(2/dof) (*scatter*) of the true model's on the same recording (*truth*). *conceal*: "
         "largest contribution RMS of all the terms together / noise RMS.", "",
         "| | |", "|---|---|",
         f"| recordings judged correct (names + params + floor) | {sum(r['correct'] for r in rows)}/{n} |",
         f"| every term named, nothing else | {sum(r['names_right'] for r in rows)}/{n} |",
         f"| every parameter within K se | {sum(r['params_right'] for r in rows)}/{n} |",
         f"| held-out fit at the noise floor | {sum(r['at_noise_floor'] for r in rows)}/{n} |",
         f"| concealed (all terms together < noise RMS on every channel) | {sum(r['concealed'] for r in rows)}/{n} |",
         "", "| case | seed | named (ranked by contribution) | names | params | held chi2/dof nominal -> final (truth) | "
         "+- scatter | floor | conceal | time |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        conceal = max((x["ratio"] for x in r["concealment"].values()), default=0.0)
        named = ", ".join(f"{k} ({v[0]:.0f}/{v[1]:.0f})" for k, v in r["contributions"].items()) or r["status"]
        L.append(f"| {r['case']} | {r['seed']} | {named} | {'yes' if r['names_right'] else 'NO'} | "
                 f"{'yes' if r['params_right'] else 'NO'} | {r['held_reduced_nominal']:.3f} -> "
                 f"{r['held_reduced_final']:.4f} ({r['held_reduced_truth']:.4f}) | {r['held_scatter']:.4f} | "
                 f"{'yes' if r['at_noise_floor'] else 'NO'} | {conceal:.2f} | {r['time_s']:.0f} s |")
    L += ["", "(x/y after a name: chi^2 drop on the fit / held-out part when that term is removed from the joint model.)",
          "", "### Terms present against terms named", "",
          "| term present | recordings | named | missed | named where absent |", "|---|---|---|---|---|"]
    keys = sorted({k for r in rows for k in r["truth"]} | {k for r in rows for k in r["named"]})
    for k in keys:
        pres = [r for r in rows if k in r["truth"]]
        L.append(f"| {k} | {len(pres)} | {sum(k in r['named'] for r in pres)} | "
                 f"{sum(k not in r['named'] for r in pres)} | {sum(k in r['named'] and k not in r['truth'] for r in rows)} |")
    L += ["", "### Parameters of the joint fit", "", "| case | seed | term parameter: estimate +- stderr (truth, error in se, relative error) |",
          "|---|---|---|"]
    for r in rows:
        L.append(f"| {r['case']} | {r['seed']} | " + "; ".join(_fmt_param(p) for p in r["parameters"]) + " |")
    zs = [abs(p["z"]) for r in rows for p in r["parameters"] if p["z"] is not None]
    if zs:
        L += ["", f"|error| / stderr over {len(zs)} parameters: median {float(np.median(zs)):.2f}, "
              f"largest {max(zs):.2f} (K = {SC.K_SIGMA:.2f})."]
    return "\n".join(L) + "\n"


def splice_section(path: str, section: str, heading: str = COMPOUND_HEADING) -> None:
    """Write ``section`` at the end of ``path`` in place of an earlier one under ``heading``."""
    old = open(path).read() if os.path.exists(path) else ""
    keep = old.split("\n" + heading + "\n", 1)[0].rstrip("\n")
    with open(path, "w") as fh:
        fh.write((keep + "\n\n" if keep else "") + section)


def main_compound(a, cmd: str) -> int:
    cases = [SC.compound_case(n) for n in a.cases.split(",")] if a.cases else list(SC.COMPOUND)
    jobs = [SC.variant(c, seed=c.seed + 1000 * k) if k else c for c in cases for k in range(a.seeds)]
    wd = tempfile.mkdtemp(prefix="bench_mismatch_compound_")
    t0 = time.time()
    rows = [one_compound(c, wd) for c in tqdm(jobs, desc="compound recordings")]
    elapsed = time.time() - t0
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    splice_section(a.out + ".md", compound_markdown(rows, cmd, elapsed))
    with open(a.out + "_compound.json", "w") as fh:
        json.dump({"command": cmd, "elapsed_s": elapsed, "rows": rows}, fh, indent=1,
                  default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    print(f"{sum(r['correct'] for r in rows)}/{len(rows)} compound recordings correct; written {a.out}.md, "
          f"{a.out}_compound.json")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2, help="seeds per case: the fixed one, then +1000, +2000 ...")
    ap.add_argument("--cases", default="", help="comma-separated case names (default: the full suite)")
    ap.add_argument("--no-id-gust", action="store_true", help="skip the identification-gust block")
    ap.add_argument("--calibration-seeds", type=int, default=4,
                    help="seeds per term of the detection-limit calibration (0: skip it)")
    ap.add_argument("--out", default="bench/results/mismatch", help="output path without extension")
    ap.add_argument("--compound", action="store_true", help="run the compound suite (suite_compound) instead")
    a = ap.parse_args(argv)
    cmd = "python " + " ".join([os.path.relpath(sys.argv[0])] + (argv if argv is not None else sys.argv[1:]))
    if a.compound:
        return main_compound(a, cmd)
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
    below = [] if a.cases else [one(SU.variant(c, seed=c.seed + 1000 * k) if k else c, wd, baseline=False)
                                for c in SU.BELOW_LIMIT for k in range(a.seeds)]
    calib = calibration(wd, a.calibration_seeds) if a.calibration_seeds > 0 and not a.cases else []
    elapsed = time.time() - t0
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out + ".md", "w") as fh:
        fh.write(markdown(rows, id_rows, cmd, elapsed, calib, below))
    with open(a.out + ".json", "w") as fh:
        json.dump({"command": cmd, "elapsed_s": elapsed, "rows": rows, "identification_gust": id_rows,
                   "below_limit": below, "calibration": calib}, fh,
                  indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    print(f"{sum(r['correct'] for r in rows)}/{len(rows)} correct; written {a.out}.md, {a.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
