"""Recordings to and from bags (rosbag2 MCAP via :mod:`store_rig.bag`), without rclpy.

Written: ``/sensors/<channel>`` (``store_rig_msgs/msg/SensorSamples``, blocks of samples
with ``first_sample`` and ``sample_period``) and ``/store_plant/conditions``
(``store_rig_msgs/msg/RunConditions``: one message, or one per airspeed step and ramp as the
plant node publishes them when the recording's airspeed changes) -- the topics the suite's recorder writes, so a CSV
import or a suite case looks like a recorded run.  Messages are serialized with ``rosbags``
from the installed ``.msg`` definitions.

Read: only those topics, under whatever namespace the run was recorded in
(:class:`store_rig.ros.names.BagTopics`).  The run configuration a bag carries (metadata record) is not read:
the diagnosis must not see how a recording was made.
"""
from __future__ import annotations

import math
import os
from functools import lru_cache
from typing import Any

import numpy as np

from ..bag import BagReader, BagWriter
from ..errors import UserError
from ..model.airspeed import ConditionsAirspeed
from ..model.sensors import CHANNELS
from ..ros import names
from .recording import Recording

#: the topics written (root namespace)
SENSOR_PREFIX = names.join("/", names.SENSOR_PREFIX)
CONDITIONS = names.join("/", names.CONDITIONS)
SENSOR_TYPE = "store_rig_msgs/msg/SensorSamples"
CONDITIONS_TYPE = "store_rig_msgs/msg/RunConditions"
DOF_CODES = {"plunge_only": 0, "pitch_only": 1, "coupled": 2}
DOF_NAMES = {v: k for k, v in DOF_CODES.items()}
RELIABLE_QOS = [{"history": "keep_last", "depth": 1000, "reliability": "reliable", "durability": "volatile",
                 "deadline": {"sec": 9223372036, "nsec": 854775807},
                 "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": "automatic",
                 "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
                 "avoid_ros_namespace_conventions": False}]


@lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from ..bag.schema import msg_text

    ts = get_typestore(Stores.ROS2_JAZZY)
    add = {}
    for name in ("SensorSamples", "RunConditions"):
        add.update(get_types_from_msg(msg_text(f"store_rig_msgs/msg/{name}"), f"store_rig_msgs/msg/{name}"))
    ts.register(add)
    return ts


def _header(ts: Any, ns: int):
    Time = ts.types["builtin_interfaces/msg/Time"]
    Header = ts.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000)), frame_id="")


def airspeed_messages(rec: Recording) -> list[tuple]:
    """(sample, airspeed, target, rate) of the RunConditions that carry the recording's
    airspeed: one steady message at sample 0, or for a varying series one per piece of
    constant slope -- a steady value, or a ramp from its first sample towards its last at
    its rate (m/s^2) -- which :class:`store_rig.model.airspeed.ConditionsAirspeed` replays exactly."""
    u: Any                           # m/s: the steady value, else the series
    if rec.airspeed is None:
        u = float(rec.conditions.get("airspeed", math.nan))
        return [(0, u, u, 0.0)]
    u = np.asarray(rec.airspeed, dtype=float)
    d = np.diff(u, prepend=u[0])
    brk = [0] + [k for k in range(1, len(u)) if abs(d[k] - d[k - 1]) > 1e-9 * max(1.0, abs(u[k]))]
    out = []
    for b, e in zip(brk, brk[1:] + [len(u)]):
        if e - b > 1 and abs(u[e - 1] - u[b]) > 1e-12:
            out.append((b, float(u[b]), float(u[e - 1]), abs(float(d[b + 1])) / rec.dt))
        else:
            out.append((b, float(u[b]), float(u[b]), 0.0))
    return out


def _airspeed_series(msgs: list, n: int, dt: float, base_ns: int):
    """Per-sample airspeed (m/s) from the RunConditions (stamp ns, airspeed, target, rate) of a
    bag, None when it never changes (a run at constant airspeed)."""
    if not msgs or all(m[3] <= 0 and m[1] == msgs[0][1] for m in msgs):
        return None
    msgs = sorted(msgs)
    tunnel = ConditionsAirspeed(msgs[0][1], 1.0 / dt)
    u = np.empty(n)
    ks = [max(0, min(n, int(round((m[0] - base_ns) * 1e-9 / dt)))) for m in msgs] + [n]
    u[:ks[0]] = msgs[0][1]
    for m, k0, k1 in zip(msgs, ks, ks[1:]):
        tunnel.update(m[1], m[0], m[2], m[3])
        if k1 > k0:
            u[k0:k1] = tunnel.block(k0, k1 - k0, base_ns)
    return u


