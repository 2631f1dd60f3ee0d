"""Recorder node as a real process, fed by publisher processes written here.

- SIGINT mid-run: the bag is closed and indexed and holds every message the recorder
  received: exactly the messages 0..N-1 of a reliable publisher (still publishing), N equal
  to what the recorder reports received and at least what the publisher had sent 0.5 s
  before the signal.
- SIGKILL: ``store-rig info`` reads the bag up to its last complete chunk, reports it as
  truncated, and the recovered messages are a gap-free prefix losing at most about one
  second (flush period 0.5 s).
- sim_time mode: the recorder is a lockstep participant; a master gated on its
  acknowledgements completes and every block is in the bag; /diagnostics reports counts.
- SIGKILL in sim time: every block the recorder acknowledged to the master is in the
  recovered bag, and the provisional metadata.yaml counts what is in the file.
- Log times of the recorder's bags are non-decreasing in file order (tests/test_log_order.py).
"""
from __future__ import annotations

import re
import signal
import subprocess
import time

import yaml

from conftest_bag import REPO, bag_env, node_cmd, read_until, spawn, stop, store_rig  # noqa: F401
from store_rig.bag import BagReader
from test_log_order import assert_ordered

# A reliable publisher of std_msgs/UInt64 0, 1, 2, ... on /test/seq at RATE Hz, plus a latched
# String on /test/latched.  It waits until the recorder's subscription is matched, prints
# "SENT n" every EVERY messages, runs until killed.
PUBLISHER = r"""
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy
from std_msgs.msg import UInt64, String
rate, every = float(sys.argv[1]), int(sys.argv[2])
rclpy.init()
node = Node("seq_publisher")
pub = node.create_publisher(UInt64, "/test/seq", QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
latched = node.create_publisher(String, "/test/latched",
                                QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
latched.publish(String(data="conditions"))
t0 = time.monotonic()
while pub.get_subscription_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.02)
    if time.monotonic() - t0 > 60:
        print("NO SUBSCRIBER", flush=True); sys.exit(1)
print("MATCHED", flush=True)
i = 0
t_next = time.monotonic()
while True:
    pub.publish(UInt64(data=i))
    i += 1
    if i % every == 0:
        print(f"SENT {i}", flush=True)
    t_next += 1.0 / rate
    time.sleep(max(0.0, t_next - time.monotonic()))
"""


