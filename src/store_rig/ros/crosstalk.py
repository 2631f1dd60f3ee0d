"""Another run's data on a node's input, said loudly (ERROR on /diagnostics and in the log).

Runs share nothing but the ROS domain: each has its own namespace (:mod:`store_rig.ros.names`)
and run id.  When two meet anyway (two runs started with the same ``--namespace``, a bag played
into a live rig, a stray publisher), an input carries blocks of both and the node would be
driven by the other run's data.  :class:`InputGuard` notices it by three signs:

- a second publisher on a stream input (every stream of a run has exactly one);
- a block whose ``first_sample`` does not continue the stream (behind or repeating it);
- RunConditions carrying another run id than this run's (its own, or the first one heard).

Each sign is logged at ERROR level once per input; the node's /diagnostics status stays ERROR
(with the number of occurrences) for the rest of the run.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticStatus

from .names import join

if TYPE_CHECKING:
    from rclpy.node import Node


class InputGuard:
    """Watches the inputs of ``node``; ``run_id``: this run's id ("" = take the first heard)."""

    def __init__(self, node: Node, run_id: str = ""):
        self.node = node
        self.run_id = run_id
        self.streams: list = []
        self.problems: dict = {}        # (sign, topic) -> text of its latest occurrence
        self.count = 0

    def watch(self, *subscriptions) -> None:
        """Stream subscriptions that must have one publisher only."""
        self.streams.extend(subscriptions)

    def check_publishers(self) -> None:
        for s in self.streams:
            pubs = self.node.get_publishers_info_by_topic(s.topic_name)
            if len(pubs) > 1:
                who = ", ".join(sorted(join(p.node_namespace, p.node_name) for p in pubs))
                self._report(("publishers", s.topic_name), f"{len(pubs)} publishers on {s.topic_name} ({who}): "
                             "another run's data reaches this input")

    def out_of_sequence(self, topic: str, k0: int, expected: int) -> None:
        """A block at sample ``k0`` where the stream stands at ``expected`` (> ``k0``)."""
        self._report(("sequence", topic), f"{topic}: block at sample {k0} does not continue the stream "
                     f"(at sample {expected}): another run publishes on this input")

    def conditions(self, topic: str, run_id: str) -> None:
        """RunConditions of run ``run_id`` heard on ``topic``."""
        if not run_id:
            return
        if not self.run_id:
            self.run_id = run_id
        elif run_id != self.run_id:
            self._report(("run_id", topic), f"{topic}: RunConditions of run {run_id!r}, this run is "
                         f"{self.run_id!r}: another run publishes on this input")

    def _report(self, key: tuple[str, str], text: str) -> None:
        self.count += 1
        if key not in self.problems:
            self.node.get_logger().error(text)
        self.problems[key] = text           # the latest (graph names complete once discovered)

    def status(self, level: int, message: str) -> tuple[int, str]:
        """A node's ``(level, message)``, ERROR while another run's data has been heard."""
        self.check_publishers()
        if not self.problems:
            return level, message
        return DiagnosticStatus.ERROR, (f"another run's data on the inputs ({self.count} times): "
                                        + "; ".join(self.problems.values()))
