"""``player`` node: replays a bag onto its topics, publishing ``/clock``.

Each recorded topic whose message type is installed here is published with the recorded QoS (reliability and durability of its
publishers' offers when they agree, else reliable/volatile; history keep-last ``qos_depth``)
and the recorded CDR bytes (``publisher.publish(bytes)``: nothing is re-serialized), with
the message class imported from the type name (``pkg/msg/Name`` -> ``pkg.msg.Name``); the
topics whose type is not installed are named (warning at start, and in the final line).
Any bag :class:`~store_rig.bag.BagReader` reads is replayed (split, sqlite3, older
rosbag2 layouts); a damaged chunk stops the replay with one error line naming it.
Messages go out in log-time order:

- ``rate > 0``: at the recorded timing scaled by ``rate`` (1.0 = as recorded, 2.0 = twice as
  fast), paced on the wall clock from the first message;
- ``rate == 0``: as fast as possible.

``/clock`` (rosgraph_msgs/Clock, reliable) carries each message's recorded log time just
before the first message with that time, so nodes with ``use_sim_time`` follow the replay;
it is monotonic.  The recorded ``/clock`` itself is not replayed (``exclude_topics``).

As fast as possible, a slow subscriber would lose messages (a reliable keep-last writer
overwrites what its reader has not taken, and Fast DDS acknowledges only at its heartbeat
period, about 3 s, so waiting for acknowledgements per message is no usable throttle).
The remedy is lockstep: with ``lockstep_participants`` the player is the lockstep time
master (:class:`store_rig.ros.lockstep.LockstepMaster`): the k-th message (0-based) of every
lockstep topic is published only when every participant has acknowledged more than
``k - lockstep_window`` blocks, so no queue holds more than ``lockstep_window`` messages per
topic however slow the participants are.  Participants count blocks as messages of those
topics (the recorder does).  Without lockstep, a rate factor (``rate: 10``) is the throttle:
the player then never publishes faster than 10x the recorded rate.

``wait_for_subscribers`` (count per topic) delays the start until the subscribers are
matched, since a volatile topic's messages published before matching are not delivered.
The node exits when the bag is done (after the last messages are acknowledged).
"""
from __future__ import annotations

import signal
import sys
import time
from typing import TYPE_CHECKING, Callable

import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from ..bag import qos as qosmod
from ..bag.msg_layout import CYCLE_TYPES, legacy_layout
from ..bag.reader import BagReader, ros_message_class
from ..errors import UserError
from ..ros import names
from ..ros import topics as T
from ..ros.descriptors import typed_descriptor
from ..ros.host import main_on_this_host

if TYPE_CHECKING:
    from types import FrameType

    from rclpy.executors import Executor

DEFAULT_EXCLUDE = [T.CLOCK, names.join("/", T.LOCKSTEP_ACK), names.join("/", T.LOCKSTEP_JOIN), "/rosout",
                   "/parameter_events"]


