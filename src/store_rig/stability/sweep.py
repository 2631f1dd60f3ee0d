"""Airspeed sweeps of the nonlinear response, run in parallel (local processes or Dask).

A sweep is a list of :class:`Branch` tasks.  A continuation branch ("up" or "down") steps
through its airspeeds in order, each point starting from the previous point's final state
(:func:`store_rig.stability.response.continuation`), so it is one sequential task; independent points
("independent") each start from the perturbed static equilibrium and are one task each.
Tasks run on a :class:`concurrent.futures.ProcessPoolExecutor` on the local cores by
default, or on an existing Dask distributed cluster (``scheduler="tcp://host:port"``).
The numerics are deterministic and the same code runs on either, so the results are
identical bit for bit; results come back in task order whatever the completion order.

Cost: a point costs (simulated time) x (sample rate) x substeps RK4 steps of the plant
(about 1.5-2 thousand times real time on one core at 800 Hz), plus a Welch PSD over the
analysis window; a sweep costs the sum over its points divided by the number of workers,
as long as there are at least as many tasks as workers (a continuation branch cannot be
split).
"""
from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from ..model.params import RigParams
from . import response


@dataclass(frozen=True)
class Branch:
    """One task: airspeeds (m/s) simulated in order for one model and theta0."""

    rp: RigParams
    speeds: tuple
    direction: str                  # "up", "down" or "independent"
    settings: response.ResponseSettings

    @property
    def n_points(self) -> int:
        return len(self.speeds)


#: the most airspeed points one sweep may hold (every model, theta0 and direction counted)
MAX_POINTS = 10_000
#: bytes the kept results of a sweep may take: each point keeps its final window (t, phi, h)
#: and its decimated history at full precision, 3 float64 arrays each
MAX_RESULT_BYTES = 2 * 1024 ** 3
MAX_SAMPLE_RATE = 20_000.0     # Hz, as run.sample_rate of the configuration schema


def check_settings(s: response.ResponseSettings, n_points: int) -> None:
    """Refuse, before any work, settings a sweep of ``n_points`` points cannot honour.

    Checks: duration, window and sample rate positive and finite; the analysed window
    (``--window``) at most half the simulated time (the first half is the transient); the
    sample rate at most :data:`MAX_SAMPLE_RATE`; the samples per point within the
    configuration's ``MAX_RUN_SAMPLES``; the kept results within :data:`MAX_RESULT_BYTES`.
    Raises :class:`~store_rig.errors.UserError` naming the command-line option.
    """
    from ..errors import UserError
    from ..model.config import MAX_RUN_SAMPLES

    for name, v in (("--duration", s.duration), ("--window", s.window), ("--sample-rate", 1.0 / s.dt)):
        if not (math.isfinite(v) and v > 0):
            raise UserError(f"{name} must be a finite number > 0, got {v:g}")
    if not math.isfinite(s.perturb_phi_deg) or abs(s.perturb_phi_deg) > 30.0:
        raise UserError(f"--perturb {s.perturb_phi_deg:g}: must be within -30..30 deg")
    if s.window > 0.5 * s.duration:
        raise UserError(f"--window {s.window:g} s: at most half of --duration {s.duration:g} s "
                        f"(the first half of every point is its transient)")
    if 1.0 / s.dt > MAX_SAMPLE_RATE:
        raise UserError(f"--sample-rate {1.0 / s.dt:g} Hz: at most {MAX_SAMPLE_RATE:g} Hz")
    per_point = s.duration / s.dt
    if per_point > MAX_RUN_SAMPLES:
        raise UserError(f"--duration {s.duration:g} s at {1.0 / s.dt:g} Hz is {per_point:.3g} samples per point, "
                        f"more than {MAX_RUN_SAMPLES:.0e}")
    if n_points > MAX_POINTS:
        raise UserError(f"--u: {n_points} points in all (airspeeds x models x theta0 x directions), "
                        f"more than {MAX_POINTS}")
    kept = n_points * 3 * 8 * (s.window / s.dt + s.duration * s.record_rate)
    if kept > MAX_RESULT_BYTES:
        raise UserError(f"the sweep would keep {kept / 1024 ** 3:,.1f} GiB of results ({n_points} points with "
                        f"--window {s.window:g} s at {1.0 / s.dt:g} Hz), more than "
                        f"{MAX_RESULT_BYTES / 1024 ** 3:g} GiB; use fewer points or a shorter --window")