def _values(bag, topic):
    """UInt64 values of ``topic`` read back with rosbags (folder) and with our reader."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:
        conns = [c for c in r.connections if c.topic == topic]
        vals = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages(connections=conns)]
    ours = [m.msg.data for m in BagReader(bag).messages(topics=[topic], decode=True)]
    assert ours == vals
    return vals


def _closed_counts(text: str) -> dict:
    m = re.search(r"recorder: closed (\S+): (\d+) messages received and written \((.*?)\); sequence", text)
    assert m, text
    return {k: int(v) for k, v in (item.split("=") for item in m.group(3).split(", ") if item)}


def test_sigint_leaves_indexed_bag_with_every_message_received(bag_env, tmp_path):  # noqa: F811  (fixture)
    bag = tmp_path / "sigint_bag"
    rec = subprocess.Popen(node_cmd("store_rig.nodes.recorder", "-p", f"bag:={bag}", "-p", "mode:=real_time"),
                           env=bag_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           cwd=str(tmp_path))
    pub = spawn(PUBLISHER, bag_env, tmp_path, "pub", 400, 100)
    try:
        read_until(pub, r"^MATCHED", 90)
        read_until(pub, r"^SENT 400$", 30)
        time.sleep(0.5)              # messages sent 0.5 s ago have arrived (loopback)
        rec.send_signal(signal.SIGINT)                                   # publisher still running
        out, _ = rec.communicate(timeout=30)
    finally:
        stop(pub)
        stop(rec)
    assert rec.returncode == 0, out
    counts = _closed_counts(out)
    vals = _values(bag, "/test/seq")
    n = counts["/test/seq"]
    assert n >= 400
    assert vals == list(range(n)), "bag must hold 0..N-1 without gap or duplicate"
    assert "sequence gaps 0;" in out
    r = BagReader(bag)
    assert r.indexed and not r.truncated
    assert r.topics["/test/seq"].count == n
    assert r.topics["/test/latched"].count == 1 == counts["/test/latched"]
    assert sum(counts.values()) == r.message_count
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["store_rig.status"] == "closed"
    assert meta["message_count"] == r.message_count
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert [q["reliability"] for q in qos["/test/seq"]] == ["reliable"]
    assert [q["durability"] for q in qos["/test/latched"]] == ["transient_local"]
    info = store_rig("info", bag, env=bag_env)
    assert info.returncode == 0 and "Integrity:      OK" in info.stdout, info.stdout + info.stderr
    assert_ordered(bag)                                 # receive times


def test_sigkill_leaves_bag_info_reads_to_last_complete_chunk(bag_env, tmp_path):  # noqa: F811  (fixture)
    bag = tmp_path / "kill_bag"
    rate = 200.0
    rec = subprocess.Popen(node_cmd("store_rig.nodes.recorder", "-p", f"bag:={bag}",
                                    "-p", "topics:=['/test/seq']", "-p", "flush_period:=0.5"),
                           env=bag_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=str(tmp_path))
    pub = spawn(PUBLISHER, bag_env, tmp_path, "pub", rate, 50)
    try:
        read_until(pub, r"^MATCHED", 90)
        read_until(pub, r"^SENT 600$", 30)      # 3 s of messages
        time.sleep(0.2)
        sent = 600 + int(0.2 * rate)            # about what the recorder has received by now
        rec.kill()
        rec.wait(10)
    finally:
        stop(pub)
        stop(rec)
    assert rec.returncode == -signal.SIGKILL
    info = store_rig("info", bag, env=bag_env)
    assert info.returncode == 0, info.stderr
    assert "Integrity:      TRUNCATED" in info.stdout and "Truncated at:   byte" in info.stdout
    m = re.search(r"^Messages:\s+(\d+)", info.stdout, re.M)
    recovered = int(m.group(1))
    r = BagReader(bag)
    assert r.truncated
    vals = [m.msg.data for m in r.messages(decode=True)]
    assert len(vals) == recovered > 0
    assert vals == list(range(recovered)), "recovered messages must be a gap-free prefix"
    # at most ~1 s lost (flush period 0.5 s)
    assert recovered >= sent - 1.0 * rate, (recovered, sent)
    # the provisional metadata.yaml stayed valid and reports what was flushed
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["store_rig.status"] == "recording"
    assert 0 < meta["message_count"] <= recovered
    # --recover: the readable part becomes a closed bag that rosbags opens
    fixed = tmp_path / "kill_bag_recovered"
    rec2 = store_rig("info", bag, "--recover", fixed, env=bag_env)
    assert rec2.returncode == 0 and f"recovered {recovered} messages" in rec2.stdout, rec2.stderr
    assert _values(fixed, "/test/seq") == list(range(recovered))
    assert BagReader(fixed).indexed


# A lockstep master of N blocks on /test/stream (SensorSamples, reliable deep queue): block k
# is published only when the recorder has acknowledged more than k - window; it exits 0 when
# the recorder acknowledged all N, and prints the recorder's last /diagnostics values.
MASTER = r"""
import sys, time, rclpy
from rclpy.node import Node
from store_rig.ros import topics
from store_rig.ros.lockstep import LockstepMaster
from store_rig_msgs.msg import SensorSamples
from diagnostic_msgs.msg import DiagnosticArray
n_blocks = int(sys.argv[1])
rclpy.init()
node = Node("test_master")
pub = node.create_publisher(SensorSamples, "/test/stream", topics.stream_qos(True))
master = LockstepMaster(node, ["/recorder"], window=4)
diag = {}
def on_diag(msg):
    for st in msg.status:
        if "recorder" in st.name:
            diag.update({kv.key: kv.value for kv in st.values})
node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
t_end = time.monotonic() + 120
while not master.ready:
    rclpy.spin_once(node, timeout_sec=0.05)
    if time.monotonic() > t_end:
        print("NO ACK", flush=True); sys.exit(1)
k = 0
max_ahead = 0
while k < n_blocks:
    if master.may_publish(k):
        m = SensorSamples(first_sample=k * 40, sample_period=1 / 800, channel="test")
        m.samples = [float(k)] * 40
        pub.publish(m)
        k += 1
        max_ahead = max(max_ahead, k - master.min_done())
    else:
        rclpy.spin_once(node, timeout_sec=0.01)
    if time.monotonic() > t_end:
        print("STUCK", k, master.participants, flush=True); sys.exit(1)
while not master.all_done(n_blocks):
    rclpy.spin_once(node, timeout_sec=0.05)
    if time.monotonic() > t_end:
        print("NOT DONE", master.participants, flush=True); sys.exit(1)
t_diag = time.monotonic() + 5
while int(diag.get("messages_written", 0)) < n_blocks and time.monotonic() < t_diag:
    rclpy.spin_once(node, timeout_sec=0.1)
