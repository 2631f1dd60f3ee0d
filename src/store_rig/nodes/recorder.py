"""``recorder`` node: writes the suite's topics to a rosbag2-compatible MCAP bag.

Generic: it subscribes with ``raw=True`` and stores the CDR bytes exactly as received (never
re-serialized), to the configured topics or, when ``topics`` is empty, to every topic it
discovers (minus ``exclude_topics``; a recorder in a namespace other than the root: only the
topics under its namespace, i.e. its own run's), polling the graph every ``discovery_period``.
A bag that receives more than one run's data (:mod:`store_rig.bag.runs`) is reported ERROR on
/diagnostics and in the closing line.
The offered QoS of every publisher is recorded (MCAP channel user data and metadata.yaml).

Timing: log times are non-decreasing in file order, as rosbag2 writes them (strict-order
readers, ``mcap doctor --strict-message-order``, accept the bag).  With ``log_time: receive``
(default in real time) a message's log time is the node clock at reception, as rosbag2 does;
with ``log_time: header`` (default in sim time) it is the stamp of messages whose first field
is a std_msgs/Header or a Time (streams, /clock, conditions; the node clock for other types),
so that a sim-time bag carries each block at its sample time, independent of how the executor
interleaved /clock (a reception clock advances in lockstep windows), and the player's /clock
reproduces the run's clock.  To keep the order, messages are held (at most ``HOLD_MAX``) and
written in stamp order up to the low-water mark: the oldest of the latest stamps of the
lockstep streams, before which no stream message can still arrive (each stream's stamps
increase).  Stream blocks are so logged exactly at their stamps; a message that arrives
after later-stamped data was written (an identification result stamped at the cycle end it
describes) is logged at the latest log time written instead, i.e. when it was received in
sample time; its header keeps the stamp.  ``publish_time`` is the publisher's source
timestamp; the MCAP ``sequence`` is the publication sequence number.
On the stream topics (one publisher each) gaps in it count as messages lost upstream,
reported on /diagnostics and in the closing line (sequence numbers are per publisher and the
message info does not name the publisher, so other topics are not checked).

Crash safety: chunks are closed every ``flush_period`` seconds (wall), at ``chunk_size``
bytes, and before every lockstep acknowledgement, whichever comes first; each closed chunk is
handed to the operating system at once and metadata.yaml then counts exactly the complete
chunks (:class:`store_rig.bag.writer.BagWriter`).  So a SIGKILL loses at most about
``flush_period`` of data, and no lockstep block that was acknowledged; ``store-rig info``
reads such a file up to its last complete chunk.  SIGINT/SIGTERM: the messages already
queued that were published before the signal are drained and written (later ones are not),
the bag is closed (summary, indexes, footer, final metadata.yaml) and the node exits 0.

Real-time mode: stream topics are subscribed with the sensor-data profile of
``topics.stream_qos(False)`` (best effort) but a reader queue of ``queue_depth``.
Deterministic mode (``mode: sim_time``): stream topics are subscribed with
``topics.stream_qos(True)`` (transient-local instead of volatile when every publisher offers
it, so blocks sent before the match come from the writers' history) and the node is a
lockstep participant: it acknowledges ``blocks_done = min`` over the lockstep stream
topics present in the run of the messages in complete chunks handed to the operating system
(``durability: file``, the default), so the time master never runs ahead of what is in the
file: a SIGKILL of the recorder, or of every process, loses no acknowledged block.  That
survives a process kill (the kernel writes the file out), not a power loss or kernel crash:
``durability: fsync`` forces each such chunk to the device first, and ``durability:
received`` acknowledges on reception (the master may then run up to ``flush_period`` ahead
of the file).  Cost (``bench/results/recorder_durability.md``): ``file`` 0.91 of the
sim-time throughput of ``received`` (+2.5 ms of writer CPU per simulated second), ``fsync``
0.60; acknowledged blocks lost to a SIGKILL: 0 with either, up to 303 with ``received``.
To keep chunks from
being tiny, the chunk is closed and the blocks acknowledged once ``ack_blocks`` blocks wait,
and at least every ``ack_period``.  "In the file" means handed to the kernel (write(2)
done): the page cache outlives the process, so fsync is needed only against a power loss.
It only starts acknowledging once its subscriptions to those topics, to ``start_topics`` and
to the run's /clock are matched with their publishers (or after ``lockstep_start_timeout``
with the topics found by then).
"""
from __future__ import annotations

