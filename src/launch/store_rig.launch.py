"""Launch the store_rig suite on a ROS 2 Jazzy install (``ros2 launch store_rig store_rig.launch.py``).

    ros2 launch store_rig store_rig.launch.py run:=identification_lift
    ros2 launch store_rig store_rig.launch.py run:=$PWD/my_run.yaml detector:=false record:=false duration:=5.0
    ros2 launch store_rig store_rig.launch.py run:=flutter_ramp_theta10 campaign:=true namespace:=rig1

``run`` is the name of a run file installed with the package (share/store_rig/config/runs,
e.g. identification_lift) or a path.  The run file is validated first (a wrong key stops
the launch before any node starts) by :func:`store_rig.suite.runner.plan_run`, which lays out the
nodes as ``store-rig launch`` does: plant, sensor emulator and gust generator, the live
``online_identifier`` (``identifier``) and ``lco_detector`` (``detector``), the ``campaign``
(``campaign``), the ``live_view`` (``live``: a Foxglove WebSocket server, ``live_host``,
``live_port``; run in the sensor emulator's process by the ``container`` executable unless
``live_process``) and the recorder (``record``: empty = the run file's ``run.record``).  The
parameters file is the one ``store-rig launch`` writes (one section per node) and every node
gets it as ``--params-file``.  The launch ends when the gust generator has published the
run's duration (in sim_time once every block is acknowledged), or when a node fails.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: launch argument -> (default, description)
ARGUMENTS = {
    "run": (None, "run file: the name of an installed one (e.g. identification_lift) or a path"),
    "identifier": ("true", "start the live online_identifier"),
    "detector": ("true", "start the live lco_detector"),
    "campaign": ("false", "start the flutter campaign (climbs from the run's airspeed, backs off on an LCO alarm)"),
    "namespace": ("", "namespace of the run's nodes, topics and /clock (empty: a unique /<run id>; / for the root)"),
    "record": ("", "start the recorder: true or false (empty: the run file's run.record)"),
    "bag": ("", "bag folder (default: run.bag or bags/<name>_<time>)"),
    "duration": ("", "override run.duration, s"),
    "live": ("false", "start the live_view node: a Foxglove WebSocket server of the run (steering included)"),
    "live_host": ("", "address the live view listens on (empty: 127.0.0.1)"),
    "live_port": ("", "port of the live view (empty: 8765)"),
    "live_process": ("false", "run the live view in a process of its own, not in the sensor_emulator's"),
}
_BOOL = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}


def _flag(context, name: str):
    """A boolean launch argument (None when empty); a value that is none raises naming it."""
    text = LaunchConfiguration(name).perform(context).strip().lower()
    if not text:
        return None
    if text not in _BOOL:
        raise ValueError(f"launch argument {name}:={text!r}: expected true or false")
    return _BOOL[text]


def _exit_handler(spec, master: bool):
    """On a node's exit: the run is over when the master exits, or failed when another node
    does (a companion, the campaign, may finish first)."""
    def on_exit(event, context):
        if master:
            why = "run complete" if event.returncode == 0 else f"{spec.name} failed ({event.returncode})"
        elif spec.role == "companion" and event.returncode == 0:
            return None
        else:
            why = f"{spec.name} exited ({event.returncode}) before the end of the run"
        return [EmitEvent(event=Shutdown(reason=why))]
    return on_exit


def _suite(context, *args, **kwargs):
    from store_rig.suite import runner

    duration = LaunchConfiguration("duration").perform(context)
    plan = runner.plan_run(LaunchConfiguration("run").perform(context),
                           duration=float(duration) if duration else None, record=_flag(context, "record"),
                           bag=LaunchConfiguration("bag").perform(context) or None,
                           identifier=_flag(context, "identifier") is not False,
                           detector=_flag(context, "detector") is not False, campaign=bool(_flag(context, "campaign")),
                           namespace=LaunchConfiguration("namespace").perform(context).strip() or None,
                           live=bool(_flag(context, "live")),
                           live_host=LaunchConfiguration("live_host").perform(context).strip() or None,
                           live_port=int(port) if (port := LaunchConfiguration("live_port").perform(context).strip())
                           else None, live_process=bool(_flag(context, "live_process")))
    params_file = str(runner.write_params(plan))
    actions = []
    for spec, hosted in plan.processes():
        # a process that hosts nodes beside its own is the container of them all; no name=
        # there, as a process-wide node-name remapping would rename every node in it
        program = (dict(executable="container", arguments=[spec.name] + [h.name for h in hosted]) if hosted
                   else dict(executable=spec.name, name=spec.name))
        node = Node(package="store_rig", **program, ros_arguments=plan.ros_args,
                    parameters=[params_file], output="screen", emulate_tty=True)
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=_exit_handler(spec, spec.role == "master"))))
    return actions


def generate_launch_description():
    declared = [DeclareLaunchArgument(name, description=text) if default is None
                else DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription(declared + [OpaqueFunction(function=_suite)])
