"""Runs that share one ROS domain without touching each other's data, namespaces that move
every topic, another run's data said loudly, and one clock per bag.

Real processes throughout (``store-rig launch``, the node executables as ``ros2 run`` starts
them), real bags read back with :class:`store_rig.bag.BagReader` and the independent ``mcap``
reader.

- Two full runs at once on one ROS_DOMAIN_ID with default settings, in sim time and in real
  time: each bag holds exactly its own run (one namespace, every stream counting 0, 40, 80 ...
  with no repeat, one run id in its RunConditions, ``store-rig info`` OK), and the
  identification of each equals that of the same run alone.  Sim time: the streams (and so
  the results) are byte-identical.  Real time: a sample's value depends only on its index
  (gust and noise seeded per sample stream, the plant stepped sample by sample), never on
  when it was sent, so a run whose bag holds every block identifies exactly what it does
  alone; the stamps differ (wall-clock start), which the identification does not use
  beyond the differences between them.
- The node executables with ``-r __ns:=/rig1``: every topic moves under /rig1 and a sim-time
  lockstep run completes; ``-r __node:=plant_a`` moves the plant's own topics.
- A foreign publisher on a real-time rig's gust input: the plant reports it ERROR on
  /diagnostics (the runner names it and exits 1), and ``store-rig info`` says MIXED.
- Sim-time nodes started with only ``run_config``: every stamp and log time in the bag is on
  the run's clock.
"""
from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("store_rig_msgs.msg")

from conftest import CONFIG, domain_env, stop_processes  # noqa: E402
from store_rig.bag import (
    BagReader,  # noqa: E402
    runs,  # noqa: E402
)
from store_rig.bag.info import bag_info  # noqa: E402
from store_rig.offline.replay import analyze_bag  # noqa: E402
from store_rig.ros import names  # noqa: E402

BLOCK = 40                      # samples per block in the run files used here
DURATION = 3.0                  # s
N_BLOCKS = int(DURATION * 800) // BLOCK
STREAM_TYPES = runs.STREAM_TYPES


def _run_file(tmp_path: Path, which: str, mode: str) -> Path:
    """identification_lift or _moment, ``DURATION`` s in ``mode``."""
    import yaml

    src = CONFIG / "runs" / f"identification_{which}.yaml"
    doc = yaml.safe_load(src.read_text())
    doc["rig"] = str((src.parent / doc["rig"]).resolve())
    doc["run"].update(duration=DURATION, mode=mode)
    path = tmp_path / f"{which}_{mode}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _launch(run_file: Path, bag: Path, env: dict, *extra) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "store_rig.cli", "launch", str(run_file), "--bag", str(bag),
                             "--run-dir", str(bag.parent / f"{bag.name}_run"), "--no-progress", *extra],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finish(proc: subprocess.Popen, timeout: float = 400) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def _run_id(out: str) -> str:
    return re.search(r"run id (\S+)\)", out).group(1)


def _ident(bag: Path) -> list:
    """The identification of a bag, exactly: per cycle and estimator, validity and the bytes
    of the values and standard errors."""
    a = analyze_bag(bag, lco=False)
    assert a.reports, a.problems
    return [(rep.k1, name, bool(res.valid), np.asarray(res.values, float).tobytes(),
             np.asarray(res.stderr, float).tobytes()) for rep in a.reports for name, res in sorted(rep.methods.items())]


def _streams(bag: Path) -> dict:
    """topic -> [(first_sample, CDR bytes)] of every stream message, in log order."""
    r = BagReader(bag)
    got: dict = {}
    for m in r.messages([n for n, t in r.topics.items() if t.type in STREAM_TYPES]):
        got.setdefault(m.topic, []).append((runs.first_sample(m.data), m.data))
    return got


