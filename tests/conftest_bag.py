"""Helpers of the bag, recorder and player tests (imported by those test modules).

- ``bag_env`` fixture: a ROS_DOMAIN_ID of its own in 60-79 (held by an exclusive file lock,
  so concurrent pytest runs never share one), DDS on loopback, rcl logs under tmp_path;
  returned as the environment for child processes.
- :func:`spawn`: run a Python script (text) in a child process of this venv's interpreter.
- :func:`cdr`: exact CDR bytes of a message built with ``rosbags`` (independent of rclpy,
  whose ``serialize_message`` can leave garbage in padding bytes).
"""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from conftest import domain_env

REPO = Path(__file__).resolve().parents[1]
DOMAIN_IDS = range(60, 80)


@pytest.fixture
def bag_env(tmp_path):
    """Environment for child processes: own domain id, loopback discovery, logs in tmp."""
    with domain_env(tmp_path, DOMAIN_IDS) as env:
        yield env


def spawn(script: str, env: dict, tmp_path: Path, name: str, *args, stdout=subprocess.PIPE) -> subprocess.Popen:
    """Start ``script`` (Python source) as a child process; stdout piped (text), stderr to a file."""
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(script), encoding="utf-8")
    err = open(tmp_path / f"{name}.stderr", "w")
    return subprocess.Popen([sys.executable, str(path), *map(str, args)], env=env, stdout=stdout,
                            stderr=err, text=True, cwd=str(tmp_path))


def node_cmd(module: str, *ros_args: str) -> list[str]:
    """Command line of a store_rig node run as a module with ``--ros-args``."""
    return [sys.executable, "-m", module, "--ros-args", *ros_args]


def store_rig(*args, env: dict, timeout: float = 120.0, cwd=None) -> subprocess.CompletedProcess:
    """Run ``store-rig ARGS`` (python -m store_rig.cli) and capture its output."""
    return subprocess.run([sys.executable, "-m", "store_rig.cli", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


def read_until(proc: subprocess.Popen, pattern: str, timeout: float) -> re.Match:
    """Read the child's stdout line by line until ``pattern`` matches (regex); fail on timeout."""
    import selectors

    rx = re.compile(pattern)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    end = time.monotonic() + timeout
    seen = []
    while time.monotonic() < end:
        if not sel.select(timeout=max(0.0, min(0.5, end - time.monotonic()))):
            if proc.poll() is not None:
                break
            continue
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        seen.append(line)
        m = rx.search(line)
        if m:
            return m
    raise AssertionError(f"no line matching {pattern!r} within {timeout} s; got: {''.join(seen)[-2000:]}")


def stop(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """Terminate a helper process that is still running (test cleanup)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


# -- CDR without rclpy -----------------------------------------------------------------------
_TYPESTORE = None


def typestore():
    """rosbags typestore (Jazzy) with the store_rig_msgs types registered from their .msg files."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        from store_rig.bag.schema import msg_text

        ts = get_typestore(Stores.ROS2_JAZZY)
        add = {}
        for name in ("PlantState", "SensorSamples", "GustState", "RunConditions", "LockstepAck"):
            add.update(get_types_from_msg(msg_text(f"store_rig_msgs/msg/{name}"), f"store_rig_msgs/msg/{name}"))
        ts.register(add)
        _TYPESTORE = ts
    return _TYPESTORE


def cdr(type_name: str, **fields) -> bytes:
    """CDR bytes of ``type_name`` with ``fields`` (nested messages given as rosbags objects;
    missing float64[] fields are empty arrays, scalars 0, strings '')."""
    import numpy as np

    ts = typestore()
    cls = ts.types[type_name]
    values = {}
    for fname, fdef in cls.__dataclass_fields__.items():
        if fname == "__msgtype__" or str(fdef.type).startswith("ClassVar"):
            continue
        if fname in fields:
            v = fields[fname]
            values[fname] = np.asarray(v, dtype=np.float64) if isinstance(v, list) else v
        else:
            values[fname] = _default(ts, fdef.type)
    return bytes(ts.serialize_cdr(cls(**values), type_name))


def _default(ts, annotation):
    import numpy as np

    a = str(annotation)
    if "ndarray" in a:
        return np.zeros(0, dtype=np.float64)
    if a.startswith("list"):
        return []
    if a in ("str", "<class 'str'>"):
        return ""
    if a in ("float", "<class 'float'>"):
        return 0.0
    if a in ("int", "<class 'int'>"):
        return 0
    if a in ("bool", "<class 'bool'>"):
        return False
    # nested message type name, e.g. "std_msgs__msg__Header"
    name = a.strip("'\"").replace("__msg__", "/msg/").replace("__", "/")
    cls = ts.types[name]
    return cls(**{f: _default(ts, d.type) for f, d in cls.__dataclass_fields__.items()
                  if f != "__msgtype__" and not str(d.type).startswith("ClassVar")})


def header(sec: int = 0, nanosec: int = 0, frame_id: str = ""):
    ts = typestore()
    return ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec, nanosec),
                                          frame_id=frame_id)
