"""Shared fixtures.

``ros_env``: a ROS_DOMAIN_ID of its own for the test (a free id in 80-99, held by an
exclusive file lock so concurrent pytest processes on this machine never share one), DDS on
loopback, rcl logs in the test's tmp folder; set in ``os.environ`` for in-process rclpy
and returned as the environment for child processes.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
DOMAIN_IDS = range(80, 100)
_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp"))


def claim_domain(ids: range = DOMAIN_IDS, timeout: float = 600.0):
    """A free ROS_DOMAIN_ID in ``ids``, held by an exclusive file lock: ``(id, lock file)``."""
    end = time.monotonic() + timeout
    while True:
        for did in ids:
            fh = open(_LOCK_DIR / f"store_rig_ros_domain_{did}.lock", "w")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            return did, fh
        if time.monotonic() > end:
            raise RuntimeError(f"no free ROS_DOMAIN_ID in {ids.start}-{ids.stop - 1}")
        time.sleep(0.5)


@contextlib.contextmanager
def domain_env(tmp_path: Path, ids: range = DOMAIN_IDS, **extra: str):
    """Environment for child processes with a domain id of its own (held while in the
    block), DDS on loopback, rcl logs under ``tmp_path``, unbuffered output, plus ``extra``."""
    did, lock = claim_domain(ids)
    log_dir = tmp_path / "ros_log"
    log_dir.mkdir(exist_ok=True)
    env = dict(os.environ)
    env.update({"ROS_DOMAIN_ID": str(did), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                "ROS_LOG_DIR": str(log_dir), "PYTHONUNBUFFERED": "1", **extra})
    try:
        yield env
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


@pytest.fixture
def ros_env(monkeypatch, tmp_path):
    with domain_env(tmp_path) as env:
        for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
            monkeypatch.setenv(key, env[key])
        yield env


@pytest.fixture
def python() -> str:
    """The interpreter for child processes (the project venv's)."""
    return sys.executable


def write_run(folder: Path, name: str = "test_run", rig: str = "rig_identification.yaml", run: dict | None = None,
              overrides: dict | None = None, **sections) -> Path:
    """A run file in ``folder`` referring to a rig file of config/; returns its path."""
    doc = {"rig": str(CONFIG / rig), "run": {"name": name, **(run or {})}}
    doc.update(sections)
    if overrides:
        doc["overrides"] = overrides
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path


@pytest.fixture
def run_file(tmp_path):
    """Factory: ``run_file(**kwargs)`` -> path of a run file written by :func:`write_run`."""
    return lambda **kw: write_run(tmp_path, **kw)


def stop_processes(procs, timeout: float = 30.0) -> None:
    """SIGINT every process of ``procs`` still running (None entries skipped), then wait up to
    ``timeout`` s for each; one that does not stop by then is killed."""
    procs = [p for p in procs if p is not None]
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)