import heapq
import itertools
import math
import os
import signal
import sys
import time
from typing import TYPE_CHECKING, Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ..bag import qos as qosmod
from ..bag import recording_host
from ..bag.reader import ros_message_class
from ..bag.runs import RunCheck
from ..bag.schema import cdr_stamp_ns, msg_text, starts_with_stamp
from ..bag.writer import COMPRESSION, BagWriter
from ..errors import UserError
from ..ros import topics as T
from ..ros.clock import follow_run_mode
from ..ros.descriptors import typed_descriptor
from ..ros.host import main_on_this_host

if TYPE_CHECKING:
    from collections.abc import Callable
    from types import FrameType

    from rclpy.executors import Executor

    from ..ros.lockstep import LockstepParticipant

DEFAULT_EXCLUDE = ["/rosout", "/parameter_events"]
DRAIN_MAX_S = 10.0      # longest drain of queued messages after a stop request, s
HOLD_MAX = 5000         # messages held for the log-time order (about 60 in lockstep); beyond, the oldest go out
DURABILITY = ("received", "file", "fsync")


PARAMETERS = {
    # name: (default, descriptor)
    "bag": ("", typed_descriptor("bag folder to create (metadata.yaml + .mcap); empty: bags/recording_<date>_<time>",
                                 ParameterType.PARAMETER_STRING)),
    "topics": ([], typed_descriptor("topics to record; empty: every topic discovered (minus exclude_topics)",
                                    ParameterType.PARAMETER_STRING_ARRAY)),
    "exclude_topics": (DEFAULT_EXCLUDE, typed_descriptor("topics never recorded when recording all",
                                                         ParameterType.PARAMETER_STRING_ARRAY)),
    "mode": ("", typed_descriptor("real_time: sensor-data QoS on streams (acknowledges only 'ready', which gates "
                                  "the start); sim_time: reliable streams and lockstep participation; empty: run.mode of run_config, else real_time",
                                  ParameterType.PARAMETER_STRING)),
    "lockstep_topics": ([], typed_descriptor(
        "stream topics whose minimum message count is acknowledged as blocks_done (sim_time); "
        "empty: the streams the run publishes (gust, plant state, enabled sensors) when run_config "
        "is given, else all the suite's stream topics", ParameterType.PARAMETER_STRING_ARRAY)),
    "start_topics": ([], typed_descriptor(
        "topics that must have a publisher, and a subscription here, before the recorder lets the run "
        "start (the live nodes' results, volatile: what is published before would be lost); waited for "
        "as long as lockstep_start_timeout", ParameterType.PARAMETER_STRING_ARRAY)),
    "lockstep_start_timeout": (5.0, typed_descriptor(
        "s (wall): after the first lockstep topic is matched, how long to wait for the others "
        "before acknowledging with the topics found", ParameterType.PARAMETER_DOUBLE, fmin=0.0, fmax=600.0)),
    "log_time": ("", typed_descriptor("what a message's MCAP log time is: receive (node clock at reception, as "
                                      "rosbag2) or header (the header/clock stamp for types that start with one, "
                                      "else the node clock); empty: header in sim_time mode, receive in real_time",
                                      ParameterType.PARAMETER_STRING)),
    "chunk_size": (256 * 1024, typed_descriptor("bytes of uncompressed messages per MCAP chunk",
                                                ParameterType.PARAMETER_INTEGER, imin=1024, imax=64 * 2**20)),
    "flush_period": (0.5, typed_descriptor("s (wall): close the open chunk and refresh metadata.yaml this often; "
                                           "bounds what a SIGKILL loses", ParameterType.PARAMETER_DOUBLE,
                                           fmin=0.05, fmax=60.0)),
    "compression": ("zstd", typed_descriptor("chunk compression: zstd, lz4 or none", ParameterType.PARAMETER_STRING)),
    "durability": ("file", typed_descriptor(
        "when a lockstep block is acknowledged (sim_time): file (its chunk handed to the operating system: "
        "survives a kill of the process), fsync (forced to the device: survives a power loss), received "
        "(on reception: the master may run up to flush_period ahead of the file)", ParameterType.PARAMETER_STRING)),
    "ack_blocks": (4, typed_descriptor("close the chunk and acknowledge once this many lockstep blocks wait (durability "
                                       "file/fsync)", ParameterType.PARAMETER_INTEGER, imin=1, imax=100000)),
    "ack_period": (0.01, typed_descriptor("s (wall): and at least this often while a block waits", ParameterType.PARAMETER_DOUBLE,
                                          fmin=0.001, fmax=10.0)),
    "queue_depth": (T.LOCKSTEP_DEPTH, typed_descriptor("history depth of non-stream subscriptions",
                                                       ParameterType.PARAMETER_INTEGER, imin=1, imax=100000)),
    "discovery_period": (0.2, typed_descriptor("s (wall) between graph polls for new topics/publishers",
                                               ParameterType.PARAMETER_DOUBLE, fmin=0.01, fmax=10.0)),
    "diagnostics_period": (1.0, typed_descriptor("s (wall) between /diagnostics reports",
                                                 ParameterType.PARAMETER_DOUBLE, fmin=0.1, fmax=60.0)),
    "run_config": ("", typed_descriptor("run file (as the other nodes take it): validated with `overrides` and "
                                        "stored in the bag as store_rig.run_config; gives the defaults of mode, "
                                        "topics, bag and lockstep_topics (empty: none)", ParameterType.PARAMETER_STRING)),
    "overrides": ("", typed_descriptor("YAML mapping merged over run_config (same layout as a run file)",
                                       ParameterType.PARAMETER_STRING)),
    "overwrite": (False, typed_descriptor("replace an existing bag at `bag`", ParameterType.PARAMETER_BOOL)),
    "duration": (0.0, typed_descriptor("s (wall): stop and close after this long; 0: until SIGINT/SIGTERM",
                                       ParameterType.PARAMETER_DOUBLE, fmin=0.0, fmax=1e7)),
}


