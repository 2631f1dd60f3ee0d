"""Launch the store_rig suite on a ROS 2 Jazzy install (``ros2 launch store_rig store_rig.launch.py``).

    ros2 launch store_rig store_rig.launch.py run_config:=config/runs/identification_lift.yaml
    ros2 launch store_rig store_rig.launch.py run_config:=... record:=false duration:=5.0

The run file is validated first (a wrong key stops the launch before any node starts); the
parameters file is the one ``store-rig launch`` writes (one section per node: run_config,
overrides, use_sim_time from run.mode, the lockstep participants of the gust generator), and
every node gets it as ``--params-file``.  The launch ends when the gust generator has
published the run's duration (in sim_time once every block is acknowledged).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _suite(context, *args, **kwargs):
    from store_rig import runner

    run_config = LaunchConfiguration("run_config").perform(context)
    record = LaunchConfiguration("record").perform(context).lower() in ("1", "true", "yes")
    duration = LaunchConfiguration("duration").perform(context)
    bag = LaunchConfiguration("bag").perform(context) or None
    plan = runner.plan_run(run_config, duration=float(duration) if duration else None, record=record, bag=bag)
    params_file = str(runner.write_params(plan))
    actions = []
    master = None
    for spec in plan.nodes:
        node = Node(package="store_rig", executable=spec.name, name=spec.name, ros_arguments=plan.ros_args,
                    parameters=[params_file], output="screen", emulate_tty=True)
        actions.append(node)
        if spec.role == "master":
            master = node
    actions.append(RegisterEventHandler(OnProcessExit(
        target_action=master, on_exit=[EmitEvent(event=Shutdown(reason="run complete"))])))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("run_config", description="run file, e.g. config/runs/identification_lift.yaml"),
        DeclareLaunchArgument("record", default_value="true", description="start the recorder"),
        DeclareLaunchArgument("duration", default_value="", description="override run.duration, s"),
        DeclareLaunchArgument("bag", default_value="", description="bag folder (default bags/<name>_<time>)"),
        OpaqueFunction(function=_suite),
    ])
