"""A configuration the rig cannot run is refused before anything starts.

For a negative mass, a zero stiffness, an unknown key and a time step too large for a
stable RK4 integration: ``store-rig launch`` exits non-zero with a message naming the key
and starts no process; the store_plant node run on its own refuses the file the same way.
"""
from __future__ import annotations

import subprocess
import sys

import pytest

BAD = {
    "negative_mass": ({"rig": {"published": {"structure": {"m_m": -0.91}}}}, "rig.published.structure.m_m"),
    "zero_plunge_stiffness": ({"rig": {"published": {"structure": {"K_h": 0.0}}}}, "rig.published.structure.K_h"),
    "zero_pitch_stiffness": ({"rig": {"published": {"structure": {"K_phi": 0}}}}, "rig.published.structure.K_phi"),
    "unknown_key": ({"gust": {"frequncy": 4.29}}, "gust.frequncy"),
    # |lambda| h of the coupled model at 25.7 m/s is 0.78 at 50 Hz, 2.6 at 15 Hz (limit 2.5)
    "time_step_too_large": ({"run": {"sample_rate": 12.0}}, "run.sample_rate"),
    # regularised dry friction, tanh(v / 2 mm/s): stiff at the default 800 Hz, needs substeps
    "time_step_too_large_for_friction": ({"rig": {"extra_physics": {"pitch_coulomb_friction": 0.05}}},
                                         "run.sample_rate"),
}


def _bad_file(run_file, case):
    over, key = BAD[case]
    return run_file(name=f"bad_{case}", run={"duration": 1.0, "dof_mode": "coupled"}, overrides=over), key


@pytest.mark.parametrize("case", list(BAD))
def test_launch_refuses_and_starts_nothing(case, run_file, tmp_path, monkeypatch, capsys):
    path, key = _bad_file(run_file, case)
    import store_rig.suite.runner as runner
    from store_rig import cli

    started = []
    monkeypatch.setattr(runner.subprocess, "Popen", lambda *a, **k: started.append(a) or pytest.fail("Popen called"))
    rc = cli.main(["launch", str(path), "--no-record", "--run-dir", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc != 0
    assert key in err, err
    assert started == []
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("case", ["negative_mass", "time_step_too_large"])
def test_launch_command_exit_code(case, run_file, tmp_path, ros_env):
    path, key = _bad_file(run_file, case)
    p = subprocess.run([sys.executable, "-m", "store_rig.cli", "launch", str(path), "--no-record",
                        "--run-dir", str(tmp_path / "run")], env=ros_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert key in p.stderr
    assert "error" in p.stderr
    assert not (tmp_path / "run").exists()


def test_time_step_message_says_what_to_do(run_file, capsys):
    path, _ = _bad_file(run_file, "time_step_too_large")
    from store_rig import cli

    assert cli.main(["launch", str(path), "--no-record"]) == 2
    err = capsys.readouterr().err
    assert "plant.substeps" in err and "RK4" in err


@pytest.mark.parametrize("case", list(BAD))
def test_plant_node_refuses(case, run_file, ros_env):
    path, key = _bad_file(run_file, case)
    p = subprocess.run([sys.executable, "-m", "store_rig.nodes.store_plant", "--ros-args", "-p", f"run_config:={path}"],
                       env=ros_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert key in p.stderr, p.stderr


@pytest.mark.parametrize("module", ["gust_generator", "sensor_emulator"])
def test_other_nodes_refuse(module, run_file, ros_env):
    path, key = _bad_file(run_file, "unknown_key")
    p = subprocess.run([sys.executable, "-m", f"store_rig.nodes.{module}", "--ros-args", "-p", f"run_config:={path}"],
                       env=ros_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert key in p.stderr, p.stderr


def test_sensor_node_refuses_unknown_channel(run_file, ros_env):
    path = run_file(name="good", run={"duration": 1.0})
    p = subprocess.run([sys.executable, "-m", "store_rig.nodes.sensor_emulator", "--ros-args",
                        "-p", f"run_config:={path}", "-p", "channels:=[rvdt_pitc]"],
                       env=ros_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "channels" in p.stderr and "rvdt_pitc" in p.stderr


def test_node_without_run_config(ros_env):
    p = subprocess.run([sys.executable, "-m", "store_rig.nodes.store_plant"], env=ros_env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "run_config" in p.stderr
