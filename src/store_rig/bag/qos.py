"""Offered QoS profiles as rosbag2 stores them (metadata version 9), read in every layout.

A profile is a plain dict::

    {history: keep_last, depth: 10, reliability: reliable, durability: volatile,
     deadline: {sec, nsec}, lifespan: {sec, nsec}, liveliness: automatic,
     liveliness_lease_duration: {sec, nsec}, avoid_ros_namespace_conventions: false}

``metadata.yaml`` holds the list of a topic's offered profiles as a YAML sequence; the MCAP
channel's ``offered_qos_profiles`` user-data entry holds the same list as YAML text.
An infinite duration is ``{sec: 9223372036, nsec: 854775807}`` (RMW_DURATION_INFINITE).

Older layouts are read too (:func:`load` normalises them to the form above): metadata
versions 4-8 and Humble/Iron MCAP channels store the list as YAML *text* with the policies as
rmw enum *integers* (``reliability: 1``); Foxy-era recordings wrote "infinite" as the RMW's
own largest value (``{sec: 2147483647, nsec: 4294967295}`` Fast DDS, ``2**63-1`` ns Cyclone,
``{sec: 2147483647, nsec: 2147483647}`` Connext), read here as infinite as rosbag2 does.

:func:`from_profile` reads any object with the attributes of ``rclpy.qos.QoSProfile`` (so
this module itself needs no rclpy); :func:`to_kwargs` turns a profile back into keyword
arguments for ``QoSProfile``.
"""
from __future__ import annotations

from typing import Any

import yaml

from ..util import yamlio

INFINITE_SEC = 9223372036
INFINITE_NSEC = 854775807
INFINITE_NS = INFINITE_SEC * 1_000_000_000 + INFINITE_NSEC

# rmw enum values -> rosbag2 v9 names
HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
LIVELINESS = {0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic", 4: "unknown", 5: "best_available"}


def _duration(value: Any) -> dict:
    """rclpy Duration (``.nanoseconds``), int ns or None -> {sec, nsec}; >= 2**63-1 ns is infinite."""
    if value is None:
        ns = 0
    elif isinstance(value, int):
        ns = value
    else:
        ns = int(value.nanoseconds)
    if ns >= INFINITE_NS or ns < 0:
        return {"sec": INFINITE_SEC, "nsec": INFINITE_NSEC}
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _name(table: dict, value: int) -> str:
    return table.get(int(value), "unknown")


def from_profile(profile: Any) -> dict:
    """A QoSProfile-like object -> rosbag2 v9 profile dict."""
    return {
        "history": _name(HISTORY, profile.history),
        "depth": int(profile.depth),
        "reliability": _name(RELIABILITY, profile.reliability),
        "durability": _name(DURABILITY, profile.durability),
        "deadline": _duration(profile.deadline),
        "lifespan": _duration(profile.lifespan),
        "liveliness": _name(LIVELINESS, profile.liveliness),
        "liveliness_lease_duration": _duration(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


class NoAliasDumper(yaml.SafeDumper):
    """Safe YAML dumper that writes repeated objects in full (no &anchors / *aliases)."""

    def ignore_aliases(self, data: object) -> bool:
        return True


def dump(profiles: list[dict]) -> str:
    """YAML text of a profile list (the MCAP channel user-data value); '' for none."""
    if not profiles:
        return ""
    return yaml.dump(list(profiles), Dumper=NoAliasDumper, sort_keys=False,
                     default_flow_style=False).strip()


#: durations older RMWs reported as "infinite" ({sec, nsec})
_FOXY_INFINITE = {(2147483647, 4294967295), (2147483647, 2147483647), (9223372036, 854775807)}
_POLICIES = {"history": HISTORY, "reliability": RELIABILITY, "durability": DURABILITY,
             "liveliness": LIVELINESS}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def load(value: object) -> list[dict]:
    """A profile list from metadata.yaml (sequence, or YAML text before version 9) or MCAP
    user data (YAML text), normalised to the version 9 form (policy names, {sec, nsec}).

    Raises ValueError when the value is not a list of mappings.
    """
    if not value:
        return []
    if isinstance(value, str):
        value = yamlio.safe_load(value) or []
    if not isinstance(value, list) or not all(isinstance(p, dict) for p in value):
        raise ValueError(f"offered_qos_profiles: expected a list of mappings, got {value!r:.80}")
    return [normalise(p) for p in value]


def normalise(profile: dict) -> dict:
    """One profile with rmw enum integers replaced by their names and old infinite durations
    by RMW_DURATION_INFINITE; names and other keys are kept as they are."""
    out = dict(profile)
    for key, table in _POLICIES.items():
        v = out.get(key)
        if isinstance(v, int) and not isinstance(v, bool):
            out[key] = table.get(v, "unknown")
        elif isinstance(v, str):
            out[key] = v.lower()
    for key in _DURATIONS:
        d = out.get(key)
        if isinstance(d, dict):
            sec, nsec = d.get("sec"), d.get("nsec")
            if (sec, nsec) in _FOXY_INFINITE or (isinstance(sec, int) and isinstance(nsec, int)
                                                 and sec * 1_000_000_000 + nsec >= INFINITE_NS):
                out[key] = {"sec": INFINITE_SEC, "nsec": INFINITE_NSEC}
    return out


def playback_policies(profiles: list[dict]) -> dict:
    """Reliability and durability to offer when replaying a topic recorded with ``profiles``.

    As rosbag2 does: if every recorded offer agrees, use it; otherwise reliable/volatile.
    Returns ``{"reliability": name, "durability": name}``.
    """
    rel = {p.get("reliability") for p in profiles} - {"unknown", "system_default", None}
    dur = {p.get("durability") for p in profiles} - {"unknown", "system_default", None}
    return {
        "reliability": rel.pop() if len(rel) == 1 else "reliable",
        "durability": dur.pop() if len(dur) == 1 else "volatile",
    }


def dedupe(profiles: list[dict]) -> list[dict]:
    """Profiles without repetitions, order kept."""
    out: list[dict] = []
    for p in profiles:
        if p not in out:
            out.append(p)
    return out
