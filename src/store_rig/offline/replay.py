"""Offline re-analysis of a recorded bag: the live identifier and LCO detector, no DDS.

:func:`analyze_bag` reads a bag (:class:`store_rig.bag.BagReader`), takes the run
configuration stored in it, and feeds the recorded sensor blocks in their recorded order to
the same :class:`~store_rig.ident.OnlineIdentifier` and :class:`store_rig.monitor.lco.LcoDetector`
the nodes run, with the run conditions applied at the samples their stamps name (exactly as
the ``online_identifier`` node does).  The results are compared with the messages the nodes
published live into the same bag (``/identification/*``, ``/lco/status``).

``SensorSamples`` are decoded here from their CDR bytes (numpy, no ROS install needed); the
sparse topics through ``mcap_ros2`` with the schema stored in the bag.
"""
from __future__ import annotations

import heapq
import itertools
import math
import struct
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import yaml

from ..bag.msg_layout import CYCLE_TYPES, legacy_layout
from ..errors import UserError
from ..ident import METHODS, IdentOptions, OnlineIdentifier
from ..ident.force_coefficients import CHANNELS, COEFFICIENT_FOR_DOF
from ..ident.freqresp import onera_ck, theodorsen
from ..ident.live_tolerance import LiveTolerance, within
from ..model.airspeed import ConditionsAirspeed
from ..model.config import ConfigError, validate
from ..monitor.pairing import BlockPairer
from ..ros import names
from ..util import yamlio

if TYPE_CHECKING:
    import os
    from collections.abc import Callable, Iterable

    from ..bag.reader import BagMessage, BagReader
    from ..ident.streaming import CycleReport, MethodResult
    from ..model.params import RigParams
    from ..monitor.flutter_margin import MarginMonitor
    from ..monitor.lco import CycleReport as LcoReport
    from ..monitor.lco import LcoDetector

#: s of log time a sensor block waits for RunConditions recorded after it but stamped before it
REORDER_S = 1.0
DOF_NAMES = {0: "plunge_only", 1: "pitch_only", 2: "coupled"}
NAMES = {"L": "lift", "M": "moment"}


# -- CDR (little endian, XCDR1) ----------------------------------------------------------
class CdrReader:
    """Sequential reader of a CDR_LE payload (4-byte encapsulation header first)."""

    def __init__(self, data: bytes):
        if len(data) < 4 or data[1] not in (0x01, 0x03):
            raise ValueError("not a little-endian CDR payload")
        self.b = data
        self.o = 4

    def _align(self, n: int) -> None:
        self.o += (-(self.o - 4)) % n

    def _prim(self, fmt: str, n: int) -> Any:
        self._align(n)
        v = struct.unpack_from("<" + fmt, self.b, self.o)[0]
        self.o += n
        return v

    def u32(self) -> int:
        return self._prim("I", 4)

    def i32(self) -> int:
        return self._prim("i", 4)

    def u64(self) -> int:
        return self._prim("Q", 8)

    def f64(self) -> float:
        return self._prim("d", 8)

    def string(self) -> str:
        n = self.u32()
        s = self.b[self.o:self.o + max(n - 1, 0)].decode("utf-8")
        self.o += n
        return s

    def f64_seq(self) -> np.ndarray:
        n = self.u32()
        if n == 0:
            return np.zeros(0)
        self._align(8)
        a = np.frombuffer(self.b, dtype="<f8", count=n, offset=self.o)
        self.o += 8 * n
        return a

    def u8(self) -> int:
        v = self.b[self.o]
        self.o += 1
        return v

    def string_seq(self) -> list:
        return [self.string() for _ in range(self.u32())]

    def header(self) -> _Header:
        sec, nsec = self.i32(), self.u32()
        frame = self.string()
        return _Header(_Stamp(sec, nsec), frame)


@dataclass
class SensorBlock:
    stamp_ns: int
    first_sample: int
    sample_period: float
    channel: str
    unit: str
    samples: np.ndarray
    noise_std: float
    quantization: float


