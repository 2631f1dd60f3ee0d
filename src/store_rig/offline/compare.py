"""Live results against offline ones: the AeroCoefficients and LcoStatus a bag's nodes
published, against what the same code computes from the same blocks, within a
:class:`store_rig.ident.live_tolerance.LiveTolerance`.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..bag.decode import _stamp_ns
from ..ident.live_tolerance import LiveTolerance, within

if TYPE_CHECKING:
    import os

    from ..ident.streaming import CycleReport, MethodResult


# -- comparison with the live messages ----------------------------------------------------
def _rel(a: float | np.ndarray, b: float | np.ndarray) -> float:
    """Largest relative difference of two numbers or arrays (NaN equals NaN)."""
    a = np.atleast_1d(np.asarray(a, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    if a.shape == b.shape and a.tobytes() == b.tobytes():      # the usual case: bit-identical
        return 0.0
    if a.shape != b.shape:
        return math.inf
    if a.size == 0:
        return 0.0
    both_nan = np.isnan(a) & np.isnan(b)
    same_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
    ok = ~(both_nan | same_inf)
    if not ok.any():
        return 0.0
    a, b = a[ok], b[ok]
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return math.inf
    den = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)
    return float(np.max(np.abs(a - b) / den))


NUMERIC_FIELDS = ("values", "stderr", "scatter", "condition_number", "snr", "frequency", "airspeed", "theta0",
                  "loop_alpha", "loop_measured", "loop_simulated")


def offline_message_fields(rep: CycleReport, res: MethodResult) -> dict:
    """The AeroCoefficients fields the node would publish for ``res`` of ``rep``."""
    valid = bool(res.valid)
    empty = np.zeros(0)
    return {
        "coefficient": rep.coefficient, "method": res.method, "valid": valid, "reason": res.reason,
        "cycles": int(res.cycles), "airspeed": rep.airspeed, "theta0": rep.theta0, "frequency": rep.frequency,
        "names": [str(n) for n in res.names],
        "values": res.values if valid else empty, "stderr": res.stderr if valid else empty,
        "scatter": res.scatter if valid else empty, "condition_number": res.condition_number, "snr": rep.snr,
        "loop_alpha": res.loop_alpha if valid else empty, "loop_measured": res.loop_measured if valid else empty,
        "loop_simulated": res.loop_simulated if valid else empty, "cycle": int(rep.index),
    }


def live_message_fields(msg: Any) -> dict:
    return {
        "coefficient": msg.coefficient, "method": msg.method, "valid": bool(msg.valid), "reason": msg.reason,
        "cycles": int(msg.cycles), "airspeed": msg.airspeed, "theta0": msg.theta0, "frequency": msg.frequency,
        "names": list(msg.names), "values": np.asarray(msg.values, float), "stderr": np.asarray(msg.stderr, float),
        "scatter": np.asarray(msg.scatter, float), "condition_number": msg.condition_number, "snr": msg.snr,
        "loop_alpha": np.asarray(msg.loop_alpha, float), "loop_measured": np.asarray(msg.loop_measured, float),
        "loop_simulated": np.asarray(msg.loop_simulated, float), "cycle": int(msg.cycle),
    }


def compare_identification(live: list[tuple], offline: list[tuple], tol: LiveTolerance) -> dict:
    """Match live and offline results by (stamp, method) and compare every field (``tol``:
    :mod:`store_rig.ident.live_tolerance`)."""
    off = {(s, f["method"]): f for s, f in offline}
    out: dict[str, Any] = {"messages_live": len(live), "messages_offline": len(offline), "matched": 0, "max_rel_diff": 0.0,
           "tolerance": tol.computed_rel, "tolerance_policy": tol.to_json(), "mismatches": []}
    for stamp, lf in live:
        of = off.get((stamp, lf["method"]))
        if of is None:
            out["mismatches"].append({"stamp_ns": stamp, "method": lf["method"], "problem": "no offline result"})
            continue
        out["matched"] += 1
        for key in ("coefficient", "valid", "reason", "cycles", "names", "cycle"):
            if lf[key] != of[key]:
                out["mismatches"].append({"stamp_ns": stamp, "method": lf["method"], "field": key,
                                          "live": lf[key], "offline": of[key]})
        se = np.fmax(np.abs(lf["stderr"]), np.abs(of["stderr"])) if lf["stderr"].shape == of["stderr"].shape else None
        for key in NUMERIC_FIELDS:
            d = _rel(lf[key], of[key])
            out["max_rel_diff"] = max(out["max_rel_diff"], d)
            if not tol.field_within(key, lf[key], of[key], se):
                out["mismatches"].append({"stamp_ns": stamp, "method": lf["method"], "field": key,
                                          "rel_diff": d})
    live_keys = {(s, f["method"]) for s, f in live}
    extra = [k for k in off if k not in live_keys]
    out["offline_only"] = len(extra)
    out["equal"] = bool(live) and not out["mismatches"] and out["matched"] == len(live)
    return out


def live_tolerance_for(mcap_path: str | os.PathLike[str]) -> LiveTolerance:
    """Exact if the bag at ``mcap_path`` was recorded on a machine like this one, else cross-machine."""
    from ..bag import recording_host
    from ..ident.live_tolerance import CROSS_MACHINE, EXACT

    same, why = recording_host.same_machine(recording_host.read(mcap_path))
    return (EXACT if same else CROSS_MACHINE).with_reason(why)


def compare_lco(live: list, offline: list, base_ns: int, tol: LiveTolerance) -> dict:
    """Live /lco/status messages against the offline detector's reports (by time); every
    number within ``tol.computed_rel`` (:mod:`store_rig.ident.live_tolerance`)."""
    off = {int(round(r.t * 1e9)) + base_ns: r for r in offline}
    out: dict[str, Any] = {"messages_live": len(live), "reports_offline": len(offline), "matched": 0, "max_rel_diff": 0.0,
           "tolerance": tol.computed_rel, "tolerance_policy": tol.to_json(), "mismatches": []}
    for m in live:
        st = _stamp_ns(m)
        r = off.get(st)
        if r is None:
            # stamps may be rounded to the sample: nearest within half a microsecond
            near = [k for k in off if abs(k - st) < 500]
            r = off[near[0]] if near else None
        if r is None:
            out["mismatches"].append({"stamp_ns": st, "problem": "no offline report"})
            continue
        out["matched"] += 1
        if m.label != r.classification:
            out["mismatches"].append({"stamp_ns": st, "field": "label", "live": m.label, "offline": r.classification})
        if m.cycle != r.cycle:
            out["mismatches"].append({"stamp_ns": st, "field": "cycle", "live": m.cycle, "offline": r.cycle})
        for key, lv, ov in (("amplitude_peak", m.amplitude_peak, r.amplitude_peak),
                            ("amplitude_rms", m.amplitude_rms, r.amplitude_rms),
                            ("growth_rate", m.growth_rate, r.growth_rate),
                            ("frequencies", np.asarray(m.frequencies, float), np.asarray(r.frequencies, float))):
            d = _rel(lv, ov)
            out["max_rel_diff"] = max(out["max_rel_diff"], d)
            if not within(lv, ov, tol.computed_rel):
                out["mismatches"].append({"stamp_ns": st, "field": key, "rel_diff": d})
    out["equal"] = bool(live) and not out["mismatches"] and out["matched"] == len(live)
    return out
