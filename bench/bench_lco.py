"""Benchmark of the LCO detector (issue 3, accuracy targets) on the emulated rig.

1. Latency: the limit cycle classified within 3 cycles of being established.  Plant runs
   (store_rig.model.pipeline, pitch RVDT with its default noise) that grow into an LCO; the true
   cycles are cut from the plant state phi; "established" = the first cycle from which every
   later cycle amplitude stays within +-2 % (also reported: +-5 %) of the final amplitude
   (median of the last 20 cycles); latency = detector reports (cycles) from the end of that
   cycle to the first "limit_cycle" report that is held to the end of the run.
2. False alarms: one hour of stable noisy sim-time data (coupled, theta0 = 10 deg, unsteady,
   tunnel turbulence 0.4 deg rms in alpha_G, RVDT noise 2e-4 rad) fed block by block from
   store_rig.model.pipeline.blocks -- the numbers the sim-time node suite publishes -- through the
   detector as the lco_detector node feeds it; alarm = any report classified growing,
   limit_cycle, quasi_periodic, chaotic or diverged.  At 0.88 u_f (the target) and at
   0.95 u_f (plunge-mode damping ratio about 0.1 %, to show where the method's limit is).

3. Flutter speed predicted during a stepped campaign (store_rig.monitor.campaign.run_offline, seed
   003's procedure): theta0 = 10 deg, 1.5 m/s steps held 240 s from 16 m/s in 0.3 deg
   turbulence, ZW margin and damping extrapolation after every sub-critical step, against
   the linearised flutter speed.
4. Cold start close to the flutter speed (issue 15): plant runs at 0.95, 0.97, 0.99 and
   0.995 u_f (theta0 = 10 deg, unsteady, the run file's 2 mm plunge perturbation), with and
   without the run file's 0.05 deg turbulence, several seeds, each a fresh detector (no
   background learnt): the true envelope (cycles of the plant state phi) decays over the
   whole run; counted are the limit_cycle and growing reports (any alarm), and the decay
   rates reported against the linearised rate (store_rig.stability.flutter.least_damped_rate).
5. Ramp campaign started at u_f - 1 m/s (0.963 u_f; test_campaign's settings otherwise) over
   13 seeds: the class and airspeed of the alarm that backs the tunnel off.

Results go to bench/results/lco.md with the command that produced them; ``--part N`` runs
one part and replaces only its section of that file (each section names its command).

    python bench/bench_lco.py [--quick] [--part N] [--more-seeds N]   (--quick: 10 minutes instead of an hour)
"""
from __future__ import annotations

import argparse
import collections
import math
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from store_rig.model.config import load_run  # noqa: E402
from store_rig.model.params import rig_params  # noqa: E402
from store_rig.model.pipeline import blocks, build_rig, simulate_run  # noqa: E402
from store_rig.monitor.lco.classes import ALARM_CLASSES  # noqa: E402
from store_rig.monitor.lco.detector import LcoDetector, detect_record  # noqa: E402
from store_rig.stability import flutter  # noqa: E402

RUN = os.path.join(HERE, "..", "config", "runs", "flutter_ramp_theta10.yaml")
DT = 1.0 / 800.0


def flutter_speed(theta0: float, aero: str) -> float:
    rp = rig_params(load_run(RUN, {"run": {"theta0_deg": theta0, "aero_model": aero}}))
    sw = flutter.eigen_sweep(rp, np.arange(15.0, 45.0, 0.5))
    return min(c.u for c in flutter.find_crossings(rp, sw) if c.direction == "unstable" and c.kind == "flutter")


def cfg_for(theta0, aero, u, duration, h=0.002, turbulence=0.0, seed=0):
    return load_run(RUN, {"run": {"theta0_deg": theta0, "aero_model": aero, "airspeed": u, "duration": duration,
                                  "airspeed_schedule": [], "seed": seed, "initial_perturbation": {"h": h}},
                          "gust": {"enabled": False, "turbulence_deg": turbulence}})


def true_cycles(phi: np.ndarray):
    y = phi - np.mean(phi[-int(20 / DT):])
    idx = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    return np.array([((b + 1) * DT, 0.5 * (y[a:b + 1].max() - y[a:b + 1].min())) for a, b in zip(idx[:-1], idx[1:])])


