"""AeroCoefficients and LcoStatus carry their cycle counter in the ``cycle`` field (frame_id
empty); bags recorded before (counter in ``header.frame_id`` as "cycle N") are still read, in
their own layout, recognised by the schema stored in the bag.

The new layout is serialized by the ROS type support (rclpy), the old one by the project's
CDR writer from the old field list, and both are decoded by the replay's readers.
"""
from __future__ import annotations

import math

import numpy as np
from rclpy.serialization import serialize_message
from store_rig_msgs.msg import AeroCoefficients, LcoStatus, RunConditions

from store_rig.bag.decode import decode_aero_coefficients, decode_lco_status
from store_rig.bag.msg_layout import legacy_layout
from store_rig.bag.schema import msg_text
from store_rig.nodes.lco_detector import status_message
from store_rig.nodes.online_identifier import report_message
from store_rig.util.cdr import CdrWriter


def _old_lco(cycle: int) -> bytes:
    """LcoStatus as the nodes wrote it before the cycle field."""
    w = CdrWriter()
    w.header(1_500_000_000, f"cycle {cycle}")
    w.prim("B", 1, 3)
    w.string("limit_cycle")
    w.string("rvdt_pitch")
    for v in (27.0, 0.1, 0.07):
        w.prim("d", 8, v)
    w.f64_sequence([1.6])
    w.prim("d", 8, 0.0)
    w.prim("d", 8, 12.5)
    w.f64_sequence([0.1, 0.2])
    w.f64_sequence([0.2, 0.1])
    w.prim("d", 8, math.nan)
    w.prim("d", 8, math.nan)
    return w.data()


def test_schema_tells_the_layouts_apart():
    assert not legacy_layout(msg_text("store_rig_msgs/msg/LcoStatus"))
    assert not legacy_layout(msg_text("store_rig_msgs/msg/AeroCoefficients"))
    old = "std_msgs/Header header\nuint8 classification\nstring label\n"
    assert legacy_layout(old)
    # a nested type's field named cycle does not count (only the top-level definition)
    assert legacy_layout(old + "=" * 80 + "\nMSG: pkg/Other\nint32 cycle\n")


def test_lco_status_new_and_old_layout():
    class Rep:
        t, cycle, classification, airspeed = 1.5, 12, "limit_cycle", 27.0
        amplitude_peak, amplitude_rms, frequencies, growth_rate, onset_time = 0.1, 0.07, [1.6], 0.0, 12.5
        poincare = np.array([[0.1, 0.2], [0.2, 0.1]])

    class Pred:
        u_zw = u_zw_std = math.nan

    msg = status_message(Rep, "rvdt_pitch", 0, Pred)
    assert msg.cycle == 12 and msg.header.frame_id == ""
    new = decode_lco_status(serialize_message(msg))
    old = decode_lco_status(_old_lco(12), legacy=True)
    for m in (new, old):
        assert (m.cycle, m.header.frame_id, m.label, m.channel, m.onset_time) == (12, "", "limit_cycle", "rvdt_pitch", 12.5)
        assert list(m.poincare_y) == [0.2, 0.1]


def test_aero_coefficients_cycle_field():
    class Rep:
        index, k1, coefficient, airspeed, theta0, frequency, snr = 7, 800, "L", 25.7, 0.0, 4.29, 40.0

    class Res:
        method, valid, reason, cycles, names = "output_error", True, "", 4, ["lambda", "delta", "s"]
        values, stderr, scatter = np.array([0.16, 1.5, 2.2]), np.zeros(3), np.zeros(3)
        loop_alpha = loop_measured = loop_simulated = np.zeros(2)
        condition_number = 8.6

    msg = report_message(Rep, Res, 0, 800.0)
    assert isinstance(msg, AeroCoefficients) and msg.cycle == 7 and msg.header.frame_id == ""
    m = decode_aero_coefficients(serialize_message(msg))
    assert (m.cycle, m.method, list(m.names), m.snr) == (7, "output_error", ["lambda", "delta", "s"], 40.0)
    assert LcoStatus.get_fields_and_field_types()["cycle"] == "int32"     # -1: a report without a cycle


def test_player_leaves_out_a_topic_of_the_old_layout(ros_env, tmp_path):
    import rclpy

    from store_rig.bag import BagWriter
    from store_rig.nodes.player import Player

    new = msg_text("store_rig_msgs/msg/LcoStatus")
    old = "\n".join(ln for ln in new.splitlines() if not ln.startswith("int32 cycle"))
    assert legacy_layout(old)
    path = tmp_path / "old_bag"
    w = BagWriter(path)
    w.add_topic("/lco/status", "store_rig_msgs/msg/LcoStatus", schema_text=old)
    w.add_topic("/store_plant/conditions", "store_rig_msgs/msg/RunConditions")
    w.write("/lco/status", _old_lco(3), 1_000)
    w.write("/store_plant/conditions", serialize_message(RunConditions()), 2_000)
    w.close()
    rclpy.init()
    try:
        node = Player({"bag": str(path)})
        assert set(node.pubs) == {"/store_plant/conditions"}      # the old layout would be misread
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