PARAMETERS = {
    "bag": ("", typed_descriptor("bag folder (or .mcap file) to replay", ParameterType.PARAMETER_STRING)),
    "rate": (1.0, typed_descriptor("playback speed factor on recorded timing; 0: as fast as possible",
                                   ParameterType.PARAMETER_DOUBLE, fmin=0.0, fmax=1000.0)),
    "topics": ([], typed_descriptor("topics to replay; empty: all recorded (minus exclude_topics)",
                                    ParameterType.PARAMETER_STRING_ARRAY)),
    "exclude_topics": (DEFAULT_EXCLUDE, typed_descriptor("recorded topics not replayed",
                                                         ParameterType.PARAMETER_STRING_ARRAY)),
    "clock": (True, typed_descriptor("publish /clock from the recorded log times", ParameterType.PARAMETER_BOOL)),
    "qos_depth": (T.LOCKSTEP_DEPTH, typed_descriptor("keep-last depth of the replay publishers",
                                                     ParameterType.PARAMETER_INTEGER, imin=1, imax=100000)),
    "delay": (0.0, typed_descriptor("s (wall) to wait after creating the publishers, before the first message",
                                    ParameterType.PARAMETER_DOUBLE, fmin=0.0, fmax=3600.0)),
    "wait_for_subscribers": (0, typed_descriptor("before starting, wait until every replayed topic has at "
                                                 "least this many matched subscriptions",
                                                 ParameterType.PARAMETER_INTEGER, imin=0, imax=1000)),
    "wait_timeout": (30.0, typed_descriptor("s (wall): give up waiting for subscribers/participants (error)",
                                            ParameterType.PARAMETER_DOUBLE, fmin=0.0, fmax=3600.0)),
    "lockstep_participants": ([], typed_descriptor("node names (fully qualified) the player waits for as "
                                                   "lockstep master; empty: no lockstep",
                                                   ParameterType.PARAMETER_STRING_ARRAY)),
    "lockstep_topics": (list(T.STREAM_TOPICS), typed_descriptor("topics gated by lockstep",
                                                                ParameterType.PARAMETER_STRING_ARRAY)),
    "lockstep_window": (8, typed_descriptor("messages per topic a participant may lag behind",
                                            ParameterType.PARAMETER_INTEGER, imin=1, imax=T.LOCKSTEP_DEPTH)),
    "lockstep_timeout": (30.0, typed_descriptor("s (wall) without lockstep progress before the player warns "
                                                "and stops waiting (0: wait forever)",
                                                ParameterType.PARAMETER_DOUBLE, fmin=0.0, fmax=3600.0)),
}


