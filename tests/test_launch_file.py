"""The launch file (src/launch/store_rig.launch.py) and what colcon installs.

``launch`` and ``launch_ros`` are not on PyPI (only an unrelated ``launch`` 0.1.3 is), so the
launch file is imported here with a stand-in for the few launch classes it uses, which only
records what it is given.  Its description is checked (arguments and defaults), its
``OpaqueFunction`` is evaluated as ``ros2 launch`` would with given arguments, and the Node
actions it returns are started as launch_ros starts them (the installed executable of
``lib/store_rig``, ``--ros-args -r __node:=<name> <ros_arguments> --params-file <file>``): a real run that
must complete, record, and hold live results equal to ``store-rig analyze``.
"""
from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import types
from pathlib import Path

import pytest
import yaml

from conftest import CONFIG, REPO

INSTALL = REPO / "ros_ws" / "install" / "store_rig"
SHARE = INSTALL / "share" / "store_rig"
NODES = {"gust_generator", "store_plant", "sensor_emulator", "recorder", "player", "online_identifier",
         "lco_detector", "campaign", "live_view", "container"}


class _Recorded:
    """A launch class of the stand-in: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Recorded):
    def perform(self, context):
        return context.launch_configurations[self.args[0]]


def _stand_in() -> dict:
    """sys.modules entries for the names the launch file imports."""
    mods = {n: types.ModuleType(n) for n in ("launch", "launch.actions", "launch.event_handlers", "launch.events",
                                             "launch.substitutions", "launch_ros", "launch_ros.actions")}
    mods["launch"].LaunchDescription = type("LaunchDescription", (_Recorded,), {})
    for name in ("DeclareLaunchArgument", "EmitEvent", "OpaqueFunction", "RegisterEventHandler"):
        setattr(mods["launch.actions"], name, type(name, (_Recorded,), {}))
    mods["launch.event_handlers"].OnProcessExit = type("OnProcessExit", (_Recorded,), {})
    mods["launch.events"].Shutdown = type("Shutdown", (_Recorded,), {})
    mods["launch.substitutions"].LaunchConfiguration = _LaunchConfiguration
    mods["launch_ros.actions"].Node = type("Node", (_Recorded,), {})
    return mods


@pytest.fixture
def launch_file(monkeypatch):
    for name, mod in _stand_in().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("store_rig_launch", SHARE / "launch" / "store_rig.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _evaluate(mod, **arguments):
    """The actions of the launch file's OpaqueFunction for ``arguments`` (over the defaults)."""
    ld = mod.generate_launch_description()
    entities = ld.args[0]
    declared = {e.args[0]: e.kwargs.get("default_value") for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    values = {k: v for k, v in declared.items() if v is not None}
    values.update(arguments)
    context = types.SimpleNamespace(launch_configurations=values)
    opaque = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    assert len(opaque) == 1
    return opaque[0].kwargs["function"](context)


def test_arguments_and_defaults(launch_file):
    entities = launch_file.generate_launch_description().args[0]
    declared = {e.args[0]: e.kwargs.get("default_value") for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    assert declared == {"run": None, "identifier": "true", "detector": "true", "campaign": "false", "namespace": "",
                        "record": "", "bag": "", "duration": "", "live": "false", "live_host": "", "live_port": "",
                        "live_process": "false"}


def test_run_by_name_from_any_folder_starts_the_switched_nodes(launch_file, ros_env, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)       # no config/ here: the name resolves to the installed run file
    actions = _evaluate(launch_file, run="flutter_ramp_theta10", detector="false", campaign="true", record="false",
                        namespace="/rig1", duration="2.0", live="true", live_port="9876")
    nodes = [a for a in actions if type(a).__name__ == "Node"]
    # the live view runs in the sensor emulator's process: the container of both, which has no
    # name= (a process-wide node-name remapping would give both nodes one name)
    assert [n.kwargs["executable"] for n in nodes] == ["store_plant", "container", "online_identifier",
                                                      "campaign", "gust_generator"]
    container = nodes[1]
    assert container.kwargs["arguments"] == ["sensor_emulator", "live_view"] and "name" not in container.kwargs
    assert all(n.kwargs["ros_arguments"][:2] == ["-r", "__ns:=/rig1"] and n.kwargs["package"] == "store_rig"
               for n in nodes)
    assert all(n.kwargs["name"] == n.kwargs["executable"] for n in nodes if n is not container)
    params = yaml.safe_load(Path(nodes[0].kwargs["parameters"][0]).read_text())
    run_config = params["/rig1/store_plant"]["ros__parameters"]["run_config"]
    assert run_config == str(SHARE / "config" / "runs" / "flutter_ramp_theta10.yaml")
    assert yaml.safe_load(params["/rig1/store_plant"]["ros__parameters"]["overrides"]) == {"run": {"duration": 2.0}}
    camp = yaml.safe_load(params["/rig1/campaign"]["ros__parameters"]["settings"])
    assert camp == {"theta0_deg": 10.0, "dof_mode": "coupled", "aero_model": "unsteady", "u_start": 22.0}
    view = params["/rig1/live_view"]["ros__parameters"]
    assert view["port"] == 9876 and "host" not in view           # 127.0.0.1 unless widened
    # one exit handler per node: the master's exit ends the launch, the campaign's own end does not
    handlers = {a.args[0].kwargs["target_action"].kwargs["executable"]: a.args[0].kwargs["on_exit"]
                for a in actions if type(a).__name__ == "RegisterEventHandler"}
    assert set(handlers) == {n.kwargs["executable"] for n in nodes}
    done = types.SimpleNamespace(returncode=0)
    assert handlers["gust_generator"](done, None)[0].kwargs["event"].kwargs["reason"] == "run complete"
    assert handlers["campaign"](done, None) is None
    stop = handlers["store_plant"](types.SimpleNamespace(returncode=1), None)[0].kwargs["event"].kwargs["reason"]
    assert stop == "store_plant exited (1) before the end of the run"
    # live_process: the live view in a process of its own, as before
    actions = _evaluate(launch_file, run="flutter_ramp_theta10", record="false", live="true", live_process="true")
    assert [a.kwargs["executable"] for a in actions if type(a).__name__ == "Node"] == [
        "store_plant", "sensor_emulator", "online_identifier", "lco_detector", "live_view", "gust_generator"]


def test_bad_argument_is_named(launch_file, ros_env):
    with pytest.raises(ValueError, match=r"launch argument identifier:='maybe': expected true or false"):
        _evaluate(launch_file, run="identification_lift", identifier="maybe")
    from store_rig.model.config import ConfigError

    with pytest.raises(ConfigError, match=r"'no_such_run' is neither a file nor an installed run .*identification_lift"):
        _evaluate(launch_file, run="no_such_run")


def _label(node) -> str:
    return node.kwargs.get("name") or node.kwargs["executable"]


def _start(node, env, log):
    """The process launch_ros starts for a Node action (as ``ros2 run`` would find it)."""
    name = node.kwargs.get("name")
    cmd = [str(INSTALL / "lib" / "store_rig" / node.kwargs["executable"]), *node.kwargs.get("arguments", []),
           "--ros-args", *(["-r", f"__node:={name}"] if name else []), *node.kwargs["ros_arguments"],
           "--params-file", node.kwargs["parameters"][0]]
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def test_launched_actions_run_the_suite_with_live_results(launch_file, ros_env, tmp_path, monkeypatch):
    from store_rig.offline.replay import analyze_bag

    monkeypatch.chdir(tmp_path)
    bag = tmp_path / "bag"
    # live: the installed container executable runs the sensor emulator and the live view
    actions = _evaluate(launch_file, run="identification_lift", duration="3.0", bag=str(bag), record="true",
                        live="true", live_port="0")
    nodes = [a for a in actions if type(a).__name__ == "Node"]
    assert [_label(n) for n in nodes] == ["recorder", "store_plant", "container", "online_identifier",
                                          "lco_detector", "gust_generator"]
    procs = {}
    try:
        for n in nodes:
            procs[_label(n)] = _start(n, ros_env, open(tmp_path / f"{_label(n)}.log", "wb"))
        assert procs["gust_generator"].wait(300) == 0, (tmp_path / "gust_generator.log").read_text()
    finally:
        for name in sorted(procs, key=lambda n: n == "recorder"):      # the recorder last
            p = procs[name]
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(60)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait(10)
    for name, p in procs.items():
        assert p.returncode in (0, -signal.SIGINT), f"{name}: {p.returncode}\n{(tmp_path / f'{name}.log').read_text()}"
    a = analyze_bag(bag)
    assert a.comparison["equal"] and a.comparison["messages_live"] > 0, a.comparison
    assert a.lco_comparison["equal"] and a.lco_comparison["messages_live"] > 0, a.lco_comparison
    # plunge only: the detector classifies the free DOF's RVDT by default, not the locked pitch
    assert {m.channel for m in a.live_lco} == {"rvdt_plunge"}
    # both nodes of the container ran, with their own names and parameters
    log = (tmp_path / "container.log").read_text()
    assert "live_view: serving ws://127.0.0.1:" in log and "sensor_emulator" in log, log[-2000:]


def test_install_holds_the_config_and_lists_only_nodes_as_executables():
    src = sorted(p.relative_to(CONFIG) for p in CONFIG.rglob("*.yaml"))
    installed = sorted(p.relative_to(SHARE / "config") for p in (SHARE / "config").rglob("*.yaml"))
    assert src and installed == src
    from store_rig.model.config import load_run

    for run in (SHARE / "config" / "runs").glob("*.yaml"):      # each finds its rig file from there
        cfg = load_run(str(run))
        assert Path(cfg["source"]["rig_file"]).parent == SHARE / "config", run
    # what `ros2 pkg executables store_rig` lists: the executables of lib/store_rig
    lib = INSTALL / "lib" / "store_rig"
    assert {p.name for p in lib.iterdir() if os.access(p, os.X_OK)} == NODES
    r = subprocess.run([str(INSTALL / "bin" / "store-rig"), "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.startswith("usage: store-rig"), r.stderr


@pytest.mark.parametrize("args, why", [([], "no node named"), (["store_plant", "nope"], "unknown node 'nope'"),
                                       (["live_view", "live_view", "--ros-args"], "a node named twice")])
def test_container_refuses_what_it_cannot_host(ros_env, args, why):
    r = subprocess.run([str(INSTALL / "lib" / "store_rig" / "container"), *args], env=ros_env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == "", r
    assert r.stderr.count("\n") == 1 and r.stderr.startswith(f"container: error: {why}"), r.stderr


def test_launch_runs_the_live_view_in_the_sensor_emulators_process(ros_env, tmp_path):
    from store_rig.suite import runner

    run = str(CONFIG / "runs" / "identification_lift.yaml")
    plan = runner.plan_run(run, live=True, record=False, run_dir=str(tmp_path), namespace="/rig1")
    assert [(n.name, [h.name for h in hosted]) for n, hosted in plan.processes()] == [
        ("store_plant", []), ("sensor_emulator", ["live_view"]), ("gust_generator", [])]
    assert plan.log_path("live_view") == tmp_path / "sensor_emulator.log"
    own = runner.plan_run(run, live=True, record=False, run_dir=str(tmp_path), live_process=True)
    assert [n.name for n, hosted in own.processes() if not hosted] == [n.name for n in own.nodes]
    assert own.log_path("live_view") == tmp_path / "live_view.log"
