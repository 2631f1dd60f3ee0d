"""Live ``online_identifier`` and offline ``store-rig analyze`` agree on a recorded bag.

Real processes: the node suite, the ``online_identifier`` (``--identifier``, a lockstep
participant) and the recorder started by ``store-rig launch`` (sim-time lockstep); the
recorder's bag is then analysed offline and every AeroCoefficients message published live must be
reproduced to 1e-9 relative (here: exactly).
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import CONFIG, domain_env
from store_rig.offline.replay import analyze_bag

DOMAIN_IDS = range(100, 120)          # this module's ids (other suites use 60-99)


@pytest.fixture
def ident_env(tmp_path):
    with domain_env(tmp_path, DOMAIN_IDS) as env:
        yield env


def test_live_identification_equals_analyze_of_the_recorded_bag(tmp_path, ident_env):
    run_file = CONFIG / "runs/identification_lift.yaml"
    duration = 5.0
    bag = tmp_path / "bag"
    r = subprocess.run([sys.executable, "-m", "store_rig.cli", "launch", str(run_file), "--duration", str(duration),
                        "--identifier", "--no-detector", "--bag", str(bag), "--run-dir", str(tmp_path / "run"),
                        "--no-progress"], env=ident_env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "online_identifier" in r.stdout and "lco_detector" not in r.stdout, r.stdout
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
