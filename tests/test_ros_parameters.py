"""The run's settings as ROS parameters, set-points changed at run time, latched conditions.

Real processes: the installed node executables (what ``ros2 run store_rig <node>`` starts)
with a standard ``--params-file`` (``/**: ros__parameters:``) naming an installed run by its
name and setting ``run.*`` / ``gust.*`` over it; this test talks to them through rclpy's
parameter client and plain subscriptions, as ``ros2 param`` and ``ros2 topic echo`` would.
"""
from __future__ import annotations

import math
import subprocess
import time

import pytest
import rclpy  # noqa: E402
import yaml
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from store_rig_msgs.msg import AirspeedCommand, GustCommand, GustState, RunConditions  # noqa: E402

from conftest import REPO, stop_processes
from store_rig.ros import topics  # noqa: E402

LIB = REPO / "ros_ws" / "install" / "store_rig" / "lib" / "store_rig"
#: a late joiner as ``ros2 topic echo`` would subscribe a transient-local topic: it asks for
#: more than one sample, so what it gets is what the writer keeps
LATE_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Client:
    """This test's node: parameter clients, command and conditions subscriptions."""

    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = Node("param_test", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.gust, self.gust_cmds, self.air_cmds, self.cond = [], [], [], []
        self.node.create_subscription(RunConditions, topics.CONDITIONS, self.cond.append, LATE_READER)
        self.node.create_subscription(GustState, topics.GUST, self.gust.append, topics.stream_qos(False))
        self.node.create_subscription(GustCommand, topics.GUST_COMMAND, self.gust_cmds.append, topics.RELIABLE)
        self.node.create_subscription(AirspeedCommand, topics.AIRSPEED_COMMAND, self.air_cmds.append, topics.RELIABLE)

    def params(self, node: str) -> AsyncParameterClient:
        pc = AsyncParameterClient(self.node, node)
        self.until(pc.services_are_ready, 60, f"parameter services of {node}")
        return pc

    def call(self, future, timeout=30.0):
        self.until(future.done, timeout, "a parameter service answer")
        return future.result()

    def until(self, cond, timeout, what):
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                pytest.fail(f"timed out waiting for {what}")
            self.ex.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _start(exe, params, env, log):
    return subprocess.Popen([str(LIB / exe), "--ros-args", "--params-file", str(params)], env=env,
                            stdout=open(log, "wb"), stderr=subprocess.STDOUT, start_new_session=True)


def test_params_file_set_points_and_latched_conditions(ros_env, tmp_path):
    params = tmp_path / "params.yaml"
    bag = tmp_path / "bag"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "run_config": "identification_lift",                 # an installed run, by name
        "run": {"duration": 12.0, "mode": "real_time", "seed": 3},
        "gust": {"frequency": 5.0}}},
        "/recorder": {"ros__parameters": {"bag": str(bag)}}}))
    procs = []
    c = Client()
    try:
        for exe in ("recorder", "store_plant", "sensor_emulator", "gust_generator"):
            procs.append(_start(exe, params, ros_env, tmp_path / f"{exe}.log"))
        gen, plant = c.params("/gust_generator"), c.params("/store_plant")
        # the params file set the run: every node took it over the run file
        for pc in (gen, plant):
            got = c.call(pc.get_parameters(["run.duration", "run.mode", "gust.frequency", "run.airspeed"])).values
            assert [got[0].double_value, got[1].string_value, got[2].double_value, got[3].double_value] == \
                [12.0, "real_time", 5.0, 25.7]
        c.until(lambda: len(c.gust) >= 40, 60, "gust blocks")
        assert {m.frequency_cmd for m in c.gust} == {5.0}
        # a set-point changes at run time, through the command topic (so a bag records it)
        res = c.call(gen.set_parameters([Parameter("gust.frequency", value=6.5)])).results[0]
        assert res.successful, res.reason
        c.until(lambda: c.gust[-1].frequency_cmd == 6.5, 30, "the new gust frequency in the blocks")
        c.until(lambda: c.gust_cmds, 10, "the GustCommand of the parameter change")
        assert c.gust_cmds[-1].frequency == 6.5 and math.isnan(c.gust_cmds[-1].amplitude)
        # a setting the run is built from is read-only, and says so
        res = c.call(gen.set_parameters([Parameter("run.duration", value=3.0)])).results[0]
        assert not res.successful and res.reason == "Trying to set a read-only parameter: run.duration."
        desc = c.call(gen.describe_parameters(["run.duration", "gust.amplitude_deg"])).descriptors
        assert desc[0].read_only and "fixed at start" in desc[0].additional_constraints
        assert not desc[1].read_only and desc[1].floating_point_range[0].to_value == 10.0
        res = c.call(gen.set_parameters([Parameter("gust.amplitude_deg", value=12.0)])).results[0]
        assert not res.successful and "out of range" in res.reason
        # the airspeed set-point of the plant: a step, as an AirspeedCommand on its topic
        res = c.call(plant.set_parameters([Parameter("airspeed_target", value=22.0)])).results[0]
        assert res.successful, res.reason
        c.until(lambda: c.air_cmds, 10, "the AirspeedCommand of the parameter change")
        assert (c.air_cmds[-1].target, c.air_cmds[-1].rate) == (22.0, 0.0)
        c.until(lambda: c.cond and c.cond[-1].airspeed == 22.0, 30, "the conditions after the airspeed step")
        assert [m.airspeed for m in c.cond] == [25.7, 22.0]        # a reader from the start hears each change
        # a late joiner (ros2 topic echo --once) gets the conditions in force, not the first ones
        heard = []
        c.node.create_subscription(RunConditions, topics.CONDITIONS, heard.append, LATE_READER)
        c.until(lambda: heard, 30, "the latched conditions")
        c.spin_for(1.0)                 # a writer's history would arrive within this
        assert [m.airspeed for m in heard] == [22.0]
        c.until(lambda: procs[-1].poll() is not None, 60, "the end of the run")
        assert procs[-1].returncode == 0, (tmp_path / "gust_generator.log").read_text()
    finally:
        c.close()
        stop_processes(procs)
    # the recorder stored the configuration the nodes ran: the run file with the parameters over it
    from store_rig.bag.reader import BagReader

    stored = yaml.safe_load(BagReader(bag).run_config)
    assert (stored["run"]["duration"], stored["run"]["mode"], stored["gust"]["frequency"]) == (12.0, "real_time", 5.0)
    assert stored["run"]["name"] == "identification_lift"


def test_bad_parameter_is_one_line_naming_it(ros_env, tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"run_config": "identification_lift",
                                                                  "run": {"duration": 5}}}}))
    r = subprocess.run([str(LIB / "store_plant"), "--ros-args", "--params-file", str(params)], env=ros_env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("store_plant: error: run.duration: expected float"), r.stderr
    r = subprocess.run([str(LIB / "store_plant"), "--ros-args", "-p", "run_config:=identification_lift",
                        "-p", "run.mode:=fast"], env=ros_env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "run.mode: must be one of ['sim_time', 'real_time'], got 'fast'" in r.stderr, r.stderr
