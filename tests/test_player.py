"""Player node: replay a bag to a subscriber process and compare with what was recorded.

The bag is written with BagWriter from messages serialized by ``rosbags``; the subscriber
process takes the replayed messages raw (``raw=True``) and /clock, and saves them; the test
compares bytes and decoded fields message by message, and /clock against the log times.
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from conftest_bag import bag_env, cdr, header, read_until, spawn, stop, store_rig  # noqa: F401
from store_rig.bag import BagWriter

RELIABLE = {"history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
            "deadline": {"sec": 9223372036, "nsec": 854775807},
            "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": "automatic",
            "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
            "avoid_ros_namespace_conventions": False}
LATCHED = dict(RELIABLE, durability="transient_local")
N = 100
DT = 20_000_000               # 20 ms between blocks -> the bag spans 1.98 s
T0 = 500_000_000              # sim time 0.5 s


def _make_bag(path):
    """PlantState + SensorSamples streams, latched RunConditions, and a recorded /clock."""
    w = BagWriter(path, chunk_size=8192)
    w.add_topic("/store_plant/state", "store_rig_msgs/msg/PlantState", [RELIABLE])
    w.add_topic("/sensors/rvdt_pitch", "store_rig_msgs/msg/SensorSamples", [RELIABLE])
    w.add_topic("/store_plant/conditions", "store_rig_msgs/msg/RunConditions", [LATCHED])
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [RELIABLE])
    recorded = {"/store_plant/state": [], "/sensors/rvdt_pitch": [], "/store_plant/conditions": []}
    times = []
    ts_clock = []
    c = cdr("store_rig_msgs/msg/RunConditions", header=header(0, T0), airspeed=25.7, airspeed_target=25.7,
            theta0=0.0, air_density=1.2, dof_mode=0, aero_model="unsteady", configuration="player_test",
            run_id="player_test")
    w.write("/store_plant/conditions", c, T0)
    recorded["/store_plant/conditions"].append(c)
    times.append(T0)
    for i in range(N):
        t = T0 + i * DT
        k = np.arange(40) + 40 * i
        s = cdr("store_rig_msgs/msg/PlantState", header=header(*divmod(t, 10**9)), first_sample=40 * i,
                sample_period=1 / 800, h=list(1e-3 * np.sin(k / 30)), phi=list(1e-2 * np.cos(k / 17)),
                alpha=list(1e-2 * np.sin(k / 11)), airspeed=[25.7] * 40, theta0=0.0, h_bar=-1e-4)
        y = cdr("store_rig_msgs/msg/SensorSamples", header=header(*divmod(t, 10**9)), first_sample=40 * i,
                sample_period=1 / 800, channel="rvdt_pitch", unit="rad",
                samples=list(1e-2 * np.cos(k / 17) + 1e-4 * np.sin(k)), noise_std=1e-4, quantization_step=1e-5)
        w.write("/store_plant/state", s, t + 1000)
        w.write("/sensors/rvdt_pitch", y, t + 2000)
        w.write("/clock", cdr("rosgraph_msgs/msg/Clock", clock=header(*divmod(t + 500, 10**9)).stamp), t + 500)
        ts_clock.append(t + 500)
        recorded["/store_plant/state"].append(s)
        recorded["/sensors/rvdt_pitch"].append(y)
        times += [t + 1000, t + 2000]
    w.close()
    return recorded, sorted(times), ts_clock


# Subscriber: raw bytes of the replayed topics and /clock values; saves JSON when it has
# `expect` messages per stream topic, 3 s after the last message, or after `timeout` s.  With a node name and a delay it
# is a slow lockstep participant (sleeps `delay` s per message, queue depth `depth`).
SUBSCRIBER = r"""
import json, sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from store_rig_msgs.msg import PlantState, SensorSamples, RunConditions
out, expect, timeout, name, delay, depth, topics = (sys.argv[1], int(sys.argv[2]), float(sys.argv[3]),
                                                    sys.argv[4], float(sys.argv[5]), int(sys.argv[6]),
                                                    sys.argv[7].split(","))
rclpy.init()
node = Node(name)
got = {t: [] for t in topics}
clock = []
types = {"/store_plant/state": PlantState, "/sensors/rvdt_pitch": SensorSamples,
         "/store_plant/conditions": RunConditions}
lock = None
if delay > 0:
    from store_rig.ros.lockstep import LockstepParticipant
    lock = LockstepParticipant(node)
last = [None]
def make(topic):
    def cb(data):
        last[0] = time.monotonic()
        got[topic].append(data.hex())
        if delay > 0:
            time.sleep(delay)
        if lock is not None and topic == "/sensors/rvdt_pitch":
            lock.done(len(got[topic]))
    return cb
for t in topics:
    q = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL if t.endswith("conditions") else DurabilityPolicy.VOLATILE)
    node.create_subscription(types[t], t, make(t), q, raw=True)
node.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec),
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
print("READY", flush=True)
t_end = time.monotonic() + timeout
streams = [t for t in topics if not t.endswith("conditions")]
while time.monotonic() < t_end and not all(len(got[t]) >= expect for t in streams):
    rclpy.spin_once(node, timeout_sec=0.05)
    if last[0] is not None and time.monotonic() - last[0] > 3.0:
        break           # the replay is over (it never pauses that long)
t_quiet = time.monotonic() + 0.5
while time.monotonic() < t_quiet:
    rclpy.spin_once(node, timeout_sec=0.05)
