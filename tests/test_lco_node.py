"""The ``lco_detector`` and ``campaign`` nodes as real processes in a sim-time lockstep run.

``store-rig launch`` starts the suite, the lco_detector (``--detector``, a lockstep
participant) and the recorder; the campaign, with settings of its own, is started here.  The recorded bag is
read back by the project's independent replay (``store_rig.offline.replay.analyze_bag``,
which reads the MCAP and runs the detector over the recorded sensor stream): every
/lco/status published live must be reproduced exactly, and equal the detector run over
the offline chain (``store_rig.model.pipeline.simulate_run``) of the same configuration.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import CONFIG, domain_env, stop_processes

DOMAIN_IDS = range(120, 140)


@pytest.fixture
def lco_env(tmp_path):
    with domain_env(tmp_path, DOMAIN_IDS, OPENBLAS_NUM_THREADS="1") as env:
        yield env


def _start(module: str, params: Path, log: Path, env: dict, ready: str) -> subprocess.Popen:
    out = open(log, "wb")
    p = subprocess.Popen([sys.executable, "-m", module, "--ros-args", "--params-file", str(params)], env=env,
                         stdout=out, stderr=subprocess.STDOUT)
    end = time.monotonic() + 90
    while time.monotonic() < end:
        if ready in log.read_text(errors="replace"):
            return p
        if p.poll() is not None:
            pytest.fail(f"{module} exited with {p.returncode}:\n{log.read_text(errors='replace')}")
        time.sleep(0.2)
    p.kill()
    pytest.fail(f"{module} did not start:\n{log.read_text(errors='replace')}")


def _run_file(tmp_path: Path, duration: float, stops: float = 0.0, schedule=True) -> Path:
    base = yaml.safe_load((CONFIG / "runs/flutter_ramp_theta10.yaml").read_text())
    base["rig"] = str(CONFIG / "rig_flutter.yaml")
    base["run"]["duration"] = duration
    base["run"]["name"] = "lco_node_test"
    if not schedule:
        base["run"]["airspeed_schedule"] = []
    base["overrides"] = {"rig": {"extra_physics": {"amplitude_stops_deg": stops}}}
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(base, sort_keys=False))
    return path


def _launch(run_file, bag, tmp_path, env):
    """The suite with the runner's lco_detector (``--detector``), without the identifier, in the
    root namespace, where the test's own campaign node runs."""
    return subprocess.run([sys.executable, "-m", "store_rig.cli", "launch", str(run_file), "--namespace", "/", "--detector",
                           "--no-identifier", "--bag", str(bag), "--run-dir", str(tmp_path / "rundir"), "--no-progress"],
                          env=env, capture_output=True, text=True, timeout=900)


