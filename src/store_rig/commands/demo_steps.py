"""Steps of the main job after the lift run: moment run, C(k) sweep, flutter run, analyses,
diagnosis of a concealed effect, HTML report.

Each step takes the demo context dict (see :mod:`store_rig.commands.demo`).  Runs go through
the node suite (``store_rig.suite.runner``, sim-time, recorded); the analyses read the bags with the
same code the live nodes run (:func:`store_rig.offline.replay.analyze_bag`).
"""
from __future__ import annotations

import math
import os
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from numpy.typing import NDArray

    from ..offline.analysis import Analysis

SEED_VALUES = {  # seed 000 Sec. III.D, u = 25.7 m/s, theta0 = 0
    "L": {"lambda": 0.195, "delta": 1.615, "s": 2.51},
    "M": {"lambda": 0.32, "delta": -3.1, "s": 1.2},
}
RUNS = {
    "moment": "config/runs/identification_moment.yaml",
    "sweep": "config/runs/sweep_ck.yaml",
    "flutter": "config/runs/demo_flutter_theta10.yaml",
}


def repo_file(rel: str) -> str:
    """``rel`` (a path relative to the repository) found from the working directory or from
    this package's location; ``rel`` unchanged if neither holds it."""
    here = Path(__file__).resolve()
    for base in [Path.cwd(), *here.parents]:
        if (base / rel).is_file():
            return str(base / rel)
    return rel


def _bags_root(ctx: dict) -> Path:
    return Path(ctx["bag"]).resolve().parent


