"""Names of a run: its topics relative to the run's namespace, its namespace and run id, and
how the offline tools find a run's topics in a bag.  No ROS imports (the offline tools use it).

Every topic of a run is a relative name, resolved in the node's namespace as ROS resolves any
name: a node's own outputs and commands are private (store_plant's ``~/state`` is
``<ns>/store_plant/state``) and its readers name the publisher (``store_plant/state``), so
``-r __ns:=/rig1`` moves a whole rig and ``-r __node:=plant_a`` moves that node's topics (its
readers then remap ``store_plant/state:=plant_a/state``, as with any ROS package).  Two names
stay absolute: ``/diagnostics`` (ROS convention: one aggregated topic) and ``/clock`` (the
time source of every node reads it); ``store-rig launch`` remaps ``/clock`` into the run's
namespace (``-r /clock:=<ns>/clock``) so two sim-time runs on one domain keep their clocks.
"""
from __future__ import annotations

import os
import re
import socket
import time
from typing import Iterable

from ..errors import UserError

CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
GUST = "gust_generator/gust"
GUST_COMMAND = "gust_generator/command"
PLANT_STATE = "store_plant/state"
CONDITIONS = "store_plant/conditions"
AIRSPEED_COMMAND = "store_plant/airspeed_command"
SENSOR_PREFIX = "sensors/"
LOCKSTEP_ACK = "lockstep/ack"
LOCKSTEP_JOIN = "lockstep/join"
IDENT_LIFT = "identification/lift"
IDENT_MOMENT = "identification/moment"
LCO_STATUS = "lco/status"

#: the run's topics (relative), by which a bag's namespace is recognised
RUN_TOPICS = (GUST, GUST_COMMAND, PLANT_STATE, CONDITIONS, AIRSPEED_COMMAND, LOCKSTEP_ACK, LOCKSTEP_JOIN,
              IDENT_LIFT, IDENT_MOMENT, LCO_STATUS)

_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def private(topic: str) -> str:
    """The name under which the node that owns ``topic`` (``<node>/<name>``) uses it: ``~/<name>``."""
    return "~/" + topic.split("/", 1)[1]


def join(namespace: str, name: str) -> str:
    """``name`` (relative) in ``namespace`` ("/" or "" for the root), as an absolute name."""
    return namespace.rstrip("/") + "/" + name


def namespace(text: str) -> str:
    """A valid absolute ROS namespace from ``text`` ("rig1" -> "/rig1", "/" stays "/");
    raises :class:`UserError` naming what is wrong."""
    inner = text.strip().strip("/")
    tokens = inner.split("/") if inner else []
    for t in tokens:
        if not _TOKEN.match(t):
            raise UserError(f"--namespace {text!r}: {t!r} is not a valid ROS name token "
                            "(letters, digits and _, not starting with a digit)")
    return "/" + "/".join(tokens)


def is_node_name(text: str) -> bool:
    """Whether ``text`` is a ROS node name, relative or fully qualified: '/'-separated valid
    tokens (letters, digits and _, not starting with a digit), one leading '/' at most."""
    body = text[1:] if text.startswith("/") else text
    return bool(body) and all(_TOKEN.match(t) for t in body.split("/"))


def new_run_id(run_name: str) -> str:
    """A run id unique on this domain: run name, host, process id and start time (a valid ROS
    name token, so it can be the run's namespace)."""
    raw = f"{run_name}_{socket.gethostname().split('.')[0]}_{os.getpid()}_{time.strftime('%Y%m%d%H%M%S')}"
    token = re.sub(r"[^A-Za-z0-9_]", "_", raw)
    return token if _TOKEN.match(token) else "run_" + token


# -- bags ----------------------------------------------------------------------------------
def _namespace_of(topic: str) -> str | None:
    """The namespace under which ``topic`` is one of the run's topics ("" for the root), or None."""
    head, _, leaf = topic.rpartition("/")
    if head.endswith("/" + SENSOR_PREFIX.rstrip("/")) or head == "/" + SENSOR_PREFIX.rstrip("/"):
        return head[: -len(SENSOR_PREFIX)]
    for rel in RUN_TOPICS:
        if topic.endswith("/" + rel):
            return topic[: -len(rel) - 1]
    return None


def bag_namespace(topic_names: Iterable[str], path: str | os.PathLike[str] = "bag") -> str:
    """The namespace ("" for the root) under which a bag's run topics lie.

    Raises :class:`UserError` naming the namespaces when the bag holds runs of several (each
    run of ``store-rig launch`` has its own; a recorder of the whole domain may mix them)."""
    found = {ns for ns in map(_namespace_of, topic_names) if ns is not None}
    if len(found) > 1:
        raise UserError(f"{path}: the bag holds the topics of several runs, in namespaces "
                        + ", ".join(sorted(n or "/" for n in found)) + "; record one run per bag")
    return found.pop() if found else ""


class BagTopics:
    """The run's topic names as they are in a bag recorded in namespace ``ns`` ("" = root)."""

    def __init__(self, ns: str = ""):
        self.ns = ns.rstrip("/")

    @classmethod
    def of(cls, topic_names: Iterable[str], path: str | os.PathLike[str] = "bag") -> "BagTopics":
        return cls(bag_namespace(list(topic_names), path))

    def name(self, rel: str) -> str:
        return join(self.ns, rel)

    def sensor(self, channel: str) -> str:
        return self.name(SENSOR_PREFIX + channel)

    @property
    def sensor_prefix(self) -> str:
        return self.name(SENSOR_PREFIX)
