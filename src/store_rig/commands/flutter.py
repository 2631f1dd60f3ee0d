"""``store-rig flutter``: linear stability of the coupled store against airspeed.

Prints every imaginary-axis crossing (speed, frequency, mode) of the perturbation system
(seed 000 Eqs. 19-24) for the chosen aerodynamic models and theta0 values; with ``--out``
writes V-g/V-f and root-locus PNGs, and with ``--theta0-sweep`` the flutter speed against
theta0 (seed Fig. 9), plus ``flutter.json``.  ``--pk`` adds the p-k cross-check.
"""
from __future__ import annotations

import json
import math
import os
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from ..errors import UserError
from ..model.config import load_config as load_analysis_config  # noqa: F401 (sweep, report_stability)

if TYPE_CHECKING:
    import argparse

    from ..model.params import RigParams
    from ..stability.flutter import Crossing

MODELS = ("unsteady", "quasi_steady")


#: the most points a grid given on the command line may have (checked before it is made)
MAX_GRID_POINTS = 100_000


def parse_range(text: str, name: str, max_points: int = MAX_GRID_POINTS) -> np.ndarray:
    """``START:STOP:STEP`` (STOP included when on the grid) or a comma list -> array.

    Raises :class:`UserError` for a malformed or non-finite value, or a grid of more than
    ``max_points`` points (counted before anything is allocated).
    """
    try:
        parts = [float(p) for p in (text.split(":") if ":" in text else text.split(",")) if p.strip()]
    except ValueError:
        raise UserError(f"{name} {text!r}: expected START:STOP:STEP or a comma-separated list") from None
    if not all(math.isfinite(p) for p in parts):
        raise UserError(f"{name} {text!r}: values must be finite numbers")
    if ":" not in text:
        n = len(parts)
    elif len(parts) != 3:
        raise UserError(f"{name} {text!r}: expected START:STOP:STEP or a comma-separated list")
    else:
        a, b, c = parts
        if c <= 0 or b < a:
            raise UserError(f"{name} {text!r}: need START <= STOP and STEP > 0")
        n = int(math.floor((b - a) / c + 1e-9)) + 1
    if n > max_points:
        raise UserError(f"{name} {text!r}: {n:.3g} points, more than the {max_points} allowed; use a larger STEP")
    if ":" not in text:
        return np.array(parts)
    return a + c * np.arange(n)


def check_airspeeds(speeds: np.ndarray, name: str = "--u") -> None:
    """Airspeeds (m/s) above wind-off (plant.U_MIN) and up to the cap of ``run.airspeed``."""
    from ..model.config import SCHEMA
    from ..model.plant import U_MIN

    top = SCHEMA["run"]["airspeed"].high
    if len(speeds) == 0:
        raise UserError(f"{name}: no airspeed given")
    if speeds.min() <= U_MIN or speeds.max() > top:
        raise UserError(f"{name}: airspeeds must be within ({U_MIN:g}, {top:g}] m/s (run.airspeed's range), "
                        f"got {speeds.min():g}..{speeds.max():g}")


def rig_for(cfg: dict, model: str, theta0_deg: float) -> RigParams:
    """RigParams of ``cfg`` in coupled mode with the given model and theta0 (deg)."""
    from ..model.params import rig_params

    rp = rig_params(cfg)
    return rp.with_(aero_model=model, theta0=math.radians(theta0_deg), dof_mode="coupled")


def check_theta0(values: Sequence[float] | np.ndarray, name: str = "--theta0") -> None:
    """Initial pitch angles (deg) within -30..30, as ``run.theta0_deg`` of the schema."""
    if len(values) == 0:
        raise UserError(f"{name}: no value given")
    for t in values:
        if not -30.0 <= t <= 30.0:
            raise UserError(f"{name} {t:g}: must be within -30..30 deg (run.theta0_deg)")


def check_workers(workers: int | None) -> None:
    """A process count within 1..4 x the machine's cores (None: the executor's default)."""
    top = 4 * (os.cpu_count() or 1)
    if workers is not None and not 1 <= workers <= top:
        raise UserError(f"--workers {workers}: must be within 1..{top} (4 x this machine's cores)")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("flutter", help="linear flutter analysis: eigenvalues against airspeed",
                       description=__doc__)
    p.add_argument("config", help="rig file (e.g. config/rig_flutter.yaml) or run file")
    p.add_argument("--theta0", type=float, nargs="+", metavar="DEG",
                   help="initial pitch angles theta0, deg (default: the config's run.theta0_deg)")
    p.add_argument("--model", choices=MODELS + ("both",), default="both",
                   help="aerodynamic model (default both)")
    p.add_argument("--u", default="0.5:70:0.25", metavar="START:STOP:STEP",
                   help="airspeed grid, m/s (crossings are refined between grid points)")
    p.add_argument("--theta0-sweep", metavar="START:STOP:STEP",
                   help="also compute the flutter speed against theta0 (deg), seed Fig. 9")
    p.add_argument("--pk", action="store_true", help="cross-check the crossings with the p-k method")
    p.add_argument("--out", metavar="DIR", help="write PNG figures and flutter.json here")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument("--workers", type=int, default=None, help="processes for --theta0-sweep")
    p.set_defaults(func=run)


def _crossing_rows(model: str, theta0: float, crossings: Iterable[Crossing]) -> list[dict]:
    return [dict(model=model, theta0_deg=theta0, **c.as_dict()) for c in crossings]


