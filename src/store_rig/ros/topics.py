"""Topic names and QoS profiles of the suite: one place, used by every node and tool.

Stream topics carry blocks of samples (see the .msg files); in the real-time mode they use
the sensor-data profile (best effort, shallow), as a DAQ stream would; in the deterministic
sim-time mode nothing may be lost, so they are reliable with a queue deeper than the
lockstep window.  Commands and results are always reliable; run conditions and lockstep
acknowledgements are transient-local so a late joiner gets the latest value.

Names are relative, resolved in each node's namespace (:mod:`store_rig.ros.names`).
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from .names import (  # noqa: F401
    AIRSPEED_COMMAND,
    CLOCK,
    CONDITIONS,
    DIAGNOSTICS,
    GUST,
    GUST_COMMAND,
    IDENT_LIFT,
    IDENT_MOMENT,
    LCO_STATUS,
    LOCKSTEP_ACK,
    LOCKSTEP_JOIN,
    PLANT_STATE,
    SENSOR_PREFIX,
    private,
)

SENSOR_CHANNELS = ("rvdt_plunge", "rvdt_pitch", "accel_plunge", "accel_pitch", "gust_probe")


def sensor_topic(channel: str) -> str:
    return SENSOR_PREFIX + channel


#: Stream topics of the suite (those a lockstep recorder counts blocks on), relative names.
STREAM_TOPICS = (GUST, PLANT_STATE) + tuple(sensor_topic(c) for c in SENSOR_CHANNELS)

LOCKSTEP_DEPTH = 1000


def stream_qos(deterministic: bool) -> QoSProfile:
    """QoS of the block streams: sensor-data profile live, reliable deep queue in lockstep."""
    if not deterministic:
        return qos_profile_sensor_data
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


#: Commands and results: reliable, moderate queue.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: Latest-value topics (run conditions, lockstep acks): reliable, transient local.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Reader of the lockstep acknowledgements: transient local like the writers, deep queue.
ACK_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: /clock: reliable so that a lockstep subscriber never misses a tick.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
