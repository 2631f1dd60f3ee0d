"""Raw subscriptions read in batches, on a timer, instead of one executor callback each.

An executor wakes its thread for every message: with rclpy that costs about 50 us of CPU per
message with the EventsExecutor and 240 us with the SingleThreadedExecutor (4 streams of
400 blocks, measured on this project's 2-core host), more than a viewer's own work on it.  A
:class:`BatchReader` leaves its subscriptions' messages in their DDS reader queues and takes
them all at once when asked (:meth:`take`, from a timer of the caller's node): about 8 us per
message for the take itself, and one wake-up per batch.  The queue depth bounds a batch (the
subscription's QoS), and what waits longer than that depth is overwritten as it would be for a
slow callback.

The subscriptions belong to a helper node (``<name>_streams`` in the caller's namespace, no
parameter services, no rosout, no global arguments) that is never added to an executor, so no
executor takes their messages.  Topic names are resolved by the caller's node first, so its
namespace and remappings apply.  The take is rclpy's own (``Subscription.handle.take_message``,
what its executors call; rclpy 7, ROS 2 Jazzy).

:meth:`BatchReader.follow_clock` does the same for the node's ``/clock`` with ``use_sim_time``:
rclpy's TimeSource takes every /clock message through the executor (about 170 us of CPU each
in the viewer, measured: as much as all its block streams' batches), so the reader takes over
that subscription, same topic and QoS, and hands the newest message of each batch to the
TimeSource (:meth:`take_clock`).  The node's clock then advances in batch steps.
"""
from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from builtin_interfaces.msg import Time
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile
    from rclpy.subscription import Subscription


def _never(data: bytes) -> None:      # no executor ever runs it
    raise AssertionError("a batch-read subscription has no callback")


class BatchReader:
    """Raw (CDR bytes) subscriptions of ``node`` whose messages are taken in batches."""

    def __init__(self, node: Node):
        self.node = node
        self._reader = Node(f"{node.get_name()}_streams", namespace=node.get_namespace(), context=node.context,
                            use_global_arguments=False, start_parameter_services=False, enable_rosout=False)
        self._clock: Subscription | None = None
        self._time_source = None

    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile) -> Subscription:
        """A raw subscription to ``topic`` as ``node`` resolves it (namespace, remappings)."""
        name = self.node.resolve_topic_name(topic)
        return self._reader.create_subscription(msg_type, name, _never, qos, raw=True)

    @staticmethod
    def take(sub: Subscription) -> list[bytes]:
        """Every message waiting on ``sub``, oldest first (CDR bytes)."""
        out: list[bytes] = []
        handle = sub.handle
        with handle:
            while (taken := handle.take_message(sub.msg_type, True)) is not None:
                out.append(taken[0])
        return out

    def follow_clock(self) -> bool:
        """Take over the node's /clock subscription (see the module docstring); False when
        the node does not follow /clock (``use_sim_time`` false) or rclpy's TimeSource is not
        the one known here, and the node keeps it."""
        source = getattr(self.node, "_time_source", None)
        sub = getattr(source, "_clock_sub", None)
        if source is None or sub is None or not callable(getattr(source, "clock_callback", None)):
            return False
        self._clock = self._reader.create_subscription(Clock, sub.topic_name, _never, sub.qos_profile, raw=True)
        self.node.destroy_subscription(sub)
        source._clock_sub = None     # its use_sim_time switch sees no subscription of its own
        self._time_source = source
        return True

    def take_clock(self) -> None:
        """Hand the newest /clock message waiting, if any, to the node's TimeSource."""
        if self._clock is None or self._time_source is None:
            return
        msgs = self.take(self._clock)
        if msgs:
            sec, nanosec = struct.unpack_from("<iI", msgs[-1], 4)     # CDR: encapsulation, then Time
            self._time_source.clock_callback(Clock(clock=Time(sec=sec, nanosec=nanosec)))

    def unsubscribe(self, sub: Subscription) -> None:
        self._reader.destroy_subscription(sub)

    def destroy(self) -> None:
        self._reader.destroy_node()
