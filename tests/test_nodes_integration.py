"""The node suite as real processes (``store-rig launch``), heard by a subscriber in this
test process that is itself a lockstep participant, so in sim time nothing can be lost.

- sim time: every block arrives once, in order; /clock carries each block's first-sample
  time; the numbers equal :func:`store_rig.model.pipeline.simulate_run` exactly; two runs and a
  ``--composed`` run give byte-identical message sequences;
- record + replay: the bag holds exactly what was published (independent readers: the
  ``mcap`` / ``mcap_ros2`` libraries and ``rosbags``); ``store-rig play`` puts the same
  messages back on the topics, field by field;
- real time: paced, no sample missed, stamps exact; set-points changed at run time by
  parameter (a bad value refused) and by command topic; airspeed command and RunConditions;
- Ctrl-C on the runner stops every process and leaves a valid indexed bag.
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("store_rig_msgs.msg")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from store_rig_msgs.msg import AirspeedCommand, GustCommand, GustState, PlantState, RunConditions, SensorSamples  # noqa: E402

from store_rig.bag import runs  # noqa: E402
from store_rig.model.config import load_run  # noqa: E402
from store_rig.model.pipeline import simulate_run  # noqa: E402
from store_rig.nodes.common import CONDITIONS_QOS, STATE_FIELDS, from_time, reader_qos, sample_ns  # noqa: E402
from store_rig.ros import topics  # noqa: E402
from store_rig.ros.lockstep import ParticipantGate  # noqa: E402

STREAMS = {topics.GUST: GustState, topics.PLANT_STATE: PlantState,
           **{topics.sensor_topic(c): SensorSamples for c in topics.SENSOR_CHANNELS}}


def in_bag(topic: str) -> str:
    """A topic's name in the bags of these runs (the root namespace: ``--namespace /``)."""
    return topic if topic.startswith("/") else "/" + topic
DURATION = 1.51          # s: 1208 samples = 30 blocks of 40 and a last one of 8


class Collector:
    """Raw subscriber of the suite's topics in this process; lockstep participant."""

    def __init__(self, name: str, deterministic: bool, participant: bool = True, clock_qos=None):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = Node(name, context=self.ctx)
        self.raw: dict[str, list[bytes]] = {t: [] for t in STREAMS}
        self.raw[topics.CLOCK] = []
        self.raw[topics.CONDITIONS] = []
        q = reader_qos(deterministic)
        self.stream_subs = [self.node.create_subscription(cls, t, self._cb(t), q, raw=True)
                            for t, cls in STREAMS.items()]
        self.node.create_subscription(Clock, topics.CLOCK, self._cb(topics.CLOCK), clock_qos or q, raw=True)
        self.node.create_subscription(RunConditions, topics.CONDITIONS, self._cb(topics.CONDITIONS),
                                      CONDITIONS_QOS, raw=True)
        # ready (ack 0) only once this reader has discovered every stream's writer, as the
        # suite's own participants do: before that a best-effort stream would be lost to it
        self.gate = ParticipantGate(self.node, self.stream_subs) if participant else None
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def _cb(self, topic):
        def cb(data):
            self.raw[topic].append(bytes(data))
            if self.gate is not None and self.gate.participant is not None and topic in STREAMS:
                self.gate.done(min(len(self.raw[t]) for t in STREAMS))
        return cb

    def decoded(self, topic):
        cls = STREAMS.get(topic) or {topics.CLOCK: Clock, topics.CONDITIONS: RunConditions}[topic]
        return [deserialize_message(b, cls) for b in self.raw[topic]]

    def spin_while(self, proc, timeout: float, tick=None):
        end = time.monotonic() + timeout
        while proc.poll() is None:
            if time.monotonic() > end:
                proc.send_signal(signal.SIGINT)
                proc.wait(30)
                pytest.fail(f"{proc.args} did not finish within {timeout} s")
            self.ex.spin_once(timeout_sec=0.02)
            if self.gate is not None:
                self.gate.ready()
            if tick:
                tick()
        drain = time.monotonic() + 0.3
        while time.monotonic() < drain:
            self.ex.spin_once(timeout_sec=0.02)

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _random_values(cls, n, rng):
    vals = {}
    for name, typ in cls.get_fields_and_field_types().items():
        if typ == "std_msgs/Header":
            vals[name] = (int(rng.integers(0, 10 ** 12)), "")
        elif typ == "sequence<double>":
            vals[name] = rng.standard_normal(n)
        elif typ == "string":
            vals[name] = "x" * int(rng.integers(0, 7))
        elif typ == "double":
            vals[name] = float(rng.standard_normal())
        elif typ == "uint64":
            vals[name] = int(rng.integers(0, 2 ** 40))
        elif typ == "uint8":
            vals[name] = int(rng.integers(0, 3))
        else:
            raise AssertionError(typ)
    return vals