def decode_sensor_samples(data: bytes) -> SensorBlock:
    """store_rig_msgs/msg/SensorSamples from its CDR bytes."""
    if len(data) < 4 or data[1] not in (0x01, 0x03):
        raise ValueError("not a little-endian CDR payload")
    # fast path for the layout every stream message has: empty frame_id
    sec, nsec, flen = struct.unpack_from("<iII", data, 4)
    if flen == 1:
        k0, dt, clen = struct.unpack_from("<QdI", data, 20)
        o = 40
        channel = data[o:o + clen - 1].decode("utf-8")
        o += clen
        o += (-(o - 4)) % 4
        (ulen,) = struct.unpack_from("<I", data, o)
        unit = data[o + 4:o + 4 + ulen - 1].decode("utf-8")
        o += 4 + ulen
        o += (-(o - 4)) % 4
        (n,) = struct.unpack_from("<I", data, o)
        o += 4
        if n:
            o += (-(o - 4)) % 8
        samples = np.frombuffer(data, dtype="<f8", count=n, offset=o)
        o += 8 * n
        o += (-(o - 4)) % 8
        noise, q = struct.unpack_from("<dd", data, o)
        return SensorBlock(sec * 10 ** 9 + nsec, k0, dt, channel, unit, samples, noise, q)
    r = CdrReader(data)
    sec, nsec = r.i32(), r.u32()
    r.string()                                   # frame_id
    k0 = r.u64()
    dt = r.f64()
    channel = r.string()
    unit = r.string()
    samples = r.f64_seq()
    noise = r.f64()
    q = r.f64()
    return SensorBlock(sec * 10 ** 9 + nsec, k0, dt, channel, unit, samples, noise, q)


class _Stamp:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp: _Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class _Msg:
    """Attribute bag for a decoded message."""

    def __init__(self, **kw: Any) -> None:
        self.__dict__.update(kw)


def decode_run_conditions(data: bytes) -> _Msg:
    """store_rig_msgs/msg/RunConditions from its CDR bytes."""
    r = CdrReader(data)
    h = r.header()
    return _Msg(header=h, airspeed=r.f64(), airspeed_target=r.f64(), airspeed_rate=r.f64(), theta0=r.f64(),
                air_density=r.f64(), dof_mode=r.u8(), aero_model=r.string(), configuration=r.string(),
                run_id=r.string() if r.o + (-(r.o - 4)) % 4 + 4 <= len(r.b) else "")   # absent in older bags


def _cycle(r: CdrReader, h: _Header, legacy: bool) -> int:
    """The ``cycle`` field, or in the layout before it existed (``legacy``) the counter the
    node wrote into ``header.frame_id`` as ``"cycle N"`` (then cleared, as the new layout has it)."""
    if not legacy:
        return r.i32()
    text = h.frame_id
    h.frame_id = ""
    try:
        return int(text.split()[-1]) if text.startswith("cycle ") else -1
    except ValueError:
        raise ValueError(f"frame_id {text!r} is not a cycle counter") from None


def decode_aero_coefficients(data: bytes, legacy: bool = False) -> _Msg:
    """store_rig_msgs/msg/AeroCoefficients from its CDR bytes (``legacy``: without the cycle field)."""
    r = CdrReader(data)
    h = r.header()
    m = _Msg(header=h, cycle=_cycle(r, h, legacy), coefficient=r.string(), method=r.string(), valid=bool(r.u8()),
             reason=r.string(), cycles=r.u32(), airspeed=r.f64(), theta0=r.f64(), frequency=r.f64(),
             names=r.string_seq(), values=r.f64_seq(), stderr=r.f64_seq(), scatter=r.f64_seq(),
             condition_number=r.f64(), snr=r.f64(), loop_alpha=r.f64_seq(), loop_measured=r.f64_seq(),
             loop_simulated=r.f64_seq())
    return m


