"""The twin's node set with ``ros2 launch`` (what ``sommer-twin up`` starts, plus the recorder).

    ros2 launch sommer_twin twin.launch.py --show-args
    ros2 launch sommer_twin twin.launch.py scenario:=second_kind voltage:=60.0
    ros2 launch sommer_twin twin.launch.py scenario:=second_kind voltage:=60.0 supervised:=true \\
        speed_target:=130.0 record:=true record_out:=/tmp/run1 namespace:=twin1

clock_node, motor_node and rotor_node (plus capture_detector_node and supervisor_node with
``supervised:=true``, and the recorder with ``record:=true``) as processes, each with
the scenario's parameters and the launch's (``sommer_twin.tools.launch_plan`` decides
them and checks every argument: a bad one is a one-line error before anything starts).
With ``respawn:=true`` (the default, as ``sommer-twin up``) a node that exits is started
again after 1 s, at most 5 times, and rejoins the running twin; with ``respawn:=false``
the exit of any node stops the launch (the recorder's always does).  Ctrl-C stops every
node and the recorder finalises its bag.  ``use_sim_time:=true`` puts every node's ROS
clock on the twin's ``/clock``.  Scenario names are looked up in the
installed ``share/sommer_twin/config``, else beside this file (a source checkout).
"""
import shutil
import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnShutdown
from launch_ros.actions import Node

from sommer_twin.tools.launch_plan import LAUNCH_ARGUMENTS, PACKAGE, launch_arguments, plan_twin

#: s before an exited node is started again (respawn:=true), and how many times at most
RESPAWN_DELAY = 1.0
RESPAWN_MAX_RETRIES = 5


def config_dir() -> Path:
    """``share/sommer_twin/config`` of the installed package, else the checkout's ``config/``."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (ImportError, LookupError, OSError, ValueError):  # not installed, or no ament index at all
        return Path(__file__).resolve().parents[1] / "config"


def _twin(context):
    """The plan of the resolved arguments, as launch_ros nodes.

    Each node reads a parameter file written by ``write_params_file`` (as ``sommer-twin
    up``'s), not a dict given to launch_ros: launch_ros writes list parameters
    (``voltage_profile``) as ``!!python/tuple``, which the nodes' check of
    ``--params-file`` (``yaml.safe_load``) refuses.  The files go when the launch ends.
    """
    from sommer_twin.ros.params import write_params_file

    values = {a.name: context.launch_configurations[a.name] for a in LAUNCH_ARGUMENTS}
    plan = plan_twin(values, config_dir())
    files = Path(tempfile.mkdtemp(prefix="sommer_twin_launch_"))
    actions = [LogInfo(msg=plan.summary()),
               RegisterEventHandler(event_handler=OnShutdown(on_shutdown=[OpaqueFunction(
                   function=lambda _context: shutil.rmtree(files, ignore_errors=True))]))]
    for node in plan.nodes:
        params = write_params_file(files / f"{node.executable}.yaml", node.parameters)
        again = plan.respawn and node.executable != "recorder_node"  # a recorder does not overwrite its bag
        exit_action = ({"respawn": True, "respawn_delay": RESPAWN_DELAY, "respawn_max_retries": RESPAWN_MAX_RETRIES}
                       if again else {"on_exit": Shutdown(reason=f"{node.executable} exited")})
        actions.append(Node(
            package=PACKAGE, executable=node.executable, namespace=node.namespace or None,
            parameters=[str(params)], remappings=list(node.remappings), output="screen", **exit_action))
    return actions


def generate_launch_description():
    arguments = [DeclareLaunchArgument(a.name, default_value=a.default, description=a.description,
                                       **({"choices": list(a.choices)} if a.choices else {}))
                 for a in launch_arguments(config_dir())]
    return LaunchDescription([*arguments, OpaqueFunction(function=_twin)])
