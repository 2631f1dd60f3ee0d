"""Which clock a node runs on: ``use_sim_time`` follows the run's mode unless the user set it.

A sim-time run is stamped from 0 by the time master's ``/clock``; a node of it on the wall
clock would stamp its /diagnostics (and a recorder its log times) at ~1.8e9 s beside streams
at 0-20 s, so one bag would mix two clocks.  Started by ``store-rig launch`` every node gets
``use_sim_time`` in its parameters file; started by ``ros2 run`` with only ``run_config``
it now follows ``run.mode`` too.  An explicit ``-p use_sim_time:=...`` (or a parameters-file
entry) wins.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from rclpy.parameter import Parameter

if TYPE_CHECKING:
    from rclpy.node import Node

USE_SIM_TIME = "use_sim_time"


def follow_run_mode(node: Node, sim_time: bool) -> bool:
    """Set ``use_sim_time`` of ``node`` to ``sim_time`` unless given explicitly; returns the
    value in force.  (rclpy keeps the values given on the command line, in a parameters file
    or as ``parameter_overrides`` in ``Node._parameter_overrides``.)"""
    if USE_SIM_TIME not in getattr(node, "_parameter_overrides", {}):
        if node.get_parameter(USE_SIM_TIME).value != bool(sim_time):
            node.set_parameters([Parameter(USE_SIM_TIME, value=bool(sim_time))])
    return bool(node.get_parameter(USE_SIM_TIME).value)
