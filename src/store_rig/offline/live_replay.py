"""``store-rig play <bag> --live``: a recorded run served as the live view serves a live one.

The bag's messages go out in log-time order on a :class:`store_rig.monitor.live_view.LiveServer`
(no DDS): each topic under its name relative to the run's namespace, with the schema text
stored in the bag and the recorded CDR bytes, log time = the recorded log time; the derived
channels come from the same :class:`store_rig.monitor.live_view.Derived` (the configured
coefficients from the run configuration stored in the bag, when there is one).  Pacing:
message i goes out at ``t0 + (log_time_i - log_time_0) / rate`` on the monotonic clock
(``rate`` 0: as fast as possible; a client that cannot keep up then has its oldest messages
dropped by the server, see :mod:`store_rig.monitor.live_view`).  No steering: a recording cannot be
steered.
"""
from __future__ import annotations

import time

from ..bag.reader import BagReader
from ..errors import UserError
from ..monitor.live_view import Derived, LiveServer, relative, series_fields
from ..ros.names import CLOCK, LOCKSTEP_ACK, LOCKSTEP_JOIN, BagTopics

#: relative topics a live view does not serve (its clock is the Time capability)
SKIPPED = (CLOCK, "/" + LOCKSTEP_ACK, "/" + LOCKSTEP_JOIN)


def _config(reader: BagReader) -> dict | None:
    from .replay import config_from_bag

    try:
        return config_from_bag(reader)
    except UserError:
        return None          # a bag of another recorder: served without configured coefficients


def wait_for_clients(live: LiveServer, n: int, timeout: float) -> None:
    """Block until ``n`` client subscriptions were made (``timeout`` s at most, then UserError)."""
    end = time.monotonic() + timeout
    while live.subscribers < n:
        if time.monotonic() > end:
            raise UserError(f"play --live: no client subscribed to {live.url} within {timeout:g} s "
                            "(--wait-subscribers)")
        time.sleep(0.02)


def bag_channels(reader: BagReader) -> list[tuple[str, str, str]]:
    """(served name, type, schema text) of the bag's topics, for :class:`LiveServer` ``topics``
    (advertised before anything is served, so a client can subscribe to all of them first)."""
    ns = BagTopics.of(reader.topics, reader.bag).ns
    return [(relative(name, ns), info.type, info.schema_text) for name, info in reader.topics.items()
            if relative(name, ns) not in SKIPPED and info.schema_text]


def serve_bag(reader: BagReader, live: LiveServer, rate: float = 1.0) -> int:
    """Serve every message of ``reader`` on ``live`` at ``rate`` x recorded timing; returns the count."""
    ns = BagTopics.of(reader.topics, reader.bag).ns
    infos = reader.topics
    derived = Derived(series_fields(relative(t, ns) for t in infos), _config(reader), wanted=live.wanted)
    t0 = first = None
    n = 0
    for m in reader.messages():
        rel = relative(m.topic, ns)
        if rel in SKIPPED:
            continue
        if first is None:
            t0, first = time.monotonic(), m.log_time
        if rate > 0:
            assert t0 is not None           # set with first
            delay = t0 + (m.log_time - first) * 1e-9 / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        info = infos[m.topic]
        live.forward(rel, info.type, info.schema_text, m.data, m.log_time)
        live.time(m.log_time)
        live.emit(derived.feed(rel, info.type, m.data))
        n += 1
    return n