def run_recorded(ctx: dict, key: str) -> str:
    """Run ``RUNS[key]`` through the node suite in sim-time, recorded; return the bag path."""
    from ..errors import UserError
    from ..model.config import load_run
    from ..suite import runner

    run_file = repo_file(RUNS[key])
    name = load_run(run_file)["run"]["name"]
    bag = str(_bags_root(ctx) / f"{name}_{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    args = ctx["args"]
    plan = runner.plan_run(run_file, mode="sim_time", record=True, bag=bag, composed=args.composed)
    res = runner.launch(plan, progress=not args.no_progress)
    if res.exit_code != 0:
        raise UserError(f"the {name} run failed (exit {res.exit_code}); node logs in {res.run_dir}")
    ctx.setdefault("bags", {})[key] = plan.bag
    assert plan.bag is not None      # record=True: plan_run names the bag
    return plan.bag


def step_runs(ctx: dict) -> None:
    ctx.setdefault("bags", {})["lift"] = ctx["bag"]
    for key in ("moment", "sweep", "flutter"):
        run_recorded(ctx, key)


def step_analyze(ctx: dict) -> None:
    from ..offline.replay import analyze_bag

    ctx["analyses"] = {key: analyze_bag(bag) for key, bag in ctx["bags"].items()}


def _last_coefficients(doc: dict) -> dict:
    """{method: {name: (value, stderr)}} from the last run summary of an analysis document."""
    idn = doc.get("identification") or {}
    runs = idn.get("runs") or []
    if not runs:
        return {}
    r = runs[0]
    block = r["lift"] if idn["coefficient"] == "L" else r["moment"]
    return {m: {n: (c["value"], c["stderr"]) for n, c in b["coefficients"].items()} for m, b in (block or {}).items()}


def step_identification_table(ctx: dict, out: Callable[..., object] = print) -> None:
    from ..model.params import rig_params

    rows = []
    for key, z in (("lift", "L"), ("moment", "M")):
        a = ctx["analyses"][key]
        doc = a.to_json()
        rp = rig_params(a.cfg)
        truth = {"lambda": getattr(rp, f"lambda_{z}"), "delta": getattr(rp, f"delta_{z}"), "s": getattr(rp, f"s_{z}")}
        est = _last_coefficients(doc)
        for name in ("lambda", "delta", "s"):
            row = [f"{name}_{z}", truth[name], SEED_VALUES[z][name]]
            for m in sorted(est):
                v, e = est[m].get(name, (None, None))
                row.append((v, e))
            rows.append((row, sorted(est)))
    ctx["ident_rows"] = rows
    methods = rows[0][1] if rows else []
    out("\nIdentified linear ONERA coefficients (Eqs. 8, 14), u = 25.7 m/s, theta0 = 0; mean over cycles +- stderr")
    out(f"  {'coef':9s} {'configured':>10s} {'seed 000':>9s}  " + "  ".join(f"{m:>22s}" for m in methods))
    for row, _ in rows:
        cells = []
        for v, e in row[3:]:
            cells.append(f"{'-':>22s}" if v is None else f"{v:10.4f} +- {e:<8.2g}  ")
        out(f"  {row[0]:9s} {row[1]:10.4f} {row[2]:9.4f}  " + "  ".join(cells))


def _lco_events(a: Analysis) -> list:
    doc = a.to_json()
    return (doc.get("lco") or {}).get("events") or []


def schedule_airspeed(cfg: dict, t: NDArray[np.float64]) -> np.ndarray:
    """Tunnel airspeed (m/s) at times ``t`` (s) from the run's configured schedule.

    The recorded run conditions mark where a ramp starts and ends, not every sample of it,
    so ramp speeds are read off the same :class:`~store_rig.model.airspeed.AirspeedSchedule` the
    plant ran (the bag carries the run configuration).
    """
    from ..model.airspeed import AirspeedSchedule

    dt = 1.0 / cfg["run"]["sample_rate"]
    t = np.atleast_1d(np.asarray(t, dtype=float))
    n = int(np.ceil(max(float(t.max()), 0.0) / dt)) + 2
    u = AirspeedSchedule(cfg["run"]["airspeed"], dt, cfg["run"]["airspeed_schedule"]).block(n)
    return u[np.clip(np.round(t / dt).astype(int), 0, n - 1)]


def step_lco_summary(ctx: dict, out: Callable[..., object] = print) -> None:
    from ..model.params import rig_params
    from ..stability import flutter

    a = ctx["analyses"]["flutter"]
    doc = a.to_json()
    events = _lco_events(a)
    onset = next((e for e in events if e["class"] in ("growing", "limit_cycle", "diverged")), None)
    lco = next((e for e in events if e["class"] == "limit_cycle"), None)
    for e in (onset, lco):
        if e is not None:
            e["airspeed"] = float(schedule_airspeed(a.cfg, e["t"])[0])
    rp = rig_params(a.cfg)
    try:
        sweep = flutter.eigen_sweep(rp, np.arange(15.0, 45.0, 0.25))
        u_lin = min((c.u for c in sweep.crossings if c.direction == "unstable" and c.kind == "flutter"), default=None)
    except Exception as exc:    # the analysis is a reference line; report why it is missing
        u_lin = None
        out(f"  (linear flutter speed not available: {exc})")
    fl = doc.get("flutter_speed") or {}
    ctx["lco_summary"] = {"onset": onset, "lco": lco, "u_linear": u_lin, "predicted": fl}
    out("\nCoupled flutter run, theta0 = 10 deg, unsteady aerodynamics (LCO detector on rvdt_pitch)")
    if onset:
        out(f"  onset: {onset['class']} at t = {onset['t']:.1f} s, u = {onset['airspeed']:.2f} m/s, "
            f"f = {onset['frequency_hz']:.3f} Hz")
    else:
        out("  no growth or limit cycle detected")
    if lco:
        out(f"  limit cycle: u = {lco['airspeed']:.2f} m/s, pitch amplitude {math.degrees(lco['amplitude_peak']):.2f} deg "
            f"peak ({math.degrees(lco['amplitude_rms']):.2f} deg rms), f = {lco['frequency_hz']:.3f} Hz")
    if u_lin is not None:
        out(f"  linear flutter speed (eigen-analysis of Eqs. 19-24): {u_lin:.2f} m/s")
    if fl.get("value") is not None:
        out(f"  predicted from sub-critical steps (Zimmerman-Weissenburger): {fl['value']:.2f} +- "
            f"{fl['stderr'] or float('nan'):.2g} m/s")
    else:
        out("  predicted flutter speed: not available (too few identified sub-critical steps)")


def step_diagnose(ctx: dict, out: Callable[..., object] = print) -> None:
    from ..mismatch import report
    from ..mismatch.bagio import read_recording
    from ..mismatch.diagnose import diagnose
    from ..mismatch.suite import case, write_case
    from ..model.config import load_run

    folder = str(_bags_root(ctx) / "concealed")
    bag, model, _truth = write_case(case("pitch_friction"), folder)   # the truth stays in memory
    d = diagnose(read_recording(bag), load_run(model), progress=not ctx["args"].no_progress)
    rep_dir = os.path.join(ctx["report_dir"], "diagnosis")
    report.write_report(d, rep_dir)
    ctx["diagnosis"] = d
    out(f"\nDiagnosis of a pitch-only recording with a concealed effect ({bag}):")
    out("  " + d.summary.replace("\n", "\n  "))
    out(f"  verdict: {d.verdict}; report: {os.path.join(rep_dir, 'report.md')}")


def step_html(ctx: dict, out: Callable[..., object] = print) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..util.htmlreport import Report
    from .analyze import _bode, _loops

    rep = Report(ctx["report_dir"], "store_rig main job")
    an = ctx["analyses"]
    rep.heading("Runs")
    rep.table(["run", "bag"], [[k, v] for k, v in ctx["bags"].items()])
    rep.heading("Identified linear coefficients")
    methods = ctx["ident_rows"][0][1] if ctx.get("ident_rows") else []
    rep.table(["coefficient", "configured", "seed 000"] + methods,
              [[r[0], f"{r[1]:.4f}", f"{r[2]:.4f}"] + ["-" if v is None else f"{v:.4f} ± {e:.2g}" for v, e in r[3:]]
               for r, _ in ctx.get("ident_rows", [])])
    rep.heading("Time histories")
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=False)
    _time_history(ax[0], an["lift"], "rvdt_plunge", 1e3, "h, mm (lift run)")
    _time_history(ax[1], an["flutter"], "rvdt_pitch", 180 / math.pi, "phi, deg (flutter run)")
    rep.figure(fig, "time_histories", "Plunge in the lift run; pitch through the flutter run")
    rep.heading("Hysteresis loops and C(k)")
    for key in ("lift", "moment"):
        path = os.path.join(ctx["report_dir"], f"loops_{key}.png")
        _loops(an[key], path)
        rep.parts.append(f'<figure><img src="loops_{key}.png"><figcaption>C_z against alpha, {key} run '
                         "(measured and re-simulated)</figcaption></figure>")
    if an["sweep"].ck:
        _bode(an["sweep"], os.path.join(ctx["report_dir"], "bode.png"))
        rep.parts.append('<figure><img src="bode.png"><figcaption>C(k) from the stepped sweep (3-sigma bands) '
                         "beside Theodorsen</figcaption></figure>")
    rep.heading("LCO status and flutter speed")
    fig = _lco_figure(an["flutter"], ctx.get("lco_summary", {}))
    rep.figure(fig, "lco_status", "LCO class per cycle and airspeed; flutter speed predicted vs found")
    if ctx.get("diagnosis") is not None:
        rep.heading("Diagnosis of a concealed effect")
        rep.preformatted(ctx["diagnosis"].summary)
        rep.parts.append('<p><a href="diagnosis/report.md">diagnosis report</a></p>')
    path = rep.write()
    out(f"\nreport: {path}")