def make_branches(rps: list, speeds: Iterable[float], settings: response.ResponseSettings, down: bool = False,
                  up: bool = True, independent: bool = False) -> list:
    """Tasks for every RigParams in ``rps`` (one per model/theta0 combination).

    ``independent``: one task per point (each from the perturbed equilibrium).  Otherwise
    an upward continuation branch (``up``) and, with ``down``, a downward one that starts
    from the perturbed equilibrium at the highest speed.
    """
    speeds = [float(u) for u in np.sort(np.asarray(speeds, dtype=float))]
    out = []
    for rp in rps:
        if independent:
            out += [Branch(rp, (u,), "independent", settings) for u in speeds]
            continue
        if up:
            out.append(Branch(rp, tuple(speeds), "up", settings))
        if down:
            out.append(Branch(rp, tuple(speeds[::-1]), "down", settings))
    return out


def run_branch(branch: Branch) -> list:
    """Simulate one task; a list of :class:`store_rig.stability.response.ResponsePoint`."""
    if branch.direction == "independent":
        return [response.simulate_point(branch.rp, u, branch.settings) for u in branch.speeds]
    return response.continuation(branch.rp, branch.speeds, branch.settings)


def run(branches: list, scheduler: str | None = None, workers: int | None = None,
        progress: bool = True, desc: str = "sweep") -> list:
    """Run ``branches``; returns one list of points per branch, in the order given.

    ``scheduler``: address of a running Dask distributed scheduler; None runs on a local
    process pool of ``workers`` processes (default: the machine's cores; 1 runs in this
    process).  ``progress`` shows a tqdm bar counted in points.
    """
    from tqdm import tqdm

    total = sum(b.n_points for b in branches)
    results: list = [None] * len(branches)
    with tqdm(total=total, desc=desc, unit="pt", disable=not progress) as bar:
        if scheduler:
            _run_dask(branches, scheduler, results, bar)
        elif workers == 1 or len(branches) == 1:
            for i, b in enumerate(branches):
                results[i] = run_branch(b)
                bar.update(b.n_points)
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=workers) as ex:
                futs = {ex.submit(run_branch, b): i for i, b in enumerate(branches)}
                for f in as_completed(futs):
                    i = futs[f]
                    results[i] = f.result()
                    bar.update(branches[i].n_points)
    return results


def _connect(scheduler: str):
    from ..errors import UserError

    try:
        from distributed import Client
    except ImportError as exc:   # pragma: no cover - dask is in requirements.txt
        raise UserError(f"--scheduler needs dask[distributed]: {exc}") from None
    try:
        return Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None


