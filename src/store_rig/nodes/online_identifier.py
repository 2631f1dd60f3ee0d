"""``online_identifier``: unsteady aerodynamic coefficients per gust cycle, live.

Subscribes the sensor streams ``sensors/<channel>`` (:class:`store_rig_msgs.msg.SensorSamples`;
RVDT, accelerometer and gust probe of the free DOF) and the run conditions
``store_plant/conditions``; never the plant's state.  All computation is
:class:`store_rig.ident.OnlineIdentifier`, the object ``store-rig analyze`` runs offline.

Per completed gust cycle it publishes one :class:`store_rig_msgs.msg.AeroCoefficients` per
estimator on ``identification/lift`` (plunge-only runs) or ``identification/moment``
(pitch-only runs), reliable: method ``lsp_seed000`` (seed 000 Eqs. 11-18, averaged over the
last 4 / 6 cycles) and ``output_error`` (Eqs. 7-9 integrated, fitted over the same window).
A cycle without sufficient excitation or with missing data gives ``valid = false``, the reason
and no values.  ``/diagnostics`` carries the cycle counts, the latest coefficients, the
data events and the C(k) points of a gust sweep.

In the sim-time mode the node is a lockstep participant: it joins once its streams and the
conditions have matched publishers, and block b is acknowledged after its
samples have been processed and the resulting messages published.  Conditions are applied at
the sample their stamp names (stamp - stamp of sample 0, times the sample rate).
"""
from __future__ import annotations

import array
import math
from typing import TYPE_CHECKING

import numpy as np
from store_rig_msgs.msg import AeroCoefficients, RunConditions, SensorSamples

from ..ident import IdentOptions, OnlineIdentifier
from ..ident.excitation import ExcitationLimits
from ..ident.force_coefficients import CHANNELS
from ..ros import topics
from ..ros.crosstalk import InputGuard
from ..ros.lockstep import ParticipantGate
from . import common
from .common import Diagnostics, RigNode

if TYPE_CHECKING:
    import numpy.typing as npt
    from rclpy.node import Node

    from ..ident.streaming import CycleReport, MethodResult

DOF_NAMES = {RunConditions.PLUNGE_ONLY: "plunge_only", RunConditions.PITCH_ONLY: "pitch_only",
             RunConditions.COUPLED: "coupled"}
TOPIC_FOR = {"L": topics.IDENT_LIFT, "M": topics.IDENT_MOMENT}


def options_from_node(node: Node) -> IdentOptions:
    """Declare the identification parameters (with descriptors; read-only, the identifier is
    built from them at start) and build the options."""
    def d(*args, **kw):
        return common.declare(*args, read_only=True, **kw)

    lim = ExcitationLimits()
    base = IdentOptions()
    limits = ExcitationLimits(
        min_gust_deg=d(node, "min_gust_deg", lim.min_gust_deg, "smallest gust-angle amplitude, deg",
                       low=0.0, high=10.0),
        resonance_tolerance=d(node, "resonance_tolerance", lim.resonance_tolerance,
                              "largest |f_gust / f_n - 1| for identification", low=0.0, high=10.0),
        snr_min=d(node, "snr_min", lim.snr_min, "smallest C_z signal-to-noise ratio", low=0.0, high=1000.0),
        cond_max_lsp=d(node, "cond_max_lsp", lim.cond_max_lsp, "largest condition number of the LSP regressors",
                       low=1.0, high=1e12),
        cond_max_oe=d(node, "cond_max_oe", lim.cond_max_oe, "largest condition number of the output-error Jacobian",
                      low=1.0, high=1e12),
        no_cycle_timeout=d(node, "no_cycle_timeout", lim.no_cycle_timeout,
                           "s without a gust cycle before a 'no excitation' report", low=0.1, high=600.0),
    )
    return IdentOptions(
        cycles_lift=d(node, "cycles_lift", base.cycles_lift, "gust cycles averaged for the lift (seed: 4)",
                      low=1, high=1000, integer=True),
        cycles_moment=d(node, "cycles_moment", base.cycles_moment, "gust cycles averaged for the moment (seed: 6)",
                        low=1, high=1000, integer=True),
        lowpass_ratio=d(node, "lowpass_ratio", base.lowpass_ratio,
                        "identification low-pass cut-off / natural frequency of the free DOF", low=1.0, high=50.0),
        frequency_response=d(node, "frequency_response", base.frequency_response,
                             "C(k) from runs of cycles at one gust frequency (seed 001)"),
        limits=limits,
    )