class Player(Node):
    """Bag replay (see module docstring)."""

    def __init__(self, overrides: dict | None = None, **kwargs):
        params = [Parameter(k, Parameter.Type.STRING_ARRAY, list(v)) if isinstance(v, (list, tuple))
                  else Parameter(k, value=v) for k, v in (overrides or {}).items()]
        super().__init__("player", parameter_overrides=params, **kwargs)
        for name, (default, descr) in PARAMETERS.items():
            if isinstance(default, list) and not default:
                self.declare_parameter(name, Parameter.Type.STRING_ARRAY, descr)
            else:
                self.declare_parameter(name, default, descr)
        p = {name: self.get_parameter_or(name, Parameter(name, Parameter.Type.STRING_ARRAY, [])).value
             for name in PARAMETERS}
        for k in ("topics", "exclude_topics", "lockstep_participants", "lockstep_topics"):
            p[k] = list(p[k] or [])
        if not p["bag"]:
            raise UserError("player parameter bag: no bag given")
        self.p = p
        self.reader = BagReader(p["bag"])
        if self.reader.truncated:
            self.get_logger().warn(f"{p['bag']} is truncated ({self.reader.problem}); replaying the "
                                   f"{self.reader.message_count} messages of its complete chunks")
        recorded = self.reader.topics
        bag_ns = names.bag_namespace(recorded, p["bag"])     # relative names: under the run's namespace
        if p["topics"]:
            missing = [t for t in p["topics"] if t not in recorded]
            if missing:
                raise UserError(f"player parameter topics: not in {p['bag']}: {', '.join(missing)}")
            chosen = list(p["topics"])
        else:
            chosen = [t for t in recorded if t not in p["exclude_topics"] and t[len(bag_ns):] not in p["exclude_topics"]]
        self.pubs: dict = {}
        self.totals: dict = {}
        self.skipped: dict = {}          # topic -> type whose interface is not installed here
        for topic in chosen:
            info = recorded[topic]
            try:
                cls = ros_message_class(info.type)
            except UserError:
                self.skipped[topic] = info.type or "(no type)"
                continue
            if info.type in CYCLE_TYPES and legacy_layout(info.schema_text):
                self.get_logger().warn(f"{topic}: not replayed: recorded in the {info.type} layout before its cycle "
                                       "field (counter in header.frame_id), which readers of the installed type "
                                       "would misread; store-rig analyze still reads it")
                continue
            pol = qosmod.playback_policies(info.offered_qos)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=int(p["qos_depth"]),
                reliability=(ReliabilityPolicy.BEST_EFFORT if pol["reliability"] == "best_effort"
                             else ReliabilityPolicy.RELIABLE),
                durability=(DurabilityPolicy.TRANSIENT_LOCAL if pol["durability"] == "transient_local"
                            else DurabilityPolicy.VOLATILE))
            self.pubs[topic] = self.create_publisher(cls, topic, qos)
            self.totals[topic] = info.count
        if self.skipped:
            self.get_logger().warn(f"not replayed: {self.skipped_text()}")
        if not self.pubs:
            raise UserError(f"{p['bag']}: nothing to replay (topics {chosen or 'none'}"
                            + (f"; {self.skipped_text()}" if self.skipped else "") + ")")
        self.clock_pub = self.create_publisher(Clock, T.CLOCK, T.CLOCK_QOS) if p["clock"] else None
        self.master = None
        self.gated = [g for g in (names.join(bag_ns, t) if not t.startswith("/") else t for t in p["lockstep_topics"])
                      if g in self.pubs]
        if p["lockstep_participants"]:
            from ..ros.lockstep import LockstepMaster

            if not self.gated:
                raise UserError("player: lockstep_participants given but none of lockstep_topics "
                                f"({', '.join(p['lockstep_topics'])}) is replayed")
            self.master = LockstepMaster(self, p["lockstep_participants"], int(p["lockstep_window"]))
        self.published = 0
        self.clock_ticks = 0
        self.stop_reason: str | None = None
        self.last_clock: int | None = None

    # ------------------------------------------------------------------ helpers
    def skipped_text(self) -> str:
        """The recorded topics not replayed because their type's interface is not installed."""
        return ("interface not installed here for " + ", ".join(
            f"{t} ({typ})" for t, typ in sorted(self.skipped.items())))

    def _spin_until(self, executor: Executor, done: Callable[[], object], timeout: float | None,
                    step: float = 0.01) -> bool:
        """Spin until ``done()`` or ``timeout`` (s, None: forever) or a stop signal."""
        t_end = None if timeout is None else time.monotonic() + timeout
        while not done():
            if self.stop_reason:
                return False
            if t_end is not None and time.monotonic() >= t_end:
                return False
            executor.spin_once(timeout_sec=step)
        return True

    def _publish_clock(self, ns: int) -> None:
        if self.clock_pub is None or (self.last_clock is not None and ns <= self.last_clock):
            return
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(ns), 1_000_000_000)
        self.clock_pub.publish(msg)
        self.last_clock = ns
        self.clock_ticks += 1

    # --------------------------------------------------------------------- play
    def play(self, executor: Executor) -> int:
        p = self.p
        log = self.get_logger()
        need = int(p["wait_for_subscribers"])
        t_wait = time.monotonic()
        if need and not self._spin_until(
                executor, lambda: all(pub.get_subscription_count() >= need for pub in self.pubs.values()),
                float(p["wait_timeout"]) or None):
            if self.stop_reason:
                return 130
            short = [t for t, pub in self.pubs.items() if pub.get_subscription_count() < need]
            raise UserError(f"player: after {p['wait_timeout']} s, fewer than {need} subscribers on "
                            + ", ".join(short))
        if need:
            log.info(f"subscribers matched after {time.monotonic() - t_wait:.2f} s")
        if self.master is not None and not self._spin_until(
                executor, lambda: self.master.ready, float(p["wait_timeout"]) or None):  # type: ignore[union-attr]
            if self.stop_reason:
                return 130
            raise UserError("player: no lockstep acknowledgement from "
                            + ", ".join(self.master.missing()) + f" within {p['wait_timeout']} s")
        if self.master is not None:
            self.master.close_joining()
        if p["delay"] > 0:
            self._spin_until(executor, lambda: False, float(p["delay"]))
        rate = float(p["rate"])
        ordinal = {t: 0 for t in self.gated}
        t0_log: int | None = None
        wall0: float = None  # type: ignore[assignment]  # set with t0_log
        window_timeout = float(p["lockstep_timeout"]) or None
        log.info(f"replaying {self.reader.message_count} messages from {p['bag']} "
                 f"({'as fast as possible' if rate == 0 else f'rate {rate:g}'}"
                 f"{', lockstep' if self.master else ''})")
        t_start = time.monotonic()
        for m in self.reader.messages(topics=list(self.pubs)):
            if self.stop_reason:
                break
            if self.master is not None and m.topic in ordinal:
                k = ordinal[m.topic]
                if not self.master.may_publish(k):
                    ok = self._spin_until(executor, lambda: self.master.may_publish(k), window_timeout,  # type: ignore[union-attr]  # noqa: B023  (called before k changes)
                                          step=0.005)
                    if not ok and not self.stop_reason:
                        log.warn(f"lockstep: no progress for {window_timeout} s at {m.topic} message {k} "
                                 f"(acks {self.master.participants}); continuing without waiting")
                        window_timeout = 0.0
                ordinal[m.topic] = k + 1
            if rate > 0:
                if t0_log is None:
                    t0_log, wall0 = m.log_time, time.monotonic()
                target = wall0 + (m.log_time - t0_log) * 1e-9 / rate
                while not self.stop_reason:
                    left = target - time.monotonic()
                    if left <= 0:
                        break
                    executor.spin_once(timeout_sec=min(left, 0.05))
            if self.stop_reason:
                break
            self._publish_clock(m.log_time)
            pub = self.pubs[m.topic]
            pub.publish(m.data)
            self.published += 1
            if self.master is not None:
                executor.spin_once(timeout_sec=0.0)
        elapsed = time.monotonic() - t_start
        if self.master is not None and not self.stop_reason and self.gated:
            blocks = min(self.totals[t] for t in self.gated)
            self._spin_until(executor, lambda: self.master.all_done(blocks), window_timeout or 5.0)  # type: ignore[union-attr]
        # let reliable subscribers receive the tail before the publishers go away
        # (acknowledgements come with the writer heartbeat, about every 3 s)
        pending = [pub for pub in list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else [])
                   if pub.get_subscription_count() > 0]
        deadline = time.monotonic() + 4.0
        while pending and time.monotonic() < deadline and not self.stop_reason:
            pending = [pub for pub in pending if not pub.wait_for_all_acked(Duration(nanoseconds=20_000_000))]
        print(f"player: published {self.published} messages on {len(self.pubs)} topics in "
              f"{elapsed:.3f} s; /clock ticks {self.clock_ticks}"
              f"{'; not replayed: ' + self.skipped_text() if self.skipped else ''}"
              f"{'; interrupted (' + self.stop_reason + ')' if self.stop_reason else ''}", flush=True)
        return 130 if self.stop_reason else 0


def run(overrides: dict | None = None, args: list[str] | None = None) -> int:
    """Replay in this process; returns the exit code (0 done, 2 bad input, 130 interrupted)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    old = {}
    try:
        try:
            node = Player(overrides)
        except UserError as exc:
            print(f"player: error: {exc}", file=sys.stderr)
            return 2

        def on_signal(signum: int, frame: FrameType | None) -> None:
            node.stop_reason = signal.Signals(signum).name

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            return node.play(executor)
        except UserError as exc:
            print(f"player: error: {exc}", file=sys.stderr)
            return 2
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main(args: list[str] | None = None) -> int:
    return main_on_this_host(run, args)


if __name__ == "__main__":
    sys.exit(main())
