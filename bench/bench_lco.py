"""Benchmark of the LCO detector (issue 3, accuracy targets) on the emulated rig.

1. Latency: the limit cycle classified within 3 cycles of being established.  Plant runs
   (store_rig.pipeline, pitch RVDT with its default noise) that grow into an LCO; the true
   cycles are cut from the plant state phi; "established" = the first cycle from which every
   later cycle amplitude stays within +-2 % (also reported: +-5 %) of the final amplitude
   (median of the last 20 cycles); latency = detector reports (cycles) from the end of that
   cycle to the first "limit_cycle" report that is held to the end of the run.
2. False alarms: one hour of stable noisy sim-time data (coupled, theta0 = 10 deg, unsteady,
   tunnel turbulence 0.4 deg rms in alpha_G, RVDT noise 2e-4 rad) fed block by block from
   store_rig.pipeline.blocks -- the numbers the sim-time node suite publishes -- through the
   detector as the lco_detector node feeds it; alarm = any report classified growing,
   limit_cycle, quasi_periodic, chaotic or diverged.  At 0.88 u_f (the target) and at
   0.95 u_f (plunge-mode damping ratio about 0.1 %, to show where the method's limit is).

3. Flutter speed predicted during a stepped campaign (store_rig.campaign.run_offline, seed
   003's procedure): theta0 = 10 deg, 1.5 m/s steps held 240 s from 16 m/s in 0.3 deg
   turbulence, ZW margin and damping extrapolation after every sub-critical step, against
   the linearised flutter speed.

Results go to bench/results/lco.md with the command that produced them.

    python bench/bench_lco.py [--quick]      (--quick: 10 minutes instead of an hour)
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

from store_rig import flutter  # noqa: E402
from store_rig.config import load_run  # noqa: E402
from store_rig.lco import ALARM_CLASSES, LcoDetector, detect_record  # noqa: E402
from store_rig.params import rig_params  # noqa: E402
from store_rig.pipeline import blocks, build_rig, simulate_run  # noqa: E402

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


def campaign_section(uf: float) -> list[str]:
    from store_rig.campaign import CampaignSettings, campaign_overrides, run_offline

    s = CampaignSettings(mode="steps", theta0_deg=10.0, u_start=16.0, u_max=34.0, step=1.5, hold=240.0, rate=0.05,
                         start_hold=60.0, backoff_to=15.0, backoff_rate=2.0, recover_hold=60.0, stops_deg=10.0)
    ov = campaign_overrides(s)
    ov["run"].update(duration=4000.0, seed=3, initial_perturbation={"h": 0.0})
    ov["gust"] = {"enabled": False, "turbulence_deg": 0.3}
    t0 = time.perf_counter()
    res = run_offline(load_run(RUN, ov), s)
    wall = time.perf_counter() - t0
    out = ["## 3. Flutter speed predicted from the sub-critical steps of a campaign", "",
           f"Steps of {s.step:g} m/s held {s.hold:g} s from {s.u_start:g} m/s, turbulence 0.3 deg, +-10 deg stops; "
           f"linearised flutter speed {uf:.2f} m/s.  Alarm ({res.alarm.classification if res.alarm else 'none'}) "
           f"at {res.u_alarm:.2f} m/s, backed off to {s.backoff_to:g} m/s; {res.simulated:.0f} s simulated in "
           f"{wall:.0f} s.", "",
           "| after step at, m/s | steps used | ZW u_f, m/s | ZW std | ZW 5-95 %, m/s | damping extrapolation, m/s | "
           "its std |", "|---|---|---|---|---|---|---|"]
    for (tp, p), st in zip(res.predictions, res.steps):
        out.append(f"| {st.airspeed:.2f} | {p.n_steps} | {p.u_zw:.2f} | {p.u_zw_std:.2f} | "
                   f"{p.u_zw_p05:.2f} - {p.u_zw_p95:.2f} | {p.u_damping:.2f} | {p.u_damping_std:.2f} |")
    out += ["", "NaN: no root beyond the last step (too few steps, or the fitted trend does not reach zero).  The "
            "spread comes from the bootstrap over the 60-s correlation segments of each step (three per 210 s "
            "kept after the 30-s settling), so it is itself uncertain; the damping of the heavily damped "
            "pitch-like mode is the "
            "least certain input.", ""]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="10 minutes of stable data instead of an hour")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "lco.md"))
    a = ap.parse_args(argv)
    dur = 600.0 if a.quick else 3600.0
    uf10 = flutter_speed(10.0, "unsteady")
    ufm5 = flutter_speed(-5.0, "quasi_steady")
    uf125 = flutter_speed(12.5, "unsteady")
    lat = [
        latency_case("qs, theta0 = -5 deg", -5.0, "quasi_steady", round(ufm5 + 1.0, 2), 150.0, 0.01),
        latency_case("qs, theta0 = -5 deg", -5.0, "quasi_steady", round(ufm5 + 2.0, 2), 150.0, 0.01),
        latency_case("unsteady, theta0 = 10 deg", 10.0, "unsteady", round(uf10 + 0.75, 2), 300.0, 0.002),
        latency_case("unsteady, theta0 = 10 deg", 10.0, "unsteady", round(uf10 + 2.75, 2), 150.0, 0.002),
        latency_case("unsteady, theta0 = 12.5 deg", 12.5, "unsteady", round(uf125 + 1.0, 2), 300.0, 0.002),
        latency_case("unsteady, theta0 = 10 deg, turbulence", 10.0, "unsteady", round(uf10 + 2.75, 2), 150.0, 0.002,
                     turbulence=0.05),
    ]
    fa = [false_alarm_case(round(0.88 * uf10, 2), dur, 21, "0.88 u_f"),
          false_alarm_case(round(0.95 * uf10, 2), dur, 22, "0.95 u_f")]
    rp = rig_params(load_run(RUN))
    zetas = {}
    for case in fa:
        lam = flutter.eigen(rp, case["u"])[0]
        lam = lam[(lam.imag > 2 * math.pi * 1.2) & (lam.imag < 2 * math.pi * 1.8)]
        zetas[case["u"]] = float(-lam.real.max() / abs(lam[np.argmax(lam.real)]))
    cmd = "python bench/bench_lco.py" + (" --quick" if a.quick else "")
    lines = [
        "# LCO detector benchmark",
        "",
        f"Command: `{cmd}`  ",
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M')}  ",
        "Model: config/rig_flutter.yaml as committed (chosen stall curves of that file); linearised flutter "
        f"speeds (store_rig.flutter): {uf10:.2f} m/s (theta0 = 10 deg, unsteady), {ufm5:.2f} m/s "
        f"(-5 deg, quasi-steady), {uf125:.2f} m/s (12.5 deg, unsteady).  Detector: store_rig.lco defaults "
        "(stop check widened to 45 deg in part 1, where the LCOs exceed the +-10 deg stops).",
        "",
        "## 1. Limit cycle classified within 3 cycles of being established",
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
              "the last 5 % is called only once its trend is shown small.",
              "",
              f"## 2. False LCO/growth alarms in {dur / 3600:g} h of stable noisy sim-time data",
              "",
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
    lines += ["", f"Target (no alarm at 0.88 u_f) {'MET' if ok_fa else 'NOT MET'}.", ""]
    lines += campaign_section(uf10)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