print("DONE", n_blocks, "max_ahead", max_ahead, "diag", diag.get("messages_written"),
      diag.get("blocks_done"), flush=True)
"""


def test_sim_time_recorder_is_a_lockstep_participant(bag_env, tmp_path):  # noqa: F811  (fixture)
    bag = tmp_path / "lock_bag"
    n_blocks = 300
    rec = subprocess.Popen(node_cmd("store_rig.nodes.recorder", "-p", f"bag:={bag}", "-p", "mode:=sim_time",
                                    "-p", "topics:=['/test/stream', '/lockstep/ack']",
                                    "-p", "lockstep_topics:=['/test/stream']", "-p", "diagnostics_period:=0.2"),
                           env=bag_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           cwd=str(tmp_path))
    master = spawn(MASTER, bag_env, tmp_path, "master", n_blocks)
    try:
        done = read_until(master, r"^DONE (\d+) max_ahead (\d+) diag (\S+) (\S+)", 150)
        master.wait(10)
        rec.send_signal(signal.SIGINT)
        out, _ = rec.communicate(timeout=30)
    finally:
        stop(master)
        stop(rec)
    assert master.returncode == 0
    assert int(done.group(2)) <= 4                     # never more than the window ahead
    assert done.group(3) != "None" and int(done.group(3)) >= n_blocks   # /diagnostics: messages_written
    assert rec.returncode == 0, out
    msgs = list(BagReader(bag).messages(topics=["/test/stream"], decode=True))
    assert [m.msg.first_sample for m in msgs] == [40 * k for k in range(n_blocks)]
    assert all(list(m.msg.samples) == [float(k)] * 40 for k, m in enumerate(msgs))
    acks = [m.msg for m in BagReader(bag).messages(topics=["/lockstep/ack"], decode=True)]
    assert max(a.blocks_done for a in acks if a.node == "/recorder") == n_blocks


def test_records_every_block_of_a_launched_sim_time_run(bag_env, tmp_path):  # noqa: F811  (fixture)
    """The real suite (store-rig launch, sim time, lockstep with the recorder as a participant):
    every block of every stream is in the bag, which rosbags opens with the publishers' type
    hashes checked, and the stored run configuration is the validated run file."""
    from rosbags.highlevel import AnyReader

    from store_rig.ros import topics as T
    from store_rig.ros.names import BagTopics

    bag = tmp_path / "launched"
    run = store_rig("launch", REPO / "config" / "runs" / "identification_lift.yaml", "--duration", "0.5",
                    "--bag", bag, "--run-dir", tmp_path / "run", "--no-progress", env=bag_env, timeout=240,
                    cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    n_blocks = 10                                   # 0.5 s at 800 Hz in blocks of 40
    r = BagReader(bag)
    assert r.indexed
    bt = BagTopics.of(r.topics)               # the run's own namespace (default: unique per run)
    assert bt.ns.startswith("/identification_lift_")
    streams = [bt.name(t) for t in T.STREAM_TOPICS if bt.name(t) in r.topics]
    assert bt.name(T.GUST) in streams and bt.name(T.PLANT_STATE) in streams and len(streams) >= 3
    for topic in streams:
        msgs = list(r.messages(topics=[topic], decode=True))
        assert [m.msg.first_sample for m in msgs] == [40 * k for k in range(n_blocks)], topic
        # sim time: each block is logged at its sample time (header stamp), k0 / 800 Hz
        assert [m.log_time for m in msgs] == [k * 50_000_000 for k in range(n_blocks)], topic
        assert [m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec for m in msgs] == \
            [m.log_time for m in msgs]
    with AnyReader([bag]) as ar:
        counts = {}
        for conn, _, raw in ar.messages():
            ar.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        assert all(c.digest.startswith("RIHS01_") for c in ar.connections if c.topic in streams)
    assert counts == {t: i.count for t, i in r.topics.items() if i.count}
    cfg = yaml.safe_load(r.run_config)
    assert cfg["run"]["name"] == "identification_lift" and cfg["run"]["duration"] == 0.5
    assert_ordered(bag)              # header stamps of several topics, /clock, acks, diagnostics


BURST = r"""
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64
rclpy.init()
node = Node("burst_publisher")
pub = node.create_publisher(UInt64, "/test/burst", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
t0 = time.monotonic()
while pub.get_subscription_count() < 1 and time.monotonic() - t0 < 60:
    rclpy.spin_once(node, timeout_sec=0.02)
time.sleep(0.5)
for i in range(5000):
    pub.publish(UInt64(data=i))
pub.publish(UInt64(data=5000))
print("SENT 5001", flush=True)
time.sleep(1.0)
"""


def test_sequence_gaps_of_a_lossy_publisher_are_counted(bag_env, tmp_path):  # noqa: F811  (fixture)
    """A best-effort burst into a 1-deep queue loses messages; the recorder's gap count (kept
    on stream topics) equals the values missing between the first and last message it got."""
    bag = tmp_path / "gaps"
    rec = subprocess.Popen(node_cmd("store_rig.nodes.recorder", "-p", f"bag:={bag}", "-p", "queue_depth:=1",
                                    "-p", "topics:=['/test/burst']", "-p", "lockstep_topics:=['/test/burst']"),
                           env=bag_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           cwd=str(tmp_path))
    pub = spawn(BURST, bag_env, tmp_path, "burst")
    try:
        read_until(pub, "^SENT", 90)
        pub.wait(10)
        rec.send_signal(signal.SIGINT)
        out, _ = rec.communicate(timeout=30)
    finally:
        stop(pub)
        stop(rec)
    gaps = int(re.search(r"sequence gaps (\d+)", out).group(1))
    vals = [m.msg.data for m in BagReader(bag).messages(decode=True)]
    assert vals == sorted(vals) and len(vals) > 0
    missing = vals[-1] - vals[0] + 1 - len(vals)
    assert missing > 0, "the burst should overflow a 1-deep queue"
    assert gaps == missing


# A lockstep master of /test/stream blocks as fast as the recorder acknowledges them (window
# 8, as the gust generator's); it prints every acknowledgement of /recorder as "ACK n".
ACK_MASTER = r"""
import sys, time, rclpy
from rclpy.node import Node
from store_rig.ros import topics
from store_rig.ros.lockstep import LockstepMaster
from store_rig_msgs.msg import SensorSamples
rclpy.init()
node = Node("kill_master")
pub = node.create_publisher(SensorSamples, "/test/stream", topics.stream_qos(True))
master = LockstepMaster(node, ["/recorder"], window=8)
seen = -1
k = 0
t_end = time.monotonic() + 120
while time.monotonic() < t_end:
    if master.may_publish(k):
        m = SensorSamples(first_sample=k * 40, sample_period=1 / 800, channel="test")
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 50_000_000, 10**9)
        m.samples = [float(k)] * 40
        pub.publish(m)
        k += 1
    else:
        rclpy.spin_once(node, timeout_sec=0.005)
    done = master.participants.get("/recorder")
    if done is not None and done > seen:
        seen = done
        print("ACK", done, flush=True)