def _check_one_run(bag: Path, run_id: str, mode: str) -> dict:
    """The bag holds exactly the run ``run_id``: its namespace only, every stream complete
    from sample 0 without a repeat, one run id in the RunConditions, info OK.  Returns the
    streams by name relative to the namespace."""
    r = BagReader(bag)
    ns = names.bag_namespace(r.topics)                          # raises if two namespaces
    assert ns == "/" + run_id, (ns, run_id)                     # default namespace: the run id
    assert all(t.startswith(ns + "/") for t in r.topics), sorted(r.topics)
    streams = _streams(bag)
    assert len(streams) == 7, sorted(streams)                   # gust, plant state, five sensors
    for topic, blocks in streams.items():
        ks = [k for k, _ in blocks]
        assert ks == [BLOCK * i for i in range(N_BLOCKS)], f"{topic}: {ks[:8]} ... ({len(ks)} blocks, mode {mode})"
    cond = [m for m in r.messages([names.join(ns, names.CONDITIONS)])]
    assert cond and {runs.run_id(m.data) for m in cond} == {run_id}
    assert runs.check(r) == []
    info = bag_info(bag)
    assert info.integrity == "ok", info.integrity_detail
    return {t[len(ns) + 1:]: v for t, v in streams.items()}


@pytest.mark.parametrize("mode", ["sim_time", "real_time"])
def test_two_runs_at_once_on_one_domain_keep_their_own_data(tmp_path, mode):
    files = {w: _run_file(tmp_path, w, mode) for w in ("lift", "moment")}
    with domain_env(tmp_path) as env:                          # ONE domain id for every run here
        alone = {}
        for w, f in files.items():
            rc, out = _finish(_launch(f, tmp_path / f"alone_{w}", env))
            assert rc == 0, out
            alone[w] = (_run_id(out), out)
        procs = {w: _launch(f, tmp_path / f"together_{w}", env) for w, f in files.items()}
        together = {w: _finish(p) for w, p in procs.items()}
    ids = set()
    for w in files:
        rc, out = together[w]
        assert rc == 0 and "run complete" in out, out
        ids.add(_run_id(out))
        s_alone = _check_one_run(tmp_path / f"alone_{w}", alone[w][0], mode)
        s_together = _check_one_run(tmp_path / f"together_{w}", _run_id(out), mode)
        if mode == "sim_time":      # the same messages, byte for byte
            assert s_together == s_alone
        else:                       # the same samples, stamped from another wall-clock start
            assert {t: [k for k, _ in v] for t, v in s_together.items()} == \
                {t: [k for k, _ in v] for t, v in s_alone.items()}
        assert _ident(tmp_path / f"together_{w}") == _ident(tmp_path / f"alone_{w}"), w
    assert len(ids | {a[0] for a in alone.values()}) == 4          # every run its own id


def _node(module: str, log: Path, env: dict, *ros_args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", f"store_rig.nodes.{module}", "--ros-args", *ros_args],
                            env=env, stdout=open(log, "wb"), stderr=subprocess.STDOUT, cwd=log.parent)


def _suite_by_hand(tmp_path: Path, env: dict, run_file: Path, ros_args=(), master_args=(), bag_args=()):
    """recorder, store_plant, sensor_emulator, then gust_generator as ``ros2 run`` starts them;
    returns the master's exit code once it is done (the others then stopped)."""
    others = []
    try:
        for m, extra in (("recorder", bag_args), ("store_plant", ()), ("sensor_emulator", ())):
            others.append(_node(m, tmp_path / f"{m}.log", env, *ros_args, "-p", f"run_config:={run_file}", *extra))
        master = _node("gust_generator", tmp_path / "gust_generator.log", env, *ros_args,
                       "-p", f"run_config:={run_file}", *master_args)
        try:
            return master.wait(300)
        except subprocess.TimeoutExpired:
            master.kill()
            master.wait(10)
            return None
    finally:
        time.sleep(1.0)                 # the last blocks reach the recorder
        stop_processes(others[1:], 60)
        stop_processes(others[:1], 60)               # the recorder last