def _steady() -> Clock:
    return Clock(clock_type=ClockType.STEADY_TIME)


def parameter_overrides(values: dict | None) -> list:
    """ROS parameters from a plain dict (lists become string arrays)."""
    return [Parameter(k, Parameter.Type.STRING_ARRAY, list(v)) if isinstance(v, (list, tuple))
            else Parameter(k, value=v) for k, v in (values or {}).items()]


def run_streams(cfg: dict) -> list[str]:
    """Stream topics a run publishes: gust, plant state and the enabled sensor channels."""
    sensors = cfg.get("sensors", {})
    return [T.GUST, T.PLANT_STATE] + [T.sensor_topic(c) for c in T.SENSOR_CHANNELS
                                       if sensors.get(c, {}).get("enabled", True)]


class RecorderNode(Node):
    """Generic bag recorder (see module docstring).

    ``run_config_text`` (YAML) is stored as the run configuration when given directly (the
    ``store-rig record`` command passes the validated tree); otherwise parameter
    ``run_config`` names a run file, validated with ``overrides`` by
    :func:`store_rig.model.config.load_run` (a bad file raises ConfigError before any file is made).
    """

    def __init__(self, name: str = "recorder", *, run_config_text: str | None = None, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.finished = False
        self.exit_code = 0
        p, cfg, run_config_text = self._read_parameters(run_config_text)
        self.p = p
        self.deterministic = p["mode"] == "sim_time"
        # start_topics and, in sim time, the run's clock: the master publishes /clock only while
        # the run goes, so a recorder whose graph poll found it after the last tick (a short
        # run, a slow discovery) would hold none
        clock = self.resolve_topic_name(T.CLOCK)
        self._start_topics = p["start_topics"] + (
            [clock] if self.deterministic and clock not in p["start_topics"] else [])
        follow_run_mode(self, self.deterministic)
        self._streams = {self.resolve_topic_name(t) for t in T.STREAM_TOPICS} | set(p["lockstep_topics"])
        self._ns = self.get_namespace().rstrip("/") + "/"
        self.runs = RunCheck()
        bag = p["bag"]
        if not bag and cfg and cfg["run"]["bag"]:
            bag = cfg["run"]["bag"]
        if not bag:
            name = cfg["run"]["name"] if cfg else "recording"
            bag = os.path.join("bags", f"{name}_{time.strftime('%Y%m%d_%H%M%S')}")
        self.writer = BagWriter(bag, chunk_size=int(p["chunk_size"]), compression=p["compression"],
                                run_config=run_config_text, overwrite=bool(p["overwrite"]),
                                records={recording_host.RECORD: recording_host.fingerprint()},
                                fsync=p["durability"] == "fsync")
        self.bag_path = str(self.writer.path)
        self._subs: dict = {}              # topic -> Subscription
        self._types: dict = {}             # topic -> type
        self._stamped: dict = {}           # topic -> log time taken from the message's stamp
        self._counts: dict = {}            # topic -> messages received
        self._held: list = []              # heap (log time, arrival, topic, data, publish time, sequence)
        self._arrival = itertools.count()
        self._last_log: int | None = None  # latest log time written, ns
        self._last_stamp: dict = {}        # lockstep topic -> log time of its latest message, ns
        self._last_seq: dict = {}          # topic -> last publication sequence number
        self._gap_checked: dict = {}       # topic -> sequence gaps counted (one volatile publisher)
        self.gaps = 0
        self.taken = 0                     # messages taken from DDS (written or discarded)
        self.discarded = 0                 # published after the stop request: not written
        self._stop_ns: int | None = None
        self._caught_up: set = set()
        self.failed: str | None = None
        self._warned: set = set()
        self._participant: LockstepParticipant | None = None
        # ask the time master to wait for this recorder (it acknowledges "ready" once its
        # subscriptions to the lockstep streams have matched), unless it records none of them
        self._joining: LockstepParticipant | None = None
        if any(self._wanted(t) for t in p["lockstep_topics"]):
            from ..ros.lockstep import LockstepParticipant

            self._joining = LockstepParticipant(self, joining=True)
        self._lockstep_present: list[str] = []
        self._t_first_stream: float | None = None   # when the first lockstep stream was matched
        self._diag_prev = (time.monotonic(), 0, 0)
        self.diag_pub = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS, 10)
        steady = _steady()
        self.create_timer(float(p["discovery_period"]), self._discover, clock=steady)
        self.create_timer(float(p["flush_period"]), self._flush, clock=steady)
        self.create_timer(float(p["diagnostics_period"]), self._diagnostics, clock=steady)
        self.create_timer(float(p["ack_period"]), self._ack_due, clock=steady)
        self.get_logger().info(f"recording to {self.bag_path} (mode {p['mode']}, "
                               f"{'topics ' + ', '.join(p['topics']) if p['topics'] else 'all topics'})")
        self._discover()

    def _read_parameters(self, run_config_text: str | None) -> tuple[dict, dict | None, str | None]:
        """Declare the parameters and read them, with the defaults the run file gives and the
        topic names resolved in this node's namespace; (parameters, run configuration or None,
        its text to store in the bag)."""
        for pname, (default, descr) in PARAMETERS.items():
            if isinstance(default, list) and not default:
                self.declare_parameter(pname, Parameter.Type.STRING_ARRAY, descr)
            else:
                self.declare_parameter(pname, default, descr)
        p = {pname: self.get_parameter_or(pname, Parameter(pname, Parameter.Type.STRING_ARRAY, [])).value
             for pname in PARAMETERS}
        for k in ("topics", "exclude_topics", "lockstep_topics", "start_topics"):
            p[k] = list(p[k] or [])
        cfg = None
        if p["run_config"]:
            from ..model.config import dump_yaml
            from .common import parse_overrides, run_settings

            # the run's settings as parameters too (run.duration, ...), as the other nodes take them
            cfg = run_settings(self, p["run_config"], parse_overrides(p["overrides"]))
            if run_config_text is None:
                run_config_text = dump_yaml(cfg)
        if not p["mode"]:
            p["mode"] = cfg["run"]["mode"] if cfg else "real_time"
        if not p["topics"] and cfg and cfg["run"]["topics"]:
            p["topics"] = list(cfg["run"]["topics"])
        if not p["lockstep_topics"]:
            p["lockstep_topics"] = run_streams(cfg) if cfg else list(T.STREAM_TOPICS)
        if p["mode"] not in ("real_time", "sim_time"):
            raise UserError(f"recorder parameter mode: {p['mode']!r} is not real_time or sim_time")
        if not p["log_time"]:
            p["log_time"] = "header" if p["mode"] == "sim_time" else "receive"
        if p["log_time"] not in ("header", "receive"):
            raise UserError(f"recorder parameter log_time: {p['log_time']!r} is not header or receive")
        if p["durability"] not in DURABILITY:
            raise UserError(f"recorder parameter durability: {p['durability']!r} is not one of {', '.join(DURABILITY)}")
        if p["compression"] not in COMPRESSION:
            raise UserError(f"recorder parameter compression: {p['compression']!r} is not one of "
                            f"{sorted(COMPRESSION)}")
        for k in ("topics", "lockstep_topics", "start_topics"):   # relative names: in this node's namespace
            p[k] = [self.resolve_topic_name(t) for t in p[k]]
        return p, cfg, run_config_text

    # -------------------------------------------------------------- discovery
    def _wanted(self, topic: str) -> bool:
        if self.p["topics"]:
            return topic in self.p["topics"]
        return topic not in self.p["exclude_topics"] and topic.startswith(self._ns)

    def _offers(self, topic: str) -> list:
        return [qosmod.from_profile(e.qos_profile) for e in self.get_publishers_info_by_topic(topic)]

    def _type_hash(self, topic: str) -> str:
        for e in self.get_publishers_info_by_topic(topic):
            h = getattr(e, "topic_type_hash", None)
            if h is not None:
                return str(h)
        return ""

    def _sub_qos(self, topic: str, offers: list) -> QoSProfile:
        best_effort = any(o["reliability"] == "best_effort" for o in offers)
        transient = bool(offers) and all(o["durability"] == "transient_local" for o in offers)
        if self._is_stream(topic):
            if self.deterministic and best_effort:
                self._warn(f"{topic}: a publisher offers best_effort in sim_time mode; "
                           "subscribing best_effort, messages may be lost")
                return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=T.LOCKSTEP_DEPTH,
                                  reliability=ReliabilityPolicy.BEST_EFFORT)
            if self.deterministic:
                # reliable deep queue; transient-local when every publisher offers it, so blocks
                # sent before this reader was matched still arrive from the writers' history
                profile = T.stream_qos(True)
                return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=profile.depth,
                                  reliability=profile.reliability,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else profile.durability)
            # real time: the streams' sensor-data profile (best effort) with a deep reader
            # queue, so a recorder stall of a few ms does not overwrite unread blocks
            profile = T.stream_qos(False)
            return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(self.p["queue_depth"]),
                              reliability=profile.reliability, durability=profile.durability)
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=int(self.p["queue_depth"]),
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)

    def _is_stream(self, topic: str) -> bool:
        return topic in self._streams

    def _discover(self) -> None:
        if self.failed:
            return
        for topic, types in self.get_topic_names_and_types():
            if not self._wanted(topic):
                continue
            offers = self._offers(topic)
            # sequence numbers are per publisher and the message info does not say which: gaps
            # are counted on the streams, which have one publisher each
            self._gap_checked[topic] = self._is_stream(topic) and len(offers) == 1
            if topic in self._subs:
                continue        # offers stay as first seen: metadata.yaml must equal the channel's
            if not offers:
                continue        # only subscribers so far: wait for a publisher (and its QoS)
            if len(types) != 1:
                self._warn(f"{topic}: several types {types}; recording {types[0]}")
            type_name = types[0]
            try:
                cls = ros_message_class(type_name)
                self.writer.add_topic(topic, type_name, offers, self._type_hash(topic))
            except UserError as exc:
                self._warn(f"{topic}: not recorded: {exc}")
                continue
            self._types[topic] = type_name
            self._stamped[topic] = self.p["log_time"] == "header" and starts_with_stamp(msg_text(type_name))
            self._counts[topic] = 0
            self._subs[topic] = self.create_subscription(
                cls, topic, self._callback_for(topic), self._sub_qos(topic, offers), raw=True)
            self.get_logger().info(f"recording {topic} [{type_name}]")
        if self._participant is None:     # in real time too: its "ready" gates the start
            self._maybe_start_lockstep()

    def _maybe_start_lockstep(self) -> None:
        from ..ros.lockstep import LockstepParticipant

        wanted = [t for t in self.p["lockstep_topics"] if self._wanted(t)]
        present = [t for t in wanted if t in self._subs]
        matched = all(self._subs[t].get_publisher_count() > 0 for t in present)
        if not present or not matched:
            return
        if self._t_first_stream is None:
            self._t_first_stream = time.monotonic()
        waited = time.monotonic() - self._t_first_stream
        unheard = [t for t in self._start_topics if self._wanted(t)
                   and (t not in self._subs or self._subs[t].get_publisher_count() == 0)]
        missing = sorted(set(wanted) - set(present)) + unheard
        if missing and waited < float(self.p["lockstep_start_timeout"]):
            return
        if missing:
            self.get_logger().warn("lockstep without " + ", ".join(missing)
                                   + f" (no publisher after {waited:.1f} s)")
        self._lockstep_present = present
        self._participant = self._joining or LockstepParticipant(self)
        self._participant.start()           # a joining one: ready now
        self._ack()
        heard = [t for t in self._start_topics if t not in missing]
        self.get_logger().info("lockstep participant on " + ", ".join(present)
                               + ("; results subscribed: " + ", ".join(heard) if heard else ""))

    # --------------------------------------------------------------- messages
    def _callback_for(self, topic: str) -> Callable[..., None]:
        def callback(data: bytes, info: dict) -> None:
            self._on_message(topic, data, info)
        return callback

    def begin_stop(self) -> None:
        """From now on, messages published after this instant are discarded (see spin_until_stopped)."""
        if self._stop_ns is None:
            self._stop_ns = time.time_ns()

    def caught_up(self) -> bool:
        """Every topic that carried messages has delivered one published after the stop."""
        active = [t for t, c in self._counts.items() if c]
        return bool(active) and all(t in self._caught_up for t in active)

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        self.taken += 1
        if self.failed:
            return
        if self._stop_ns is not None and info and (info.get("source_timestamp") or 0) > self._stop_ns:
            self._caught_up.add(topic)
            self.discarded += 1
            return
        seq = info.get("publication_sequence_number") if info else None
        if seq is not None and self._gap_checked.get(topic):
            last = self._last_seq.get(topic)
            if last is not None and seq > last + 1:
                self.gaps += seq - last - 1
            self._last_seq[topic] = seq
        log_time = None
        if self._stamped[topic] and len(data) >= 12:
            log_time = cdr_stamp_ns(data)
        if log_time is None or log_time < 0:
            log_time = self.get_clock().now().nanoseconds
        if topic in self.p["lockstep_topics"]:
            self._last_stamp[topic] = log_time
        heapq.heappush(self._held, (log_time, next(self._arrival), topic, data,
                                    info.get("source_timestamp") if info else None, seq or 0))
        self._counts[topic] += 1
        self.runs.add(topic, self._types[topic], data)
        try:
            self._release(self._low_water())
        except Exception as exc:  # disk full, closed file: stop cleanly, say why
            self._fail(f"writing {topic} to {self.bag_path}: {exc}")
            return
        if self._participant is not None and topic in self._lockstep_present:
            self._ack()

    def _low_water(self) -> float:
        """Log time (ns) up to which held messages may be written: with header stamps, the
        oldest latest stamp of the lockstep streams subscribed; with receive times, no limit."""
        if self.p["log_time"] != "header":
            return math.inf
        streams = self._lockstep_present or [t for t in self.p["lockstep_topics"] if t in self._subs]
        return min((self._last_stamp.get(t, -math.inf) for t in streams), default=math.inf)

    def _release(self, upto: float) -> None:
        """Write the held messages logged at or before ``upto`` (and the oldest beyond
        ``HOLD_MAX``) in log-time order, none before the latest log time written."""
        held = self._held
        while held and (held[0][0] <= upto or len(held) > HOLD_MAX):
            log_time, _, topic, data, publish_time, seq = heapq.heappop(held)
            if self._last_log is not None and log_time < self._last_log:
                log_time = self._last_log
            self._last_log = log_time
            self.writer.write(topic, data, log_time, publish_time, seq)

    def _ack(self, due: bool = False) -> None:
        """Acknowledge the lockstep blocks in the file (``durability`` file/fsync: closing the
        chunk once ``ack_blocks`` wait, or when ``due``), or those received (``received``, and
        in real time, where the acknowledgement gates only the start)."""
        assert self._participant is not None    # called once the participant is made
        present = self._lockstep_present
        if self.p["durability"] == "received" or not self.deterministic:
            self._participant.done(min(self._counts[t] for t in present))
            return
        topics = self.writer.topics
        waiting = min(topics[t].count for t in present) - self._participant.blocks_done
        if waiting >= int(self.p["ack_blocks"]) or (due and waiting > 0):
            self.writer.flush()
        self._participant.done(min(topics[t].flushed for t in present))

    def _ack_due(self) -> None:
        if self._participant is not None and not self.failed and not self.writer.closed:
            try:
                self._ack(due=True)
            except Exception as exc:
                self._fail(f"flushing {self.bag_path}: {exc}")

    @property
    def received(self) -> int:
        return sum(self._counts.values())

    # ------------------------------------------------------------------ timers
    def _flush(self) -> None:
        if self.failed:
            return
        try:
            self.writer.flush()
        except Exception as exc:
            self._fail(f"flushing {self.bag_path}: {exc}")

    def _diagnostics(self) -> None:
        now = time.monotonic()
        t0, n0, b0 = self._diag_prev
        n, b = self.received, self.writer.bytes_in
        dt = max(now - t0, 1e-9)
        self._diag_prev = (now, n, b)
        st = DiagnosticStatus()
        st.name = f"{self.get_fully_qualified_name()}: bag"
        st.hardware_id = self.bag_path
        if self.failed:
            st.level, st.message = DiagnosticStatus.ERROR, self.failed
        elif self.runs.problems:
            st.level, st.message = DiagnosticStatus.ERROR, "; ".join(self.runs.problems)
        elif self.gaps:
            st.level, st.message = DiagnosticStatus.WARN, f"{self.gaps} messages lost upstream (sequence gaps)"
        else:
            st.level, st.message = DiagnosticStatus.OK, "recording"
        vals = {"messages_written": self.writer.message_count, "messages_held": len(self._held),
                "rate_msgs_per_s": f"{(n - n0) / dt:.1f}",
                "rate_MB_per_s": f"{(b - b0) / dt / 1e6:.3f}", "bytes_written": b,
                "dropped_sequence_gaps": self.gaps, "topics": len(self._subs),
                "blocks_done": self._participant.blocks_done if self._participant else -1}
        vals.update({f"count {t}": c for t, c in self._counts.items()})
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [st]
        self.diag_pub.publish(msg)

    def _fail(self, text: str) -> None:
        self.failed = text
        self.finished = True
        self.exit_code = 1
        self.get_logger().error(text)

    def _warn(self, text: str) -> None:
        if text not in self._warned:
            self._warned.add(text)
            self.get_logger().warn(text)

    # ------------------------------------------------------------------- close
    def close(self) -> None:
        """Close the bag (summary, indexes, final metadata.yaml); idempotent."""
        self.finished = True
        if not self.writer.closed:
            try:
                self._release(math.inf)
            finally:
                self.writer.close()
            per_topic = ", ".join(f"{t}={c}" for t, c in self._counts.items())
            # one parseable line on stdout, also for tests and the launcher
            print(f"recorder: closed {self.bag_path}: {self.received} messages received and written"
                  f" ({per_topic}); sequence gaps {self.gaps}; {self.discarded} published after the "
                  "stop request not written" + "".join(f"; MIXED RUNS: {p}" for p in self.runs.problems),
                  flush=True)


