"""``store-rig report-stability``: regenerate the figures and numbers of docs/flutter.md.

Reproduces seed 000 Sec. V with our model: Fig. 8 (eigenvalues against airspeed, root
locus), Fig. 9 (critical speed against theta0), the p-k cross-check, Figs. 10-16 (LCO
amplitude and frequency swept up and down, time histories, PSD, Poincare maps), and the
purely linear case (Delta C_z = 0).  Writes PNGs and ``stability_summary.json`` to ``--out``.
"""
from __future__ import annotations

import json
import math
import os
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .flutter import load_analysis_config, rig_for

if TYPE_CHECKING:
    import argparse
    from types import ModuleType

    from ..stability.response import ResponsePoint, ResponseSettings

SEED: dict[str, dict[str, Any]] = {
    "unsteady_theta0_m5": {"u_f": 28.5, "omega_f": 9.8, "u_A": 58.5, "omega_A": 8.4},
    "quasi_steady_theta0_m5": {"u_f": 30.75},
    "qs_lco_m5": {"u": 30.51, "amplitude_deg": 2.75, "f_hz": [1.612, 1.722], "u_range": [30.51, 35.0]},
    "qs_theta0_10": {"u_cr": 45.0, "divergent_above": 51.0, "f_hz": 1.66},
    "us_theta0_10": {"u_cr": 25.4, "lco_up_to": 30.4, "transient_s": 2600.0, "transient_30_s": 50.0,
                     "f_hz": [1.63, 2.2]},
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report-stability", help="regenerate the stability/LCO figures of docs/flutter.md",
                       description=__doc__)
    p.add_argument("config", nargs="?", default="config/rig_flutter.yaml", help="rig or run file")
    p.add_argument("--out", default="docs/figures", help="output folder (default docs/figures)")
    p.add_argument("--quick", action="store_true", help="coarser grids and shorter runs (a smoke test)")
    p.add_argument("--workers", type=int, default=None, help="local processes")
    p.set_defaults(func=run)


def _sweep_fig(cfg: dict, model: str, theta0: float, speeds: np.ndarray, settings: ResponseSettings, out: str,
               name: str, title: str, workers: int | None, summary: dict, key: str) -> list:
    from ..stability import sweep

    rp = rig_for(cfg, model, theta0)
    br = sweep.make_branches([rp], speeds, settings, down=True)
    res = sweep.run(br, workers=workers, desc=name)
    table = sweep.rows(br, res)
    sweep.plot_amplitude_frequency(table, os.path.join(out, name), title)
    summary[key] = [{k: r[k] for k in ("direction", "u", "classification", "amplitude_peak_deg",
                                      "amplitude_rms_deg", "frequency_hz", "lco_frequencies_hz")}
                    for r in table]
    return table


def _onset_time(r: ResponsePoint, frac: float = 0.9, min_deg: float = 1.0) -> float:
    """Duration (s) of the transient: the time at which the pitch excursion first reaches
    ``frac`` of the final half peak-to-peak amplitude; NaN if the final motion is smaller
    than ``min_deg`` (no LCO reached) or the run diverged."""
    if not len(r.history_t) or not r.metrics or r.diverged:
        return math.nan
    a = r.metrics["amplitude_peak_deg"]
    if a < min_deg:
        return math.nan
    dev = np.abs(r.history_phi_deg - r.metrics["mean_deg"])
    idx = np.where(dev >= frac * a)[0]
    return float(r.history_t[idx[0]]) if len(idx) else math.nan