def _to_msg(cls, vals):
    from builtin_interfaces.msg import Time

    m = cls()
    for name, v in vals.items():
        if name == "header":
            m.header.stamp = Time(sec=v[0] // 10 ** 9, nanosec=v[0] % 10 ** 9)
            m.header.frame_id = v[1]
        else:
            setattr(m, name, v.tolist() if isinstance(v, np.ndarray) else v)
    return m


@pytest.mark.parametrize("cls", [GustState, PlantState, SensorSamples, RunConditions])
def test_cdr_writer_matches_the_typesupport(cls):
    """The nodes' own CDR: same data bytes as rclpy's serializer, padding always zero."""
    from rclpy.serialization import serialize_message

    from store_rig.nodes.common import deserialize, serialize

    rng = np.random.default_rng(1)
    for n in (0, 1, 8, 39, 40):
        vals = _random_values(cls, n, rng)
        mine = serialize(cls, vals)
        msg = _to_msg(cls, vals)
        assert deserialize_message(mine, cls) == msg
        ref = serialize_message(msg)
        # rclpy's serialize_message may report stray bytes after the message (ros-wheels.md)
        assert len(ref) >= len(mine) and deserialize_message(ref[:len(mine)], cls) == msg
        diff = [i for i in range(len(mine)) if mine[i] != ref[i]]
        assert all(mine[i] == 0 for i in diff), "differences must be padding only"
        assert serialize(cls, vals) == mine
        back = deserialize(cls, mine)
        for name, v in vals.items():
            assert np.array_equal(back[name], v) if isinstance(v, np.ndarray) else back[name] == v, name
        back_ref = deserialize(cls, ref)
        assert all(np.array_equal(back_ref[k], back[k]) if isinstance(back[k], np.ndarray) else back_ref[k] == back[k]
                   for k in back)


def _where_stuck(pids, run_dir, lines, wait_s: float = 1.0) -> str:
    """For a run that does not stop: ask ``pids`` for their threads' stacks (STACK_SIGNAL:
    each writes them to its stderr, the launcher to ``lines``, a node to its log), then
    return the launcher's output and the tail of every node log in ``run_dir``."""
    from store_rig.ros.host import STACK_SIGNAL

    for pid in pids:
        try:
            os.kill(pid, STACK_SIGNAL)
        except ProcessLookupError:
            pass
    time.sleep(wait_s if pids else 0.0)
    parts = ["".join(lines)]
    for log in sorted(Path(run_dir).glob("*.log")):
        parts.append(f"--- {log.name} (end)\n" + "\n".join(log.read_text(errors="replace").splitlines()[-60:]))
    return "\n".join(parts)


def _launch(run_path, env, tmp_path, *extra, tag="run"):
    cmd = [sys.executable, "-m", "store_rig.cli", "launch", str(run_path), "--no-progress", "--namespace", "/",
           "--run-dir", str(tmp_path / f"rundir_{tag}"), *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _sim_run_file(run_file):
    # coupled, theta0 = 2 deg, an airspeed ramp inside the run: exercises the schedule and
    # RunConditions changes besides the plain stream
    return run_file(name="it_sim", run={"duration": DURATION, "mode": "sim_time", "seed": 11, "dof_mode": "coupled",
                                        "theta0_deg": 2.0, "airspeed": 25.7,
                                        "airspeed_schedule": [{"t": 0.5, "target": 22.0, "rate": 10.0}]},
                    gust={"frequency": 4.29, "amplitude_deg": 1.0, "harmonic2_ratio": 0.08,
                          "wander_amplitude": 0.03, "turbulence_deg": 0.02})


def _run_sim(run_path, env, tmp_path, tag, *extra):
    col = Collector("test_collector", deterministic=True)
    try:
        proc = _launch(run_path, env, tmp_path, "--participant", "/test_collector", *extra, tag=tag)
        col.spin_while(proc, timeout=240)
        out = proc.stdout.read()
        assert proc.returncode == 0, out
        return col.raw, [col.decoded(t) for t in (topics.CLOCK, topics.CONDITIONS)], out
    finally:
        col.close()


def _check_against_offline(raw, run_path):
    cfg = load_run(str(run_path))
    off = simulate_run(cfg)
    fs = cfg["run"]["sample_rate"]
    n = int(round(DURATION * fs))
    bs = cfg["run"]["block_size"]
    nb = math.ceil(n / bs)
    for topic, cls in STREAMS.items():
        msgs = [deserialize_message(b, cls) for b in raw[topic]]
        assert len(msgs) == nb, f"{topic}: {len(msgs)} blocks, expected {nb}"
        assert [m.first_sample for m in msgs] == [i * bs for i in range(nb)]
        assert [from_time(m.header.stamp) for m in msgs] == [sample_ns(i * bs, fs) for i in range(nb)]
        if cls is GustState:
            for f in ("alpha_g", "alpha_g_dot"):
                assert np.array_equal(np.concatenate([m.__getattribute__(f) for m in msgs]), off["gust"][f]), f
            airspeed = off["state"]["airspeed"]
            assert np.array_equal(np.concatenate([m.v_lateral for m in msgs]), off["gust"]["alpha_g"] * airspeed)
        elif cls is PlantState:
            for f in STATE_FIELDS:
                assert np.array_equal(np.concatenate([getattr(m, f) for m in msgs]), off["state"][f]), f
        else:
            ch = topic.rsplit("/", 1)[1]
            assert all(m.channel == ch for m in msgs)
            assert np.array_equal(np.concatenate([m.samples for m in msgs]), off["sensors"][ch]), ch
    return nb, bs, fs


def test_participant_joins_only_when_it_hears_its_inputs(ros_env):
    """A lockstep participant acknowledges "ready" only once its streams have a publisher and
    the optional inputs (the run conditions) too, or a timeout after the streams matched; a
    master that started earlier would lose stream blocks or deliver the conditions late."""
    from store_rig_msgs.msg import LockstepAck

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        reader, writer = Node("gate_reader", context=ctx), Node("gate_writer", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(reader)
        ex.add_node(writer)
        acks = []
        writer.create_subscription(LockstepAck, topics.LOCKSTEP_ACK, lambda m: acks.append(m.node), topics.ACK_READER)
        stream = reader.create_subscription(SensorSamples, topics.sensor_topic("rvdt_pitch"), lambda m: None,
                                            reader_qos(True))
        cond = reader.create_subscription(RunConditions, topics.CONDITIONS, lambda m: None, CONDITIONS_QOS)
        gate = ParticipantGate(reader, [stream], [cond], optional_timeout=60.0)

        def spin_until(done, timeout=20.0):
            end = time.monotonic() + timeout
            while not done() and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.02)
            return done()

        assert not spin_until(gate.ready, 1.0)          # nothing to hear yet
        writer.create_publisher(SensorSamples, topics.sensor_topic("rvdt_pitch"), reader_qos(True))
        assert spin_until(lambda: stream.get_publisher_count() > 0)
        assert not spin_until(gate.ready, 1.0)          # the stream, but no conditions yet
        assert "/gate_reader" not in acks
        writer.create_publisher(RunConditions, topics.CONDITIONS, CONDITIONS_QOS)
        assert spin_until(gate.ready)
        assert spin_until(lambda: "/gate_reader" in acks)
        # without a conditions publisher (a bag that has none) it joins after the timeout
        late = ParticipantGate(reader, [stream], [reader.create_subscription(
            AirspeedCommand, "/gate_test/absent", lambda m: None, 10)], optional_timeout=0.5)
        t0 = time.monotonic()
        assert spin_until(late.ready, 10.0) and time.monotonic() - t0 >= 0.5
    finally:
        rclpy.try_shutdown(context=ctx)


def test_sim_time_lockstep_exact_and_deterministic(run_file, ros_env, tmp_path):
    path = _sim_run_file(run_file)
    raw1, (clock, cond), out = _run_sim(path, ros_env, tmp_path, "a", "--no-record")
    assert "run complete" in out
    nb, bs, fs = _check_against_offline(raw1, path)
    # /clock: one tick per block, at the block's first sample, before the block
    assert [from_time(c.clock) for c in clock] == [sample_ns(i * bs, fs) for i in range(nb)]
    # RunConditions: start, ramp to 22 m/s begins (t = 0.5 s), ramp ends
    assert [(round(c.airspeed_target, 9), c.airspeed_rate) for c in cond] == [(25.7, 0.0), (22.0, 10.0), (22.0, 0.0)]
    assert cond[-1].airspeed == 22.0 and cond[0].dof_mode == RunConditions.COUPLED
    assert cond[0].theta0 == pytest.approx(math.radians(2.0))

    raw2, _, _ = _run_sim(path, ros_env, tmp_path, "b", "--no-record")
    raw3, _, out3 = _run_sim(path, ros_env, tmp_path, "c", "--no-record", "--composed")
    assert "[composed]" in out3
    for topic in raw1:
        if topic == topics.CONDITIONS:      # equal but for the run id, which every run has its own
            ids = [{runs.run_id(b) for b in r[topic]} for r in (raw1, raw2, raw3)]
            assert all(len(i) == 1 for i in ids) and len(set.union(*ids)) == 3, ids
            raw1[topic], raw2[topic], raw3[topic] = ([runs_fields(b) for b in r[topic]] for r in (raw1, raw2, raw3))
        assert raw2[topic] == raw1[topic], f"{topic}: second run differs"
        assert raw3[topic] == raw1[topic], f"{topic}: composed run differs"


def runs_fields(data: bytes) -> list:
    """A RunConditions message's fields but its run id."""
    m = deserialize_message(data, RunConditions)
    return [getattr(m, f) for f in m.get_fields_and_field_types() if f != "run_id"]


def test_record_and_replay(run_file, ros_env, tmp_path):
    from store_rig.suite.runner import recorder_available

    if not recorder_available():
        pytest.skip("recorder node not installed")
    path = _sim_run_file(run_file)
    bag = tmp_path / "bag"
    raw, _, out = _run_sim(path, ros_env, tmp_path, "rec", "--bag", str(bag))
    assert "recording to" in out
    mcaps = sorted(bag.glob("*.mcap"))
    assert len(mcaps) == 1 and (bag / "metadata.yaml").exists()

    # independent reader 1: the mcap library, its ros2 decoder for field values
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    recorded: dict[str, list[bytes]] = {}
    decoded: dict[str, list] = {}
    with open(mcaps[0], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, ros_msg in reader.iter_decoded_messages(log_time_order=True):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            recorded.setdefault(channel.topic, []).append(message.data)
            decoded.setdefault(channel.topic, []).append(ros_msg)
    for topic in STREAMS:
        assert recorded[in_bag(topic)] == raw[topic], f"{topic}: bag differs from what was published"
    assert len(recorded[topics.CLOCK]) == len(raw[topics.GUST])
    # independent reader 2: rosbags on the bag folder (metadata.yaml)
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as rb:
        counts = {c.topic: c.msgcount for c in rb.connections}
        for topic in STREAMS:
            assert counts[in_bag(topic)] == len(raw[topic])
        conn = [c for c in rb.connections if c.topic == in_bag(topics.PLANT_STATE)]
        first = next(rb.messages(connections=conn))
        h0 = rb.deserialize(first[2], conn[0].msgtype).h
        assert np.array_equal(np.asarray(h0), np.asarray(deserialize_message(raw[topics.PLANT_STATE][0], PlantState).h))

    # the same run composed in one process records the same stream bytes
    bag2 = tmp_path / "bag_composed"
    raw2, _, out2 = _run_sim(path, ros_env, tmp_path, "rec2", "--bag", str(bag2), "--composed")
    assert "[composed]" in out2
    from store_rig.bag import BagReader

    r2 = BagReader(str(bag2))
    assert r2.indexed and not r2.truncated
    for topic in STREAMS:
        assert [m.data for m in r2.messages([in_bag(topic)])] == recorded[in_bag(topic)], \
            f"{topic}: composed recording differs"
    assert all(raw2[t] == raw[t] for t in STREAMS)

    # replay as fast as possible, lockstep with a fresh collector: same messages back
    col = Collector("test_replay", deterministic=True, clock_qos=topics.CLOCK_QOS)   # the player's /clock is volatile
    try:
        proc = subprocess.Popen([sys.executable, "-m", "store_rig.cli", "play", str(bag), "--fast",
                                 "--lockstep", "/test_replay"], env=ros_env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        col.spin_while(proc, timeout=240)
        out = proc.stdout.read()
        assert proc.returncode == 0, out
        for topic, _cls in STREAMS.items():
            assert col.raw[topic] == recorded[in_bag(topic)], f"{topic}: replay differs"
            replayed = col.decoded(topic)
            assert len(replayed) == len(decoded[in_bag(topic)])
            for a, b in zip(replayed, decoded[in_bag(topic)]):
                for field in a.get_fields_and_field_types():
                    va, vb = getattr(a, field), getattr(b, field)
                    if field == "header":
                        assert (va.stamp.sec, va.stamp.nanosec, va.frame_id) == \
                               (vb.stamp.sec, vb.stamp.nanosec, vb.frame_id)
                    elif isinstance(vb, (list, tuple)) or hasattr(va, "typecode"):
                        assert np.array_equal(np.asarray(va), np.asarray(vb)), (topic, field)
                    else:
                        assert va == vb, (topic, field)
        clock = [from_time(c.clock) for c in col.decoded(topics.CLOCK)]
        assert clock and clock == sorted(clock), "replayed /clock must be monotonic"
    finally:
        col.close()


def test_real_time_paced_and_setpoints(run_file, ros_env, tmp_path):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    seconds = 4.0
    path = run_file(name="it_rt", run={"duration": seconds, "mode": "real_time", "seed": 5, "dof_mode": "plunge_only"})
    col = Collector("test_collector", deterministic=False)
    pc = AsyncParameterClient(col.node, "/gust_generator")
    gust_cmd = col.node.create_publisher(GustCommand, topics.GUST_COMMAND, topics.RELIABLE)
    air_cmd = col.node.create_publisher(AirspeedCommand, topics.AIRSPEED_COMMAND, topics.RELIABLE)
    futures = {}

    def tick():
        n = len(col.raw[topics.GUST])
        if n >= 16 and "freq" not in futures and pc.services_are_ready():
            futures["freq"] = pc.set_parameters([Parameter("gust.frequency", value=5.5)])
            futures["bad"] = pc.set_parameters([Parameter("gust.amplitude_deg", value=20.0)])
            futures["neg"] = pc.set_parameters([Parameter("gust.frequency", value=-1.0)])
        if n >= 40 and "cmd" not in futures and gust_cmd.get_subscription_count() >= 1 \
                and air_cmd.get_subscription_count() >= 2:
            futures["cmd"] = True
            gust_cmd.publish(GustCommand(enabled=True, frequency=float("nan"), amplitude=math.radians(0.5)))
            air_cmd.publish(AirspeedCommand(target=20.0, rate=20.0))
        if n >= 60 and "cmd" in futures and "get" not in futures:
            futures["get"] = pc.get_parameters(["gust.frequency", "gust.amplitude_deg"])

    try:
        t0 = time.monotonic()
        proc = _launch(path, ros_env, tmp_path, "--participant", "/test_collector", "--no-record", tag="rt")
        col.spin_while(proc, timeout=240, tick=tick)
        out = proc.stdout.read()
        assert proc.returncode == 0, out
        results = {k: f.result() for k, f in futures.items() if k != "cmd"}
        gust = col.decoded(topics.GUST)
        state = col.decoded(topics.PLANT_STATE)
        cond = col.decoded(topics.CONDITIONS)
    finally:
        col.close()
    assert results["freq"].results[0].successful
    assert not results["bad"].results[0].successful
    assert not results["neg"].results[0].successful
    # the parameters show the set-point of the command topic too
    assert [v.double_value for v in results["get"].values] == [5.5, pytest.approx(0.5)]
    fs, bs = 800.0, 40
    nb = int(seconds * fs) // bs
    for topic in STREAMS:
        msgs = col.decoded(topic)
        assert [m.first_sample for m in msgs] == [i * bs for i in range(nb)], f"{topic}: missed or repeated blocks"
    base = from_time(gust[0].header.stamp)
    assert [from_time(m.header.stamp) - base for m in gust] == [sample_ns(i * bs, fs) for i in range(nb)]
    assert [m.header.stamp for m in state] == [m.header.stamp for m in gust]
    # paced: the run's samples took about their own duration of wall time
    assert time.monotonic() - t0 > seconds
    fcmd = [m.frequency_cmd for m in gust]
    switch = fcmd.index(5.5)
    assert set(fcmd[:switch]) == {4.29} and set(fcmd[switch:]) == {5.5}
    assert 16 <= switch < nb
    acmd = [m.amplitude_cmd for m in gust]
    assert acmd[0] == pytest.approx(math.radians(1.0)) and acmd[-1] == pytest.approx(math.radians(0.5))
    # before any change the real-time numbers are the offline ones
    off = simulate_run(load_run(str(path)))
    k = switch * bs
    assert np.array_equal(np.concatenate([m.alpha_g for m in gust])[:k], off["gust"]["alpha_g"][:k])
    assert np.array_equal(np.concatenate([m.h for m in state])[:k], off["state"]["h"][:k])
    # airspeed command: ramp to 20 m/s reported and reached
    assert any(c.airspeed_target == 20.0 and c.airspeed_rate == 20.0 for c in cond)
    assert cond[-1].airspeed == 20.0 and cond[-1].airspeed_rate == 0.0
    assert state[-1].airspeed[-1] == 20.0


@pytest.mark.parametrize("mode", ["sim_time", "real_time"])
def test_ctrl_c_stops_everything_and_bag_is_valid(mode, run_file, ros_env, tmp_path):
    """Ctrl-C on the runner: every process stops, the bag is indexed and holds every message
    the recorder received.  In sim time (lockstep, reliable) the streams in the bag are also
    gap-free and within the lockstep window of one another; in real time (best effort) a
    starved recorder may miss blocks, so only what it received is checked."""
    from store_rig.suite.runner import recorder_available

    record = recorder_available()
    path = run_file(name="it_ctrlc", run={"duration": 120.0 if mode == "real_time" else 3600.0, "mode": mode,
                                          "dof_mode": "plunge_only"})
    bag = tmp_path / "bag_ctrlc"
    extra = ["--bag", str(bag)] if record else ["--no-record"]
    # started with SIGINT ignored, as a background job of a script starts it: the
    # runner must still stop on an explicit SIGINT (it once inherited the SIG_IGN)
    proc = subprocess.Popen([sys.executable, "-m", "store_rig.cli", "launch", str(path), "--no-progress",
                             "--namespace", "/", "--run-dir", str(tmp_path / "rd"), *extra], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        import threading

        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
        reader.start()
        listener = Collector("test_listener", deterministic=(mode == "sim_time"), participant=False)

        def table() -> dict:
            rows = (re.match(r"\s+(\w+)\s+(\d+)\s+running", ln) for ln in list(lines))
            return {m.group(1): int(m.group(2)) for m in rows if m}

        try:              # interrupt once the runner shows its table and the run streams (20 blocks)
            end = time.monotonic() + 180
            while (len(listener.raw[topics.GUST]) < 20 or len(table()) < 3) and proc.poll() is None \
                    and time.monotonic() < end:
                listener.ex.spin_once(timeout_sec=0.05)
        finally:
            listener.close()
        pids = table()
        assert {"gust_generator", "store_plant", "sensor_emulator"} <= set(pids), "".join(lines)
        assert proc.poll() is None, "".join(lines)
        t_int = time.monotonic()
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(90)
        except subprocess.TimeoutExpired:
            pytest.fail("store-rig launch did not stop within 90 s of SIGINT\n"
                        + _where_stuck([proc.pid, *pids.values()], tmp_path / "rd", lines))
        stop_s = time.monotonic() - t_int
        reader.join(10)
        rest = "".join(lines)
        assert proc.returncode == 130, rest
        assert "interrupted" in rest
        for _name, pid in pids.items():
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
        assert stop_s < 30
    finally:                              # never leave a run behind on this domain
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
    if not record:
        return
    from store_rig.bag import BagReader

    r = BagReader(str(bag))
    assert r.indexed and not r.truncated, r.problem
    log = (tmp_path / "rd" / "recorder.log").read_text()
    m = re.search(r"recorder: closed .*?: (\d+) messages received and written", log)
    assert m, log[-2000:]
    assert r.message_count == int(m.group(1)), "the bag lacks messages the recorder received"
    assert set(map(in_bag, STREAMS)) <= set(r.topics), f"streams missing from the bag: {sorted(r.topics)}"
    counts = {t: r.topics[in_bag(t)].count for t in STREAMS}
    assert counts[topics.GUST] >= 5, counts       # it was streaming when interrupted
    for t, cls in STREAMS.items():
        firsts = [int(deserialize_message(msg.data, cls).first_sample) for msg in r.messages([in_bag(t)])]
        assert firsts == sorted(set(firsts)), f"{t}: out of order or repeated"
        if mode == "sim_time":
            assert firsts == [i * 40 for i in range(len(firsts))], f"{t}: gap in a lockstep recording"
    if mode == "sim_time":
        assert max(counts.values()) - min(counts.values()) <= 8, counts     # lockstep window


def test_real_time_catches_up_after_a_stall(run_file, ros_env, tmp_path):
    """SIGSTOP the time master for 0.6 s: the late blocks go out at once, none is skipped."""
    import csv
    import threading

    seconds, fs, bs = 4.0, 800.0, 40
    nb = int(seconds * fs) // bs
    path = run_file(name="it_stall", run={"duration": seconds, "mode": "real_time", "dof_mode": "plunge_only"})
    timing = tmp_path / "timing.csv"
    col = Collector("test_collector", deterministic=False)
    lines: list[str] = []
    stalled = {}
    try:
        proc = _launch(path, ros_env, tmp_path, "--participant", "/test_collector", "--no-record",
                       "--timing-log", str(timing), tag="stall")
        reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
        reader.start()

        def tick():
            if "pid" not in stalled:
                for ln in list(lines):
                    m = re.match(r"\s+gust_generator\s+(\d+)\s+running", ln)
                    if m:
                        stalled["pid"] = int(m.group(1))
            elif "done" not in stalled and len(col.raw[topics.GUST]) >= 20:
                stalled["done"] = True
                os.kill(stalled["pid"], signal.SIGSTOP)
                time.sleep(0.6)
                os.kill(stalled["pid"], signal.SIGCONT)

        col.spin_while(proc, timeout=240, tick=tick)
        reader.join(5)
        assert proc.returncode == 0, "".join(lines) + _where_stuck([], tmp_path / "rundir_stall", [])
        assert stalled.get("done"), "".join(lines)
        for topic in STREAMS:
            firsts = [m.first_sample for m in col.decoded(topic)]
            assert firsts == [i * bs for i in range(nb)], f"{topic}: samples skipped or lost after the stall"
    finally:
        col.close()
    with open(timing, newline="") as fh:
        late = np.array([float(r["lateness_s"]) for r in csv.DictReader(fh)])
    assert late.size == nb
    worst = int(np.argmax(late))
    assert late[worst] > 0.5, "the stall did not delay the master"
    # caught up: the late blocks went out back to back (a 0.6 s stall is 12 blocks), so
    # within 13 blocks of the worst one the lateness is small again, and stays so typically
    # (sporadic delays of a loaded machine aside)
    back = np.flatnonzero(late[worst:] < 0.02)
    assert back.size and back[0] <= 13, late[worst:worst + 20]
    assert np.median(late[worst + back[0]:]) < 0.005, late[worst:]


def test_one_sensor_instance_per_transducer(run_file, ros_env, tmp_path):
    """Two sensor_emulator instances, channels split between them: the same numbers."""
    import yaml

    path = _sim_run_file(run_file)
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"run_config": str(path), "use_sim_time": True}}}))
    base = ["--ros-args", "--params-file", str(params)]
    cmds = {
        "plant": ["store_plant"],
        "rvdt": ["sensor_emulator", "-r", "__node:=sensors_rvdt", "-p", "channels:=[rvdt_plunge, rvdt_pitch]"],
        "other": ["sensor_emulator", "-r", "__node:=sensors_other",
                  "-p", "channels:=[accel_plunge, accel_pitch, gust_probe]"],
        "gust": ["gust_generator", "-p",
                 "lockstep_participants:=[/store_plant, /sensors_rvdt, /sensors_other, /test_collector]"],
    }
    col = Collector("test_collector", deterministic=True)
    procs = {}
    try:
        for k, (mod, *extra) in cmds.items():
            procs[k] = subprocess.Popen([sys.executable, "-m", f"store_rig.nodes.{mod}", *base[:3], *extra],
                                        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        col.spin_while(procs["gust"], timeout=240)
        assert procs["gust"].returncode == 0, procs["gust"].stdout.read()
        _check_against_offline(col.raw, path)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            p.wait(30)
        col.close()
    assert all(p.returncode == 0 for p in procs.values()), {k: p.returncode for k, p in procs.items()}


def test_node_stops_cleanly_on_sigterm(run_file, ros_env):
    """A waiting node writes its threads' stacks on STACK_SIGNAL and goes on; SIGTERM stops it."""
    from store_rig.ros.host import STACK_SIGNAL

    path = run_file(name="it_term", run={"duration": 1.0})
    p = subprocess.Popen([sys.executable, "-m", "store_rig.nodes.store_plant", "--ros-args", "-p", f"run_config:={path}"],
                         env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = p.stdout.readline()         # the node logs one line once it is up
    assert "store_plant" in line, line
    p.send_signal(STACK_SIGNAL)
    dump = [p.stdout.readline() for _ in range(4)]
    assert dump[0].startswith("Current thread") or dump[0].startswith("Thread"), dump
    assert any("File " in d for d in dump[1:]), dump
    assert p.poll() is None, "the stack dump stopped the node"
    t = time.monotonic()
    p.send_signal(signal.SIGTERM)
    assert p.wait(10) == 0
    assert time.monotonic() - t < 5


def test_demo_one_screen(ros_env, tmp_path):
    """``store-rig demo`` (shortened): records, then prints topics, counts, RMS, gust amplitude, bag."""
    from store_rig.suite.runner import recorder_available

    if not recorder_available():
        pytest.skip("recorder node not installed")
    bag = tmp_path / "demo_bag"
    p = subprocess.run([sys.executable, "-m", "store_rig.cli", "demo", "--duration", "3", "--bag", str(bag),
                        "--no-progress", "--lift-only"], env=ros_env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    out = p.stdout
    for topic in STREAMS:
        assert re.search(rf"{re.escape(topic)}\s+\S+\s+60\s+20\.00", out), f"{topic} count/rate missing:\n{out}"
    assert re.search(r"plunge h:\s+rms\s+\d+\.\d+ mm", out)
    assert re.search(r"pitch phi:\s+rms\s+0\.0000 deg", out)         # plunge-only: pitch locked
    m = re.search(r"fundamental (\d+\.\d+) deg, 2-omega (\d+\.\d+) deg", out)
    assert m and abs(float(m.group(1)) - 1.0) < 0.1 and abs(float(m.group(2)) - 0.08) < 0.03, out
    assert f"bag: {bag}" in out and "[ok:" in out