def latency_case(name, theta0, aero, u, duration, h, turbulence=0.0):
    r = simulate_run(cfg_for(theta0, aero, u, duration, h, turbulence))
    cyc = true_cycles(r["state"]["phi"])
    final = np.median(cyc[-20:, 1])
    out = {"name": name, "theta0": theta0, "aero": aero, "u": u, "amp_deg": math.degrees(final)}
    reps = detect_record(r["sensors"]["rvdt_pitch"], DT, airspeed=u, stop_amplitude=math.radians(45.0))
    cls = [x.classification for x in reps]
    k = len(reps)
    while k > 0 and cls[k - 1] == "limit_cycle":
        k -= 1
    out["held_lco"] = k < len(reps)
    t_det = reps[k].t if k < len(reps) else math.nan
    out["t_detect"] = t_det
    out["f_hz"] = float(reps[-1].frequencies[0]) if reps[-1].frequencies.size else math.nan
    cyc_reps = [x for x in reps if not math.isnan(x.period)]
    for band in (0.02, 0.05):
        bad = np.where(np.abs(cyc[:, 1] / final - 1) > band)[0]
        ie = bad[-1] + 1 if bad.size else 0
        t_e = cyc[ie, 0]
        after = [x for x in cyc_reps if x.t > t_e - 0.5 * cyc_reps[-1].period]
        # cycles from the established one to the first LCO report (0: that cycle's own report)
        n = next((i for i, x in enumerate(after) if x.classification == "limit_cycle"), -1)
        held = [x.classification == "limit_cycle" for x in after[max(n, 0):]]
        out[f"t_est_{int(band * 100)}"] = t_e
        out[f"lag_{int(band * 100)}"] = n
        out[f"held_{int(band * 100)}"] = float(np.mean(held)) if held else math.nan
    return out


def false_alarm_case(u, duration, seed, label):
    cfg = cfg_for(10.0, "unsteady", u, duration, h=0.0, turbulence=0.4, seed=seed)
    rig = build_rig(cfg)
    det = LcoDetector(rig.dt)
    counts = collections.Counter()
    alarms = []
    xs = []
    t0 = time.perf_counter()
    try:
        from tqdm import tqdm
        bar = tqdm(total=rig.n_samples, unit="sample", desc=label, leave=False)
    except ImportError:
        bar = None
    for b in blocks(rig):
        x = b.sensors["rvdt_pitch"]
        if len(xs) < 200:
            xs.append(np.std(x))
        for rep in det.update(x, b.k0 * rig.dt if b.index == 0 else None, float(b.state["airspeed"][-1])):
            counts[rep.classification] += 1
            if rep.classification in ALARM_CLASSES:
                alarms.append((rep.t, rep.classification, rep.reason))
        if bar is not None:
            bar.update(x.size)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    return {"u": u, "duration": duration, "seed": seed, "counts": dict(counts), "alarms": alarms, "wall": wall,
            "background_rms_deg": math.degrees(det.background) if math.isfinite(det.background) else math.nan,
            "noise_deg": math.degrees(det.noise)}


NEAR_FRACTIONS = (0.95, 0.97, 0.99, 0.995)


def near_flutter_case(uf: float, fr: float, seed: int, turbulence: float, duration: float) -> dict:
    """One cold-start run at fr u_f: reports of a fresh detector and the true envelope."""
    from store_rig.stability.flutter import least_damped_rate

    u = round(fr * uf, 3)
    r = simulate_run(cfg_for(10.0, "unsteady", u, duration, 0.002, turbulence, seed))
    reps = detect_record(r["sensors"]["rvdt_pitch"], DT, airspeed=u)
    cyc = true_cycles(r["state"]["phi"])
    g_true = np.polyfit(cyc[:, 0], np.log(cyc[:, 1]), 1)[0]
    dec = [x.growth_rate for x in reps if x.classification == "decaying" and math.isfinite(x.growth_rate)]
    counts = collections.Counter(x.classification for x in reps)
    first_dec = next((x.t for x in reps if x.classification == "decaying"), math.nan)
    return {"fr": fr, "u": u, "seed": seed, "turbulence": turbulence, "counts": dict(counts),
            "alarms": [(x.t, x.classification, x.reason) for x in reps if x.classification in ALARM_CLASSES],
            "g_true": float(g_true), "amp0": math.degrees(cyc[2, 1]), "amp1": math.degrees(cyc[-1, 1]),
            "g_dec": float(np.median(dec)) if dec else math.nan, "first_dec": first_dec,
            "g_lin": least_damped_rate(rig_params(load_run(RUN)), u)}