def run(args: argparse.Namespace) -> int:
    cfg = load_analysis_config(args.config)
    out = args.out
    os.makedirs(out, exist_ok=True)
    q = args.quick
    summary: dict = {"config": os.path.abspath(args.config), "seed": SEED}
    _fig08(cfg, out, q, summary)
    _fig09(cfg, out, q, args.workers, summary)
    from ..stability import flutter, response

    s = response.ResponseSettings(duration=300.0 if q else 900.0, window=60.0)
    uf = {m: {t: cast("flutter.Crossing",
                      flutter.eigen_sweep(rig_for(cfg, m, t), np.arange(1.0, 70.0, 0.5)).flutter_speed()).u
              for t in (-5.0, 10.0, 12.5)} for m in ("unsteady", "quasi_steady")}
    summary["u_cr"] = uf
    _figs10_13(cfg, out, q, args.workers, s, uf, summary)
    _figs14_15(cfg, out, q, args.workers, s, uf["unsteady"][10.0], summary)
    _fig16(cfg, out, s.duration, uf["unsteady"][12.5], summary)
    with open(os.path.join(out, "stability_summary.json"), "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1, default=_default)
    print(f"wrote figures and stability_summary.json to {out}")
    return 0


def _fig08(cfg: dict, out: str, q: bool, summary: dict) -> None:
    """Fig. 8: theta0 = -5 deg, both models (V-g, V-f, root locus, p-k cross-check); plus the
    purely linear case (dCz = 0)."""
    from ..model.params import StallCurve
    from ..stability import flutter, pk

    speeds = np.arange(1.0, 70.0 + 1e-9, 0.5 if q else 0.1)
    sws = [flutter.eigen_sweep(rig_for(cfg, m, -5.0), speeds) for m in ("unsteady", "quasi_steady")]
    flutter.plot_vg_vf(sws, os.path.join(out, "fig08_vg_vf.png"),
                       "theta0 = -5 deg, x_m = -0.06 (cf. seed Fig. 8a/b)")
    flutter.plot_root_locus(sws, os.path.join(out, "fig08_root_locus.png"),
                            "theta0 = -5 deg, x_m = -0.06 (cf. seed Fig. 8c/d)")
    summary["fig08"] = {sw.aero_model: [c.as_dict() for c in sw.crossings] for sw in sws}
    summary["pk_theta0_m5"] = {}
    for sw in sws:
        rp = rig_for(cfg, sw.aero_model, -5.0)
        summary["pk_theta0_m5"][sw.aero_model] = [c.as_dict() for c in pk.cross_check(rp, sw)]
    lin = {}
    for m in ("unsteady", "quasi_steady"):
        rp = rig_for(cfg, m, 0.0)
        flat = StallCurve(rp.stall_L.alpha_s, 0.0, rp.stall_L.w, rp.stall_L.d, rp.stall_L.e)
        flatm = StallCurve(rp.stall_M.alpha_s, 0.0, rp.stall_M.w, rp.stall_M.d, rp.stall_M.e)
        sw = flutter.eigen_sweep(rp.with_(stall_L=flat, stall_M=flatm), speeds)
        lin[m] = [c.as_dict() for c in sw.crossings]
    summary["linear_dCz_0"] = lin
    _plot_pk(cfg, out, pk, flutter)


def _fig09(cfg: dict, out: str, q: bool, workers: int | None, summary: dict) -> None:
    """Fig. 9: critical speed against theta0, both models, in worker processes."""
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from ..stability import flutter

    th = np.arange(-10.0, 15.0 + 1e-9, 1.0 if q else 0.5)
    res = []
    with tqdm(total=2 * len(th), desc="fig09", unit="case") as bar, \
            ProcessPoolExecutor(max_workers=workers) as ex:
        for m in ("unsteady", "quasi_steady"):
            res.append(flutter.flutter_vs_theta0(rig_for(cfg, m, 0.0), th, np.arange(1.0, 70.0 + 1e-9, 0.5),
                                                 executor=ex, progress=bar.update))
    flutter.plot_flutter_theta0(res, os.path.join(out, "fig09_flutter_vs_theta0.png"),
                                "critical airspeed against theta0, x_m = -0.06 (cf. seed Fig. 9)")
    summary["fig09"] = {r.aero_model: {"theta0_deg": r.theta0_deg.tolist(),
                                        "first_unstable": [None if not np.isfinite(v) else float(v)
                                                           for v in r.first_unstable()]} for r in res}


def _figs10_13(cfg: dict, out: str, q: bool, workers: int | None, s: ResponseSettings, uf: dict,
               summary: dict) -> None:
    """Figs. 10-13: quasi-steady LCO sweeps and time histories at theta0 = -5 and 10 deg,
    starting just below the critical speeds ``uf`` (m/s)."""
    from ..stability import response

    dur, du = s.duration, (1.0 if q else 0.25)
    # Figs. 10-11: theta0 = -5 deg
    u0 = uf["quasi_steady"][-5.0]
    sp = np.round(np.arange(math.floor(u0 * 4) / 4 - 1.0, u0 + 4.5 + 1e-9, du), 3)
    _sweep_fig(cfg, "quasi_steady", -5.0, sp, s, out, "fig10_qs_theta0_m5_lco.png",
               "quasi-steady, theta0 = -5 deg (cf. seed Fig. 10)", workers, summary, "fig10")
    r = response.simulate_point(rig_for(cfg, "quasi_steady", -5.0), u0 + 0.05,
                                response.ResponseSettings(duration=dur, window=60.0, record_rate=50.0))
    response.plot_time_history(r, os.path.join(out, "fig11_qs_theta0_m5_time.png"))
    summary["fig11"] = {"u": r.u, "classification": r.classification, **r.metrics}
    # Figs. 12-13: theta0 = 10 deg
    u0 = uf["quasi_steady"][10.0]
    sp = np.round(np.arange(math.floor(u0) - 2.0, u0 + 4.0 + 1e-9, du), 3)
    _sweep_fig(cfg, "quasi_steady", 10.0, sp, s, out, "fig12_qs_theta0_10_lco.png",
               "quasi-steady, theta0 = 10 deg (cf. seed Fig. 12)", workers, summary, "fig12")
    r = response.simulate_point(rig_for(cfg, "quasi_steady", 10.0), u0 + 0.05,
                                response.ResponseSettings(duration=dur, window=60.0, record_rate=50.0))
    response.plot_time_history(r, os.path.join(out, "fig13a_qs_theta0_10_time.png"))
    response.plot_psd_poincare(r, os.path.join(out, "fig13b_qs_theta0_10_poincare.png"), section="h")
    summary["fig13"] = {"u": r.u, "classification": r.classification, **r.metrics}


def _figs14_15(cfg: dict, out: str, q: bool, workers: int | None, s: ResponseSettings, u0: float,
               summary: dict) -> None:
    """Figs. 14-15: unsteady, theta0 = 10 deg (critical speed ``u0``, m/s): the LCO sweep, and
    the seed's "about 2600 s" transient at the minimum speed of onset: the speed just above
    u_cr (0.01 m/s steps) whose transient from the 0.1 deg perturbation is nearest 2600 s."""
    from tqdm import tqdm

    from ..stability import response

    sp = np.round(np.arange(math.floor(u0) - 2.0, u0 + 5.0 + 1e-9, 1.0 if q else 0.25), 3)
    _sweep_fig(cfg, "unsteady", 10.0, sp, s, out, "fig14_us_theta0_10_lco.png",
               "unsteady, theta0 = 10 deg (cf. seed Fig. 14)", workers, summary, "fig14")
    long_s = response.ResponseSettings(duration=600.0 if q else 4000.0, window=60.0, record_rate=20.0,
                                       perturb_phi_deg=0.1)
    rp10 = rig_for(cfg, "unsteady", 10.0)
    probe = response.ResponseSettings(duration=600.0 if q else 4000.0, window=30.0, record_rate=5.0,
                                      perturb_phi_deg=0.1, classify=False)
    cands = np.round(u0 + np.arange(0.05, 0.41 + 1e-9, 0.05 if q else 0.01), 2)
    times: Any = []                 # the onset times (s), then as an array
    for u in tqdm(cands, desc="fig15 transient", unit="pt"):
        times.append(_onset_time(response.simulate_point(rp10, float(u), probe)))
    times = np.array([t if np.isfinite(t) else 1e9 for t in times])
    u_slow = float(cands[int(np.argmin(np.abs(times - SEED["us_theta0_10"]["transient_s"])))])
    summary["fig15_transient_scan"] = {"u": cands.tolist(), "transient_s": times.tolist()}
    r = response.simulate_point(rp10, u_slow, long_s)
    response.plot_time_history(r, os.path.join(out, "fig15a_us_theta0_10_time.png"))
    response.plot_psd_poincare(r, os.path.join(out, "fig15b_us_theta0_10_poincare.png"), section="phidot")
    r30 = response.simulate_point(rp10, round(u0 + 3.0, 2), long_s)
    summary["fig15"] = {"u": r.u, "classification": r.classification, "transient_s": _onset_time(r),
                        "u_fast": r30.u, "transient_fast_s": _onset_time(r30), **r.metrics,
                        "lco_frequencies_hz": (r.report or {}).get("frequencies")}


def _fig16(cfg: dict, out: str, dur: float, u0: float, summary: dict) -> None:
    """Fig. 16: unsteady, theta0 = 12.5 deg, 1 m/s above its critical speed ``u0`` (m/s)."""
    from ..stability import response

    r = response.simulate_point(rig_for(cfg, "unsteady", 12.5), round(u0 + 1.0, 2),
                                response.ResponseSettings(duration=dur, window=120.0, record_rate=50.0))
    response.plot_psd_poincare(r, os.path.join(out, "fig16_us_theta0_12p5_psd_poincare.png"),
                               section="phidot")
    summary["fig16"] = {"u": r.u, "classification": r.classification, **r.metrics,
                        "lco_frequencies_hz": (r.report or {}).get("frequencies"),
                        "lyapunov": (r.report or {}).get("lyapunov")}


def _default(v: object) -> Any:
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def _plot_pk(cfg: dict, out: str, pk: ModuleType, flutter: ModuleType) -> None:
    """p-k damping and frequency (continuations a and b) over the state-space branches."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speeds = np.arange(1.0, 60.0 + 1e-9, 0.5)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for j, m in enumerate(("unsteady", "quasi_steady")):
        rp = rig_for(cfg, m, -5.0)
        sw = flutter.eigen_sweep(rp, speeds, refine=False)
        for b in sw.upper_branches():
            if sw.origin[b] == "aero":
                continue
            col = sw.lam[:, b]
            axes[0, j].plot(speeds, col.real, "k-", lw=2.5, alpha=0.35)
            axes[1, j].plot(speeds, np.abs(col.imag) / (2 * math.pi), "k-", lw=2.5, alpha=0.35)
        for cont, style in (("a", "--"), ("b", ":")):
            ps = pk.pk_sweep(rp, speeds, cont)
            for k, lab in enumerate(ps.labels):
                color = "tab:blue" if lab == "plunge" else "tab:red"
                axes[0, j].plot(speeds, ps.roots[:, k].real, style, color=color, lw=1.3,
                                label=f"p-k ({cont}) {lab}")
                axes[1, j].plot(speeds, ps.roots[:, k].imag / (2 * math.pi), style, color=color, lw=1.3)
        axes[0, j].plot([], [], "k-", lw=2.5, alpha=0.35, label="state space")
        axes[0, j].axhline(0, color="k", lw=0.6)
        axes[0, j].set_ylim(-4, 1.5)
        axes[0, j].set_title(f"{m}, theta0 = -5 deg")
        axes[0, j].set_ylabel("Re(lambda), 1/s")
        axes[1, j].set_ylabel("frequency, Hz")
        axes[1, j].set_xlabel("airspeed u, m/s")
        axes[0, j].legend(fontsize=7)
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    fig.suptitle("p-k (imaginary-axis aerodynamics, continuations a/b of seed 002) against the state-space roots")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "pk_vs_state_space.png"), dpi=110)
    plt.close(fig)