json.dump({"got": got, "clock": clock}, open(out, "w"))
print("SAVED", {t: len(v) for t, v in got.items()}, flush=True)
"""

ALL = "/store_plant/state,/sensors/rvdt_pitch,/store_plant/conditions"


def _play(bag, env, *args):
    return store_rig("play", bag, "--wait-subscribers", "1", "--wait-timeout", "60", *args, env=env, timeout=180)


def test_fast_replay_equals_recording_and_clock_is_monotonic(bag_env, tmp_path):  # noqa: F811  (fixture)
    from rclpy.serialization import deserialize_message
    from store_rig_msgs.msg import PlantState, RunConditions, SensorSamples

    bag = tmp_path / "replay_bag"
    recorded, times, rec_clock = _make_bag(bag)
    out = tmp_path / "got.json"
    sub = spawn(SUBSCRIBER, bag_env, tmp_path, "sub", out, N, 90, "replay_sub", 0, 1000, ALL)
    try:
        read_until(sub, "^READY", 60)
        play = _play(bag, bag_env, "--fast")
        read_until(sub, "^SAVED", 120)
        sub.wait(10)
    finally:
        stop(sub)
    assert play.returncode == 0, play.stdout + play.stderr
    assert f"published {2 * N + 1} messages on 3 topics" in play.stdout
    got = json.load(open(out))
    classes = {"/store_plant/state": PlantState, "/sensors/rvdt_pitch": SensorSamples,
               "/store_plant/conditions": RunConditions}
    for topic, msgs in recorded.items():
        replayed = [bytes.fromhex(h) for h in got["got"][topic]]
        assert len(replayed) == len(msgs), topic
        assert replayed == msgs, f"{topic}: replayed bytes differ from the recording"
        for a, b in zip(msgs, replayed):
            ma, mb = deserialize_message(a, classes[topic]), deserialize_message(b, classes[topic])
            assert ma == mb
            for field in ma.get_fields_and_field_types():
                va, vb = getattr(ma, field), getattr(mb, field)
                if isinstance(va, (list, np.ndarray)) or hasattr(va, "tolist"):
                    np.testing.assert_array_equal(np.asarray(va), np.asarray(vb))
                else:
                    assert va == vb, (topic, field)
    plant = deserialize_message(bytes.fromhex(got["got"]["/store_plant/state"][10]), PlantState)
    assert plant.first_sample == 400 and plant.h[0] == pytest.approx(1e-3 * np.sin(400 / 30))
    clock = got["clock"]
    assert all(b > a for a, b in zip(clock, clock[1:])), "/clock must increase strictly"
    assert clock == sorted(set(times)), "/clock carries the replayed messages' log times"
    assert not set(rec_clock) & set(clock), "the recorded /clock is not replayed"


def test_rate_factor_paces_replay(bag_env, tmp_path):  # noqa: F811  (fixture)
    bag = tmp_path / "rate_bag"
    _make_bag(bag)
    out = tmp_path / "got.json"
    sub = spawn(SUBSCRIBER, bag_env, tmp_path, "sub", out, N, 90, "rate_sub", 0, 1000, ALL)
    try:
        read_until(sub, "^READY", 60)
        play = _play(bag, bag_env, "--rate", "2")
        read_until(sub, "^SAVED", 120)
    finally:
        stop(sub)
    assert play.returncode == 0, play.stdout + play.stderr
    elapsed = float(re.search(r"in ([\d.]+) s", play.stdout).group(1))
    span = ((N - 1) * DT + 2000) * 1e-9
    assert elapsed >= 0.98 * span / 2, "a rate factor of 2 must not play faster than 2x"
    assert elapsed < span / 2 + 1.5
    got = json.load(open(out))
    assert len(got["got"]["/sensors/rvdt_pitch"]) == N


@pytest.mark.parametrize("lockstep", [True, False])
def test_lockstep_replay_loses_nothing_to_a_slow_subscriber(bag_env, tmp_path, lockstep):  # noqa: F811  (fixture)
    """A subscriber with a 5-message queue taking 10 ms per message: with lockstep it gets every
    message of a fast replay; without (the control), its queue overflows."""
    bag = tmp_path / "slow_bag"
    recorded, _, _ = _make_bag(bag)
    out = tmp_path / "got.json"
    sub = spawn(SUBSCRIBER, bag_env, tmp_path, "sub", out, N, 60, "slow_sub",
                0.01, 5, "/sensors/rvdt_pitch")
    try:
        read_until(sub, "^READY", 60)
        extra = ["--lockstep", "/slow_sub", "--lockstep-topics", "/sensors/rvdt_pitch", "--window", "3"] \
            if lockstep else []
        play = _play(bag, bag_env, "--fast", "--topics", "/sensors/rvdt_pitch", *extra)
        read_until(sub, "^SAVED", 120)
    finally:
        stop(sub)
    assert play.returncode == 0, play.stdout + play.stderr
    got = [bytes.fromhex(h) for h in json.load(open(out))["got"]["/sensors/rvdt_pitch"]]
    if lockstep:
        assert got == recorded["/sensors/rvdt_pitch"]
    else:
        assert 0 < len(got) < N      # delivered, but the queue overflowed: what lockstep prevents


def test_play_bad_input(bag_env, tmp_path):  # noqa: F811  (fixture)
    missing = store_rig("play", tmp_path / "nope", env=bag_env)
    assert missing.returncode == 2 and "nope: no such file or folder" in missing.stderr
    bag = tmp_path / "b"
    _make_bag(bag)
    unknown = store_rig("play", bag, "--topics", "/not/recorded", env=bag_env)
    assert unknown.returncode == 2 and "/not/recorded" in unknown.stderr
    neg = store_rig("play", bag, "--rate", "-1", env=bag_env)
    assert neg.returncode == 2 and "--rate" in neg.stderr