def run(args: argparse.Namespace) -> int:
    from ..stability import flutter

    cfg = load_analysis_config(args.config)
    speeds = parse_range(args.u, "--u")
    check_airspeeds(speeds)
    if len(speeds) < 2 or np.any(np.diff(speeds) <= 0):
        raise UserError(f"--u {args.u!r}: need at least two increasing airspeeds")
    lead = (speeds[0] - flutter.U_START) / (speeds[1] - speeds[0])
    if lead > MAX_GRID_POINTS:   # eigen_sweep tracks the branches from U_START at the grid's step
        raise UserError(f"--u {args.u!r}: the branches are tracked from {flutter.U_START:g} m/s at the grid's "
                        f"step, {lead:.3g} points; use a larger STEP")
    models = MODELS if args.model == "both" else (args.model,)
    thetas = args.theta0 if args.theta0 else [cfg["run"]["theta0_deg"]]
    check_theta0(thetas)
    check_workers(args.workers)
    th = parse_range(args.theta0_sweep, "--theta0-sweep", max_points=1000) if args.theta0_sweep else None
    if th is not None:
        check_theta0(th, "--theta0-sweep")
    if args.out:
        os.makedirs(args.out, exist_ok=True)
    result = {"config": os.path.abspath(args.config), "speeds": [float(speeds[0]), float(speeds[-1]),
              float(speeds[1] - speeds[0])], "cases": [], "theta0_sweep": []}
    for t in thetas:
        sweeps = []
        for model in models:
            rp = rig_for(cfg, model, t)
            sw = flutter.eigen_sweep(rp, speeds)
            sweeps.append(sw)
            case = {"model": model, "theta0_deg": t, "crossings": [c.as_dict() for c in sw.crossings],
                    "no_equilibrium_above": min(sw.no_equilibrium) if sw.no_equilibrium else None}
            if args.pk:
                from ..stability import pk

                case["pk"] = [r.as_dict() for r in pk.cross_check(rp, sw)]
            result["cases"].append(case)
        if args.out:
            tag = f"theta0_{t:+g}".replace("+", "p").replace("-", "m").replace(".", "_")
            flutter.plot_vg_vf(sweeps, os.path.join(args.out, f"vg_vf_{tag}.png"))
            flutter.plot_root_locus(sweeps, os.path.join(args.out, f"root_locus_{tag}.png"))
    if th is not None:
        res = _theta0_sweep(cfg, models, th, speeds, args.workers)
        for r in res:
            for t, cs in zip(r.theta0_deg, r.crossings):
                result["theta0_sweep"].append({"model": r.aero_model, "theta0_deg": float(t),
                                               "crossings": [c.as_dict() for c in cs]})
        if args.out:
            flutter.plot_flutter_theta0(res, os.path.join(args.out, "flutter_vs_theta0.png"),
                                        "critical airspeed against theta0 (cf. seed 000 Fig. 9)")
    if args.out:
        with open(os.path.join(args.out, "flutter.json"), "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        _print_table(result)
    return 0


def _theta0_sweep(cfg: dict, models: Sequence[str], th: np.ndarray, speeds: np.ndarray, workers: int | None):
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from ..stability import flutter

    out = []
    with tqdm(total=len(th) * len(models), desc="flutter vs theta0", unit="case") as bar, \
            ProcessPoolExecutor(max_workers=workers) as ex:
        for model in models:
            rp = rig_for(cfg, model, 0.0)
            out.append(flutter.flutter_vs_theta0(rp, th, speeds, executor=ex, progress=bar.update))
    return out


def _print_table(result: dict) -> None:
    print(f"{'model':<13}{'theta0':>7} {'u, m/s':>9} {'omega':>8} {'f, Hz':>7} "
          f"{'kind':<11}{'direction':<10}{'mode':<7}{'plunge %':>8} {'alpha_bar':>9}  branch")
    for case in result["cases"]:
        if not case["crossings"]:
            print(f"{case['model']:<13}{case['theta0_deg']:>7g}   no crossing in the speed range")
        for c in case["crossings"]:
            print(f"{case['model']:<13}{case['theta0_deg']:>7g} {c['u']:9.3f} {c['omega']:8.3f} "
                  f"{c['frequency']:7.3f} {c['kind']:<11}{c['direction']:<10}{c['mode']:<7}"
                  f"{100 * c['plunge_fraction']:8.1f} {c['alpha_bar_deg']:9.2f}  {c['branch_origin']}")
        if case.get("no_equilibrium_above") is not None:
            print(f"{'':<20} no static equilibrium from {case['no_equilibrium_above']:g} m/s on "
                  "(static divergence)")
        for r in case.get("pk", []):
            print(f"{'':<20} p-k ({r['continuation']}): u = {r['u_pk']:.4f} m/s, omega = {r['omega_pk']:.4f} rad/s "
                  f"(state space {r['u_ss']:.4f}, {r['omega_ss']:.4f}; diff {r['du']:.1e} m/s)")
    if result["theta0_sweep"]:
        print("\nlowest loss of stability against theta0:")
        for row in result["theta0_sweep"]:
            first = next((c for c in row["crossings"] if c["direction"] == "unstable"), None)
            txt = f"{first['u']:.2f} m/s ({first['kind']}, {first['mode']})" if first else "none"
            print(f"  {row['model']:<13}{row['theta0_deg']:>7g} deg: {txt}")
