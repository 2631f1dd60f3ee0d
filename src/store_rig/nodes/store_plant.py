"""``store_plant``: the store model integrated at the sample rate (seed 000 Eqs. 1-2, 7-10).

For each gust block b from ``gust_generator/gust`` (in the node's namespace) it advances
:class:`store_rig.model.plant.Plant` over the block's samples (RK4, ``plant.substeps`` steps per
sample, alpha_G and alpha_G' interpolated by cubic Hermite) with the tunnel airspeed of its
:class:`store_rig.model.airspeed.AirspeedSchedule` (the run's ``airspeed_schedule`` plus
:class:`store_rig_msgs.msg.AirspeedCommand` on ``~/airspeed_command``, applied from
the next block), and publishes the true state as :class:`store_rig_msgs.msg.PlantState`
block b (same samples, same stamp) on ``~/state``.  The static equilibrium
(h_bar, phi_bar) at the block's final airspeed is included.

:class:`store_rig_msgs.msg.RunConditions` is published latched at start and whenever the
airspeed set-point, its target or ramp rate changes (on ``~/conditions``), with the run id
(parameter ``run_id``; made here when not given).  A gust block that does not continue the
stream, or a second gust publisher, is another run's data: ERROR on /diagnostics
(:class:`store_rig.ros.crosstalk.InputGuard`), the block ignored.  In the sim-time mode a missing block
is an error (the node exits with code 1); in the real-time mode (best-effort stream) the
last input sample is held over the gap and the gap is counted on /diagnostics.

Set-points during the run: the parameters ``airspeed_target`` (m/s, the run's airspeed at
the start) and ``airspeed_rate`` (m/s^2, 0 = step); a change is published as an
AirspeedCommand, applied on receipt like any other (so the bag records it and the gust
generator's u_y follows), and a command received is mirrored into them.  The run's settings
(``run.*``, ...) are read-only parameters (:mod:`store_rig.nodes.common`).

A configuration the model cannot run (negative mass, zero stiffness, unknown key, an RK4
step too large for stability) is refused at start with the offending key and exit code 2.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from store_rig_msgs.msg import AirspeedCommand, GustState, PlantState, RunConditions

from ..model.airspeed import MAX_AIRSPEED
from ..model.pipeline import rows_to_dict
from ..model.plant import X_H, X_PHI, static_equilibrium
from ..ros import topics
from ..ros.crosstalk import InputGuard
from ..ros.lockstep import ParticipantGate
from ..ros.names import new_run_id
from . import common
from .common import Diagnostics, RigNode, StreamPublisher

if TYPE_CHECKING:
    from rclpy.parameter import Parameter

TARGET, RATE = "airspeed_target", "airspeed_rate"

DOF_CODES = {"plunge_only": RunConditions.PLUNGE_ONLY, "pitch_only": RunConditions.PITCH_ONLY,
             "coupled": RunConditions.COUPLED}


class StorePlantNode(RigNode):
    EVENTS_EXECUTOR_OK = True

    def __init__(self, **kwargs):
        super().__init__("store_plant", **kwargs)
        self.plant = self.rig.plant
        self.air = self.rig.airspeed
        self.rp = self.rig.rp
        self.k = 0
        self.blocks = 0
        self.gaps = 0
        self.lost_samples = 0
        self._eq_cache: dict[float, tuple[float, float]] = {}
        self._cond_key = None
        self._last_input = None      # (alpha_g, alpha_g_dot) of the last sample, for gap hold
        self.run_id = self.run_id or new_run_id(self.cfg["run"]["name"])
        self.state_pub = StreamPublisher(self, PlantState, topics.private(topics.PLANT_STATE), self.stream_qos)
        self.cond_pub = self.create_publisher(RunConditions, topics.private(topics.CONDITIONS), topics.LATCHED)
        self.gust_sub = self.create_subscription(GustState, topics.GUST, self._on_gust, self.reader_qos, raw=True)
        self.command_pub = self.create_publisher(AirspeedCommand, topics.private(topics.AIRSPEED_COMMAND),
                                                 topics.RELIABLE)
        self.create_subscription(AirspeedCommand, topics.private(topics.AIRSPEED_COMMAND), self._on_airspeed,
                                 topics.RELIABLE)
        self._declare_setpoints()
        self.guard = InputGuard(self, self.run_id)
        self.guard.watch(self.gust_sub)
        start = common.to_time(0) if self.deterministic else self.get_clock().now().to_msg()
        self._publish_conditions(start, np.array([self.air.u]))
        self.lockstep = ParticipantGate(self, [self.gust_sub])   # ready once it hears the gust
        self.diag = Diagnostics(self, self._status, guard=self.guard)
        self.get_logger().info(
            f"{self.cfg['run']['name']} (run {self.run_id}): {self.rp.dof_mode}, {self.rp.aero_model} aerodynamics, "
            f"u = {self.air.u:g} m/s, theta0 = {math.degrees(self.rp.theta0):g} deg")

    # -- set-points ---------------------------------------------------------------------
    def _declare_setpoints(self) -> None:
        u0 = float(self.cfg["run"]["airspeed"])
        target = common.declare(self, TARGET, u0, "tunnel airspeed set-point, m/s (changes it during the run)",
                                low=0.0, high=MAX_AIRSPEED,
                                additional="at the start it must be run.airspeed (set that to start elsewhere)")
        if target != u0:
            from ..model.config import ConfigError

            raise ConfigError(TARGET, f"{target:g} m/s at the start differs from run.airspeed = {u0:g} m/s: the run "
                                      "starts at run.airspeed (set that), airspeed_target changes it during the run")
        common.declare(self, RATE, 0.0, "ramp rate towards airspeed_target, m/s^2 (0: step)", low=0.0, high=100.0)
        self._mirroring = False
        self.add_post_set_parameters_callback(self._setpoints_set)

    def _setpoints_set(self, params: list[Parameter]) -> None:
        """airspeed_target / airspeed_rate changed: send them as an AirspeedCommand."""
        if self._mirroring or not any(p.name in (TARGET, RATE) for p in params):
            return
        target, rate = (p.value for p in self.get_parameters([TARGET, RATE]))
        self.command_pub.publish(AirspeedCommand(target=float(target), rate=float(rate)))
        self.get_logger().info(f"airspeed set-point parameters: {target:g} m/s at {rate:g} m/s^2, sent on "
                               f"{self.command_pub.topic_name}")

    # -- inputs -------------------------------------------------------------------------
    def _on_airspeed(self, msg: AirspeedCommand) -> None:
        try:
            self.air.command(msg.target, msg.rate)
        except ValueError as exc:
            self.get_logger().error(f"airspeed command refused: {exc}")
            return
        self.get_logger().info(f"airspeed command: target {msg.target:g} m/s at {msg.rate:g} m/s^2")
        from rclpy.parameter import Parameter

        self._mirroring = True      # the parameters show the set-point in force
        try:
            self.set_parameters([Parameter(TARGET, value=float(msg.target)),
                                 Parameter(RATE, value=max(float(msg.rate), 0.0))])
        finally:
            self._mirroring = False

    def _on_gust(self, data: bytes) -> None:
        if self.finished:
            return
        msg = common.deserialize(GustState, data)
        k0 = int(msg["first_sample"])
        if k0 < self.k:
            self.guard.out_of_sequence(self.gust_sub.topic_name, k0, self.k)
            return
        if k0 > self.k:
            if self.deterministic:
                self.fail(f"lost gust samples {self.k}..{k0 - 1} in lockstep mode")
                return
            self._fill_gap(k0 - self.k, msg)
        self._step({"alpha_g": msg["alpha_g"], "alpha_g_dot": msg["alpha_g_dot"]}, msg["header"][0], k0)

    def _fill_gap(self, n: int, msg: dict) -> None:
        """Real time only: hold the last gust sample over ``n`` lost samples."""
        ag, agd = self._last_input if self._last_input else (0.0, 0.0)
        self.gaps += 1
        self.lost_samples += n
        stamp_ns = msg["header"][0] - common.sample_ns(int(msg["first_sample"]), self.fs) \
            + common.sample_ns(self.k, self.fs)
        self._step({"alpha_g": np.full(n, ag), "alpha_g_dot": np.zeros(n)}, stamp_ns, self.k)

    # -- integration --------------------------------------------------------------------
    def _step(self, g: dict, stamp_ns: int, k0: int) -> None:
        n = g["alpha_g"].size
        u = self.air.block(n)
        rows = self.plant.step_block(g["alpha_g"], g["alpha_g_dot"], u)
        st = rows_to_dict(rows, g["alpha_g"])
        h_bar, phi_bar = self._equilibrium(float(u[-1]))
        # the change first, then the block it governs: receivers of the sensor blocks made
        # from this state (one hop further) then mostly hold the new conditions already
        self._publish_conditions(common.to_time(stamp_ns), u)
        self.state_pub.publish(common.state_cdr(st, k0, self.dt, stamp_ns, self.rp.theta0, h_bar, phi_bar))
        self._last_input = (float(g["alpha_g"][-1]), float(g["alpha_g_dot"][-1]))
        self.k = k0 + n
        self.blocks += 1
        self.lockstep.done(self.blocks)

    def _equilibrium(self, u: float) -> tuple[float, float]:
        eq = self._eq_cache.get(u)
        if eq is None:
            x = static_equilibrium(self.rp, u)
            eq = (float(x[X_H]), float(x[X_PHI]))
            if len(self._eq_cache) > 64:
                self._eq_cache.clear()
            self._eq_cache[u] = eq
        return eq

    def _publish_conditions(self, stamp: int, u: np.ndarray) -> None:
        """RunConditions when they change: steady, the airspeed now held; in a ramp, the
        airspeed at the stamped (first) sample of the block, from which receivers follow the
        ramp at its rate (:func:`store_rig.model.airspeed.ramp_airspeed`)."""
        steady = self.air.steady
        key = (float(u[-1]) if steady else None, self.air.target, 0.0 if steady else self.air.rate)
        if key == self._cond_key:
            return
        self._cond_key = key
        self.cond_pub.publish(common.serialize(RunConditions, {
            "header": common.from_time(stamp), "airspeed": float(u[-1] if steady else u[0]), "airspeed_target": float(self.air.target),
            "airspeed_rate": 0.0 if steady else float(self.air.rate), "theta0": float(self.rp.theta0),
            "air_density": float(self.rp.rho), "dof_mode": DOF_CODES[self.rp.dof_mode],
            "aero_model": self.rp.aero_model, "configuration": self.cfg["run"]["name"], "run_id": self.run_id}))

    def poll(self) -> float | None:
        ready = self.lockstep.ready(self.blocks > 0)
        return None if self.state_pub.flush() and ready else 0.05

    def _status(self):
        values = {"blocks": self.blocks, "sample": self.k, "airspeed_m_s": self.air.u,
                  "gaps": self.gaps, "lost_samples": self.lost_samples}
        if self.gaps:
            return Diagnostics.WARN, f"{self.lost_samples} input samples lost and held", values
        return Diagnostics.OK, "integrating" if self.blocks else "waiting for gust", values


def main(args: list[str] | None = None) -> int:
    import sys

    sys.exit(common.run_node(StorePlantNode, "store_plant", args))


if __name__ == "__main__":
    main()