def test_ns_remapping_moves_every_topic_and_lockstep_completes(tmp_path):
    run = _run_file(tmp_path, "lift", "sim_time")
    bag = tmp_path / "rig1_bag"
    with domain_env(tmp_path) as env:
        rc = _suite_by_hand(tmp_path, env, run, ros_args=("-r", "__ns:=/rig1", "-r", "/clock:=/rig1/clock"),
                            master_args=("-p", "lockstep_participants:=[store_plant, sensor_emulator, recorder]"),
                            bag_args=("-p", f"bag:={bag}"))
        assert rc == 0, (tmp_path / "gust_generator.log").read_text()
        # -r __node: the plant's own topics follow its name
        plant = _node("store_plant", tmp_path / "plant_a.log", env, "-r", "__ns:=/rig2", "-r", "__node:=plant_a",
                      "-p", f"run_config:={run}")
        try:
            topics = _graph_topics(env, "plant_a", "/rig2", plant)
        finally:
            stop_processes([plant], 60)
    assert {"/rig2/plant_a/state", "/rig2/plant_a/conditions"} <= topics["pub"], topics
    assert {"/rig2/gust_generator/gust", "/rig2/plant_a/airspeed_command"} <= topics["sub"], topics
    r = BagReader(bag)
    assert all(t.startswith("/rig1/") for t in r.topics), sorted(r.topics)
    want = {"/rig1/gust_generator/gust", "/rig1/store_plant/state", "/rig1/store_plant/conditions",
            "/rig1/sensors/rvdt_plunge", "/rig1/clock", "/rig1/lockstep/ack"}
    assert want <= set(r.topics), sorted(r.topics)
    for topic, blocks in _streams(bag).items():       # the recorder was a participant: nothing lost
        assert [k for k, _ in blocks] == [BLOCK * i for i in range(N_BLOCKS)], topic
    assert len(_ident(bag)) > 0                        # the offline tools find the run under /rig1


def _graph_topics(env: dict, node: str, ns: str, proc: subprocess.Popen, timeout: float = 60) -> dict:
    """Topics ``ns/node`` publishes and subscribes, seen from a separate process."""
    import json

    code = f"""
import json, sys, time, rclpy
rclpy.init()
n = rclpy.create_node("graph_probe")
end = time.monotonic() + {timeout}
pub = sub = []
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.2)
    try:
        pub = [t for t, _ in n.get_publisher_names_and_types_by_node({node!r}, {ns!r})]
        sub = [t for t, _ in n.get_subscriber_names_and_types_by_node({node!r}, {ns!r})]
    except Exception:
        continue
    if any(t.endswith("/conditions") for t in pub) and any(t.endswith("/gust") for t in sub):
        break
print(json.dumps({{"pub": pub, "sub": sub}}))
"""
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout + 30)
    assert out.returncode == 0 and proc.poll() is None, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    return {k: set(v) for k, v in got.items()}


FOREIGN = r"""
import sys, time, numpy as np, rclpy
from store_rig_msgs.msg import GustState
from store_rig.nodes.common import gust_cdr, sample_ns
from store_rig.ros import topics
rclpy.init()
node = rclpy.create_node("foreign_run", namespace=sys.argv[1])
pub = node.create_publisher(GustState, topics.GUST, topics.stream_qos(False))
n, dt = 40, 1.0 / 800
t_end = time.monotonic() + float(sys.argv[2])
k = 0
while time.monotonic() < t_end:          # another run's gust: 2 deg at 9 Hz, from sample 0
    t = (k + np.arange(n)) * dt
    g = {"alpha_g": 0.035 * np.sin(2 * np.pi * 9 * t), "alpha_g_dot": 2.0 * np.cos(2 * np.pi * 9 * t),
         "frequency_cmd": 9.0, "amplitude_cmd": 0.035}
    pub.publish(gust_cdr(g, k, dt, sample_ns(k, 800.0), np.full(n, 25.7)))
    k += n
    rclpy.spin_once(node, timeout_sec=0.05)
print("foreign blocks", k // n, flush=True)
"""


