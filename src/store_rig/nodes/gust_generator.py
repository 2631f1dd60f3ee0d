"""``gust_generator``: the vane-driven lateral gust, and the time master of the suite.

Publishes :class:`store_rig_msgs.msg.GustState` blocks on ``~/gust`` (``<ns>/gust_generator/gust``) from
:class:`store_rig.model.gust.GustGenerator` (alpha_G of seed 000 Sec. II / III.D, rad; the
lateral velocity u_y = alpha_G u of Eq. 5 with u the tunnel airspeed of the run's schedule
and of the airspeed commands this node also hears).

Time modes (``run.mode``):

``sim_time``
    Lockstep, as fast as the participants allow: block b (and before it ``/clock`` at the
    time of its first sample) goes out only while ``b < min(acks) + lockstep_window``
    (:class:`store_rig.ros.lockstep.LockstepMaster`).  Block stamps are k / f_s from 0, so
    the same configuration and seed give the same messages, byte for byte.  When every block
    is out and acknowledged the node exits (code 0).
``real_time``
    Paced to the wall clock: block b is published once the time of its last sample has
    passed (deadline t_start + (k0 + n - 1) / f_s on the monotonic clock; the wait is a
    deadline sleep, and after a stall the late blocks go out at once, so no sample is
    skipped).  Stamps are t_start (ROS time) + k / f_s.  ``lateness`` = publish time minus
    deadline is reported on /diagnostics and, with ``timing_log``, written per block.

Set-points change at run time through the parameters ``gust.frequency`` (Hz),
``gust.amplitude_deg`` (deg) and ``gust.enabled``, or a :class:`store_rig_msgs.msg.GustCommand`
on ``~/command`` (amplitude in rad, NaN = unchanged).  A parameter change is
published as that command and applied when the node receives it, as any other, so a bag
records every change on the command topic; a command received is mirrored into the
parameters.  A change takes effect at the next block computed (sim time: the next block;
real time, where a block is computed ahead of its deadline: the one after).  The run's other
settings (``run.*``, ``gust.*``, ...) are read-only parameters (:mod:`store_rig.nodes.common`).
"""
from __future__ import annotations

import math
import os
import time
from typing import TYPE_CHECKING

from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock
from store_rig_msgs.msg import AirspeedCommand, GustCommand, GustState, LockstepAck

from ..model.airspeed import AirspeedSchedule
from ..model.gust import MAX_FREQUENCY
from ..ros import topics
from ..ros.lockstep import LockstepMaster
from . import common
from .common import Diagnostics, RigNode, StreamPublisher

if TYPE_CHECKING:
    import numpy as np
    from rclpy.parameter import Parameter

#: the first block waits this long (steady clock) after every participant and reader is
#: there, so that late endpoint discovery cannot swallow it
SETTLE_S = 0.3
#: the run parameters that are set-points of this node (writable during the run)
FREQUENCY, AMPLITUDE, ENABLED = "gust.frequency", "gust.amplitude_deg", "gust.enabled"


