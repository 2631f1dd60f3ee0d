"""Fast DDS shared-memory files of killed processes (store_rig.ros.shm).

- Real DDS: a participant process is SIGKILLed; its segment files stay in /dev/shm
  and are found stale, while the files of a participant that is still running are not.
  (Read-only on /dev/shm: other users' live runs share it.)
- ``clean_stale`` in a private folder: a group whose lock file a live process holds is kept,
  an unheld group (lock, segment, port semaphore) is removed, recent files are left alone.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time

from conftest_bag import bag_env, read_until, spawn, stop  # noqa: F401  (bag_env: fixture)
from store_rig.ros import shm

PARTICIPANT = r"""
import rclpy, time
from rclpy.node import Node
from std_msgs.msg import String
rclpy.init()
node = Node("shm_probe")
pub = node.create_publisher(String, "/test/shm", 10)
sub = node.create_subscription(String, "/test/shm", lambda m: None, 10)
t0 = time.monotonic()
while pub.get_subscription_count() < 1 and time.monotonic() - t0 < 60:
    rclpy.spin_once(node, timeout_sec=0.05)
pub.publish(String(data="x" * 100))
rclpy.spin_once(node, timeout_sec=0.2)
print("UP", flush=True)
while True:
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def _own_segment_files(pid: int) -> set:
    """The participant segments of process ``pid``: the lock files it holds open (others' runs
    share /dev/shm, and a reader also maps the writers' segments) and the segments they lock."""
    locks = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            name = os.path.basename(os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:
            continue
        if name.startswith("fastrtps_") and not name.startswith("fastrtps_port") and name.endswith(("_el", "_sl")):
            locks.add(name)
    return locks | {n[:-3] for n in locks}


def test_files_of_a_killed_participant_are_stale_and_a_live_ones_are_not(bag_env, tmp_path):  # noqa: F811  (fixture)
    victim = spawn(PARTICIPANT, bag_env, tmp_path, "victim")
    live = spawn(PARTICIPANT, bag_env, tmp_path, "live")
    try:
        read_until(victim, "^UP", 90)
        read_until(live, "^UP", 90)
        victim_files, live_files = _own_segment_files(victim.pid), _own_segment_files(live.pid)
        assert victim_files and live_files, (victim_files, live_files)
        victim.kill()
        victim.wait(10)
        time.sleep(0.2)
        assert victim_files <= set(os.listdir(shm.SHM_DIR)), "a SIGKILLed participant leaves its files"
        found = {p.name for p in shm.stale(min_age=0.0)}
        assert victim_files <= found, (victim_files, found)
        assert not (found & live_files), found & live_files
    finally:
        stop(victim)
        stop(live)


def test_clean_stale_removes_unheld_groups_only(tmp_path):
    d = tmp_path
    for base in ("fastrtps_0123456789abcdef", "fastrtps_fedcba9876543210", "fastrtps_port7411"):
        (d / base).write_bytes(b"\0" * 4096)
        (d / f"{base}_el").write_bytes(b"")
    (d / "sem.fastrtps_port7411_mutex").write_bytes(b"\0" * 32)
    (d / "unrelated_el").write_bytes(b"")
    old = time.time() - 60
    for f in d.iterdir():
        os.utime(f, (old, old))
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, sys, time; f = open(sys.argv[1], 'ab'); fcntl.flock(f, fcntl.LOCK_EX); "
        "print('HELD', flush=True); time.sleep(60)"), str(d / "fastrtps_0123456789abcdef_el")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "HELD"
        (d / "fastrtps_fedcba9876543210_el").touch()                  # just created: left alone
        assert shm.clean_stale(d, min_age=5.0) == (3, 4096 + 32)     # the port: lock, segment, semaphore
        assert shm.clean_stale(d, min_age=0.0) == (2, 4096)          # now the other one too
        assert sorted(f.name for f in d.iterdir()) == [
            "fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el", "unrelated_el"]
    finally:
        holder.kill()
        holder.wait(10)
