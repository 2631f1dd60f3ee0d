"""``live_view``: a Foxglove WebSocket view of the run, and steering from it.

Serves :class:`store_rig.monitor.live_view.LiveServer` on ``host``:``port`` (default 127.0.0.1:8765;
``host: 0.0.0.0`` widens it, ``port: 0`` takes a free one, logged).  It subscribes, with
``raw=True``, to the run's topics in its namespace (the streams, conditions, commands and the
live results) and forwards each message's CDR bytes unchanged with the type's full ros2msg
schema (:func:`store_rig.bag.schema.msg_definition`, as the recorder stores it), log time =
the message's header stamp (the run's time); the gust blocks also set the clients' clock.
The derived channels (``/live/response``, ``/live/lco``, ``/live/coefficients``,
``/live/flutter``: :class:`store_rig.monitor.live_view.Derived`) are computed from the same
blocks, only while a client subscribes to them.  The block streams are not read through the
executor, one wake-up per block, but in batches (:class:`store_rig.ros.batch_reader.BatchReader`):
every ``BATCH_PERIOD`` s (wall) the node takes what each stream's queue holds and forwards it,
the clients' clock set once per batch (to the latest gust block); a viewer refreshes at about
that rate anyway.  A block stream is subscribed only while a client wants it or the
``/live/response`` it feeds (checked every 0.1 s; in sim time the streams are
transient-local, so the blocks published since the start still arrive).  The low-rate topics
(conditions, commands, results) keep their callbacks.

Steering: the server's parameters (Foxglove parameter protocol) ``gust.frequency`` (Hz),
``gust.amplitude_deg`` (deg), ``gust.enabled``, ``airspeed_target`` (m/s), ``airspeed_rate``
(m/s^2) and ``back_off`` (true: the airspeed goes to the campaign's ``backoff_to`` at
``backoff_rate``).  Each change is published as a GustCommand on ``gust_generator/command``
or an AirspeedCommand on ``store_plant/airspeed_command``, the topics ``ros2 param set`` and
the campaign use, so the bag records it; commands from elsewhere update the parameters.

``store-rig launch --live`` runs this node in the sensor emulator's process
(:mod:`store_rig.nodes.container`), where every stream it forwards is published or received
already: serving the run then costs no delivery of each block to one more process, which
cost the sim-time pipeline more than the node's own work (docs/live-view.md, "Cost").  As
``ros2 run store_rig live_view`` (or ``--live-process``) it is a process of its own.

The node joins the lockstep only to hold the run's start until its server listens (so the
first blocks are not missed, and its start-up does not compete with the run): it
acknowledges every block of the run at once, so a viewer never slows a run.  In sim time the
streams are read reliable and transient-local with the lockstep depth (a viewer that keeps
up loses nothing; one more than ``LOCKSTEP_DEPTH`` blocks behind would skip), in real time
with the readers' best-effort profile.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rclpy.clock import Clock, ClockType
from store_rig_msgs.msg import (
    AeroCoefficients,
    AirspeedCommand,
    GustCommand,
    GustState,
    LcoStatus,
    PlantState,
    RunConditions,
    SensorSamples,
)

from ..bag.schema import cdr_stamp_ns, msg_definition
from ..errors import UserError
from ..model.config import ConfigError
from ..monitor import live_view as core
from ..monitor.campaign import CampaignSettings
from ..ros import topics
from ..ros.batch_reader import BatchReader
from ..ros.lockstep import LockstepParticipant
from . import common
from .common import Diagnostics, RigNode

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.qos import QoSProfile
    from rclpy.subscription import Subscription

SUBSCRIBE_PERIOD = 0.1      # s (wall) between checks of what the clients subscribe to
#: s (wall) between two batches of block-stream messages: a viewer's frame (50 Hz); in sim
#: time at 25x real time a batch holds about 12 blocks per stream, far below the readers'
#: depth (LOCKSTEP_DEPTH), in real time one or two (depth 100)
BATCH_PERIOD = 0.02
#: s the server stays up after forwarding the blocks taken at the node's end, so that they
#: leave its queues (the SDK's stop drops what is still queued)
FLUSH_S = 0.2
_TYPES = {GustState: "store_rig_msgs/msg/GustState", PlantState: "store_rig_msgs/msg/PlantState",
          SensorSamples: "store_rig_msgs/msg/SensorSamples", RunConditions: "store_rig_msgs/msg/RunConditions",
          GustCommand: "store_rig_msgs/msg/GustCommand", AirspeedCommand: "store_rig_msgs/msg/AirspeedCommand",
          AeroCoefficients: "store_rig_msgs/msg/AeroCoefficients", LcoStatus: "store_rig_msgs/msg/LcoStatus"}


class LiveViewNode(RigNode):
    EVENTS_EXECUTOR_OK = True        # raw callbacks without message info; sim time: cheaper per block
    def __init__(self, **kwargs):
        super().__init__("live_view", **kwargs)
        d = common.declare
        host = d(self, "host", core.DEFAULT_HOST, "address the WebSocket server listens on (0.0.0.0: every "
                 "interface)", read_only=True)
        port = d(self, "port", core.DEFAULT_PORT, "TCP port (0: any free port, logged)", low=0, high=65535,
                 integer=True, read_only=True)
        rate = d(self, "series_rate", core.SERIES_RATE, "Hz, rate of the decimated /live/response series",
                 low=1.0, high=self.fs, read_only=True)
        backlog = d(self, "backlog", core.DEFAULT_BACKLOG, "messages queued per client; beyond, a slow client's "
                    "oldest messages are dropped", low=16, high=1_000_000, integer=True, read_only=True)
        back = CampaignSettings.from_dict({})
        self.gust_pub = self.create_publisher(GustCommand, topics.GUST_COMMAND, topics.RELIABLE)
        self.air_pub = self.create_publisher(AirspeedCommand, topics.AIRSPEED_COMMAND, topics.RELIABLE)
        self.steering = core.Steering(self.cfg, self._send_gust, self._send_airspeed, back.backoff_to,
                                      back.backoff_rate)
        self.ns = self.get_namespace()
        streams, others = self._inputs()
        served = [(self._served(t), _TYPES[cls], msg_definition(_TYPES[cls])) for t, cls, _ in streams + others]
        try:
            self.live = core.LiveServer(host, port, name=f"store_rig {self.ns}", steering=self.steering,
                                        backlog=backlog, on_status=self.get_logger().info, topics=served)
        except UserError as exc:
            raise ConfigError("port", str(exc)) from None
        self.forwarded = 0
        self.latest_gust_ns: int | None = None     # stamp of the newest gust block of the batch
        self.cpu_first = None      # process CPU time (s) at the first block taken (the run's start)
        self.cpu_batches = 0.0     # CPU time (s) of this node's batches (its own share in a shared process)
        hold = topics.LOCKSTEP_DEPTH if self.deterministic else core.HOLD_BLOCKS
        self.derived = core.Derived(core.series_fields(t for t, _, _ in streams), self.cfg, rate, self.live.wanted,
                                    hold)
        self.always = [self._subscribe(*i) for i in others]
        # a block stream is read only while a client wants it (itself, or /live/response it
        # feeds), in batches
        self.streams = {self._served(t): (t, cls, q) for t, cls, q in streams}
        self.reader = BatchReader(self)
        self.reader.follow_clock()         # sim time: /clock in batches too
        self.stream_subs: dict[str, tuple[Subscription, Callable[[bytes], list]]] = {}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(SUBSCRIBE_PERIOD, self._follow_clients, clock=steady)
        self.create_timer(BATCH_PERIOD, self._take_streams, clock=steady)
        self.diag = Diagnostics(self, self._status)
        # a lockstep participant only to hold the start until the server listens: it
        # acknowledges every block at once, so it never slows the run
        self.lockstep = LockstepParticipant(self)
        self.lockstep.done(self.n_blocks)
        self.get_logger().info(f"live view on {self.live.url} ({len(streams) + len(others)} topics)")
        print(f"live_view: serving {self.live.url}", flush=True)     # one parseable line for the launcher's log

    def _inputs(self) -> tuple[list, list]:
        """(block streams, other topics) as (topic, class, QoS)."""
        sensors = self.cfg["sensors"]
        streams = [(topics.GUST, GustState, self.reader_qos), (topics.PLANT_STATE, PlantState, self.reader_qos)]
        streams += [(topics.sensor_topic(c), SensorSamples, self.reader_qos) for c in topics.SENSOR_CHANNELS
                    if sensors.get(c, {}).get("enabled", True)]
        others = [(topics.CONDITIONS, RunConditions, common.CONDITIONS_QOS),
                  (topics.GUST_COMMAND, GustCommand, topics.RELIABLE),
                  (topics.AIRSPEED_COMMAND, AirspeedCommand, topics.RELIABLE),
                  (topics.IDENT_LIFT, AeroCoefficients, topics.RELIABLE),
                  (topics.IDENT_MOMENT, AeroCoefficients, topics.RELIABLE),
                  (topics.LCO_STATUS, LcoStatus, topics.RELIABLE)]
        return streams, others

    def _served(self, topic: str) -> str:
        """The name ``topic`` (relative, of this run) is served under."""
        return core.relative(self.resolve_topic_name(topic), self.ns)

    def _follow_clients(self) -> None:
        """Subscribe to a block stream while a client wants it, drop the subscription after.
        In sim time the streams are transient-local (the lockstep depth), so a subscription
        made now still receives the blocks published since the run began."""
        response = self.live.wanted(core.RESPONSE)
        for rel, (topic, cls, qos) in self.streams.items():
            want = self.live.has_sinks(rel) or (response and rel.lstrip("/") in core.SERIES_SOURCES)
            if want and rel not in self.stream_subs:
                self.stream_subs[rel] = (self.reader.subscribe(cls, topic, qos), self._forwarder(topic, cls))
            elif not want and rel in self.stream_subs:
                self.reader.unsubscribe(self.stream_subs.pop(rel)[0])

    def _take_streams(self) -> int:
        """One batch: every block waiting on each stream, forwarded; the clients' clock to the
        latest gust block's stamp.  Returns the number of blocks forwarded."""
        t0 = time.thread_time()
        self.reader.take_clock()
        before = self.forwarded
        rows: list[tuple[str, int, bytes]] = []
        for sub, forward in self.stream_subs.values():
            blocks = self.reader.take(sub)
            if blocks and self.cpu_first is None:
                self.cpu_first = time.process_time()
            for data in blocks:
                rows += forward(data)
        # the batch's derived rows in one go, back-to-back, so that the SDK's sender may still
        # be awake for the next one (a gain too small to show in bench/bench_live_view.py)
        self.live.emit(rows)
        if self.latest_gust_ns is not None:
            self.live.time(self.latest_gust_ns)
            self.latest_gust_ns = None
        self.cpu_batches += time.thread_time() - t0
        return self.forwarded - before

    def _forwarder(self, topic: str, cls: type) -> Callable[[bytes], list[tuple[str, int, bytes]]]:
        """``f(CDR bytes) -> derived rows``: forward one message of ``topic``; what derives from
        it is returned, for the caller to emit (:meth:`LiveServer.emit`)."""
        type_name = _TYPES[cls]
        rel = self._served(topic)
        log = self.live.logger(rel, type_name, msg_definition(type_name))
        derive = self.derived.handler(rel, type_name)
        clock = rel.lstrip("/") == topics.GUST
        # only the command and conditions topics can change a parameter (Steering.observe)
        steered = cls in (GustCommand, AirspeedCommand, RunConditions)

        def forward(data: bytes) -> list[tuple[str, int, bytes]]:
            stamp = cdr_stamp_ns(data)
            log(data, stamp)
            self.forwarded += 1
            if clock:
                self.latest_gust_ns = stamp
            if steered and self.steering.observe(type_name, data):
                self.live.publish_parameters()
            return derive(data)
        return forward

    def _subscribe(self, topic: str, cls: type, qos: QoSProfile) -> Subscription:
        """A low-rate topic, read with a callback (its derived rows emitted at once)."""
        forward, emit = self._forwarder(topic, cls), self.live.emit

        def take(data: Any) -> None:       # bytes: the subscription is raw
            emit(forward(data))
        return self.create_subscription(cls, topic, take, qos, raw=True)

    # -- steering (called from the server's thread) -------------------------------------
    def _send_gust(self, enabled: bool, frequency: float, amplitude: float) -> None:
        m = GustCommand(enabled=enabled, frequency=frequency, amplitude=amplitude)
        m.header.stamp = self.get_clock().now().to_msg()    # the run's time (sim time: /clock)
        self.gust_pub.publish(m)
        self.get_logger().info(f"viewer: gust command enabled={enabled} f={frequency} Hz A={amplitude} rad")

    def _send_airspeed(self, target: float, rate: float) -> None:
        m = AirspeedCommand(target=float(target), rate=float(rate))
        m.header.stamp = self.get_clock().now().to_msg()
        self.air_pub.publish(m)
        self.get_logger().info(f"viewer: airspeed command {target:g} m/s at {rate:g} m/s^2")

    def _status(self):
        values = {"url": self.live.url, "forwarded": self.forwarded, "client_subscriptions": self.live.subscribers,
                  "streams_read": len(self.stream_subs)}
        return Diagnostics.OK, "serving", values

    def destroy_node(self) -> None:
        if self._take_streams():      # blocks that came after the last batch: let them go out
            time.sleep(FLUSH_S)
        if self.cpu_first is not None:      # one parseable line: what serving the run cost this process
            print(f"live_view: {self.forwarded} messages forwarded, {time.process_time() - self.cpu_first:.3f} s "
                  f"of CPU from the first block ({self.cpu_batches:.3f} s of it in its batches)", flush=True)
        self.live.stop()
        self.reader.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    import sys

    sys.exit(common.run_node(LiveViewNode, "live_view", args))


if __name__ == "__main__":
    main()