def _run_dask(branches: list[Branch], scheduler: str, results: list, bar: Any) -> None:
    from distributed import as_completed

    client = _connect(scheduler)
    try:
        futs = client.map(run_branch, branches, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        for f in as_completed(futs):
            i = index[f.key]
            results[i] = client.gather(f)
            bar.update(branches[i].n_points)
    finally:
        client.close()


# -- results ----------------------------------------------------------------------------

COLUMNS = ("aero_model", "theta0_deg", "direction", "u", "start", "classification",
           "amplitude_peak_deg", "amplitude_rms_deg", "frequency_hz", "growth_rate", "mean_deg",
           "offset_deg", "phi_bar_deg", "simulated_s", "diverged",
           "lco_amplitude_peak_deg", "lco_amplitude_rms_deg", "lco_frequencies_hz", "lco_growth_rate")


def rows(branches: list, results: list) -> list:
    """Flat table rows (dicts with :data:`COLUMNS`) of a sweep."""
    out = []
    for b, pts in zip(branches, results):
        for p in pts:
            m = p.metrics or {}
            rep = p.report or {}
            row = dict(aero_model=p.aero_model, theta0_deg=round(p.theta0_deg, 10),
                       direction=b.direction, u=p.u, start=p.start, classification=p.classification,
                       amplitude_peak_deg=m.get("amplitude_peak_deg", math.nan),
                       amplitude_rms_deg=m.get("amplitude_rms_deg", math.nan),
                       frequency_hz=m.get("frequency_hz", math.nan),
                       growth_rate=m.get("growth_rate", math.nan), mean_deg=m.get("mean_deg", math.nan),
                       offset_deg=m.get("offset_deg", math.nan), phi_bar_deg=p.phi_bar_deg,
                       simulated_s=p.simulated, diverged=p.diverged,
                       lco_amplitude_peak_deg=_deg(rep.get("amplitude_peak")),
                       lco_amplitude_rms_deg=_deg(rep.get("amplitude_rms")),
                       lco_frequencies_hz=rep.get("frequencies"),
                       lco_growth_rate=rep.get("growth_rate"))
            out.append(row)
    return out


def _deg(v: float | None) -> float | None:
    return None if v is None else math.degrees(float(v))


def write_results(branches: list, results: list, out_dir: str, meta: dict | None = None) -> dict:
    """sweep.csv, sweep.json and the amplitude/frequency PNGs in ``out_dir``; returns paths."""
    os.makedirs(out_dir, exist_ok=True)
    table = rows(branches, results)
    paths = {"csv": os.path.join(out_dir, "sweep.csv"), "json": os.path.join(out_dir, "sweep.json")}
    with open(paths["csv"], "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in table:
            w.writerow({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()})
    with open(paths["json"], "w", encoding="utf-8") as fh:
        json.dump({"meta": meta or {}, "points": table}, fh, indent=1, default=_json_default)
    for (model, th), sub in _groups(table).items():
        tag = f"{model}_theta0_{th:+g}".replace("+", "p").replace("-", "m").replace(".", "_")
        p = os.path.join(out_dir, f"lco_{tag}.png")
        plot_amplitude_frequency(sub, p, f"{model}, theta0 = {th:g} deg")
        paths[f"png_{tag}"] = p
    return paths


def _json_default(v: object):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(type(v))


def _groups(table: Iterable[dict]) -> dict:
    g: dict = {}
    for r in table:
        g.setdefault((r["aero_model"], r["theta0_deg"]), []).append(r)
    return g


def plot_amplitude_frequency(table: list, path: str, title: str = "") -> None:
    """LCO pitch amplitude (peak and rms) and frequency against u, by sweep direction.

    Seed Figs. 10, 12, 14.  Divergent points are drawn at the top edge with an x.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"up": ("tab:blue", "^", "swept up"), "down": ("tab:red", "v", "swept down"),
              "independent": ("tab:green", "o", "from equilibrium")}
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0))
    top = max([r["amplitude_peak_deg"] for r in table if np.isfinite(r["amplitude_peak_deg"])
               and not r["diverged"]] + [1.0]) * 1.15
    for d, (color, mk, lab) in styles.items():
        sub = sorted([r for r in table if r["direction"] == d], key=lambda r: r["u"])
        if not sub:
            continue
        u = np.array([r["u"] for r in sub])
        div = np.array([bool(r["diverged"]) for r in sub])
        for ax, key in ((axes[0], "amplitude_peak_deg"), (axes[1], "amplitude_rms_deg")):
            y = np.array([r[key] for r in sub], dtype=float)
            y = np.where(div, np.nan, y)
            ax.plot(u, y, "-" + mk, color=color, ms=4, lw=1, label=lab, mfc="none")
            if div.any():
                ax.plot(u[div], np.full(div.sum(), top), "x", color=color)
        f = np.array([r["frequency_hz"] if (r["amplitude_peak_deg"] or 0) > 0.05 else np.nan
                      for r in sub], dtype=float)
        axes[2].plot(u, np.where(div, np.nan, f), mk, color=color, ms=4, mfc="none", label=lab)
    axes[0].set_ylabel("pitch amplitude (half peak-to-peak), deg")
    axes[1].set_ylabel("pitch amplitude (rms), deg")
    axes[2].set_ylabel("dominant frequency, Hz")
    for ax in axes:
        ax.set_xlabel("airspeed u, m/s")
        ax.grid(alpha=0.3)
    axes[0].set_ylim(0, top * 1.05)
    axes[1].set_ylim(0, top * 1.05)
    axes[0].legend(fontsize=7)
    fig.suptitle((title + "  (x: divergent)") if title else "x: divergent")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