def _time_history(ax: Axes, analysis: Analysis, channel: str, scale: float, label: str) -> None:
    from ..bag import BagReader
    from ..bag.decode import decode_sensor_samples
    from ..ros.names import BagTopics

    reader = BagReader(analysis.bag)
    topic = BagTopics.of(reader.topics, analysis.bag).sensor(channel)
    t, y = [], []
    for m in reader.messages(topics=[topic]):
        b = decode_sensor_samples(m.data)
        t.append((b.first_sample + np.arange(len(b.samples))) * b.sample_period)
        y.append(np.asarray(b.samples))
    if t:
        ax.plot(np.concatenate(t), np.concatenate(y) * scale, lw=0.6)
    ax.set_xlabel("t, s")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)


def _lco_figure(a: Analysis, summary: dict):
    import matplotlib.pyplot as plt

    from ..monitor.lco.classes import CLASSES

    classes = list(CLASSES)
    t = np.array([r.t for r in a.lco_reports])
    c = np.array([classes.index(r.classification) for r in a.lco_reports])
    u = schedule_airspeed(a.cfg, t) if len(t) else np.zeros(0)
    fig, ax = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    ax[0].scatter(t, c, s=6, c=c, cmap="viridis")
    ax[0].set_yticks(range(len(classes)), classes)
    ax[0].grid(alpha=0.3)
    ax[1].plot(t, u, "k-", lw=1, label="airspeed (run schedule)")
    onset = summary.get("onset")
    if onset:
        ax[1].axhline(onset["airspeed"], color="r", ls="--", label=f"found: {onset['class']} at {onset['airspeed']:.2f} m/s")
    if summary.get("u_linear") is not None:
        ax[1].axhline(summary["u_linear"], color="b", ls=":", label=f"linear analysis {summary['u_linear']:.2f} m/s")
    pr = summary.get("predicted") or {}
    if pr.get("value") is not None:
        s = pr.get("stderr") or 0.0
        ax[1].axhspan(pr["value"] - 2 * s, pr["value"] + 2 * s, color="g", alpha=0.2,
                      label=f"predicted (ZW) {pr['value']:.2f} ± {2 * s:.2f} m/s (2σ)")
    ax[1].set_xlabel("t, s")
    ax[1].set_ylabel("u, m/s")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    return fig
