"""A node process whose rclpy teardown blocks still exits, with its code and one line saying so.

rclpy's ``Node.destroy_node`` can wait forever for a handle still "in use" (seen once in CI:
an ``online_identifier`` stuck there after its run, killed by the runner, the run failed).
Here the teardown is made to block on purpose (``Node.destroy_node`` replaced by a sleep in
the child process): the gust generator, run alone in sim time with no participants,
completes its run and must exit 0 within its TEARDOWN_TIMEOUT_S, not hang."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("store_rig_msgs.msg")

from conftest import domain_env  # noqa: E402

CHILD = r"""
import sys, time
import rclpy.node
rclpy.node.Node.destroy_node = lambda self: time.sleep(3600)     # a teardown that never returns
from store_rig.nodes import gust_generator
sys.argv = ["gust_generator", "--ros-args", "-p", "run_config:=identification_lift", "-p", "run.duration:=0.5",
            "-p", "run.mode:=sim_time", "-p", "lockstep_participants:=['']"]
gust_generator.main()
"""


def test_a_blocked_rclpy_teardown_does_not_hold_the_process(tmp_path):
    from store_rig.nodes.common import TEARDOWN_TIMEOUT_S

    with domain_env(tmp_path) as env:
        t0 = time.monotonic()
        out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                             timeout=120, cwd=tmp_path)
        took = time.monotonic() - t0
    assert out.returncode == 0, out.stdout + out.stderr
    assert "rclpy did not release the node" in out.stderr, out.stderr
    assert "run complete" in out.stdout + out.stderr
    assert took < 60 + TEARDOWN_TIMEOUT_S, took
