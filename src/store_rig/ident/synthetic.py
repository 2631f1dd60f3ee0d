"""Recordings of emulated runs without ROS: sensor blocks in memory or as a bag folder.

For tests and benchmarks of the identification: the blocks come from
:func:`store_rig.model.pipeline.blocks` (the numbers the node suite publishes), and
:func:`write_bag` stores them with :class:`store_rig.bag.BagWriter` exactly as the recorder
would (``/sensors/<channel>`` SensorSamples, ``/store_plant/conditions`` RunConditions, the
run configuration as ``store_rig.run_config``), optionally damaged: non-finite samples,
dropped blocks (gaps), swapped blocks (out of order), topics left out, and optionally with
identification results written as the ``online_identifier`` node publishes them.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Collection, Iterable

import numpy as np

from ..bag.decode import _sample_ns
from ..model.config import dump_yaml
from ..model.pipeline import blocks, build_rig
from ..util.cdr import CdrWriter

if TYPE_CHECKING:
    from .streaming import OnlineIdentifier

DOF_CODES = {"plunge_only": 0, "pitch_only": 1, "coupled": 2}


@dataclass
class Block:
    channel: str
    first_sample: int
    samples: np.ndarray
    noise_std: float
    quantization: float
    unit: str


def recording(cfg: dict, n_samples: int | None = None) -> tuple[list[Block], list[tuple]]:
    """Sensor blocks in publication order and the run-condition changes as the store_plant
    node publishes them: ``(k0 of the block, airspeed at its end, target, rate)`` whenever
    the set-point, its target or the ramp rate changes (rate 0 when steady)."""
    rig = build_rig(cfg)
    out, conds, key = [], [], None
    for b in blocks(rig, n_samples):
        for ch, y in b.sensors.items():
            c = rig.sensors.channels[ch]
            out.append(Block(ch, b.k0, np.asarray(y, float), c.noise_std, c.q, c.unit))
        air = rig.airspeed
        u = float(b.state["airspeed"][-1])
        steady = air.steady
        k = (u if steady else None, air.target, 0.0 if steady else air.rate)
        if k != key:
            key = k
            conds.append((b.k0, u, float(air.target), 0.0 if steady else float(air.rate)))
    return out, conds


def sensor_blocks(cfg: dict, n_samples: int | None = None) -> list[Block]:
    """All sensor blocks of a run, in publication order (block by block, channels in turn)."""
    return recording(cfg, n_samples)[0]


def feed(identifier: OnlineIdentifier, blks: Iterable[Block]) -> list:
    """Feed blocks to an :class:`~store_rig.ident.OnlineIdentifier`; all reports incl. finalize."""
    reps = []
    for b in blks:
        reps += identifier.feed(b.channel, b.first_sample, b.samples, b.noise_std, b.quantization)
    return reps + identifier.finalize()


# -- CDR writing (store_rig.util.cdr; the inverse of replay.CdrReader) -----------------------
def sensor_cdr(b: Block, dt: float, stamp_ns: int) -> bytes:
    w = CdrWriter()
    w.header(stamp_ns)
    w.prim("Q", 8, b.first_sample)
    w.prim("d", 8, dt)
    w.string(b.channel)
    w.string(b.unit)
    w.f64_sequence(b.samples)
    w.prim("d", 8, b.noise_std)
    w.prim("d", 8, b.quantization)
    return w.data()


def conditions_cdr(cfg: dict, stamp_ns: int, airspeed: float, theta0: float, rate: float = 0.0,
                   target: float | None = None, run_id: str = "synthetic") -> bytes:
    w = CdrWriter()
    w.header(stamp_ns)
    for v in (airspeed, airspeed if target is None else target, rate, theta0, cfg["rig"]["chosen"]["air_density"]):
        w.prim("d", 8, float(v))
    w.prim("B", 1, DOF_CODES[cfg["run"]["dof_mode"]])
    w.string(cfg["run"]["aero_model"])
    w.string(cfg["run"]["name"])
    w.string(run_id)
    return w.data()


def aero_cdr(f: dict, stamp_ns: int) -> bytes:
    """AeroCoefficients CDR from the fields of :func:`store_rig.offline.compare.offline_message_fields`."""
    w = CdrWriter()
    w.header(stamp_ns)
    w.prim("I", 4, int(f["cycle"]))
    w.string(f["coefficient"])
    w.string(f["method"])
    w.prim("?", 1, bool(f["valid"]))
    w.string(f["reason"])
    w.prim("I", 4, int(f["cycles"]))
    for k in ("airspeed", "theta0", "frequency"):
        w.prim("d", 8, float(f[k]))
    w.prim("I", 4, len(f["names"]))
    for n in f["names"]:
        w.string(n)
    for k in ("values", "stderr", "scatter"):
        w.f64_sequence(f[k])
    w.prim("d", 8, float(f["condition_number"]))
    w.prim("d", 8, float(f["snr"]))
    for k in ("loop_alpha", "loop_measured", "loop_simulated"):
        w.f64_sequence(f[k])
    return w.data()


def write_bag(path: str | os.PathLike[str], cfg: dict, blks: list[Block] | None = None, *,
              drop_topics: Collection[str] = (), conditions: bool = True,
              results: list | None = None, run_config: bool = True, conditions_delay_s: float = 0.0) -> str:
    """Bag folder at ``path`` with the sensor blocks (and conditions) of ``cfg``'s run.

    ``blks`` default to :func:`sensor_blocks`; pass a modified list to damage the record.
    Log times are the block stamps (sim time), as the recorder writes them in sim-time mode;
    ``conditions_delay_s`` writes the RunConditions that much later in log time (stamps
    unchanged), as a recorder that received them after the sensor blocks they govern.
    """
    import math

    from ..bag import BagWriter, recording_host

    fs = float(cfg["run"]["sample_rate"])
    dt = 1.0 / fs
    if blks is None:
        blks, conds = recording(cfg)
    else:
        conds = [(0, float(cfg["run"]["airspeed"]), float(cfg["run"]["airspeed"]), 0.0)]
    text = dump_yaml({k: v for k, v in cfg.items() if k != "source"}) if run_config else None
    msgs = []                       # (log time, topic, CDR): written in log-time order, as a recorder
    # the results are computed on this machine, as the recorder's host record says
    with BagWriter(path, run_config=text, records={recording_host.RECORD: recording_host.fingerprint()}) as w:
        if conditions and "/store_plant/conditions" not in drop_topics:
            w.add_topic("/store_plant/conditions", "store_rig_msgs/msg/RunConditions")
            th0 = math.radians(cfg["run"]["theta0_deg"])
            for k0, u, target, rate in conds:
                st = _sample_ns(k0, fs)
                msgs.append((st + int(round(conditions_delay_s * 1e9)), "/store_plant/conditions",
                             conditions_cdr(cfg, st, u, th0, rate, target)))
        for b in blks:
            topic = "/sensors/" + b.channel
            if topic in drop_topics:
                continue
            if topic not in w.topics:
                w.add_topic(topic, "store_rig_msgs/msg/SensorSamples")
            stamp = _sample_ns(b.first_sample, fs)
            msgs.append((stamp, topic, sensor_cdr(b, dt, stamp)))
        # identification results as the node publishes them: (topic, stamp_ns, fields)
        for topic, stamp, f in results or []:
            if topic not in w.topics:
                w.add_topic(topic, "store_rig_msgs/msg/AeroCoefficients")
            msgs.append((stamp, topic, aero_cdr(f, stamp)))
        for log_time, topic, data in sorted(msgs, key=lambda m: m[0]):     # stable: ties keep their order
            w.write(topic, data, log_time)
    return str(path)