def test_live_status_equals_replay_and_offline_chain(tmp_path, lco_env):
    from store_rig.model.config import load_run
    from store_rig.model.pipeline import simulate_run
    from store_rig.monitor.lco.detector import detect_record
    from store_rig.offline.replay import analyze_bag

    # a 40 s stretch of the theta0 = 10 deg configuration above its flutter speed: growth
    run_file = _run_file(tmp_path, 40.0, schedule=False)
    doc = yaml.safe_load(run_file.read_text())
    doc["run"]["airspeed"] = 28.5
    run_file.write_text(yaml.safe_dump(doc, sort_keys=False))
    bag = tmp_path / "bag"
    r = _launch(run_file, bag, tmp_path, lco_env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "classifying rvdt_pitch" in (tmp_path / "rundir" / "lco_detector.log").read_text(errors="replace")
    a = analyze_bag(bag)
    c = a.lco_comparison
    assert c is not None and c["messages_live"] >= 40, c
    assert c["equal"] and c["max_rel_diff"] == 0.0, json.dumps(c["mismatches"][:3], default=str)
    live = a.live_lco
    assert {m.label for m in live} >= {"growing"}
    # the offline chain of the same configuration gives the same reports
    sim = simulate_run(load_run(str(run_file)))
    off = detect_record(sim["sensors"]["rvdt_pitch"], sim["rig"].dt, airspeed=28.5)
    assert len(off) == len(live)
    for m, rep in zip(live, off):
        assert m.label == rep.classification
        assert m.amplitude_peak == rep.amplitude_peak or (math.isnan(m.amplitude_peak) and math.isnan(rep.amplitude_peak))
        assert list(m.frequencies) == list(rep.frequencies)
        assert (m.header[0] if isinstance(m.header, tuple) else 0) >= 0
    # the status carries the channel and a Poincare section of the cycle maxima
    assert all(m.channel == "rvdt_pitch" for m in live)
    assert len(live[-1].poincare_x) == len(live[-1].poincare_y) >= 20


def test_campaign_node_backs_the_tunnel_off(tmp_path, lco_env):
    from store_rig.offline.replay import analyze_bag

    run_file = _run_file(tmp_path, 260.0, stops=10.0, schedule=False)
    doc = yaml.safe_load(run_file.read_text())
    doc["run"]["airspeed"] = 26.0
    run_file.write_text(yaml.safe_dump(doc, sort_keys=False))
    summary = tmp_path / "campaign.json"
    settings = {"mode": "ramp", "u_start": 26.0, "u_max": 31.0, "rate": 0.05, "start_hold": 10.0,
                "backoff_to": 20.0, "backoff_rate": 2.0, "recover_hold": 20.0}
    params = tmp_path / "nodes.yaml"
    params.write_text(yaml.safe_dump({
        "/campaign": {"ros__parameters": {"run_config": str(run_file), "use_sim_time": True,
                                          "settings": yaml.safe_dump(settings), "summary_file": str(summary)}}}))
    camp = None
    bag = tmp_path / "bag"
    try:
        # started here, with settings of its own (store-rig launch --campaign takes the run's)
        camp = _start("store_rig.nodes.campaign", params, tmp_path / "camp.log", lco_env, "campaign ramp")
        r = _launch(run_file, bag, tmp_path, lco_env)
        assert r.returncode == 0, r.stdout + r.stderr
        end = time.monotonic() + 30
        while camp.poll() is None and time.monotonic() < end:
            time.sleep(0.2)
    finally:
        stop_processes([camp])
    from store_rig.bag.reader import BagReader

    log = (tmp_path / "camp.log").read_text(errors="replace")
    plant_log = (tmp_path / "rundir" / "store_plant.log").read_text(errors="replace")
    heard = [ln for ln in plant_log.splitlines() if "airspeed command" in ln]
    doc = json.loads(summary.read_text())
    states = [e["state"] for e in doc["events"]]
    # the bag holds the commands and the tunnel's response to them (read with mcap_ros2)
    rd = BagReader(bag)
    cmds = [(m.msg.target, m.msg.rate) for m in rd.messages(["/store_plant/airspeed_command"], decode=True)]
    why = f"campaign:\n{log}\nplant heard:\n" + "\n".join(heard) + f"\nrecorded commands: {cmds}"
    assert len(heard) == len(cmds) == len(doc["events"]) - 2, why   # recover and done send nothing
    assert states == ["start_hold", "climb", "backoff", "recover", "done"], why
    assert cmds == [(26.0, 0.05), (31.0, 0.05), (20.0, 2.0)]
    assert doc["alarm"]["classification"] in ("growing", "limit_cycle", "diverged")
    u_alarm = doc["u_alarm"]
    assert 26.0 < u_alarm < 31.0
    cond = [m.msg for m in rd.messages(["/store_plant/conditions"], decode=True)]
    assert any(c.airspeed_target == 20.0 and c.airspeed_rate == 2.0 for c in cond)
    assert cond[-1].airspeed == pytest.approx(20.0)
    a = analyze_bag(bag)
    assert a.lco_comparison["equal"]
    # every live status carries the tunnel's airspeed at its cycle end, ramps included
    # (the detector follows a running ramp from the conditions; compared with the plant)
    fs = 800.0
    u_at: dict = {}
    for m in rd.messages(["/store_plant/state"], decode=True):
        k0 = int(m.msg.first_sample)
        for i, v in enumerate(m.msg.airspeed):
            u_at[k0 + i] = v
    # the alarm's airspeed is the tunnel's when it came (the climb followed from the
    # conditions), not the speed at which the ramp began; the detector's report is older by
    # the campaign's reaction time, during which the climb went on at 0.05 m/s^2
    t_alarm = doc["events"][2]["t"]
    assert u_alarm == pytest.approx(u_at[round(t_alarm * fs)], abs=0.005), (t_alarm, u_alarm)
    assert u_alarm - doc["alarm"]["airspeed"] == pytest.approx(0.05 * (t_alarm - doc["alarm"]["t"]), abs=0.005)
    ramped = 0
    for m in a.live_lco:
        k = round((m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec) * fs / 1e9)
        u_true = u_at.get(k, u_at.get(k - 1))
        assert u_true is not None
        assert abs(m.airspeed - u_true) < 0.01, (k / fs, m.airspeed, u_true)
        ramped += min(abs(u_true - 26.0), abs(u_true - 20.0)) > 0.05   # away from the held speeds
    assert ramped >= 3, ramped              # statuses published during the climb and the back-off