def test_foreign_data_on_an_input_is_reported_and_the_bag_is_not_ok(tmp_path):
    run = _run_file(tmp_path, "lift", "real_time")
    bag = tmp_path / "mixed"
    with domain_env(tmp_path) as env:
        foreign = subprocess.Popen([sys.executable, "-c", FOREIGN, "/mix1", "60"], env=env,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            rc, out = _finish(_launch(run, bag, env, "--namespace", "/mix1"))
        finally:
            foreign.terminate()
            foreign.communicate(timeout=30)
    # the plant said so on /diagnostics (the runner heard it there) and in its log, and the run failed
    assert rc == 1, out
    assert re.search(r"/mix1/store_plant reported ERROR: another run's data on the inputs .*"
                     r"2 publishers on /mix1/gust_generator/gust \(/mix1/foreign_run, /mix1/gust_generator\)", out), out
    plant_log = (tmp_path / "mixed_run" / "store_plant.log").read_text()
    assert "[ERROR]" in plant_log and "another run publishes on this input" in plant_log, plant_log
    # the recorder too: on /diagnostics and in its closing line
    assert "/mix1/recorder: bag reported ERROR: /mix1/gust_generator/gust: " in out, out
    assert "MIXED RUNS: /mix1/gust_generator/gust" in (tmp_path / "mixed_run" / "recorder.log").read_text()
    info = subprocess.run([sys.executable, "-m", "store_rig.cli", "info", str(bag), "--strict"],
                          capture_output=True, text=True, timeout=120)
    assert info.returncode == 1, info.stdout + info.stderr
    assert re.search(r"Integrity:\s+MIXED: more than one run in the bag: /mix1/gust_generator/gust: \d+ blocks "
                     r"repeat or go back", info.stdout), info.stdout


def test_sim_time_nodes_started_like_ros2_run_keep_one_clock(tmp_path):
    """Only ``run_config`` given (no use_sim_time, no lockstep_participants): every header
    stamp and log time of the bag, /diagnostics and /lockstep/ack included, is on the run's
    clock (0 .. duration).  The recorder polls the graph only every 10 s, so it finds the gust
    generator's topics (its gust stream, /clock) long after the 3 s run would be over: the
    bag still holds every block and every tick, because the recorder asked the master to wait
    for it (ros.lockstep joining)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    run = _run_file(tmp_path, "lift", "sim_time")
    with domain_env(tmp_path) as env:
        rc = _suite_by_hand(tmp_path, env, run, bag_args=("-p", "discovery_period:=10.0"))
    assert rc == 0, (tmp_path / "gust_generator.log").read_text()
    (mcap_file,) = (tmp_path / "bags").glob("*/*.mcap")
    limit = int((DURATION + 1.0) * 1e9)
    seen: dict = {}
    with open(mcap_file, "rb") as f:
        for _, channel, message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            stamp = getattr(getattr(msg, "header", None), "stamp", None)
            stamps = [message.log_time] + ([stamp.sec * 10 ** 9 + stamp.nanosec] if stamp is not None else [])
            assert all(0 <= s <= limit for s in stamps), (channel.topic, stamps)
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    assert seen.get("/diagnostics", 0) >= 3 and seen.get("/lockstep/ack", 0) > 0, seen
    streams = ["/gust_generator/gust", "/store_plant/state", "/sensors/rvdt_plunge", "/clock"]
    assert all(seen.get(t, 0) == N_BLOCKS for t in streams), seen


def test_a_join_writer_the_graph_has_not_named_yet_holds_the_start_briefly(ros_env):
    """The graph can show a writer on lockstep/join before it knows the writer's node (rmw's
    placeholder names _NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_).  Taken by that name it
    was a participant that never acknowledges: the run waited 30 s (JOIN_TIMEOUT_S) in 2 of
    6 recorder runs.  Now the start waits for the name at most UNNAMED_WAIT_S.  The graph's
    answer is replaced here (the state lasts milliseconds, too short to catch for real)."""
    from collections import namedtuple

    import rclpy

    from store_rig.ros import lockstep

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("gust_generator", context=ctx)
        master = lockstep.LockstepMaster(node, ["/store_plant"])
        master.participants["/store_plant"] = 0                 # the listed participant is ready
        master.t_created -= lockstep.JOIN_WINDOW_S              # and the join window is over
        endpoint = namedtuple("endpoint", "node_name node_namespace")
        graph = [endpoint("_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_")]
        node.get_publishers_info_by_topic = lambda topic: graph
        assert not master.ready                                 # waits for the name...
        assert master.missing() == [] and set(master.participants) == {"/store_plant"}
        master.t_unnamed -= lockstep.UNNAMED_WAIT_S
        assert master.ready                                     # ...not for a node that does not exist
        graph[:] = [endpoint("recorder", "/")]                  # named: a joiner like any other
        assert not master.ready and master.missing() == ["/recorder"]
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
