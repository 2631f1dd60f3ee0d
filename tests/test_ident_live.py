"""Live ``online_identifier`` and offline ``store-rig analyze`` agree on a recorded bag.

Real processes: the node suite and recorder started by ``store-rig launch`` (sim-time
lockstep) and the ``online_identifier`` node -- started here as an extra lockstep participant
while the runner's suite does not include it, else by the runner itself; the recorder's bag
is then analysed offline and every AeroCoefficients message published live must be
reproduced to 1e-9 relative (here: exactly).
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from store_rig.ident.replay import analyze_bag

from conftest import CONFIG, domain_env

DOMAIN_IDS = range(100, 120)          # this module's ids (other suites use 60-99)


@pytest.fixture
def ident_env(tmp_path):
    with domain_env(tmp_path, DOMAIN_IDS) as env:
        yield env


def _wait_for(path: Path, text: str, proc, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            pytest.fail(f"online_identifier exited with {proc.returncode}:\n{path.read_text(errors='replace')}")
        time.sleep(0.2)
    pytest.fail(f"online_identifier did not start within {timeout} s:\n{path.read_text(errors='replace')}")


def test_live_identification_equals_analyze_of_the_recorded_bag(tmp_path, ident_env):
    run_file = CONFIG / "runs/identification_lift.yaml"
    duration = 5.0
    params = tmp_path / "ident.yaml"
    params.write_text(
        "/online_identifier:\n  ros__parameters:\n"
        f"    run_config: {run_file}\n    overrides: 'run: {{duration: {duration}}}'\n    use_sim_time: true\n")
    log = tmp_path / "ident.log"
    bag = tmp_path / "bag"
    from store_rig import runner

    own_node = "online_identifier" not in runner.SUITE
    node = None
    extra = ["--participant", "/online_identifier"] if own_node else []
    try:
        if own_node:
            with open(log, "wb") as out:
                node = subprocess.Popen([sys.executable, "-m", "store_rig.nodes.online_identifier", "--ros-args",
                                         "--params-file", str(params)], env=ident_env, stdout=out,
                                        stderr=subprocess.STDOUT)
            _wait_for(log, "identifying lift", node, 60)
        r = subprocess.run([sys.executable, "-m", "store_rig.cli", "launch", str(run_file), "--duration", str(duration),
                            "--namespace", "/", *extra, "--bag", str(bag), "--run-dir", str(tmp_path / "run"), "--no-progress"],
                           env=ident_env, capture_output=True, text=True, timeout=400)
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        if node is not None:
            node.send_signal(signal.SIGINT)
            try:
                node.wait(30)
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait(10)
    a = analyze_bag(bag)
    c = a.comparison
    assert c is not None, "the recorder did not record /identification/lift"
    n_cycles = len([rep for rep in a.reports])
    assert c["messages_live"] == 2 * n_cycles >= 30           # one message per estimator per cycle
    assert c["equal"], json.dumps(c["mismatches"][:5], default=str)
    assert c["max_rel_diff"] <= 1e-9
    # the same through the command line, with the exit code that says so
    r = subprocess.run([sys.executable, "-m", "store_rig.cli", "analyze", str(bag), "--require-live-equal", "--no-lco"],
                       env=ident_env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "EQUAL" in r.stdout
