"""What :func:`store_rig.offline.replay.analyze_bag` found (:class:`Analysis`), and its JSON
form (the ``store-rig analyze --json`` schema, docs/analyze-json.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..ident import METHODS
from ..ident.freqresp import onera_ck, theodorsen

if TYPE_CHECKING:
    from collections.abc import Iterable

    from ..ident.streaming import CycleReport
    from ..model.params import RigParams
    from ..monitor.lco.classes import CycleReport as LcoReport


NAMES = {"L": "lift", "M": "moment"}


# -- results -----------------------------------------------------------------------------
@dataclass
class Analysis:
    """Everything :func:`.replay.analyze_bag` found; ``to_json()`` gives the documented schema."""

    bag: str
    cfg: dict
    coefficient: str | None
    reports: list = field(default_factory=list)
    summaries: list = field(default_factory=list)
    ck: list = field(default_factory=list)
    lco_reports: list = field(default_factory=list)
    lco_channel: str | None = None
    live_lco: list = field(default_factory=list)
    flutter_live: dict | None = None
    flutter_offline: dict | None = None
    problems: list = field(default_factory=list)
    comparison: dict | None = None
    lco_comparison: dict | None = None
    data_seconds: float = 0.0
    cpu_seconds: float = 0.0
    events: list = field(default_factory=list)
    truncated: bool = False

    def to_json(self, per_cycle: bool = False) -> dict:
        return analysis_json(self, per_cycle)


def _coeff_block(names: Iterable[str], values: Iterable[float], stderr: Iterable[float],
                 scatter: Iterable[float]) -> dict:
    return {str(n): {"value": _num(v), "stderr": _num(e), "scatter": _num(s)}
            for n, v, e, s in zip(names, values, stderr, scatter)}


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def analysis_json(a: Analysis, per_cycle: bool = False) -> dict:
    """The ``store-rig analyze --json`` document (schema in docs/analyze-json.md)."""
    run = a.cfg["run"]
    runs = []
    for s in a.summaries:
        entry = {"coefficient": s.coefficient, "t_start": s.k0 * (1.0 / run["sample_rate"]),
                 "t_end": s.k1 * (1.0 / run["sample_rate"]), "airspeed": s.airspeed,
                 "theta0_deg": math.degrees(s.theta0), "frequency_hz": s.frequency, "step": s.step,
                 "lift": None, "moment": None}
        block = {}
        for m, v in s.methods.items():
            block[m] = {"coefficients": _coeff_block(v["names"], v["values"], v["stderr"], v["scatter"]),
                        "cycles": v["cycles"], "how": v.get("how", "")}
        entry[NAMES[s.coefficient]] = block
        runs.append(entry)
    last = {}
    valid_counts = {m: 0 for m in METHODS}
    reasons: dict = {}
    for rep in a.reports:
        for m, res in rep.methods.items():
            if res.valid:
                valid_counts[m] += 1
                last[m] = {"t_end": rep.t_end, "cycles": res.cycles, "step": res.step,
                           "condition_number": _num(res.condition_number),
                           "coefficients": _coeff_block(res.names, res.values, res.stderr, res.scatter)}
            elif res.reason:
                key = _reason_key(res.reason)
                reasons[key] = reasons.get(key, 0) + 1
    ck = []
    for p in a.ck:
        th = complex(theodorsen(p.k))
        d = {"coefficient": p.coefficient, "frequency_hz": p.frequency, "k": p.k, "real": p.real, "imag": p.imag,
             "gain": p.gain, "gain_sigma": p.gain_sigma, "phase_deg": math.degrees(p.phase),
             "phase_sigma_deg": math.degrees(p.phase_sigma), "cycles": p.cycles, "airspeed": p.airspeed,
             "t_start": p.t_start, "t_end": p.t_end,
             "theodorsen": {"gain": abs(th), "phase_deg": math.degrees(math.atan2(th.imag, th.real))}}
        rp = _rp(a.cfg)
        lam, dl, slope = ((rp.lambda_L, rp.delta_L, rp.a_L) if p.coefficient == "L" else
                          (rp.lambda_M, rp.delta_M, rp.a_M))
        on = complex(onera_ck(p.k, lam, dl, slope))
        d["onera_configured"] = {"gain": abs(on), "phase_deg": math.degrees(math.atan2(on.imag, on.real))}
        ck.append(d)
    lco = None
    if a.lco_channel is not None:
        events, prev = [], None
        counts: dict = {}
        for r in a.lco_reports:
            counts[r.classification] = counts.get(r.classification, 0) + 1
            if r.classification != prev:
                events.append(_lco_event(r))
                prev = r.classification
        lco = {"channel": a.lco_channel, "reports": len(a.lco_reports), "counts": counts, "events": events,
               "final": _lco_event(a.lco_reports[-1]) if a.lco_reports else None}
    doc: dict[str, Any] = {
        "schema": "store_rig.analyze/1",
        "bag": a.bag,
        "run": {"name": run["name"], "mode": run["mode"], "dof_mode": run["dof_mode"],
                "aero_model": run["aero_model"], "airspeed": run["airspeed"], "theta0_deg": run["theta0_deg"],
                "gust_frequency_hz": a.cfg["gust"]["frequency"], "duration": run["duration"],
                "sample_rate": run["sample_rate"], "seed": run["seed"]},
        "truncated": a.truncated,
        "problems": list(a.problems),
        "identification": None if a.coefficient is None else {
            "coefficient": a.coefficient, "runs": runs, "last": last,
            "cycles": {"reports": len(a.reports), "valid": valid_counts, "invalid_reasons": reasons},
            "data_events": [{"channel": e.channel, "t_start": e.k0 / run["sample_rate"],
                             "t_end": e.k1 / run["sample_rate"], "cause": e.cause} for e in a.events],
        },
        "runs": runs,
        "ck": ck,
        "lco": lco,
        "flutter_speed": _flutter_json(a),
        "live_comparison": {"identification": a.comparison, "lco": a.lco_comparison},
        "timing": {"data_seconds": a.data_seconds, "cpu_seconds": a.cpu_seconds,
                   "speed_x_real_time": (a.data_seconds / a.cpu_seconds) if a.cpu_seconds > 0 else None},
    }
    if per_cycle and a.coefficient is not None:
        doc["identification"]["per_cycle"] = [_cycle_json(r) for r in a.reports]
    return doc


def _flutter_json(a: Analysis) -> dict:
    """Predicted flutter speed: offline (same monitor as the lco_detector node) and live."""
    off = a.flutter_offline or {}
    live = a.flutter_live or {}
    value = off.get("value")
    source = "offline" if value is not None else None
    if value is None and live.get("value") is not None:
        value, source = live["value"], "live"
    return {"value": value, "stderr": off.get("stderr") if source == "offline" else live.get("stderr"),
            "source": source, "offline": a.flutter_offline, "live": a.flutter_live}


def _reason_key(reason: str) -> str:
    """Group reasons by their kind (numbers stripped)."""
    return reason.split(":")[0] if ":" in reason else reason


def _lco_event(r: LcoReport) -> dict:
    freqs = [float(f) for f in np.asarray(r.frequencies).ravel()]
    return {"t": r.t, "airspeed": _num(r.airspeed), "amplitude_peak": _num(r.amplitude_peak),
            "amplitude_rms": _num(r.amplitude_rms), "frequency_hz": freqs[0] if freqs else None,
            "frequencies_hz": freqs, "class": r.classification, "growth_rate": _num(r.growth_rate)}


def _cycle_json(rep: CycleReport) -> dict:
    return {"index": rep.index, "t_start": rep.t_start, "t_end": rep.t_end, "frequency_hz": _num(rep.frequency),
            "snr": _num(rep.snr), "reason": rep.reason,
            "methods": {m: {"valid": r.valid, "reason": r.reason, "step": r.step, "cycles": r.cycles,
                            "condition_number": _num(r.condition_number),
                            "coefficients": _coeff_block(r.names, r.values, r.stderr, r.scatter) if r.valid else {},
                            "cycle_values": [_num(v) for v in r.cycle_values]}
                        for m, r in rep.methods.items()}}


_RP_CACHE: dict = {}


def _rp(cfg: dict) -> RigParams:
    from ..model.params import rig_params

    key = id(cfg)
    if key not in _RP_CACHE:
        _RP_CACHE[key] = rig_params(cfg)
    return _RP_CACHE[key]
