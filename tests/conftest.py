"""Shared fixtures.

``ros_env``: a ROS_DOMAIN_ID of its own for the test (a free id in 80-99, held by an
exclusive file lock so concurrent pytest processes on this machine never share one), DDS on
loopback, rcl logs in the test's tmp folder; set in ``os.environ`` for in-process rclpy
and returned as the environment for child processes.
"""
from __future__ import annotations

import fcntl
import os
import sys
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
DOMAIN_IDS = range(80, 100)
_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp"))


def _claim_domain(timeout: float = 600.0):
    end = time.monotonic() + timeout
    while True:
        for did in DOMAIN_IDS:
            fh = open(_LOCK_DIR / f"store_rig_ros_domain_{did}.lock", "w")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            return did, fh
        if time.monotonic() > end:
            raise RuntimeError(f"no free ROS_DOMAIN_ID in {DOMAIN_IDS.start}-{DOMAIN_IDS.stop - 1}")
        time.sleep(0.5)


@pytest.fixture
def ros_env(monkeypatch, tmp_path):
    did, lock = _claim_domain()
    log_dir = tmp_path / "ros_log"
    log_dir.mkdir()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(did))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(log_dir))
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    try:
        yield env
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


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
