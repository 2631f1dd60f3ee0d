"""``lco_detector``: live classification of the aeroelastic response, one status per cycle.

Subscribes ``sensors/<channel>`` (default ``rvdt_pitch``, ``rvdt_plunge`` in a plunge-only run;
:class:`store_rig_msgs.msg.SensorSamples`),
``sensors/rvdt_plunge`` (for the flutter-margin modes), ``sensors/gust_probe`` (the
measured excitation: a periodic response locked to it is "forced", not a limit cycle) and
``store_plant/conditions`` (airspeed, theta0); never the plant's state.  All computation is ROS-free:
:class:`store_rig.monitor.lco.LcoDetector` (the object ``store-rig analyze`` and the airspeed sweep
run offline) and :class:`store_rig.monitor.flutter_margin.MarginMonitor` (sub-critical steps ->
Zimmerman-Weissenburger flutter speed).

Publishes :class:`store_rig_msgs.msg.LcoStatus` on ``lco/status`` (reliable) after every
detected cycle (and every quiet interval), with the classification, amplitude (peak and
rms), dominant frequencies, envelope growth rate, onset time (run time, s), Poincare-section
points (return map of successive cycle maxima, rad) and the latest predicted flutter speed
with its standard deviation (NaN until two sub-critical steps are identified); and
``/diagnostics`` (class, reason, noise and floor, background, cycles, margin steps).

Thresholds: :func:`store_rig.monitor.lco.thresholds_for_config` of the run (the stop check at the
rig's amplitude stops, none when the run fits none), then the ``thresholds`` parameter.

Airspeed: the detector gets, per sample, the airspeed of the latest RunConditions received,
followed along a running ramp at its rate (:func:`store_rig.model.airspeed.ramp_airspeed`; as
``store-rig analyze`` does when it replays a bag); the margin monitor gets it only while the
tunnel is steady (ramp rate 0), so that a step begins when a ramp ends.

Bad input: a block earlier than the last one is ignored with a warning; a gap in
``first_sample`` restarts the cycle tracking after the gap (the detector's envelope history
stays); non-finite samples are reported as "diverged" (the detector's rule) and skipped.
In the sim-time mode the node is a lockstep participant: it joins once its streams and the
conditions have matched publishers (:class:`store_rig.ros.lockstep.ParticipantGate`), and
block b is acknowledged after its reports are published.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from store_rig_msgs.msg import LcoStatus, RunConditions, SensorSamples

from ..model.airspeed import ConditionsAirspeed
from ..model.config import ConfigError
from ..model.sensors import CHANNELS
from ..monitor.flutter_margin import FlutterMarginTracker, IdentSettings, MarginMonitor
from ..monitor.lco.classes import CLASS_CODES, LcoThresholds
from ..monitor.lco.detector import LcoDetector, channel_for_config, excitation_for_config, thresholds_for_config
from ..monitor.pairing import BlockPairer
from ..ros import topics
from ..ros.crosstalk import InputGuard
from ..ros.lockstep import ParticipantGate
from . import common
from .common import Diagnostics, RigNode

if TYPE_CHECKING:
    from ..monitor.flutter_margin import FlutterPrediction
    from ..monitor.lco.classes import CycleReport

PLUNGE = "rvdt_plunge"
PROBE = "gust_probe"


def thresholds_from_text(text: str) -> dict:
    """The ``thresholds`` parameter: a YAML mapping of :class:`store_rig.monitor.lco.LcoThresholds` fields."""
    d = common.yaml_mapping(text, "thresholds")
    try:
        LcoThresholds.from_kw(**d)
    except (TypeError, ValueError) as exc:
        raise ConfigError("thresholds", str(exc)) from None
    return d


def status_message(rep: CycleReport, channel: str, base_ns: int, prediction: FlutterPrediction) -> LcoStatus:
    """LcoStatus for one :class:`store_rig.monitor.lco.CycleReport` (report time = run time, s)."""
    m = LcoStatus()
    m.header.stamp = common.to_time(base_ns + int(round(rep.t * 1e9)))
    m.cycle = int(rep.cycle)
    m.classification = CLASS_CODES[rep.classification]
    m.label = rep.classification
    m.channel = channel
    m.airspeed = float(rep.airspeed)
    m.amplitude_peak = float(rep.amplitude_peak)
    m.amplitude_rms = float(rep.amplitude_rms)
    m.frequencies = [float(f) for f in np.asarray(rep.frequencies).ravel()]
    m.growth_rate = float(rep.growth_rate)
    m.onset_time = float(rep.onset_time)
    pts = np.asarray(rep.poincare, dtype=float).reshape(-1, 2)
    m.poincare_x = [float(v) for v in pts[:, 0]]
    m.poincare_y = [float(v) for v in pts[:, 1]]
    m.flutter_speed_predicted = float(prediction.u_zw)
    m.flutter_speed_stderr = float(prediction.u_zw_std)
    return m


class LcoDetectorNode(RigNode):
    def __init__(self, **kwargs):
        super().__init__("lco_detector", **kwargs)
        d = common.declare
        self.channel = d(self, "channel", channel_for_config(self.cfg),
                         "signal classified (a SensorSamples channel; default: rvdt_plunge in a plunge_only run, "
                         "else rvdt_pitch)", read_only=True, additional=f"one of {', '.join(CHANNELS)}")
        if self.channel not in CHANNELS:
            raise ConfigError("channel", f"unknown channel {self.channel!r} (known: {', '.join(CHANNELS)})")
        th = thresholds_from_text(d(self, "thresholds", "",
                                    "YAML mapping of LcoThresholds fields to change, e.g. '{snr_min: 20}' "
                                    "(over store_rig.monitor.lco.thresholds_for_config of the run; a replay must "
                                    "use the same)", read_only=True))
        self.excitation = d(self, "excitation_channel", PROBE,
                            "measured excitation for the forced-response test ('' for none)", read_only=True,
                            additional=f"one of {', '.join(CHANNELS)} or ''")
        if self.excitation and self.excitation not in CHANNELS:
            raise ConfigError("excitation_channel",
                              f"unknown channel {self.excitation!r} (known: {', '.join(CHANNELS)}, or '' for none)")
        self.margin_on = d(self, "flutter_margin", True, "predict the flutter speed from sub-critical steps",
                           read_only=True)
        settle = d(self, "margin_settle", 30.0, "s skipped after each airspeed change", low=0.0, high=3600.0,
                   read_only=True)
        min_dur = d(self, "margin_min_duration", 120.0, "s of steady data needed for a step", low=10.0,
                    high=36000.0, read_only=True)
        max_dur = d(self, "margin_max_duration", 600.0, "s of a step used at most", low=10.0, high=36000.0,
                    read_only=True)
        f_lo = d(self, "margin_f_low", 0.9, "Hz, lower edge of the band of the two flutter modes", low=0.01,
                 high=100.0, read_only=True)
        f_hi = d(self, "margin_f_high", 3.0, "Hz, upper edge of the band of the two flutter modes", low=0.01,
                 high=100.0, read_only=True)
        if not f_lo < f_hi:
            raise ConfigError("margin_f_low", f"must be below margin_f_high ({f_lo} >= {f_hi})")
        if min_dur > max_dur:
            raise ConfigError("margin_min_duration", f"{min_dur} s exceeds margin_max_duration {max_dur} s")
        base = thresholds_for_config(self.cfg, self.channel)
        base.update(th)
        self.det = LcoDetector(self.dt, channel=self.channel, **base)
        rho = float(self.rig.rp.rho)
        self.monitor = MarginMonitor(self.dt, rho=rho, settle=settle, min_duration=min_dur, max_duration=max_dur,
                                     tracker=FlutterMarginTracker(rho=rho, settings=IdentSettings(f_band=(f_lo, f_hi))))
        self.use_plunge = self.margin_on and self.cfg["sensors"][PLUNGE]["enabled"] and self.channel != PLUNGE
        self.use_probe = excitation_for_config(self.cfg, self.channel, self.excitation) is not None
        self.base_ns = 0 if self.deterministic else None
        self.airspeed = float(self.cfg["run"]["airspeed"])
        self.steady = not self.cfg["run"]["airspeed_schedule"]
        self.tunnel = ConditionsAirspeed(self.airspeed, self.fs)   # per-sample airspeed, ramps followed
        self.k_next = 0
        self.blocks = 0
        inputs = [self.channel] + ([PLUNGE] if self.use_plunge else []) + ([self.excitation] if self.use_probe else [])
        self.pairs = BlockPairer(set(inputs), self.deterministic)
        self.published = 0
        self.last = None
        self.gaps = 0
        self.refused = 0
        self.steps = 0
        self.last_error = ""
        self.pub = self.create_publisher(LcoStatus, topics.LCO_STATUS, topics.RELIABLE)
        streams = [self.create_subscription(SensorSamples, topics.sensor_topic(c),
                                            lambda m, c=c: self._on_samples(c, m), self.stream_qos)
                   for c in inputs]
        cond = self.create_subscription(RunConditions, topics.CONDITIONS, self._on_conditions, common.CONDITIONS_QOS)
        # the master starts only when this node hears its streams and the conditions, so that
        # a ramp's conditions do not arrive after the blocks they govern
        self.lockstep = ParticipantGate(self, streams, [cond])
        self.guard = InputGuard(self, self.run_id)
        self.guard.watch(*streams)
        self._cond_topic = cond.topic_name
        self.diag = Diagnostics(self, self._status, guard=self.guard)
        self.get_logger().info(f"classifying {self.channel}" + (" (flutter margin from "
                               f"{self.channel} + {PLUNGE})" if self.use_plunge else "")
                               + (f", excitation {self.excitation}" if self.use_probe else ""))

    # -- inputs ----------------------------------------------------------------------------
    def _on_conditions(self, msg: RunConditions) -> None:
        self.guard.conditions(self._cond_topic, msg.run_id)
        self.airspeed = float(msg.airspeed)
        self.steady = float(msg.airspeed_rate) == 0.0
        self.tunnel.update(msg.airspeed, common.from_time(msg.header.stamp), msg.airspeed_target,
                           msg.airspeed_rate)

    def _on_samples(self, channel: str, msg: SensorSamples) -> None:
        if self.finished:
            return
        k0 = int(msg.first_sample)
        if self.base_ns is None:
            self.base_ns = common.from_time(msg.header.stamp) - common.sample_ns(k0, self.fs)
        if k0 < self.k_next:
            self.refused += 1
            self.guard.out_of_sequence(topics.sensor_topic(channel), k0, self.k_next)
            return
        for k, blk in self.pairs.add(k0, channel, np.array(msg.samples, dtype=float)):
            self._process(k, blk)

    def _process(self, k0: int, blk: dict) -> None:
        x = blk.get(self.channel)
        if x is None:
            return
        if k0 > self.k_next:
            self.gaps += 1
            self.get_logger().warn(f"gap: samples {self.k_next}..{k0 - 1} missing; cycle tracking restarts")
        e = blk.get(self.excitation) if self.use_probe else None
        try:
            reps = self.det.update(x, k0 * self.dt, self.tunnel.block(k0, x.size, self.base_ns),
                                   e if e is not None and e.size == x.size else None)
        except ValueError as exc:
            self.refused += 1
            self.last_error = str(exc)
            self.get_logger().warn(str(exc))
            return
        if self.margin_on:
            cols = [x] + ([blk[PLUNGE]] if self.use_plunge and PLUNGE in blk and blk[PLUNGE].size == x.size else [])
            if len(cols) == (2 if self.use_plunge else 1):
                u = self.airspeed if self.steady else math.nan
                if self.monitor.update(np.column_stack(cols), u) is not None:
                    self.steps += 1
                    p = self.monitor.prediction
                    self.get_logger().info(f"step at {self.monitor.tracker.steps[-1].airspeed:.3f} m/s identified; "
                                           f"flutter speed (ZW) {p.u_zw:.3f} +- {p.u_zw_std:.3f} m/s, "
                                           f"damping extrapolation {p.u_damping:.3f} m/s")
        for rep in reps:
            self.pub.publish(status_message(rep, self.channel, self.base_ns or 0, self.monitor.prediction))
            self.published += 1
            self.last = rep
        self.k_next = k0 + x.size
        self.blocks = (self.k_next + self.block_size - 1) // self.block_size
        self.lockstep.done(self.blocks)

    def poll(self) -> float | None:
        return None if self.lockstep.ready(self.blocks > 0) else 0.05

    # -- diagnostics -----------------------------------------------------------------------
    def _status(self):
        p = self.monitor.prediction
        values = {"messages": self.published, "blocks": self.blocks, "gaps": self.gaps, "refused_blocks": self.refused,
                  "noise_std": self.det.noise, "background_rms": self.det.background,
                  "margin_steps": len(self.monitor.tracker.steps), "margin_rejected": len(self.monitor.tracker.rejected),
                  "flutter_speed_zw": p.u_zw, "flutter_speed_zw_std": p.u_zw_std,
                  "flutter_speed_damping": p.u_damping, "flutter_speed_damping_std": p.u_damping_std}
        if self.last is not None:
            r = self.last
            values.update(classification=r.classification, reason=r.reason, t=r.t, airspeed=r.airspeed,
                          amplitude_peak=r.amplitude_peak, growth_rate=r.growth_rate, floor=r.floor)
        if self.monitor.tracker.rejected:
            values["margin_last_rejection"] = self.monitor.tracker.rejected[-1][1]
        if self.last is None:
            return Diagnostics.OK, "waiting for cycles", values
        if self.last.classification == "diverged":
            return Diagnostics.ERROR, f"diverged: {self.last.reason}", values
        if self.last.alarm:
            return Diagnostics.WARN, f"{self.last.classification}: {self.last.reason}", values
        if self.gaps or self.refused:
            return Diagnostics.WARN, f"{self.gaps} gaps, {self.refused} blocks refused", values
        return Diagnostics.OK, self.last.classification, values


def main(args: list[str] | None = None) -> int:
    import sys

    sys.exit(common.run_node(LcoDetectorNode, "lco_detector", args))


if __name__ == "__main__":
    main()
