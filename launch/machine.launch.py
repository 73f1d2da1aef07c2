"""The capture detector and supervisor on a machine, with ``ros2 launch`` (machine timing).

    ros2 launch sommer_twin machine.launch.py --show-args
    ros2 launch sommer_twin machine.launch.py scenario:=fitted.yaml \\
        remaps:=$(ros2 pkg prefix sommer_twin)/share/sommer_twin/launch/rig_remaps.yaml
    ros2 launch sommer_twin machine.launch.py standin:=true plant_set:="drive.torque_constant=0.55" \\
        remaps:=.../rig_remaps.yaml speed_target:=130.0          # hardware in the loop, without the hardware

``capture_detector_node`` and ``supervisor_node`` with ``timing: machine``: the detector
reads the machine's JointState topics through its sensor front-end, the supervisor
decides on each status at its measured instant and sends the drive's command topic every
control period of its own clock; nothing waits for the machine.  The rig's topic and joint
names come from a remap file (``remaps:=``; the package's ``launch/rig_remaps.yaml`` is
the one of ``bags/rig_second_kind``'s rig).  ``standin:=true`` adds ``machine_node``, the
twin as a free-running stand-in publishing on those names.  Every argument is checked
before anything starts (``sommer_twin.tools.launch_plan.plan_machine``).
"""
import shutil
import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnShutdown
from launch_ros.actions import Node

from sommer_twin.tools.launch_plan import MACHINE_ARGUMENTS, PACKAGE, plan_machine


def config_dir() -> Path:
    """``share/sommer_twin/config`` of the installed package, else the checkout's ``config/``."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (ImportError, LookupError, OSError, ValueError):
        return Path(__file__).resolve().parents[1] / "config"


def _machine(context):
    from sommer_twin.ros.params import write_params_file

    values = {a.name: context.launch_configurations[a.name] for a in MACHINE_ARGUMENTS}
    plan = plan_machine(values, config_dir())
    files = Path(tempfile.mkdtemp(prefix="sommer_twin_machine_launch_"))
    actions = [LogInfo(msg=f"sommer_twin: machine timing, scenario {plan.scenario}; nodes "
                           f"{', '.join(n.executable for n in plan.nodes)}"),
               RegisterEventHandler(event_handler=OnShutdown(on_shutdown=[OpaqueFunction(
                   function=lambda _context: shutil.rmtree(files, ignore_errors=True))]))]
    for node in plan.nodes:
        params = write_params_file(files / f"{node.executable}.yaml", node.parameters)
        actions.append(Node(package=PACKAGE, executable=node.executable, namespace=node.namespace or None,
                            parameters=[str(params)], remappings=list(node.remappings), output="screen",
                            on_exit=Shutdown(reason=f"{node.executable} exited")))
    return actions


def generate_launch_description():
    names = ", ".join(sorted(p.stem for p in config_dir().glob("*.yaml")))
    arguments = [DeclareLaunchArgument(a.name, default_value=a.default,
                                       description=a.description.replace("{scenarios}", names),
                                       **({"choices": list(a.choices)} if a.choices else {}))
                 for a in MACHINE_ARGUMENTS]
    return LaunchDescription([*arguments, OpaqueFunction(function=_machine)])