def near_flutter_section(uf: float, seeds=(1, 2, 3), duration: float = 240.0, more: int = 0) -> list[str]:
    t0 = time.perf_counter()
    rows = [near_flutter_case(uf, fr, sd, turb, duration)
            for fr in NEAR_FRACTIONS for turb in (0.0, 0.05) for sd in seeds]
    # further seeds of the turbulent cases closest to flutter (counts only)
    extra = [near_flutter_case(uf, fr, sd, 0.05, duration)
             for fr in NEAR_FRACTIONS[-2:] for sd in range(max(seeds) + 1, max(seeds) + 1 + more)]
    wall = time.perf_counter() - t0
    cmd = "python bench/bench_lco.py --part 4" + (f" --more-seeds {more}" if more else "")
    out = ["## 4. Cold start close to the flutter speed: no limit cycle on a decaying response", "",
           f"Command: `{cmd}`; {len(rows)} runs of {duration:g} s (seeds "
           f"{', '.join(map(str, seeds))}){f' + {len(extra)}' if extra else ''}, {wall:.0f} s wall.  theta0 = 10 deg, "
           "unsteady, 2 mm plunge "
           "perturbation, turbulence 0 or 0.05 deg; a fresh detector per run (store_rig.monitor.lco defaults, +-10 deg "
           "stops).", "",
           "| u / u_f | u, m/s | turbulence, deg | seed | true amplitude start -> end, deg | true envelope rate, 1/s | "
           "linearised rate, 1/s | reported decay rate (median), 1/s | first decaying, s | limit_cycle | growing | "
           "other alarms | reports |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in rows:
        n = c["counts"]
        other = sum(v for k, v in n.items() if k in ALARM_CLASSES and k not in ("limit_cycle", "growing"))
        out.append(f"| {c['fr']:.3f} | {c['u']:.3f} | {c['turbulence']:g} | {c['seed']} | {c['amp0']:.3f} -> "
                   f"{c['amp1']:.3f} | {c['g_true']:.4f} | {c['g_lin']:.4f} | {c['g_dec']:.4f} | {c['first_dec']:.1f} | "
                   f"{n.get('limit_cycle', 0)} | {n.get('growing', 0)} | {other} | {sum(n.values())} |")
    bad = [c for c in rows if c["alarms"]]
    decays = all(c["g_true"] < 0 for c in rows)
    out += ["", f"Runs with a limit_cycle or growing (or any alarm) report: {len(bad)} of {len(rows)}; the true "
            f"envelope decays in {'every' if decays else 'not every'} run (log-linear fit over the run).  "
            "'True amplitude' from the plant state (half peak-to-peak per cycle, about the last 20 s mean; it "
            "ends at the turbulence response in the runs with turbulence).", ""]
    for c in bad[:6]:
        out.append(f"- {c['fr']} u_f, turbulence {c['turbulence']:g}, seed {c['seed']}: " + "; ".join(
            f"t = {t:.1f} s {k}: {why[:140]}" for t, k, why in c["alarms"][:3]))
    out += [""] if bad else []
    for fr in sorted({c["fr"] for c in extra}):
        ex = [c for c in extra if c["fr"] == fr]
        n_lg = sum(1 for c in ex if c["counts"].get("limit_cycle", 0) + c["counts"].get("growing", 0))
        n_any = sum(1 for c in ex if c["alarms"])
        out.append(f"Further seeds {ex[0]['seed']}-{ex[-1]['seed']} at {fr} u_f, 0.05 deg turbulence: runs with a "
                   f"limit_cycle or growing report {n_lg} of {len(ex)}, with any alarm {n_any} of {len(ex)}; "
                   f"true envelope rate {min(c['g_true'] for c in ex):.4f} to {max(c['g_true'] for c in ex):.4f} 1/s.  ")
        for c in [c for c in ex if c["alarms"]][:4]:
            out.append(f"- seed {c['seed']}: " + "; ".join(f"t = {t:.1f} s {k}: {why[:140]}"
                                                          for t, k, why in c["alarms"][:2]) + "  ")
    return out + ([""] if extra else [])


def ramp_campaign_section(uf: float, seeds=range(1, 14)) -> list[str]:
    from store_rig.monitor.campaign import CampaignSettings, campaign_overrides, run_offline

    s = CampaignSettings(mode="ramp", theta0_deg=10.0, u_start=uf - 1.0, u_max=uf + 5.0, rate=0.02, start_hold=30.0,
                         backoff_to=uf - 7.0, backoff_rate=2.0, recover_hold=40.0, stops_deg=10.0)
    rows = []
    t0 = time.perf_counter()
    for sd in seeds:
        ov = campaign_overrides(s)
        ov["run"].update(duration=900.0, seed=int(sd), initial_perturbation={"h": 0.002})
        res = run_offline(load_run(RUN, ov), s)
        a = res.alarm
        rows.append((sd, a.classification if a else "none", res.u_alarm, a.t if a else math.nan,
                     math.degrees(a.amplitude_peak) if a else math.nan, a.growth_rate if a else math.nan))
    wall = time.perf_counter() - t0
    out = ["## 5. Ramp campaign from 0.963 u_f: what backs the tunnel off", "",
           f"Command: `python bench/bench_lco.py --part 5`; {len(rows)} seeds, {wall:.0f} s wall.  Ramp at "
           f"{s.rate:g} m/s^2 from {s.u_start:.2f} m/s after a {s.start_hold:g} s hold, 2 mm plunge perturbation, "
           f"the run file's 0.05 deg turbulence, +-10 deg stops; linearised flutter speed {uf:.2f} m/s.", "",
           "| seed | alarm | u, m/s | u / u_f | t, s | peak, deg | growth rate, 1/s |", "|---|---|---|---|---|---|---|"]
    for sd, k, u, t, pk, g in rows:
        out.append(f"| {sd} | {k} | {u:.2f} | {u / uf:.3f} | {t:.1f} | {pk:.3f} | {g:.4f} |")
    below = sum(1 for r in rows if r[2] < uf)
    grow = sum(1 for r in rows if r[1] == "growing" and r[2] >= uf)
    out += ["", f"Backed off below the linearised flutter speed: {below} of {len(rows)}; on growing above it: "
            f"{grow} of {len(rows)}.", ""]
    return out


def campaign_section(uf: float) -> list[str]:
    from store_rig.monitor.campaign import CampaignSettings, campaign_overrides, run_offline

    s = CampaignSettings(mode="steps", theta0_deg=10.0, u_start=16.0, u_max=34.0, step=1.5, hold=240.0, rate=0.05,
                         start_hold=60.0, backoff_to=15.0, backoff_rate=2.0, recover_hold=60.0, stops_deg=10.0)
    ov = campaign_overrides(s)
    ov["run"].update(duration=4000.0, seed=3, initial_perturbation={"h": 0.0})
    ov["gust"] = {"enabled": False, "turbulence_deg": 0.3}
    t0 = time.perf_counter()
    res = run_offline(load_run(RUN, ov), s)
    wall = time.perf_counter() - t0
    out = ["## 3. Flutter speed predicted from the sub-critical steps of a campaign", "",
           "Command: `python bench/bench_lco.py --part 3`", "",
           f"Steps of {s.step:g} m/s held {s.hold:g} s from {s.u_start:g} m/s, turbulence 0.3 deg, +-10 deg stops; "
           f"linearised flutter speed {uf:.2f} m/s.  Alarm ({res.alarm.classification if res.alarm else 'none'}) "
           f"at {res.u_alarm:.2f} m/s, backed off to {s.backoff_to:g} m/s; {res.simulated:.0f} s simulated in "
           f"{wall:.0f} s.", "",
           "| after step at, m/s | steps used | ZW u_f, m/s | ZW std | ZW 5-95 %, m/s | damping extrapolation, m/s | "
           "its std |", "|---|---|---|---|---|---|---|"]
    for (_tp, p), st in zip(res.predictions, res.steps):
        out.append(f"| {st.airspeed:.2f} | {p.n_steps} | {p.u_zw:.2f} | {p.u_zw_std:.2f} | "
                   f"{p.u_zw_p05:.2f} - {p.u_zw_p95:.2f} | {p.u_damping:.2f} | {p.u_damping_std:.2f} |")
    out += ["", "NaN: no root beyond the last step (too few steps, or the fitted trend does not reach zero).  The "
            "spread comes from the bootstrap over the 60-s correlation segments of each step (three per 210 s "
            "kept after the 30-s settling), so it is itself uncertain; the damping of the heavily damped "
            "pitch-like mode is the "
            "least certain input.", ""]
    return out


def latency_section(uf10: float, ufm5: float, uf125: float) -> list[str]:
    lat = [
        latency_case("qs, theta0 = -5 deg", -5.0, "quasi_steady", round(ufm5 + 1.0, 2), 150.0, 0.01),
        latency_case("qs, theta0 = -5 deg", -5.0, "quasi_steady", round(ufm5 + 2.0, 2), 150.0, 0.01),
        latency_case("unsteady, theta0 = 10 deg", 10.0, "unsteady", round(uf10 + 0.75, 2), 300.0, 0.002),
        latency_case("unsteady, theta0 = 10 deg", 10.0, "unsteady", round(uf10 + 2.75, 2), 150.0, 0.002),
        latency_case("unsteady, theta0 = 12.5 deg", 12.5, "unsteady", round(uf125 + 1.0, 2), 300.0, 0.002),
        latency_case("unsteady, theta0 = 10 deg, turbulence", 10.0, "unsteady", round(uf10 + 2.75, 2), 150.0, 0.002,
                     turbulence=0.05),
    ]
    lines = [
        "## 1. Limit cycle classified within 3 cycles of being established",
        "",
        "Command: `python bench/bench_lco.py --part 1`",
        "",
        "| case | u, m/s | LCO amplitude, deg | f, Hz | established +-2 %, s | lag, cycles | LCO share after | "
        "established +-5 %, s | lag, cycles | LCO share after | LCO held from, s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in lat:
        lines.append(f"| {c['name']} | {c['u']:.2f} | {c['amp_deg']:.2f} | {c['f_hz']:.3f} | {c['t_est_2']:.1f} | "
                     f"{c['lag_2']} | {c['held_2']:.3f} | {c['t_est_5']:.1f} | {c['lag_5']} | {c['held_5']:.3f} | "
                     f"{c['t_detect']:.1f} |")
    n2 = sum(1 for c in lat if 0 <= c["lag_2"] <= 3)
    n5 = sum(1 for c in lat if 0 <= c["lag_5"] <= 3)
    lines += ["", f"Lag <= 3 cycles: {n2} of {len(lat)} cases with 'established' = every later cycle within +-2 % of "
              f"the final amplitude; {n5} of {len(lat)} with +-5 %.  Lag = cycles from the end of the first "
              "established cycle to the first limit_cycle report (0: the report of that cycle already says so); "
              "'LCO share after' = fraction of the later cycle reports that are limit_cycle; 'held from' = start of "
              "the limit_cycle run that lasts to the end.  The detector's own test is +-5 % over 4 cycles with an "
              "equivalence test on the trend (steady_cycles, steady_tolerance), so an LCO approached slowly in "
              "the last 5 % is called only once its trend is shown small.", ""]
    return lines


def false_alarm_section(uf10: float, dur: float, quick: bool) -> list[str]:
    fa = [false_alarm_case(round(0.88 * uf10, 2), dur, 21, "0.88 u_f"),
          false_alarm_case(round(0.95 * uf10, 2), dur, 22, "0.95 u_f")]
    rp = rig_params(load_run(RUN))
    zetas = {}
    for case in fa:
        lam = flutter.eigen(rp, case["u"])[0]
        lam = lam[(lam.imag > 2 * math.pi * 1.2) & (lam.imag < 2 * math.pi * 1.8)]
        zetas[case["u"]] = float(-lam.real.max() / abs(lam[np.argmax(lam.real)]))
    lines = [f"## 2. False LCO/growth alarms in {dur / 3600:g} h of stable noisy sim-time data", "",
             "Command: `python bench/bench_lco.py --part 2" + (" --quick" if quick else "") + "`", "",
             "| u, m/s | u / u_f | plunge-mode damping ratio | seed | reports | alarms | classes | "
             "background rms, deg | noise, deg | wall, s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for c in fa:
        n = sum(c["counts"].values())
        lines.append(f"| {c['u']:.2f} | {c['u'] / uf10:.2f} | {zetas[c['u']]:.4f} | {c['seed']} | {n} | "
                     f"{len(c['alarms'])} | {c['counts']} | {c['background_rms_deg']:.3f} | {c['noise_deg']:.4f} | "
                     f"{c['wall']:.0f} |")
    for c in fa:
        if c["alarms"]:
            lines.append("")
            lines.append(f"Alarms at {c['u']:.2f} m/s (first 5): " + "; ".join(
                f"t = {t:.1f} s {k}: {why[:120]}" for t, k, why in c["alarms"][:5]))
    ok_fa = not fa[0]["alarms"]
    return lines + ["", f"Target (no alarm at 0.88 u_f) {'MET' if ok_fa else 'NOT MET'}.", ""]


def merge_sections(path: str, header: list[str], sections: dict) -> str:
    """The results file with ``header`` and the ``sections`` (part number -> lines) replacing
    those parts' sections (from their "## N." heading to the next) of the file at ``path``."""
    old = {}
    if os.path.exists(path):
        part = None
        with open(path, encoding="utf-8") as fh:
            for line in fh.read().splitlines():
                if line.startswith("## ") and line[3:4].isdigit():
                    part = int(line[3:].split(".")[0])
                    old[part] = []
                if part is not None:
                    old[part].append(line)
    old.update(sections)
    lines = list(header)
    for k in sorted(old):
        lines += old[k]
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="10 minutes of stable data instead of an hour")
    ap.add_argument("--part", type=int, choices=range(1, 6), action="append",
                    help="run only this part (repeatable); its section of --out is replaced, the others kept")
    ap.add_argument("--more-seeds", type=int, default=0, metavar="N",
                    help="part 4: also N further seeds of the turbulent runs at 0.99 and 0.995 u_f (counts only)")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "lco.md"))
    a = ap.parse_args(argv)
    parts = sorted(set(a.part or range(1, 6)))
    dur = 600.0 if a.quick else 3600.0
    uf10 = flutter_speed(10.0, "unsteady")
    ufm5 = flutter_speed(-5.0, "quasi_steady")
    uf125 = flutter_speed(12.5, "unsteady")
    make = {1: lambda: latency_section(uf10, ufm5, uf125), 2: lambda: false_alarm_section(uf10, dur, a.quick),
            3: lambda: campaign_section(uf10), 4: lambda: near_flutter_section(uf10, more=a.more_seeds),
            5: lambda: ramp_campaign_section(uf10)}
    sections = {k: make[k]() for k in parts}
    header = [
        "# LCO detector benchmark",
        "",
        "Command: `python bench/bench_lco.py` (all parts; `--part N` runs one and names itself in its section)  ",
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M')} (parts {', '.join(map(str, parts))} of this run)  ",
        "Model: config/rig_flutter.yaml as committed (chosen stall curves of that file); linearised flutter "
        f"speeds (store_rig.stability.flutter): {uf10:.2f} m/s (theta0 = 10 deg, unsteady), {ufm5:.2f} m/s "
        f"(-5 deg, quasi-steady), {uf125:.2f} m/s (12.5 deg, unsteady).  Detector: store_rig.monitor.lco defaults "
        "(stop check widened to 45 deg in part 1, where the LCOs exceed the +-10 deg stops).",
        "",
    ]
    text = merge_sections(a.out, header, sections)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w", encoding="utf-8") as fh:
        fh.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