def decode_lco_status(data: bytes, legacy: bool = False) -> _Msg:
    """store_rig_msgs/msg/LcoStatus from its CDR bytes (``legacy``: without the cycle field)."""
    r = CdrReader(data)
    h = r.header()
    return _Msg(header=h, cycle=_cycle(r, h, legacy), classification=r.u8(), label=r.string(), channel=r.string(),
                airspeed=r.f64(), amplitude_peak=r.f64(), amplitude_rms=r.f64(), frequencies=r.f64_seq(),
                growth_rate=r.f64(), onset_time=r.f64(), poincare_x=r.f64_seq(), poincare_y=r.f64_seq(),
                flutter_speed_predicted=r.f64(), flutter_speed_stderr=r.f64())


DECODERS: dict[str, Callable[..., _Msg]] = {"store_rig_msgs/msg/RunConditions": decode_run_conditions,
            "store_rig_msgs/msg/AeroCoefficients": decode_aero_coefficients,
            "store_rig_msgs/msg/LcoStatus": decode_lco_status}

def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 10 ** 9 + int(msg.header.stamp.nanosec)


def _sample_ns(k: int, fs: float) -> int:
    """Time of sample k after the run start, integer ns (as the nodes stamp it)."""
    if float(fs).is_integer():
        f = int(fs)
        return (2 * k * 10 ** 9 + f) // (2 * f)
    return int(round(k * 1e9 / fs))


