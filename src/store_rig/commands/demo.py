"""``store-rig demo``: the main job (about 3 minutes) — recorded sim-time runs of the lift and
moment identification cases, a C(k) gust sweep and a flutter-configuration ramp through the
LCO onset, every bag re-analysed, a diagnosis of a recording with concealed friction, and an
HTML report; ``--lift-only`` stops after the first run's screen.

The job is a sequence of :class:`Step` s sharing one context dict (:data:`STEPS`).  The first
three:

1. ``run``: 20 s sim-time run of ``config/runs/identification_lift.yaml`` (plunge only,
   u = 25.7 m/s, theta0 = 0, gust 4.29 Hz about 1 deg with a small 2-omega part),
   recorded under ``bags/`` by the node suite (``store-rig launch``);
2. ``read``: the bag, read back with :mod:`store_rig.bag` (counts, rates, integrity) and
   its plant-state, gust and probe streams decoded;
3. ``report``: topics, message counts and rates; RMS of h and phi about the static
   equilibrium; the gust amplitude (least-squares fit of the fundamental and 2-omega part at
   the commanded frequency, from the true alpha_G and from the pressure probe); the bag path.

The rest (:mod:`store_rig.commands.demo_steps`): the other runs, the analyses, the identification and
LCO tables, the diagnosis and the HTML report.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, TextIO

import numpy as np

from . import demo_steps

if TYPE_CHECKING:
    import argparse

DEFAULT_RUN = "config/runs/identification_lift.yaml"


@dataclass
class Step:
    name: str
    doc: str
    fn: Callable[[dict], None]


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demo", help="the main job (~3 min): lift and moment identification runs, C(k) sweep, "
                                           "flutter/LCO run, analyses, diagnosis, HTML report",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--run-file", default=None, help=f"run file (default: {DEFAULT_RUN} of the repository)")
    p.add_argument("--duration", type=float, metavar="S", help="override run.duration (default: the file's, 20 s)")
    p.add_argument("--bag", metavar="DIR", help="bag folder (default: bags/<name>_<time>)")
    p.add_argument("--composed", action="store_true", help="run the nodes in one process")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--lift-only", action="store_true",
                   help="stop after the lift run's screen (skip the moment, sweep and flutter runs, the analyses, "
                        "the diagnosis and the HTML report)")
    p.add_argument("--report-dir", metavar="DIR", help="HTML report folder (default: reports/demo_<time>)")
    p.set_defaults(func=run)


# -- steps ---------------------------------------------------------------------------------
def step_run(ctx: dict) -> None:
    from datetime import datetime

    from ..errors import UserError
    from ..model.config import load_run
    from ..suite import runner

    args = ctx["args"]
    run_file = args.run_file or demo_steps.repo_file(DEFAULT_RUN)
    bag = args.bag
    if bag is None:   # bags/ of the repository for the default run, else of the current folder
        root = Path(run_file).resolve().parents[2] if not args.run_file else Path.cwd()
        name = load_run(run_file)["run"]["name"]
        bag = str(root / "bags" / f"{name}_{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    plan = runner.plan_run(run_file, duration=args.duration, mode="sim_time", record=True, bag=bag,
                           composed=args.composed)
    res = runner.launch(plan, progress=not args.no_progress)
    if res.exit_code != 0:
        raise UserError(f"the run failed (exit {res.exit_code}); node logs in {res.run_dir}")
    ctx.update(plan=plan, result=res, bag=plan.bag)


def step_read(ctx: dict) -> None:
    from rclpy.serialization import deserialize_message
    from store_rig_msgs.msg import GustState, PlantState, SensorSamples

    from ..bag import BagReader
    from ..bag.info import bag_info
    from ..ros import names, topics

    info = bag_info(ctx["bag"])
    reader = BagReader(ctx["bag"])
    bag_topics = names.BagTopics.of(reader.topics, ctx["bag"])
    want = {topics.PLANT_STATE: PlantState, topics.GUST: GustState, topics.sensor_topic("gust_probe"): SensorSamples}
    msgs: dict[str, list] = {t: [] for t in want}         # by relative name
    in_bag = {bag_topics.name(t): t for t in want}
    for m in reader.messages(list(in_bag)):
        msgs[in_bag[m.topic]].append(deserialize_message(m.data, want[in_bag[m.topic]]))
    ctx.update(info=info, msgs=msgs, namespace=bag_topics.ns)


def _harmonic_fit(t: np.ndarray, y: np.ndarray, f: float) -> tuple[float, float, float]:
    """Amplitudes of the f and 2f components and the residual rms, by least squares."""
    w = 2 * math.pi * f
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.sin(2 * w * t), np.cos(2 * w * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ c
    return math.hypot(c[0], c[1]), math.hypot(c[2], c[3]), float(np.sqrt(np.mean(resid ** 2)))


def step_report(ctx: dict, out: TextIO | None = None) -> None:
    from ..ros import topics

    out = out or sys.stdout
    plan, info, msgs = ctx["plan"], ctx["info"], ctx["msgs"]
    cfg = plan.cfg
    run, gcfg = cfg["run"], cfg["gust"]
    state = msgs[topics.PLANT_STATE]
    gust = msgs[topics.GUST]
    probe = msgs[topics.sensor_topic("gust_probe")]
    cat = lambda ms, f: np.concatenate([np.asarray(getattr(m, f)) for m in ms]) if ms else np.zeros(0)
    h, phi = cat(state, "h"), cat(state, "phi")
    h_hat = h - np.repeat([m.h_bar for m in state], [len(m.h) for m in state])
    phi_hat = phi - np.repeat([m.phi_bar for m in state], [len(m.phi) for m in state])
    ag = cat(gust, "alpha_g")
    dt = 1.0 / run["sample_rate"]
    t = np.arange(ag.size) * dt
    settle = t >= gcfg["start_time"] + gcfg["ramp_time"] + 1.0
    f_cmd = gust[-1].frequency_cmd if gust else gcfg["frequency"]
    a1, a2, res = _harmonic_fit(t[settle], ag[settle], f_cmd)
    u = cat(state, "airspeed")
    dp = cat(probe, "samples")
    rho, kp = cfg["rig"]["chosen"]["air_density"], cfg["rig"]["chosen"]["probe_gain"]
    p1: float | None = None
    p2: float | None = None
    if dp.size == u.size and dp.size:
        ag_probe = dp / (kp * 0.5 * rho * u ** 2)
        p1, p2, _ = _harmonic_fit(t[settle], ag_probe[settle], f_cmd)
    res_ok = ctx["result"]
    w = out.write
    w("\n")
    w(f"store-rig demo: {run['name']} — {run['dof_mode'].replace('_', '-')}, u = {run['airspeed']:g} m/s, "
      f"theta0 = {run['theta0_deg']:g} deg, {run['aero_model']} aerodynamics, seed {run['seed']}\n")
    w(f"  {plan.duration:g} s of samples at {run['sample_rate']:g} Hz in blocks of {run['block_size']} "
      f"({run['mode']}, lockstep; {res_ok.wall_s:.1f} s wall"
      + (f", {plan.duration / res_ok.run_wall_s:.1f}x real time once running" if res_ok.run_wall_s else "") + ")\n\n")
    ns = ctx["namespace"]
    w(f"  topics in the run's namespace {ns or '/'}:\n")
    w(f"  {'topic':32s} {'type':36s} {'count':>6s} {'rate Hz':>8s}\n")
    for tp in info.topics:
        if tp.count == 0:
            continue
        rate = f"{tp.rate_hz:8.2f}" if tp.rate_hz else f"{'-':>8s}"
        name = tp.name[len(ns) + 1:] if ns and tp.name.startswith(ns + "/") else tp.name
        w(f"  {name:32s} {tp.type:36s} {tp.count:6d} {rate}\n")
    w(f"  {'total':32s} {'':36s} {info.message_count:6d}\n\n")
    w(f"  plunge h:   rms {np.sqrt(np.mean(h_hat ** 2)) * 1e3:8.4f} mm about h_bar = {state[-1].h_bar * 1e3:.4f} mm "
      f"(peak {np.max(np.abs(h_hat)) * 1e3:.4f} mm)\n")
    pitch_note = " (pitch locked)" if run["dof_mode"] == "plunge_only" else ""
    w(f"  pitch phi:  rms {math.degrees(np.sqrt(np.mean(phi_hat ** 2))):8.4f} deg about phi_bar = "
      f"{math.degrees(state[-1].phi_bar):.4f} deg{pitch_note}\n")
    w(f"  gust alpha_G at {f_cmd:g} Hz (fit after t = {t[settle][0]:.1f} s): fundamental {math.degrees(a1):.4f} deg, "
      f"2-omega {math.degrees(a2):.4f} deg (ratio {a2 / a1:.3f}), rest rms {math.degrees(res):.4f} deg\n")
    w(f"             configured: {gcfg['amplitude_deg']:g} deg, ratio {gcfg['harmonic2_ratio']:g}, wander "
      f"{gcfg['wander_amplitude']:g} rel. rms, turbulence {gcfg['turbulence_deg']:g} deg rms\n")
    if p1 is not None:
        assert p2 is not None        # fitted together with p1
        w(f"  gust probe (Delta p / (k_p q)): fundamental {math.degrees(p1):.4f} deg, 2-omega {math.degrees(p2):.4f} deg "
          f"(includes its pneumatic lag and noise)\n")
    w(f"\n  bag: {ctx['bag']}  [{info.integrity}: {info.integrity_detail}]\n")
    w(f"  node logs: {res_ok.run_dir}\n")
    w(f"  inspect: store-rig info {ctx['bag']}    replay: store-rig play {ctx['bag']}\n")
    out.flush()


STEPS: list[Step] = [
    Step("run", "record a sim-time run of the identification case", step_run),
    Step("read", "read the bag back", step_read),
    Step("report", "one screen: topics, counts, rates, RMS, gust amplitude, bag", step_report),
    Step("runs", "record the moment run, the C(k) sweep and the flutter run", demo_steps.step_runs),
    Step("analyze", "identification and LCO detection over every bag (the nodes' code)", demo_steps.step_analyze),
    Step("identification", "identified coefficients beside the configured truth and the seed", demo_steps.step_identification_table),
    Step("lco", "LCO onset, amplitude, frequency; flutter speed predicted and found", demo_steps.step_lco_summary),
    Step("diagnose", "diagnosis of a recording with a concealed effect", demo_steps.step_diagnose),
    Step("html", "HTML report with figures", demo_steps.step_html),
]
LIFT_ONLY = ("run", "read", "report")


def run(args: argparse.Namespace) -> int:
    from datetime import datetime

    ctx: dict = {"args": args}
    root = Path(demo_steps.repo_file(DEFAULT_RUN)).resolve().parents[2]
    ctx["report_dir"] = args.report_dir or str(root / "reports" / f"demo_{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    for step in STEPS:
        if args.lift_only and step.name not in LIFT_ONLY:
            continue
        step.fn(ctx)
    return 0
