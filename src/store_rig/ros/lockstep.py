"""Lockstep flow control for the deterministic (sim-time) mode.

The time master (the gust generator) publishes block b, and /clock at its first sample,
only while ``b < min_p(blocks_done_p) + window`` over the configured participants, so no
queue ever holds more than ``window`` blocks and nothing is dropped however slow a
participant is.  Participants publish :class:`store_rig_msgs.msg.LockstepAck` after each
block they have fully processed, and re-send the latest one periodically (the topic is
transient-local as well, so a master that joins late still hears it).

Participants are named relative to the master's namespace (``store_plant`` is
``<ns>/store_plant``) or fully qualified, and acknowledge on ``lockstep/ack`` in their own
namespace, so a run in ``/rig1`` waits only for the nodes of ``/rig1``.

A node not in the master's list can ask to be waited for: it publishes its fully qualified
name on ``lockstep/join`` (std_msgs/String, transient-local) as soon as it starts
(:class:`LockstepParticipant` with ``joining=True``), before it is ready.  A master with
participants that hears this before its first block (or sees a writer of that topic in the
graph: the message may still be on the way) takes the node into the run, waits for
its "ready" (0) like the others', and drops it with a warning if that does not come within
``JOIN_TIMEOUT_S``.  So a recorder started by hand (``ros2 run store_rig recorder``) beside a
suite of ``ros2 run`` nodes holds the run's start until it has subscribed to every stream,
and in sim time the master never runs ahead of it; one that starts after the first block
records what it can, as before.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Iterable

from std_msgs.msg import String
from store_rig_msgs.msg import LockstepAck

from . import topics
from .names import join

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.subscription import Subscription

#: s (wall): a node that asked to join and has not acknowledged "ready" this long after is
#: dropped from the run (with a warning)
JOIN_TIMEOUT_S = 30.0
#: s (wall): a master that takes joiners does not start before it has existed this long, so
#: that DDS has discovered a node that was started just before it (or with it) and delivered
#: its join: the other participants' "ready" can come sooner than that
JOIN_WINDOW_S = 1.5
#: s (wall): how long the start waits for the graph to name the node of a join writer it
#: shows without one (or for that writer's message): the node's information follows its
#: endpoints within milliseconds; taken by its placeholder name, such a writer held a run
#: 30 s (JOIN_TIMEOUT_S) for a participant that does not exist
UNNAMED_WAIT_S = 1.5
_UNKNOWN_NODE, _UNKNOWN_NAMESPACE = "_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_"


class LockstepParticipant:
    """Acknowledges processed blocks on behalf of ``node``."""

    def __init__(self, node: Node, resend_period: float = 0.5, joining: bool = False):
        self.node = node
        self.name = node.get_fully_qualified_name()
        self.blocks_done = 0
        self.ready = not joining
        self.pub = node.create_publisher(LockstepAck, topics.LOCKSTEP_ACK, topics.LATCHED)
        if joining:
            self._join_pub = node.create_publisher(String, topics.LOCKSTEP_JOIN, topics.LATCHED)
            self._join_pub.publish(String(data=self.name))
        self._timer = node.create_timer(resend_period, self._send, clock=_steady_clock())
        self._send()

    def start(self) -> None:
        """A joining participant is ready: acknowledge 0."""
        if not self.ready:
            self.ready = True
            self._send()

    def done(self, blocks_done: int) -> None:
        """Report that ``blocks_done`` blocks are complete (monotonic)."""
        if blocks_done > self.blocks_done:
            self.blocks_done = blocks_done
            self._send()

    def _send(self) -> None:
        if not self.ready:
            return
        msg = LockstepAck()
        msg.node = self.name
        msg.blocks_done = self.blocks_done
        self.pub.publish(msg)


class ParticipantGate:
    """Makes ``node`` a lockstep participant (ack 0: ready) only once it can hear its inputs.

    ``required``: subscriptions that must have a matched publisher; ``optional``: ones waited
    for at most ``optional_timeout`` s (wall) after the required ones matched (a replayed bag
    may lack the run conditions, say), then the node joins without them and warns.  A master
    that started before a participant's subscription matched would lose, with a volatile
    stream, the first blocks, and with a transient-local one (the run conditions) deliver them
    late, after blocks they govern.  ``ready(started)``: True once joined; ``started`` (blocks
    already received) joins at once.
    """

    def __init__(self, node: Node, required: Iterable[Subscription], optional: Iterable[Subscription] = (),
                 optional_timeout: float = 5.0):
        self.node = node
        self.required = list(required)
        self.optional = list(optional)
        self.timeout = float(optional_timeout)
        self.participant: LockstepParticipant | None = None
        self._t_required: float | None = None

    def ready(self, started: bool = False) -> bool:
        if self.participant is not None:
            return True
        if not started:
            if not all(s.get_publisher_count() > 0 for s in self.required):
                return False
            now = time.monotonic()
            if self._t_required is None:
                self._t_required = now
            late = [s.topic_name for s in self.optional if s.get_publisher_count() == 0]
            if late and now - self._t_required < self.timeout:
                return False
            if late:
                self.node.get_logger().warn(f"lockstep without {', '.join(late)}: no publisher "
                                            f"{self.timeout:g} s after the streams matched")
            else:
                self.node.get_logger().info("lockstep participant: every input has a publisher")
        self.participant = LockstepParticipant(self.node)
        return True

    def done(self, blocks_done: int) -> None:
        self.ready(started=True)
        assert self.participant is not None  # ready(started=True) makes it
        self.participant.done(blocks_done)


class LockstepMaster:
    """Tracks participants' acknowledgements for the time master."""

    def __init__(self, node: Node, participants: Iterable[str], window: int = 8):
        self.node = node
        self.participants: dict[str, int | None] = {_fq(p, node.get_namespace()): None for p in participants}
        self.window = int(window)
        # nodes that asked to join (fully qualified name -> monotonic s when heard); only a
        # master that waits for participants at all takes joiners, and only before it starts
        self.joined: dict[str, float] = {}
        self.dropped: set[str] = set()         # joiners that were not ready in time
        self.joinable = bool(self.participants)
        self.t_created = time.monotonic()
        self.t_unnamed: float | None = None     # since when a join writer's node has no name in the graph
        # transient-local, so acks sent before we joined arrive too; a deep queue, because all
        # participants share this one reader and simultaneous acks must not displace each other
        node.create_subscription(LockstepAck, topics.LOCKSTEP_ACK, self._on_ack, topics.ACK_READER)
        node.create_subscription(String, topics.LOCKSTEP_JOIN, self._on_join, topics.ACK_READER)

    def _on_join(self, msg: String) -> None:
        self._take_joiner(msg.data)

    def _take_joiner(self, name: str) -> None:
        if self.joinable and name not in self.participants and name not in self.dropped:
            self.participants[name] = None
            self.joined[name] = time.monotonic()
            self.node.get_logger().info(f"lockstep: {name} asked to be waited for; it is a participant of this run")

    def _on_ack(self, msg: LockstepAck) -> None:
        if msg.node in self.participants:
            prev = self.participants[msg.node]
            self.participants[msg.node] = msg.blocks_done if prev is None else max(prev, msg.blocks_done)

    def close_joining(self) -> None:
        """The run starts: no node joins from now on."""
        self.joinable = False

    def _expire(self) -> None:
        """Drop joiners that did not acknowledge "ready" within JOIN_TIMEOUT_S."""
        now = time.monotonic()
        for name, t in list(self.joined.items()):
            if self.participants.get(name) is None and now - t > JOIN_TIMEOUT_S:
                del self.participants[name]
                del self.joined[name]
                self.dropped.add(name)
                self.node.get_logger().warn(f"lockstep: {name} asked to join but was not ready after "
                                            f"{JOIN_TIMEOUT_S:g} s; running without it")

    def join_window_open(self) -> bool:
        """A master that takes joiners is younger than JOIN_WINDOW_S: it waits before starting."""
        return self.joinable and time.monotonic() - self.t_created < JOIN_WINDOW_S

    def _graph_joiners(self) -> None:
        """Before the start, a writer on lockstep/join that the graph shows counts as a join
        even while its transient-local message is still on the way.  A writer whose node the
        graph does not know yet (rmw names it _NODE_NAME_UNKNOWN_ until the node's
        information arrives) is no joiner by that name: the start waits for its name, or its
        message, at most UNNAMED_WAIT_S."""
        if not self.joinable:
            return
        topic = self.node.resolve_topic_name(topics.LOCKSTEP_JOIN)
        unnamed = False
        for e in self.node.get_publishers_info_by_topic(topic):
            if e.node_name == _UNKNOWN_NODE or e.node_namespace == _UNKNOWN_NAMESPACE:
                unnamed = True
            else:
                self._take_joiner(join(e.node_namespace, e.node_name))
        if not unnamed:
            self.t_unnamed = None
        elif self.t_unnamed is None:
            self.t_unnamed = time.monotonic()

    def _unnamed_pending(self) -> bool:
        return self.t_unnamed is not None and time.monotonic() - self.t_unnamed < UNNAMED_WAIT_S

    @property
    def ready(self) -> bool:
        """Every participant has been heard from (and the join window is closed)."""
        self._graph_joiners()
        self._expire()
        return (all(v is not None for v in self.participants.values()) and not self.join_window_open()
                and not self._unnamed_pending())

    def missing(self) -> list[str]:
        self._graph_joiners()
        self._expire()
        return [p for p, v in self.participants.items() if v is None]

    def min_done(self) -> int:
        if not self.participants:
            return 2 ** 63          # nobody to wait for
        vals = [v for v in self.participants.values() if v is not None]
        return min(vals) if len(vals) == len(self.participants) else 0

    def may_publish(self, block: int) -> bool:
        """Whether block index ``block`` (0-based) may be published now."""
        return self.ready and block < self.min_done() + self.window

    def all_done(self, blocks: int) -> bool:
        return self.ready and self.min_done() >= blocks


def _fq(name: str, namespace: str) -> str:
    """Fully qualified node name: ``name`` as given if absolute, else in ``namespace``."""
    return name if name.startswith("/") else join(namespace, name)


def _steady_clock():
    from rclpy.clock import Clock, ClockType

    return Clock(clock_type=ClockType.STEADY_TIME)
