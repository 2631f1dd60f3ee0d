"""``campaign``: the flutter test procedure of seed 003 driving the tunnel airspeed.

Runs :class:`store_rig.monitor.campaign.Campaign` (ROS-free state machine): hold ``u_start``, then
ramp at a constant rate or climb in held steps, and back the airspeed off fast as soon as
``lco/status`` (the ``lco_detector`` node) reports growth, a limit cycle, quasi-periodic or
chaotic motion, or divergence (which includes the model reaching its +-10 deg amplitude
stops).  Commands go out as :class:`store_rig_msgs.msg.AirspeedCommand` on
``store_plant/airspeed_command`` (reliable); every transition is logged, put on
``/diagnostics`` (so the recorder keeps it) and, with ``summary_file``, written as JSON when
the campaign ends (state, alarm, events, last flutter-speed prediction).

Parameters: ``run_config`` / ``overrides`` (the run; its theta0, DOF mode and aerodynamic
model must be those of the campaign, else the node refuses to start, exit code 2),
``settings`` (YAML mapping of :class:`store_rig.monitor.campaign.CampaignSettings` fields),
``summary_file``.  Time is the node clock (``use_sim_time`` follows ``/clock``); a timer at
``tick`` s advances the state machine.  The campaign starts once the plant's command
subscription is matched (a reliable, volatile command sent earlier would be lost).  The
airspeed it acts on is the tunnel's at the node's time: the latest
``store_plant/conditions`` followed along a running ramp at its rate
(:class:`store_rig.model.airspeed.ConditionsAirspeed`, as the lco_detector), so ``u_alarm`` is the
airspeed reached when the alarm came, not the speed at which the ramp began.

Determinism: the node is not a lockstep participant; in the sim-time mode a command takes
effect at the plant's next block after it arrives, so the sample at which the airspeed
changes can differ by a few blocks between runs.  :func:`store_rig.monitor.campaign.run_offline`
is the deterministic reference of the same logic.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict
from typing import Iterable

import numpy as np
import yaml
from store_rig_msgs.msg import AirspeedCommand, LcoStatus, RunConditions

from ..model.airspeed import ConditionsAirspeed
from ..model.config import ConfigError
from ..monitor.campaign import Campaign, CampaignSettings
from ..monitor.flutter_margin import FlutterPrediction
from ..monitor.lco.classes import CLASSES, CycleReport
from ..ros import topics
from ..ros.crosstalk import InputGuard
from ..util import yamlio
from . import common
from .common import Diagnostics, RigNode


def report_from_status(msg: LcoStatus) -> CycleReport:
    """The fields of a CycleReport that an LcoStatus carries (the rest NaN)."""
    cls = msg.label if msg.label in CLASSES else (CLASSES[msg.classification]
                                                  if msg.classification < len(CLASSES) else "unknown")
    t = common.from_time(msg.header.stamp) * 1e-9
    pts = np.column_stack([np.asarray(msg.poincare_x, dtype=float), np.asarray(msg.poincare_y, dtype=float)])
    return CycleReport(t=t, classification=cls, amplitude_peak=float(msg.amplitude_peak),
                       amplitude_rms=float(msg.amplitude_rms), frequencies=np.asarray(msg.frequencies, dtype=float),
                       growth_rate=float(msg.growth_rate), onset_time=float(msg.onset_time), poincare=pts,
                       airspeed=float(msg.airspeed), reason=f"{cls} (from {topics.LCO_STATUS})")


def _finite(v: object) -> object:
    """JSON-safe copy: NaN/inf become null."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def settings_from_text(text: str) -> CampaignSettings:
    if not text or not text.strip():
        return CampaignSettings.from_dict({})
    try:
        d = yamlio.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError("settings", f"not valid YAML: {exc}") from None
    if d is not None and not isinstance(d, dict):
        raise ConfigError("settings", f"must be a mapping, got {d!r}")
    return CampaignSettings.from_dict(d)