"""


def test_sigkill_in_sim_time_loses_no_acknowledged_block(bag_env, tmp_path):  # noqa: F811  (fixture)
    """The master never runs ahead of the file: SIGKILL the recorder mid-run (real processes),
    recover the bag; every block it acknowledged is there, contiguous from the first, and the
    provisional metadata.yaml counts exactly what the file holds."""
    bag = tmp_path / "killed"
    rec = subprocess.Popen(node_cmd("store_rig.nodes.recorder", "-p", f"bag:={bag}", "-p", "mode:=sim_time",
                                    "-p", "topics:=['/test/stream']", "-p", "lockstep_topics:=['/test/stream']"),
                           env=bag_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=str(tmp_path))
    master = spawn(ACK_MASTER, bag_env, tmp_path, "ack_master")
    acked = 0
    try:
        acked = int(read_until(master, r"^ACK ([3-9]\d{2}|\d{4,})$", 150).group(1))   # >= 300 blocks
        rec.kill()
        rec.wait(10)
        time.sleep(0.5)                   # acks sent before the kill have arrived
        master.kill()
        rest, _ = master.communicate(timeout=10)
        acked = max([acked] + [int(x) for x in re.findall(r"^ACK (\d+)$", rest, re.M)])
    finally:
        stop(master)
        stop(rec)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    fixed = tmp_path / "recovered"
    r = store_rig("info", bag, "--recover", fixed, env=bag_env)
    assert r.returncode == 0, r.stdout + r.stderr
    firsts = [m.msg.first_sample for m in BagReader(fixed).messages(topics=["/test/stream"], decode=True)]
    assert firsts == [40 * k for k in range(len(firsts))], "recovered blocks must be contiguous from 0"
    assert len(firsts) >= acked >= 300, (len(firsts), acked)
    assert meta["custom_data"]["store_rig.status"] == "recording"
    # metadata.yaml is rewritten after each chunk reaches the file and before the blocks in it
    # are acknowledged: it may miss the one chunk (<= ack_blocks = 4 blocks) written while the
    # process died between the two writes, never more
    assert acked <= meta["message_count"] <= len(firsts) <= meta["message_count"] + 4