def spin_until_stopped(node: RecorderNode, executor: Executor, duration: float = 0.0) -> str:
    """Spin ``node`` until SIGINT/SIGTERM, ``duration`` (s, wall) or a write failure; then drain.

    Draining: :meth:`RecorderNode.begin_stop` marks the stop instant; the messages already
    queued that were published before it are still written, later ones are discarded, until
    every topic has caught up (a message published after the stop) or no message published
    before the stop arrives for 0.1 s (at most ``DRAIN_MAX_S``).  Returns the reason it stopped.
    """
    reason = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        reason.append(signal.Signals(signum).name)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        t_end = time.monotonic() + duration if duration > 0 else None
        while not reason and not node.failed and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if t_end is not None and time.monotonic() >= t_end:
                reason.append("duration")
        node.begin_stop()
        t_give_up = time.monotonic() + DRAIN_MAX_S
        quiet_since, seen = time.monotonic(), node.received
        while (time.monotonic() < t_give_up and time.monotonic() - quiet_since < 0.1
               and not node.failed and not node.caught_up()):
            executor.spin_once(timeout_sec=0.01)
            if node.received != seen:          # still taking messages published before the stop
                seen, quiet_since = node.received, time.monotonic()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return reason[0] if reason else ("failed" if node.failed else "shutdown")


def run(overrides: dict | None = None, run_config_text: str | None = None, args: list[str] | None = None) -> int:
    """Run a recorder in this process until stopped; returns the exit code
    (0 closed cleanly, 1 a write failed, 2 bad parameters or run file)."""
    from ..model.config import ConfigError

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = RecorderNode(run_config_text=run_config_text,
                                parameter_overrides=parameter_overrides(overrides))
        except (UserError, ConfigError) as exc:
            print(f"recorder: error: {exc}", file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        why = spin_until_stopped(node, executor, float(node.p["duration"]))
        node.get_logger().info(f"stopping ({why})")
        node.close()
        return 1 if node.failed else 0
    finally:
        if node is not None:
            try:
                node.close()
            except Exception as exc:  # report, keep shutting down
                print(f"recorder: error closing bag: {exc}", file=sys.stderr)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main(args: list[str] | None = None) -> int:
    return main_on_this_host(run, args)


if __name__ == "__main__":
    sys.exit(main())


#: short name
Recorder = RecorderNode