class CampaignNode(RigNode):
    _logged: int                     # events logged so far (set once the first are)

    def __init__(self, **kwargs):
        super().__init__("campaign", **kwargs)
        text = common.declare(self, "settings", "", "YAML mapping of CampaignSettings fields, e.g. "
                              "'{mode: ramp, u_start: 22.0, u_max: 30.0, rate: 0.02}'", read_only=True)
        self.summary_file = common.declare(self, "summary_file", "", "JSON summary written when the campaign ends",
                                           read_only=True)
        tick = common.declare(self, "tick", 0.1, "s between state-machine updates", low=0.001, high=10.0,
                              read_only=True)
        self.settings = settings_from_text(text)
        self.camp = Campaign(self.settings)
        rp = self.rig.rp
        self.camp.check_conditions(rp.theta0, rp.dof_mode, rp.aero_model)
        stops = self.cfg["rig"]["extra_physics"]["amplitude_stops_deg"]
        if stops <= 0:
            self.get_logger().warn("the run has no amplitude stops (rig.extra_physics.amplitude_stops_deg = 0): "
                                   "nothing limits the model's motion")
        self.tunnel = ConditionsAirspeed(float(self.cfg["run"]["airspeed"]), self.fs)
        self.reports: list[CycleReport] = []
        self.prediction = FlutterPrediction()
        self.started = False
        self._waiting = False
        self.t0 = None
        self.commands = 0
        self.pub = self.create_publisher(AirspeedCommand, topics.AIRSPEED_COMMAND, topics.RELIABLE)
        self.create_subscription(LcoStatus, topics.LCO_STATUS, self._on_status, topics.RELIABLE)
        cond = self.create_subscription(RunConditions, topics.CONDITIONS, self._on_conditions, common.CONDITIONS_QOS)
        self.guard = InputGuard(self, self.run_id)      # another run's conditions would steer its commands
        self._cond_topic = cond.topic_name
        self.timer = self.create_timer(tick, self._tick)
        self.diag = Diagnostics(self, self._status, guard=self.guard)
        s = self.settings
        self.get_logger().info(f"campaign {s.mode}: theta0 = {s.theta0_deg:g} deg, {s.dof_mode}, from {s.u_start:g} "
                               f"to at most {s.u_max:g} m/s; back-off to {s.backoff_to:g} m/s on "
                               f"{', '.join(s.alarm_classes)}")

    def _on_conditions(self, msg: RunConditions) -> None:
        self.guard.conditions(self._cond_topic, msg.run_id)
        self.tunnel.update(msg.airspeed, common.from_time(msg.header.stamp), msg.airspeed_target,
                           msg.airspeed_rate)

    @property
    def airspeed(self) -> float:
        """The tunnel airspeed (m/s) now: the latest RunConditions, followed along a running ramp."""
        k = round(self.get_clock().now().nanoseconds * self.fs / 1e9)
        return float(np.ravel(self.tunnel.block(k, 1, 0))[-1])

    def _plant_listens(self) -> bool:
        """The plant's command subscription is matched (a command sent before would be lost)."""
        subs = self.get_subscriptions_info_by_topic(self.pub.topic_name)
        return (any(i.node_name == "store_plant" for i in subs)
                and self.pub.get_subscription_count() >= len(subs))

    def _on_status(self, msg: LcoStatus) -> None:
        self.reports.append(report_from_status(msg))
        if math.isfinite(msg.flutter_speed_predicted):
            self.prediction = FlutterPrediction(u_zw=float(msg.flutter_speed_predicted),
                                                u_zw_std=float(msg.flutter_speed_stderr))

    def _now(self) -> float:
        ns = self.get_clock().now().nanoseconds
        if self.t0 is None:
            self.t0 = 0 if self.deterministic else ns
        return (ns - self.t0) * 1e-9

    def _send(self, cmds: Iterable[tuple[float, float]]) -> None:
        for target, rate in cmds:
            m = AirspeedCommand()
            m.header.stamp = self.get_clock().now().to_msg()
            m.target = float(target)
            m.rate = float(rate)
            self.pub.publish(m)
            self.commands += 1
        for e in self.camp.events[self._logged:] if hasattr(self, "_logged") else self.camp.events:
            self.get_logger().info(f"t = {e.t:.2f} s: {e.state} (u = {e.airspeed:.3f} m/s): {e.why}")
        self._logged = len(self.camp.events)

    def _tick(self) -> None:
        if self.finished:
            return
        if self.deterministic and self.get_clock().now().nanoseconds == 0 and not self.reports:
            return      # sim time has not started yet
        if not self.started and not self._plant_listens():
            if not self._waiting:
                self._waiting = True
                self.get_logger().info(f"waiting for store_plant to subscribe to {self.pub.topic_name}")
            return
        t = self._now()
        if not self.started:
            self.started = True
            self._send(self.camp.start(t, self.airspeed))
            return
        reps, self.reports = self.reports, []
        self._send(self.camp.update(t, self.airspeed, reps, self.prediction))
        if self.camp.done:
            self._write_summary()
            self.finished = True

    def _write_summary(self) -> None:
        if not self.summary_file:
            return
        doc = self.camp.summary()
        doc["settings"] = asdict(self.settings)
        with open(self.summary_file, "w", encoding="utf-8") as fh:
            json.dump(_finite(doc), fh, indent=1, default=str)

    def _status(self):
        e = self.camp.events[-1] if self.camp.events else None
        values = {"state": self.camp.state, "commands": self.commands, "airspeed": self.airspeed,
                  "u_alarm": self.camp.u_alarm, "flutter_speed_predicted": self.prediction.u_zw}
        if e is not None:
            values.update(event_t=e.t, event=e.why)
        if self.camp.alarm is not None:
            return Diagnostics.WARN, f"backed off: {self.camp.alarm.classification}", values
        return Diagnostics.OK, self.camp.state, values

    def destroy_node(self) -> None:
        if not self.camp.done:
            self._write_summary()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    import sys

    sys.exit(common.run_node(CampaignNode, "campaign", args))


if __name__ == "__main__":
    main()