# -- configuration ------------------------------------------------------------------------
def config_from_bag(reader: BagReader) -> dict:
    """The validated run configuration stored in the bag (``store_rig.run_config``)."""
    text = reader.run_config
    if not text:
        raise UserError(f"{reader.mcap_path}: the bag holds no run configuration (store_rig.run_config); "
                        "it was not recorded by the store_rig recorder with run_config set")
    try:
        raw = yamlio.safe_load(text)
    except yaml.YAMLError as exc:
        raise UserError(f"{reader.mcap_path}: stored run configuration is not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise UserError(f"{reader.mcap_path}: stored run configuration is not a mapping")
    raw.pop("source", None)
    try:
        return validate(raw, source=f"{reader.mcap_path} (stored run configuration)")
    except ConfigError as exc:
        raise UserError(str(exc)) from None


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


# -- results -----------------------------------------------------------------------------
@dataclass
class Analysis:
    """Everything :func:`analyze_bag` found; ``to_json()`` gives the documented schema."""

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


# -- the replay ---------------------------------------------------------------------------
@dataclass
class _Topics:
    """The run's topics in the bag (under its namespace) and the set the replay reads."""

    have: set
    sensor_prefix: str
    conditions: str
    lco_status: str
    ident: dict
    wanted: set = field(default_factory=set)

    @classmethod
    def of(cls, reader: BagReader, path: str | os.PathLike[str]) -> _Topics:
        bag = names.BagTopics.of(reader.topics, path)
        return cls(have={t for t, info in reader.topics.items() if info.count > 0},
                   sensor_prefix=bag.sensor_prefix, conditions=bag.name(names.CONDITIONS),
                   lco_status=bag.name(names.LCO_STATUS),
                   ident={"L": bag.name(names.IDENT_LIFT), "M": bag.name(names.IDENT_MOMENT)})


def _new_analysis(path: str | os.PathLike[str], reader: BagReader) -> Analysis:
    """The Analysis of ``path`` with its run configuration; a truncated bag is named in problems."""
    cfg = config_from_bag(reader)
    a = Analysis(str(path), cfg, COEFFICIENT_FOR_DOF.get(cfg["run"]["dof_mode"]))
    a.truncated = bool(reader.truncated)
    if a.truncated:
        where = "not indexed" if reader.truncated_at is None else f"truncated at byte {reader.truncated_at}"
        a.problems.append(f"bag {where} ({reader.problem}); the complete part was analysed")
    return a


def _identifier(a: Analysis, top: _Topics, options: IdentOptions | None) -> OnlineIdentifier | None:
    """The identifier of the run's coefficient, or None (and why, in ``a.problems``)."""
    cfg = a.cfg
    if a.coefficient is None:
        a.problems.append(f"no identification: DOF mode {cfg['run']['dof_mode']} (the lift needs plunge_only, "
                          "the moment pitch_only)")
        return None
    need = [top.sensor_prefix + c for c in CHANNELS[a.coefficient]]
    missing = [t for t in need if t not in top.have]
    if missing:
        a.problems.append(f"identification of the {NAMES[a.coefficient]} skipped: the bag has no messages on "
                          + ", ".join(missing))
        a.coefficient = None
        return None
    top.wanted.update(need)
    if top.ident[a.coefficient] in top.have:
        top.wanted.add(top.ident[a.coefficient])
    return OnlineIdentifier(cfg, a.coefficient, options)


def _lco_detector(a: Analysis, reader: BagReader, top: _Topics,
                  excitation: str | None) -> tuple[LcoDetector | None, str | None]:
    """The LCO detector as the lco_detector node sets it up (its channel: the one the live
    detector watched, else the configured one) and its excitation partner; (None, None) if
    the bag lacks the channel."""
    if top.lco_status in top.have:
        top.wanted.add(top.lco_status)
    try:
        from ..monitor.lco import LcoDetector, channel_for_config, excitation_for_config, thresholds_for_config
    except ImportError:
        a.problems.append("LCO detection skipped: store_rig.monitor.lco is not available")
        return None, None
    cfg, fs = a.cfg, float(a.cfg["run"]["sample_rate"])
    ch = channel_for_config(cfg)
    if top.lco_status in top.have:          # the channel the live detector watched
        for bm in reader.messages([top.lco_status]):
            m = reader_decode(reader, bm)
            if m is not None and m.channel:
                ch = m.channel
                break
    if top.sensor_prefix + ch not in top.have:
        a.problems.append(f"LCO detection skipped: the bag has no messages on {top.sensor_prefix + ch}")
        return None, None
    det = LcoDetector(1.0 / fs, channel=ch, **thresholds_for_config(cfg, ch))   # as the node does
    lco_excitation = excitation_for_config(cfg, ch, excitation)      # the partner, as the node takes it
    if lco_excitation is not None and top.sensor_prefix + lco_excitation not in top.have:
        lco_excitation = None
    if lco_excitation is not None:
        top.wanted.add(top.sensor_prefix + lco_excitation)
    a.lco_channel = ch
    top.wanted.add(top.sensor_prefix + ch)
    return det, lco_excitation


@dataclass
class _Margin:
    """The flutter-margin monitor, whether it reads the plunge RVDT, and whether the record is
    long enough to give it one usable step (else it is not fed)."""

    monitor: MarginMonitor
    plunge: bool
    useful: bool


def _margin_monitor(a: Analysis, reader: BagReader, top: _Topics) -> _Margin | None:
    """As the lco_detector node with its default parameters: the classified channel plus the
    plunge RVDT, airspeed only while the tunnel is steady."""
    try:
        from ..monitor.flutter_margin import FlutterMarginTracker, IdentSettings, MarginMonitor
    except ImportError:
        return None
    cfg, fs = a.cfg, float(a.cfg["run"]["sample_rate"])
    rho = float(cfg["rig"]["chosen"]["air_density"])
    margin = MarginMonitor(1.0 / fs, rho=rho, settle=30.0, min_duration=120.0, max_duration=600.0,
                           tracker=FlutterMarginTracker(rho=rho, settings=IdentSettings(f_band=(0.9, 3.0))))
    plunge = (cfg["sensors"]["rvdt_plunge"]["enabled"] and a.lco_channel != "rvdt_plunge"
              and top.sensor_prefix + "rvdt_plunge" in top.have)
    # a record shorter than one usable step (settle + min_duration) cannot give a
    # prediction: the monitor is then not fed, and its extra channel not read
    assert a.lco_channel is not None    # set by _lco_detector, which made the detector this monitors
    topic = top.sensor_prefix + a.lco_channel
    first = next(iter(reader.messages([topic])), None)
    try:
        per_block = decode_sensor_samples(first.data).samples.size if first is not None else 0
    except Exception:           # a damaged first block: judged by the block size configured
        per_block = int(cfg["run"]["block_size"])
    n_max = reader.topics[topic].count * per_block
    useful = n_max >= margin.settle_n + margin.min_n
    if plunge and useful:
        top.wanted.add(top.sensor_prefix + "rvdt_plunge")
    return _Margin(margin, plunge, useful)


class _Replay:
    """Feeds the recorded blocks, in recorded order, to the identifier, the LCO detector and
    the flutter-margin monitor, with the run conditions applied at the samples they name."""

    def __init__(self, a: Analysis, ident: OnlineIdentifier | None, det: LcoDetector | None,
                 lco_excitation: str | None, margin: _Margin | None) -> None:
        cfg = a.cfg
        self.a, self.ident, self.det, self.lco_excitation, self.margin = a, ident, det, lco_excitation, margin
        self.fs = float(cfg["run"]["sample_rate"])
        self.base_ns = 0 if cfg["run"]["mode"] == "sim_time" else None
        self.pending_cond: list = []
        self.live_ident: list[tuple] = []
        self.offline: list[tuple] = []
        self.airspeed = float(cfg["run"]["airspeed"])
        self.steady = not cfg["run"]["airspeed_schedule"]
        self.tunnel = ConditionsAirspeed(self.airspeed, self.fs)   # per-sample airspeed, as the lco_detector node
        self.k_last = 0
        # the LCO detector's reports do not depend on the block split: contiguous blocks are
        # joined into ~1 s batches (its per-call cost dominates otherwise), each sample with
        # the airspeed its block was given
        self.lco_buf: dict = {"k0": None, "parts": [], "exc": [], "u": [], "n": 0}
        # blocks of the classified channel and its excitation partner, paired by first sample
        # by the node's rule (store_rig.monitor.pairing)
        self.lco_need = {a.lco_channel} | ({lco_excitation} if lco_excitation else set())
        self.lco_pairs = BlockPairer(cast("set[str]", self.lco_need), cfg["run"]["mode"] == "sim_time")
        # the identifier's results do not depend on the block split either
        # (tests/test_ident_recovery): contiguous blocks of a channel are joined into ~0.5 s
        self.id_buf: dict = {}
        # flutter margin: blocks of the classified channel and the plunge RVDT, aligned by sample
        self.m_pending: dict = {}
        self.m_next = 0
        # RunConditions take effect by sample, not by where the recorder happened to write
        # them: a block waits until the log has moved REORDER_S past it, and the conditions
        # stamped at or before its first sample are applied first (messages of different
        # topics reach the recorder in either order; the results must not depend on it)
        self.held: deque = deque()
        self.cond_due: list = []          # heap of (sample, arrival number, msg): applied in sample order
        self.arrival = itertools.count()

    # -- run conditions
    def apply_cond(self, m: Any) -> None:
        assert self.base_ns is not None     # conditions are due only once the run start is known
        self.steady = float(m.airspeed_rate) == 0.0
        k = int(round((_stamp_ns(m) - self.base_ns) * self.fs / 1e9))
        ident_set = DOF_NAMES.get(int(m.dof_mode), "coupled")
        if self.ident is not None:
            self.ident.set_conditions(k, m.airspeed, m.theta0, m.air_density, ident_set, m.airspeed_rate)
        self.airspeed = float(m.airspeed)
        self.tunnel.update(m.airspeed, _stamp_ns(m), m.airspeed_target, m.airspeed_rate)

    def due(self, msg: Any) -> None:
        assert self.base_ns is not None     # called once the run start is known
        k = int(round((_stamp_ns(msg) - self.base_ns) * self.fs / 1e9))
        heapq.heappush(self.cond_due, (k, next(self.arrival), msg))

    # -- identification
    def take(self, reps: Iterable[CycleReport]) -> None:
        for rep in reps:
            self.a.reports.append(rep)
            stamp = (self.base_ns or 0) + _sample_ns(rep.k1, self.fs)
            for res in rep.methods.values():
                self.offline.append((stamp, offline_message_fields(rep, res)))

    def ident_flush(self, ch: str) -> None:
        b = self.id_buf.pop(ch, None)
        if b and b["parts"]:
            assert self.ident is not None   # blocks are buffered only for an identifier
            self.take(self.ident.feed(ch, b["k0"], np.concatenate(b["parts"]), b["noise"], b["q"]))

    def ident_feed(self, blk: SensorBlock) -> None:
        b = self.id_buf.get(blk.channel)
        if b is not None and (blk.first_sample != b["k0"] + b["n"] or blk.noise_std != b["noise"]
                              or blk.quantization != b["q"] or b["n"] >= int(self.fs / 2)):
            self.ident_flush(blk.channel)
            b = None
        if b is None:
            b = self.id_buf[blk.channel] = {"k0": blk.first_sample, "parts": [], "n": 0, "noise": blk.noise_std,
                                            "q": blk.quantization}
        b["parts"].append(blk.samples)
        b["n"] += blk.samples.size

    # -- LCO detection
    def lco_flush(self) -> None:
        buf = self.lco_buf
        if buf["parts"]:
            assert self.det is not None     # blocks are batched only for a detector
            x = np.concatenate(buf["parts"])
            e = np.concatenate(buf["exc"]) if self.lco_excitation else None
            try:
                self.a.lco_reports.extend(self.det.update(x, buf["k0"] / self.fs, np.concatenate(buf["u"]), e))
            except ValueError as exc:       # out-of-order block: the detector refuses it
                self.a.problems.append(str(exc))
        buf.update(k0=None, parts=[], exc=[], u=[], n=0)

    def lco_batch(self, k0: int, x: np.ndarray, e: np.ndarray | None) -> None:
        buf = self.lco_buf
        if buf["parts"] and (k0 != buf["k0"] + buf["n"] or buf["n"] >= int(self.fs)):
            self.lco_flush()
        if not buf["parts"]:
            buf["k0"] = k0
        buf["parts"].append(x)
        buf["exc"].append(e if e is not None and e.size == x.size else np.full(x.size, math.nan))
        buf["u"].append(np.broadcast_to(self.tunnel.block(k0, x.size, self.base_ns), x.shape))
        buf["n"] += x.size

    def lco_feed(self, blk: SensorBlock) -> None:
        ch, exc = self.a.lco_channel, self.lco_excitation
        for k0, got in self.lco_pairs.add(blk.first_sample, blk.channel, blk.samples):
            if ch in got:
                self.lco_batch(k0, got[ch], got.get(exc) if exc else None)

    # -- flutter margin
    def margin_feed(self, blk: SensorBlock) -> None:
        assert self.margin is not None      # fed only when there is a monitor
        plunge = self.margin.plunge
        need = {self.a.lco_channel} | ({"rvdt_plunge"} if plunge else set())
        if blk.channel not in need or blk.first_sample < self.m_next:
            return
        self.m_pending.setdefault(blk.first_sample, {})[blk.channel] = blk.samples
        for k0 in sorted(self.m_pending):
            got = self.m_pending[k0]
            if not need <= set(got):
                break
            del self.m_pending[k0]
            cols = [got[self.a.lco_channel]] + ([got["rvdt_plunge"]] if plunge else [])
            if len({c.size for c in cols}) == 1:
                self.margin.monitor.update(np.column_stack(cols), self.airspeed if self.steady else math.nan)
            self.m_next = k0 + cols[0].size

    # -- blocks in sample order
    def process(self, blk: SensorBlock) -> None:
        while self.cond_due and self.cond_due[0][0] <= blk.first_sample:
            self.apply_cond(heapq.heappop(self.cond_due)[2])
        if self.ident is not None and blk.channel in self.ident.channels:
            self.ident_feed(blk)
        if self.det is not None and blk.channel in self.lco_need:
            self.lco_feed(blk)
        if self.margin is not None and self.margin.useful:
            self.margin_feed(blk)

    def release(self, upto_ns: float) -> None:
        while self.held and self.held[0][0] <= upto_ns:
            self.process(self.held.popleft()[1])

    def sensor_block(self, bm: BagMessage) -> None:
        try:
            blk = decode_sensor_samples(bm.data)
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            self.a.problems.append(f"undecodable message on {bm.topic} at log time {bm.log_time} ns: {exc}")
            return
        if self.base_ns is None:
            self.base_ns = blk.stamp_ns - _sample_ns(blk.first_sample, self.fs)
            for m in self.pending_cond:
                self.due(m)
            self.pending_cond.clear()
        self.held.append((bm.log_time, blk))
        self.k_last = max(self.k_last, blk.first_sample + blk.samples.size)

    def sparse_message(self, reader: BagReader, bm: BagMessage, top: _Topics) -> None:
        msg = reader_decode(reader, bm)
        if msg is None:
            return
        if bm.topic == top.conditions:
            if self.base_ns is None:
                self.pending_cond.append(msg)
            else:
                self.due(msg)
        elif bm.topic in top.ident.values():
            self.live_ident.append((_stamp_ns(msg), live_message_fields(msg)))
        elif bm.topic == top.lco_status:
            self.a.live_lco.append(msg)

    def run(self, reader: BagReader, top: _Topics, progress: Callable[..., None] | None) -> None:
        """Every wanted message in log order, then what is still held or batched."""
        sensor_topics = {t for t in top.wanted if t.startswith(top.sensor_prefix)}
        for n_msgs, bm in enumerate(reader.messages(sorted(top.wanted)), start=1):
            if progress is not None and n_msgs % 200 == 0:
                progress(n_msgs)
            self.release(bm.log_time - int(REORDER_S * 1e9))
            if bm.topic in sensor_topics:
                self.sensor_block(bm)
            else:
                self.sparse_message(reader, bm, top)
        self.release(math.inf)
        while self.cond_due:                       # conditions after the last block (run end)
            self.apply_cond(heapq.heappop(self.cond_due)[2])
        if self.det is not None:
            self.lco_flush()
        if self.ident is not None:
            for ch in list(self.id_buf):
                self.ident_flush(ch)
            self.take(self.ident.finalize())


def _finish_identification(a: Analysis, ident: OnlineIdentifier, replay: _Replay, tolerance: LiveTolerance) -> None:
    a.summaries = ident.summaries
    a.ck = ident.ck_points
    a.events = ident.events
    if replay.live_ident:
        a.comparison = compare_identification(replay.live_ident, replay.offline, tolerance)


def _finish_lco(a: Analysis, base_ns: int | None, tolerance: LiveTolerance) -> None:
    """The live /lco/status against the offline reports, and the last flutter speed predicted live."""
    if a.live_lco:
        a.lco_comparison = compare_lco(a.live_lco, a.lco_reports, base_ns or 0, tolerance)
        fl = [m for m in a.live_lco if math.isfinite(m.flutter_speed_predicted)]
        if fl:
            m = fl[-1]
            a.flutter_live = {"value": m.flutter_speed_predicted, "stderr": _num(m.flutter_speed_stderr),
                              "source": "last finite prediction published live on /lco/status",
                              "t": _stamp_ns(m) / 1e9}
    if a.flutter_live is None:
        a.flutter_live = {"value": None, "stderr": None, "source": "no flutter-speed prediction in the bag"}


def _finish_margin(a: Analysis, margin: _Margin) -> None:
    monitor = margin.monitor
    p = monitor.prediction
    a.flutter_offline = {"value": _num(p.u_zw), "stderr": _num(p.u_zw_std), "p05": _num(p.u_zw_p05),
                         "p95": _num(p.u_zw_p95), "damping_extrapolation": _num(p.u_damping),
                         "damping_extrapolation_stderr": _num(p.u_damping_std), "steps": int(p.n_steps),
                         "rejected_steps": len(monitor.tracker.rejected),
                         "method": "Zimmerman-Weissenburger flutter margin over the sub-critical airspeed steps "
                                   "(store_rig.monitor.flutter_margin.MarginMonitor, lco_detector defaults)"}


def analyze_bag(path: str | os.PathLike[str], *, options: IdentOptions | None = None, lco: bool = True,
                tolerance: LiveTolerance | str = "auto", progress: Callable[..., None] | None = None,
                excitation: str | None = "gust_probe") -> Analysis:
    """Re-run identification (and LCO detection) over a bag; compare with its live results.

    ``tolerance`` of that comparison (:mod:`store_rig.ident.live_tolerance`); ``"auto"``:
    exact when the bag was recorded on a machine like this one
    (:func:`store_rig.bag.recording_host.same_machine`), cross-machine otherwise.

    ``excitation``: the sensor channel the detector takes as the measured excitation for
    its forced-response test (the ``lco_detector`` node's ``excitation_channel``; None: none).

    Raises :class:`UserError` when the bag cannot be read or holds no run configuration.
    Parts that cannot run (missing topics) are skipped and named in ``problems``.
    """
    from ..bag import BagReader

    t_cpu = time.process_time()
    reader = BagReader(path)
    a = _new_analysis(path, reader)
    top = _Topics.of(reader, path)
    ident = _identifier(a, top, options)
    det, lco_excitation = _lco_detector(a, reader, top, excitation) if lco else (None, None)
    margin = _margin_monitor(a, reader, top) if det is not None else None
    if top.conditions in top.have:
        top.wanted.add(top.conditions)
    elif ident is not None:
        a.problems.append(f"the bag has no {top.conditions}: the run file's airspeed and theta0 are used throughout")
    if ident is None and det is None:
        raise UserError(f"{path}: nothing to analyse: " + "; ".join(a.problems))
    if tolerance == "auto":
        tolerance = live_tolerance_for(reader.mcap_path)
    replay = _Replay(a, ident, det, lco_excitation, margin)
    replay.run(reader, top, progress)
    if ident is not None:
        _finish_identification(a, ident, replay, cast(LiveTolerance, tolerance))
    _finish_lco(a, replay.base_ns, cast(LiveTolerance, tolerance))
    if margin is not None:
        _finish_margin(a, margin)
    a.data_seconds = replay.k_last / replay.fs
    a.cpu_seconds = time.process_time() - t_cpu
    return a


def live_tolerance_for(mcap_path: str | os.PathLike[str]) -> LiveTolerance:
    """Exact if the bag at ``mcap_path`` was recorded on a machine like this one, else cross-machine."""
    from ..bag import recording_host
    from ..ident.live_tolerance import CROSS_MACHINE, EXACT

    same, why = recording_host.same_machine(recording_host.read(mcap_path))
    return (EXACT if same else CROSS_MACHINE).with_reason(why)


def reader_decode(reader: BagReader, bm: BagMessage) -> Any:
    """Decode one sparse-topic message (RunConditions, AeroCoefficients, LcoStatus) in the
    layout of the bag's schema; None if the type is unknown or the bytes do not parse."""
    dec = DECODERS.get(bm.type)
    if dec is None:
        return None
    try:
        if bm.type in CYCLE_TYPES:
            info = reader.topics.get(bm.topic)
            return dec(bm.data, legacy_layout(info.schema_text) if info is not None and info.schema_text else False)
        return dec(bm.data)
    except (ValueError, struct.error, UnicodeDecodeError, IndexError):
        return None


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