class OnlineIdentifierNode(RigNode):
    def __init__(self, **kwargs):
        super().__init__("online_identifier", **kwargs)
        choice = common.declare(self, "coefficient", "auto",
                                "L, M or auto (lift for plunge_only, moment for pitch_only runs)",
                                read_only=True, additional="one of auto, L, M")
        if choice not in ("auto", "L", "M"):
            from ..model.config import ConfigError

            raise ConfigError("coefficient", f"must be auto, L or M, got {choice!r}")
        self.opts = options_from_node(self)
        self.ident = OnlineIdentifier(self.cfg, None if choice == "auto" else choice, self.opts)
        self.coefficient = self.ident.coefficient
        self.base_ns = 0 if self.deterministic else None
        self._pending_conditions: list[RunConditions] = []
        self.blocks_in: dict[str, int] = {}
        self.published = 0
        self.valid_counts = {m: 0 for m in ("lsp_seed000", "output_error")}
        self.last: dict = {}
        self.last_reason = ""
        self.reports = 0
        # idle (coupled DOF) it still follows the probe stream to acknowledge blocks
        self.channels = CHANNELS[self.coefficient] if self.coefficient else ("gust_probe",)
        streams = []
        for ch in self.channels:
            streams.append(self.create_subscription(SensorSamples, topics.sensor_topic(ch),
                                                    lambda m, c=ch: self._on_samples(c, m), self.stream_qos))
            self.blocks_in[ch] = 0
        cond = self.create_subscription(RunConditions, topics.CONDITIONS, self._on_conditions, common.CONDITIONS_QOS)
        self.lockstep = ParticipantGate(self, streams, [cond])   # ready once it hears its inputs
        self.guard = InputGuard(self, self.run_id)
        self.guard.watch(*streams)
        self._cond_topic = cond.topic_name
        self.pub = (self.create_publisher(AeroCoefficients, TOPIC_FOR[self.coefficient], topics.RELIABLE)
                    if self.coefficient else None)
        self.diag = Diagnostics(self, self._status, guard=self.guard)
        what = {"L": "lift (plunge only)", "M": "moment (pitch only)", None: "nothing (coupled DOF mode)"}
        self.get_logger().info(f"identifying {what[self.coefficient]}, channels {', '.join(self.channels) or '-'}")

    def poll(self) -> float | None:
        return None if self.lockstep.ready(any(self.blocks_in.values())) else 0.05

    # -- inputs ----------------------------------------------------------------------------
    def _on_conditions(self, msg: RunConditions) -> None:
        self.guard.conditions(self._cond_topic, msg.run_id)
        if self.base_ns is None:
            self._pending_conditions.append(msg)
            return
        self._apply_conditions(msg)

    def _apply_conditions(self, msg: RunConditions) -> None:
        k = int(round((common.from_time(msg.header.stamp) - self.base_ns) * self.fs / 1e9))
        self.ident.set_conditions(k, msg.airspeed, msg.theta0, msg.air_density,
                                  DOF_NAMES.get(msg.dof_mode, "coupled"), msg.airspeed_rate)

    def _on_samples(self, channel: str, msg: SensorSamples) -> None:
        if self.finished:
            return
        k0 = int(msg.first_sample)
        if self.base_ns is None:
            self.base_ns = common.from_time(msg.header.stamp) - common.sample_ns(k0, self.fs)
            for m in self._pending_conditions:
                self._apply_conditions(m)
            self._pending_conditions.clear()
        reports = self.ident.feed(channel, k0, np.asarray(msg.samples, dtype=float), msg.noise_std,
                                  msg.quantization_step)
        for rep in reports:
            self._publish(rep)
        self.blocks_in[channel] = max(self.blocks_in[channel], (k0 + len(msg.samples) + self.block_size - 1)
                                      // self.block_size)
        self.lockstep.done(min(self.blocks_in.values()))

    # -- outputs ---------------------------------------------------------------------------
    def _publish(self, rep: CycleReport) -> None:
        self.reports += 1
        if rep.reason:
            self.last_reason = rep.reason
        for name, res in rep.methods.items():
            self.pub.publish(report_message(rep, res, self.base_ns or 0, self.fs))
            self.published += 1
            if res.valid:
                self.valid_counts[name] += 1
                self.last[name] = dict(zip(res.names, res.values))
            elif res.reason:
                self.last_reason = res.reason

    def _status(self):
        values = {"reports": self.reports, "messages": self.published, "coefficient": self.coefficient or "-",
                  "data_events": len(self.ident.events), "ck_points": len(self.ident.ck_points)}
        for m, n in self.valid_counts.items():
            values[f"{m}_valid_cycles"] = n
            for k, v in self.last.get(m, {}).items():
                values[f"{m}_{k}"] = float(v)
        if self.ident.ck_points:
            p = self.ident.ck_points[-1]
            values.update(ck_last_k=p.k, ck_last_gain=p.gain, ck_last_phase_deg=math.degrees(p.phase))
        if self.coefficient is None:
            return Diagnostics.OK, "idle: coupled DOF mode, nothing to identify", values
        if self.last_reason:
            values["last_reason"] = self.last_reason
        if self.reports == 0:
            return Diagnostics.OK, "waiting for gust cycles", values
        if self.last_reason and not any(self.valid_counts.values()):
            return Diagnostics.WARN, self.last_reason, values
        return Diagnostics.OK, "identifying", values

    def destroy_node(self) -> None:
        try:
            for rep in self.ident.finalize():
                self._publish(rep)
            for s in self.ident.summaries:
                for m, v in s.methods.items():
                    vals = ", ".join(f"{n} = {x:.4g} +- {e:.2g}" for n, x, e in zip(v["names"], v["values"], v["stderr"]))
                    self.get_logger().info(f"run summary C_{s.coefficient} {m} ({v['cycles']} cycles): {vals}")
        except Exception as exc:       # shutting down: report, do not mask the exit
            self.get_logger().error(f"finalising the identification failed: {exc}")
        super().destroy_node()


def _f64(a: npt.ArrayLike) -> array.array:
    """float64 sequence field from an array (one copy)."""
    return array.array("d", np.ascontiguousarray(a, dtype=np.float64).tobytes())


def report_message(rep: CycleReport, res: MethodResult, base_ns: int, fs: float) -> AeroCoefficients:
    """AeroCoefficients for one estimator's result of one cycle report."""
    m = AeroCoefficients()
    m.header.stamp = common.to_time(base_ns + common.sample_ns(rep.k1, fs))
    m.cycle = int(rep.index)
    m.coefficient = rep.coefficient
    m.method = res.method
    m.valid = bool(res.valid)
    m.reason = res.reason
    m.cycles = int(res.cycles)
    m.airspeed = float(rep.airspeed)
    m.theta0 = float(rep.theta0)
    m.frequency = float(rep.frequency)
    m.names = [str(n) for n in res.names]
    if res.valid:
        m.values = _f64(res.values)
        m.stderr = _f64(res.stderr)
        m.scatter = _f64(res.scatter)
        m.loop_alpha = _f64(res.loop_alpha)
        m.loop_measured = _f64(res.loop_measured)
        m.loop_simulated = _f64(res.loop_simulated)
    m.condition_number = float(res.condition_number)
    m.snr = float(rep.snr)
    return m


def main(args: list[str] | None = None) -> int:
    import sys

    sys.exit(common.run_node(OnlineIdentifierNode, "online_identifier", args))


if __name__ == "__main__":
    main()