def write_recording(path: str | os.PathLike[str], rec: Recording, block: int = 40, run_name: str = "recording",
                    aero_model: str = "", overwrite: bool = False) -> None:
    """Write ``rec`` as a bag folder at ``path`` (sensor streams + run conditions only)."""
    ts = _typestore()
    Sensor = ts.types[SENSOR_TYPE]
    Cond = ts.types[CONDITIONS_TYPE]
    fs_ns = rec.dt * 1e9
    with BagWriter(path, overwrite=overwrite) as w:
        w.add_topic(CONDITIONS, CONDITIONS_TYPE, RELIABLE_QOS)
        c = rec.conditions
        for k, u, target, rate in airspeed_messages(rec):
            t_ns = int(round(k * fs_ns))
            msg = Cond(header=_header(ts, t_ns), airspeed=u, airspeed_target=target, airspeed_rate=rate,
                       theta0=float(c.get("theta0", math.nan)), air_density=float(c.get("air_density", math.nan)),
                       dof_mode=DOF_CODES.get(c.get("dof_mode"), 255), aero_model=str(aero_model),  # type: ignore[arg-type]
                       configuration=str(run_name), run_id=str(run_name))
            w.write(CONDITIONS, bytes(ts.serialize_cdr(msg, CONDITIONS_TYPE)), t_ns)
        for ch in rec.channels:
            w.add_topic(SENSOR_PREFIX + ch, SENSOR_TYPE, RELIABLE_QOS)
        n = rec.n
        seq = 0
        for k0 in range(0, n, block):
            k1 = min(n, k0 + block)
            t_ns = int(round((k1 - 1) * fs_ns))
            for ch, y in rec.channels.items():
                unit = CHANNELS[ch][1] if ch in CHANNELS else ""
                m = Sensor(header=_header(ts, int(round(k0 * fs_ns))), first_sample=k0, sample_period=float(rec.dt),
                           channel=ch, unit=unit, samples=np.asarray(y[k0:k1], dtype=np.float64),
                           noise_std=float(rec.declared_noise.get(ch, 0.0) or 0.0), quantization_step=0.0)
                w.write(SENSOR_PREFIX + ch, bytes(ts.serialize_cdr(m, SENSOR_TYPE)), t_ns, sequence=seq)
            seq += 1


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """The sensor streams and run conditions of a bag folder (or .mcap) as a Recording."""
    reader = BagReader(path)
    topics = reader.topics
    bag_topics = names.BagTopics.of(topics, path)
    prefix, conditions = bag_topics.sensor_prefix, bag_topics.name(names.CONDITIONS)
    sensor_topics = [t for t in topics if t.startswith(prefix)]
    if not sensor_topics:
        raise UserError(f"{path}: no {prefix}* topics in the bag (topics: {', '.join(sorted(topics)) or 'none'})")
    blocks: dict[str, list] = {}
    periods: dict[str, float] = {}
    noise: dict[str, float] = {}
    cond: dict = {}
    air: list = []                 # (stamp ns, airspeed, target, rate) of every RunConditions
    base_ns = None                 # stamp of sample 0 (first sensor message)
    wanted = sensor_topics + ([conditions] if conditions in topics else [])
    for m in reader.messages(wanted, decode=True):
        if m.topic == conditions:
            c: Any = m.msg
            cond = {"airspeed": float(c.airspeed), "theta0": float(c.theta0),
                    "dof_mode": DOF_NAMES.get(int(c.dof_mode)), "air_density": float(c.air_density)}
            cond = {k: v for k, v in cond.items() if v is not None and not (isinstance(v, float) and math.isnan(v))}
            st = c.header.stamp
            air.append((int(st.sec) * 1_000_000_000 + int(st.nanosec), float(c.airspeed),
                        float(c.airspeed_target), float(c.airspeed_rate)))
            continue
        s: Any = m.msg
        if base_ns is None:
            st = s.header.stamp
            base_ns = int(st.sec) * 1_000_000_000 + int(st.nanosec) - int(round(int(s.first_sample) * float(s.sample_period) * 1e9))
        ch = str(s.channel) or m.topic[len(prefix):]
        blocks.setdefault(ch, []).append((int(s.first_sample), np.asarray(s.samples, dtype=float)))
        periods.setdefault(ch, float(s.sample_period))
        noise[ch] = float(s.noise_std)
    channels = {}
    n_common = None
    for ch, bl in blocks.items():
        bl.sort(key=lambda b: b[0])
        end = max(k + len(v) for k, v in bl)
        y = np.full(end, np.nan)
        for k, v in bl:
            y[k:k + len(v)] = v
        missing = np.flatnonzero(np.isnan(y))
        if missing.size:
            if missing[0] == 0 or (missing.size and missing[-1] < end - 1 and reader.truncated is False):
                raise UserError(f"{path}: channel {ch} misses samples {missing[0]}..{missing[-1]} "
                                f"({missing.size} samples)")
            y = y[:missing[0]]
        channels[ch] = y
        n_common = len(y) if n_common is None else min(n_common, len(y))
    dts = set(round(v, 12) for v in periods.values())
    if len(dts) != 1:
        raise UserError(f"{path}: channels have different sample periods {periods}")
    channels = {k: v[:n_common] for k, v in channels.items()}
    src = str(path)
    if reader.truncated:
        src += f" (truncated at byte {reader.truncated_at}; {n_common} complete samples used)"
    dt = dts.pop()
    assert n_common is not None      # one sample period: there are channels
    u = _airspeed_series(air, n_common, dt, base_ns or 0)
    if u is not None:
        cond["airspeed"] = float(u[0])       # the run's initial airspeed (what the model states)
    return Recording(dt, channels, cond, noise, src, airspeed=u)