class GustGeneratorNode(RigNode):
    EVENTS_EXECUTOR_OK = True
    SETPOINTS = (FREQUENCY, AMPLITUDE, ENABLED)

    def __init__(self, **kwargs):
        super().__init__("gust_generator", **kwargs)
        g = self.cfg["gust"]
        self.gen = self.rig.gust
        self.air = AirspeedSchedule(self.cfg["run"]["airspeed"], self.dt, self.cfg["run"]["airspeed_schedule"])
        self.max_frequency = max(MAX_FREQUENCY, float(g["frequency"]))
        self.participants = common.declare_string_array(
            self, "lockstep_participants", ["store_plant", "sensor_emulator"],
            "nodes that acknowledge blocks in sim_time mode: names in this node's namespace, or fully qualified")
        self.participants = [p for p in self.participants if p]
        self.window = common.declare(self, "lockstep_window", 8, "blocks ahead of the slowest participant",
                                     low=1, high=topics.LOCKSTEP_DEPTH // 2, integer=True, read_only=True)
        self.timing_log = common.declare(self, "timing_log", "",
                                         "real_time: CSV file of per-block deadline and publish time", read_only=True)
        self.rt_priority = common.declare(
            self, "realtime_priority", 0, "real_time: SCHED_FIFO priority of the pacing thread (1-99) if the "
            "system allows it (root or an rtprio limit); 0 = normal scheduling", low=0, high=99, integer=True,
            read_only=True)
        self.exit_on_complete = common.declare(self, "exit_on_complete", True,
                                               "exit when the run's duration has been published", read_only=True)
        self._mirroring = False
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._parameters_set)

        self.pub = StreamPublisher(self, GustState, topics.private(topics.GUST), self.stream_qos)
        # /clock offered like the streams (transient local in lockstep; volatile readers match)
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, self.stream_qos) if self.deterministic else None
        self.command_pub = self.create_publisher(GustCommand, topics.private(topics.GUST_COMMAND), topics.RELIABLE)
        self.create_subscription(GustCommand, topics.private(topics.GUST_COMMAND), self._on_command, topics.RELIABLE)
        self.create_subscription(AirspeedCommand, topics.AIRSPEED_COMMAND, self._on_airspeed, topics.RELIABLE)
        self.master = LockstepMaster(self, self.participants, self.window)
        # every acknowledgement, not only the latest of all participants (see common.ACK_QOS)
        self.create_subscription(LockstepAck, topics.LOCKSTEP_ACK, self.master._on_ack, common.ACK_QOS)
        self.diag = Diagnostics(self, self._status)

        self.block = 0          # next block to publish
        self.k = 0              # its first sample
        self._made_k = 0        # first sample of the next block to compute
        self._next = None       # real time: the next block, computed ahead of its deadline
        self.started = False
        self._ready_since = None
        self._last_wait_log = time.monotonic()
        self.t0 = None          # perf_counter at sample 0 (real time)
        self.base_ns = 0        # stamp of sample 0
        self.lateness: list[float] = []
        self.timing: list[tuple] = []
        self.t_first = None
        self.t_last = None
        mode = "sim_time lockstep" if self.deterministic else "real_time"
        self.get_logger().info(
            f"{self.cfg['run']['name']}: {mode}, {self.n_blocks} blocks of {self.block_size} samples at "
            f"{self.fs:g} Hz, participants {self.participants or 'none'}")

    # -- set-points ---------------------------------------------------------------------
    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == FREQUENCY and not (0 < p.value <= self.max_frequency):
                return SetParametersResult(successful=False,
                                           reason=f"{FREQUENCY} must be within (0, {self.max_frequency:g}] Hz "
                                                  "(vane drive limit)")
        return SetParametersResult(successful=True)

    def _parameters_set(self, params: list[Parameter]) -> None:
        """A set-point parameter changed: send it as a GustCommand (applied on receipt)."""
        values = {p.name: p.value for p in params if p.name in self.SETPOINTS}
        if self._mirroring or not values:
            return
        a = values.get(AMPLITUDE)
        self.command_pub.publish(GustCommand(
            enabled=bool(values.get(ENABLED, self.gen.enabled)), frequency=float(values.get(FREQUENCY, math.nan)),
            amplitude=math.nan if a is None else math.radians(a)))
        self.get_logger().info(f"gust set-point parameters {values}: sent on {topics.GUST_COMMAND}")

    def _on_command(self, msg: GustCommand) -> None:
        try:
            self.gen.command(enabled=msg.enabled, frequency=msg.frequency, amplitude=msg.amplitude)
        except ValueError as exc:
            self.get_logger().error(f"gust command refused: {exc}")
            return
        self.get_logger().info(f"gust command: enabled={msg.enabled} f={msg.frequency} Hz "
                               f"A={math.degrees(msg.amplitude) if math.isfinite(msg.amplitude) else 'unchanged'} deg")
        # the parameters show the set-point in force (re-applying it is a no-op)
        from rclpy.parameter import Parameter

        mirror = [Parameter(ENABLED, value=bool(msg.enabled))]
        if math.isfinite(msg.frequency):
            mirror.append(Parameter(FREQUENCY, value=float(msg.frequency)))
        if math.isfinite(msg.amplitude):
            mirror.append(Parameter(AMPLITUDE, value=math.degrees(msg.amplitude)))
        self._mirroring = True
        try:
            self.set_parameters(mirror)
        finally:
            self._mirroring = False

    def _on_airspeed(self, msg: AirspeedCommand) -> None:
        try:
            self.air.command(msg.target, msg.rate)
        except ValueError as exc:
            self.get_logger().warn(f"airspeed command ignored for u_y: {exc}")

    # -- publishing ---------------------------------------------------------------------
    def _make_block(self) -> tuple[int, int, dict, np.ndarray]:
        """The next block: (first sample, length, gust block, airspeed); advances the stages."""
        k0 = self._made_k
        n = min(self.block_size, self.n_samples - k0)
        g = self.gen.block(n)
        u = self.air.block(n)
        self._made_k = k0 + n
        return k0, n, g, u

    def _publish_block(self, made: tuple[int, int, dict, np.ndarray] | None = None) -> None:
        k0, n, g, u = made or self._make_block()
        assert k0 == self.k
        stamp = self.base_ns + common.sample_ns(k0, self.fs)
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=common.to_time(stamp)))
        self.pub.publish(common.gust_cdr(g, k0, self.dt, stamp, u))
        self.k += n
        self.block += 1

    def _may_publish(self) -> bool:
        return not self.participants or self.master.may_publish(self.block)

    def _waiting_for(self) -> list[str]:
        # every participant, the recorder included, acknowledges "ready" (block 0) once its
        # readers have matched the stream writers; in real time that only gates the start
        why = [f"participant {p}" for p in self.master.missing()]
        if self.master.join_window_open():
            why.append("nodes that ask to join the lockstep")
        if not self.pub.matched():
            name = self.pub.pub.topic_name
            why.append(f"{name} readers ({self.pub.pub.get_subscription_count()} matched of "
                       f"{self.count_subscribers(name)})")
        if self.clock_pub is not None:
            name = self.clock_pub.topic_name       # /clock, or where the run remapped it
            n, m = self.clock_pub.get_subscription_count(), self.count_subscribers(name)
            if n < m:
                why.append(f"{name} readers ({n} matched of {m})")
        return why

    def _can_start(self) -> bool:
        now = time.monotonic()
        why = self._waiting_for()
        if why:
            self._ready_since = None
            if now - self._last_wait_log > 5.0:
                self._last_wait_log = now
                self.get_logger().info("waiting for " + "; ".join(why))
            return False
        if self._ready_since is None:
            self._ready_since = now
        return now - self._ready_since >= SETTLE_S

    def poll(self) -> float | None:
        if self.finished:
            return None
        if not self.started:
            if not self._can_start():
                return 0.05
            self.started = True
            self.master.close_joining()
            if self.master.joined:
                self.get_logger().info("lockstep: participants " + ", ".join(self.master.participants))
            self.pub.open = True
            if not self.deterministic:
                self._pacing_setup()
                self._next = self._make_block()      # first-call costs before the clock starts
                self.base_ns = self.get_clock().now().nanoseconds
            self.t0 = time.perf_counter()
            self.t_first = time.monotonic()
        if self.block >= self.n_blocks:
            if self.deterministic and self.participants and not self.master.all_done(self.n_blocks):
                return 0.1
            self._complete()
            return None
        if self.deterministic:
            sent = 0
            while self.block < self.n_blocks and self._may_publish() and sent < self.window:
                self._publish_block()
                sent += 1
            return 0.0 if sent else 0.1
        # real time: publish every block whose deadline has passed (catch-up after a stall);
        # the next block is computed ahead, so at its deadline it only has to be sent
        while self.block < self.n_blocks:
            if self._next is None:
                self._next = self._make_block()
            k0, n = self._next[:2]
            deadline = self.t0 + (k0 + n - 1) * self.dt
            now = time.perf_counter()
            if now < deadline:
                return deadline - now
            b = self.block
            self._publish_block(self._next)     # lateness: from the deadline to the publish call
            done = time.perf_counter()
            late = now - deadline
            self._next = None
            self.lateness.append(late)
            if self.timing_log:
                self.timing.append((b, k0, deadline - self.t0, now - self.t0, late, done - now))
        return 0.0

    def _pacing_setup(self) -> None:
        """Real time: optional SCHED_FIFO for this (the pacing) thread; no garbage-collector
        pauses from the objects built so far."""
        import gc

        gc.collect()
        gc.freeze()
        if self.rt_priority > 0:
            try:
                # every thread of the process (the middleware's too: a publish may wait on a
                # lock one of them holds, and at normal priority that thread can be preempted)
                param = os.sched_param(int(self.rt_priority))
                tids = [int(t) for t in os.listdir("/proc/self/task")] if os.path.isdir("/proc/self/task") else [0]
                for tid in tids:
                    os.sched_setscheduler(tid, os.SCHED_FIFO, param)
                self.get_logger().info(f"pacing with SCHED_FIFO priority {self.rt_priority} ({len(tids)} threads)")
            except (PermissionError, OSError, AttributeError) as exc:
                self.get_logger().warn(f"realtime_priority {self.rt_priority} not granted ({exc}); "
                                       "pacing with normal scheduling")

    def _complete(self) -> None:
        self.t_last = time.monotonic()
        wall = self.t_last - self.t_first
        sim = self.n_samples * self.dt
        msg = f"run complete: {self.block} blocks, {sim:g} s of samples in {wall:.2f} s wall ({sim / wall:.1f}x real time)"
        if self.lateness:
            msg += (f"; lateness p50 {common.percentile(self.lateness, 50) * 1e3:.3f} ms, "
                    f"p99 {common.percentile(self.lateness, 99) * 1e3:.3f} ms, max {max(self.lateness) * 1e3:.3f} ms")
        self.get_logger().info(msg)
        if self.timing_log:
            self._write_timing()
        self.diag.publish()
        if self.exit_on_complete:
            # the final report (run wall time, lateness) must reach the runner before we exit
            from rclpy.duration import Duration

            self.diag.pub.wait_for_all_acked(Duration(seconds=1.0))
            self.finished = True

    def _write_timing(self) -> None:
        with open(self.timing_log, "w", encoding="utf-8") as fh:
            fh.write("block,first_sample,deadline_s,publish_s,lateness_s,publish_call_s\n")
            for row in self.timing:
                fh.write("%d,%d,%.9f,%.9f,%.9f,%.9f\n" % row)

    def _status(self):
        values = {"blocks_published": self.block, "blocks_total": self.n_blocks,
                  "sim_time_s": self.k * self.dt, "frequency_hz": self.gen.frequency,
                  "amplitude_deg": math.degrees(self.gen.amplitude_target)}
        if self.t_last is not None:
            wall = self.t_last - self.t_first
            values.update(run_wall_s=wall, real_time_factor=self.n_samples * self.dt / wall if wall > 0 else math.inf)
        if self.lateness:
            values.update(lateness_p99_ms=common.percentile(self.lateness, 99) * 1e3,
                          lateness_max_ms=max(self.lateness) * 1e3)
        if not self.started:
            missing = self.master.missing()
            return Diagnostics.WARN, ("waiting for " + ", ".join(missing)) if missing else "waiting for readers", values
        if self.block >= self.n_blocks:
            return Diagnostics.OK, "run complete" if self.finished else "waiting for final acknowledgements", values
        return Diagnostics.OK, "running", values


def main(args: list[str] | None = None) -> int:
    import sys

    sys.exit(common.run_node(GustGeneratorNode, "gust_generator", args))


if __name__ == "__main__":
    main()
