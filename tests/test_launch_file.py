"""``launch/twin.launch.py`` without ROS launch (CI has only the PyPI wheels).

``launch`` and ``launch_ros`` are not on PyPI.  The launch file is checked here by
running its ``generate_launch_description`` and its node-making function against small
stand-ins of the launch classes it uses -- stand-ins that take only the keyword
arguments the real classes take (launch 3.7 / launch_ros 0.28), so a misspelt keyword
fails here -- and by checking what it hands them: the arguments ``--show-args`` lists,
the nodes, their parameter files, namespace and remappings.  :mod:`sommer_twin.tools.launch_plan`
(the decisions) is tested directly, every bad argument included.  That the file runs
under the real ``ros2 launch`` was checked by hand (docs/interface.md, "ros2 launch").
"""
import ast
import importlib.util
import runpy
import sys
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from sommer_twin.interface import topics as itf
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.tools.launch import twin_node_parameters
from sommer_twin.tools.launch_plan import LAUNCH_ARGUMENTS, launch_arguments, plan_twin

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "launch" / "twin.launch.py"
CONFIG = ROOT / "config"

# -- stand-ins for the launch classes the file uses ------------------------------------------------
#: keyword arguments of the real constructors (launch_ros Node = Node + ExecuteProcess + ExecuteLocal)
REAL_KWARGS = {
    "Node": {"executable", "package", "name", "namespace", "exec_name", "parameters", "remappings",
             "ros_arguments", "arguments", "prefix", "cwd", "env", "additional_env", "shell", "sigterm_timeout",
             "sigkill_timeout", "emulate_tty", "output", "output_format", "cached_output", "log_cmd", "on_exit",
             "respawn", "respawn_delay", "respawn_max_retries"},
    "DeclareLaunchArgument": {"name", "default_value", "description", "choices"},
    "OpaqueFunction": {"function", "args", "kwargs"},
    "Shutdown": {"reason"},
    "LogInfo": {"msg"},
    "RegisterEventHandler": {"event_handler"},
    "OnShutdown": {"on_shutdown"},
}


def _stand_in(name):
    allowed = REAL_KWARGS[name]

    def __init__(self, *args, **kwargs):
        unknown = set(kwargs) - allowed
        assert not unknown, f"{name} takes no {sorted(unknown)}"
        self.args, self.kwargs = args, kwargs

    return type(name, (), {"__init__": __init__})


class LaunchDescription:
    def __init__(self, initial_entities=None):
        self.entities = list(initial_entities or [])


@pytest.fixture
def launch_file(monkeypatch, tmp_path):
    """The launch file as a module, imported against the stand-ins; no ament index set;
    the parameter files it writes go to ``tmp_path``."""
    import tempfile

    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    mods = {name: types.ModuleType(name) for name in ("launch", "launch.actions", "launch.event_handlers",
                                                       "launch_ros", "launch_ros.actions")}
    mods["launch"].LaunchDescription = LaunchDescription
    for cls in ("DeclareLaunchArgument", "OpaqueFunction", "Shutdown", "LogInfo", "RegisterEventHandler"):
        setattr(mods["launch.actions"], cls, _stand_in(cls))
    mods["launch.event_handlers"].OnShutdown = _stand_in("OnShutdown")
    mods["launch_ros.actions"].Node = _stand_in("Node")
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("twin_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _declared(module):
    desc = module.generate_launch_description()
    declared = [e for e in desc.entities if type(e).__name__ == "DeclareLaunchArgument"]
    opaque = [e for e in desc.entities if type(e).__name__ == "OpaqueFunction"]
    assert len(opaque) == 1 and desc.entities[-1] is opaque[0]  # after the arguments it resolves
    return declared, opaque[0].kwargs["function"]


def _launch(module, tmp_path, monkeypatch, **given):
    """Run the file's node-making function as ``ros2 launch ... name:=value`` would."""
    declared, function = _declared(module)
    configs = {d.args[0]: d.kwargs["default_value"] for d in declared}
    configs.update({k: str(v) for k, v in given.items()})
    monkeypatch.chdir(tmp_path)
    actions = function(types.SimpleNamespace(launch_configurations=configs))
    nodes = [a for a in actions if type(a).__name__ == "Node"]
    return actions, nodes


def _params(node) -> dict:
    (path,) = node.kwargs["parameters"]
    doc = yaml.safe_load(Path(path).read_text())  # what the nodes' own check of --params-file reads
    return doc["/**"]["ros__parameters"]


# -- the launch file ---------------------------------------------------------------------------------
def test_arguments_read_well(launch_file):
    declared, _ = _declared(launch_file)
    names = [d.args[0] for d in declared]
    assert names == [a.name for a in LAUNCH_ARGUMENTS]
    assert {"scenario", "namespace", "supervised", "record", "record_out", "real_time_factor", "voltage",
            "stop_time"} <= set(names)
    for d in declared:
        assert isinstance(d.kwargs["default_value"], str) and len(d.kwargs["description"]) > 30, d.args[0]
    by = {d.args[0]: d.kwargs for d in declared}
    assert by["supervised"]["choices"] == ["true", "false"] and by["record"]["default_value"] == "false"
    assert "second_kind, second_kind_kappa04, third_kind" in by["scenario"]["description"]  # names from config/
    assert by["scenario"]["default_value"] == "second_kind"


def test_supervised_recorded_twin(launch_file, tmp_path, monkeypatch):
    actions, nodes = _launch(launch_file, tmp_path, monkeypatch, scenario="second_kind", voltage="60.0",
                             supervised="true", record="true", record_out="bag1")
    wanted = [n.executable for n in itf.GRAPH_NODES + itf.SUPERVISION_NODES] + ["recorder_node"]
    assert [n.kwargs["executable"] for n in nodes] == wanted
    known = {n.executable for n in itf.NODES}
    for node in nodes:
        assert node.kwargs["package"] == "sommer_twin" and node.kwargs["executable"] in known
        assert node.kwargs["namespace"] is None and node.kwargs["remappings"] == []
        assert node.kwargs["output"] == "screen"
    for node in nodes[:5]:  # respawn:=true (the default): an exited node starts again and rejoins, as in up
        assert node.kwargs["respawn"] is True and "on_exit" not in node.kwargs
        assert node.kwargs["respawn_delay"] > 0 and node.kwargs["respawn_max_retries"] == 5
    assert type(nodes[5].kwargs["on_exit"]).__name__ == "Shutdown" and "respawn" not in nodes[5].kwargs
    motor = _params(nodes[1])
    assert "join_wait" not in motor, "a respawned motor must rejoin the twin, not start a new run"
    assert motor["supervised"] is True and motor["voltage_profile"] == [0.0, 60.0] and motor["use_sim_time"] is False
    assert motor["real_time_factor"] == 1.0 and motor["stop_time"] == 0.0
    assert Path(motor["scenario_file"]) == CONFIG / "second_kind.yaml"  # the checkout's config/ (no ament index)
    assert motor["structure"]["stiffness_eta"] == 80000.0 and motor["scenario"]["name"] == "second_kind"
    assert all(_params(n) == motor for n in nodes[:5])  # one parameter set for the twin, as up writes it
    assert _params(nodes[5]) == {"out": str(tmp_path / "bag1"), "scenario": "second_kind", "use_sim_time": False}
    summary = [a for a in actions if type(a).__name__ == "LogInfo"][0].kwargs["msg"]
    assert "scenario second_kind" in summary and "supervised" in summary and str(tmp_path / "bag1") in summary
    # the parameter files go when the launch shuts down
    (handler,) = [a for a in actions if type(a).__name__ == "RegisterEventHandler"]
    (cleanup,) = handler.kwargs["event_handler"].kwargs["on_shutdown"]
    files = Path(nodes[0].kwargs["parameters"][0]).parent
    assert files.is_dir()
    cleanup.kwargs["function"](None)
    assert not files.exists()


def test_namespace_reaches_every_node_and_the_recorders_topics(launch_file, tmp_path, monkeypatch):
    _, nodes = _launch(launch_file, tmp_path, monkeypatch, namespace="/twin1/", record="true",
                       real_time_factor="0", stop_time="5")
    assert [n.kwargs["namespace"] for n in nodes] == ["/twin1"] * 4
    assert all(n.kwargs["remappings"] == [] for n in nodes[:3])
    remap = dict(nodes[3].kwargs["remappings"])
    assert remap["/motor/state"] == "/twin1/motor/state" and remap["/rotor/whirl"] == "/twin1/rotor/whirl"
    assert "/clock" not in remap and "/diagnostics" not in remap  # absolute topics stay
    assert set(remap) == {t.qualified for t in itf.TOPICS if not t.name.startswith("/")}
    motor = _params(nodes[1])
    assert motor["real_time_factor"] == 0.0 and motor["stop_time"] == 5.0 and "supervised" not in motor
    assert "voltage_profile" not in motor  # the scenario's input.command, as up without --voltage
    assert Path(_params(nodes[3])["out"]).parent == tmp_path  # '' = a dated bag in the working directory


def test_installed_config_found_through_the_ament_index(launch_file, tmp_path, monkeypatch):
    prefix = tmp_path / "install"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "sommer_twin").write_text("")
    (prefix / "share" / "sommer_twin" / "config").mkdir(parents=True)
    (prefix / "share" / "sommer_twin" / "config" / "mine.yaml").write_text((CONFIG / "third_kind.yaml").read_text())
    assert launch_file.config_dir() == CONFIG
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert launch_file.config_dir() == prefix / "share" / "sommer_twin" / "config"
    _, nodes = _launch(launch_file, tmp_path, monkeypatch, scenario="mine")
    assert Path(_params(nodes[0])["scenario_file"]) == prefix / "share" / "sommer_twin" / "config" / "mine.yaml"


def test_a_bad_argument_is_one_line_before_anything_starts(launch_file, tmp_path, monkeypatch):
    _launch(launch_file, tmp_path, monkeypatch)
    assert len(list(tmp_path.glob("sommer_twin_launch_*"))) == 1  # where a launch writes its parameter files
    with pytest.raises(ParameterError, match=r"^real_time_factor must be a number >= 0, got 'fast'$"):
        _launch(launch_file, tmp_path, monkeypatch, real_time_factor="fast")
    assert len(list(tmp_path.glob("sommer_twin_launch_*"))) == 1  # nothing written for the refused one


# -- the decisions -----------------------------------------------------------------------------------
@pytest.mark.parametrize("given, message", [
    ({"scenario": "fourth_kind"}, r"^scenario: unknown scenario 'fourth_kind' \(known: first_kind_lateral, .*"
                                  r"third_kind_c100; or give a path to a YAML file\)$"),
    ({"scenario": "/nowhere/x.yaml"}, r"^scenario: no such scenario file '/nowhere/x.yaml'$"),
    ({"real_time_factor": "-1"}, r"^real_time_factor must be a number >= 0, got '-1'$"),
    ({"exchange_rate_hz": "0"}, r"^exchange_rate_hz must be a number > 0 \(Hz\), got '0'$"),
    ({"stop_time": "nan"}, r"^stop_time must be a number >= 0"),
    ({"voltage": "sixty"}, r"^voltage must be a number \(V\) or '', got 'sixty'$"),
    ({"supervised": "yes"}, r"^supervised must be true or false, got 'yes'$"),
    ({"speed_target": "130"}, r"^speed_target needs supervised:=true"),
    ({"record_out": "bag"}, r"^record_out is given but record is false: add record:=true$"),
    ({"namespace": "twin 1"}, r"^namespace must be ROS name tokens"),
    ({"namespace": "1twin"}, r"^namespace must be ROS name tokens"),
    ({"set": "drive.resistence=4"}, r"^unknown key 'drive.resistence' \(known: inductance, resistance, torque_constant\)$"),
    ({"voltag": "60"}, r"^unknown launch arguments voltag \(known: clock_rate_hz, coupling, exchange_rate_hz, "),
    ({"state_rate_hz": "-1"}, r"^state_rate_hz must be a number >= 0 \(Hz\), got '-1'$"),
    ({"clock_rate_hz": "0"}, r"^clock_rate_hz must be a number > 0 \(Hz\), got '0'$"),
    ({"coupling": "gauss"}, r"^coupling must be armature or extrapolated, got 'gauss'$"),
    ({"set": "drive.resistance"}, r"expects KEY=VALUE"),
])
def test_bad_arguments(given, message, tmp_path):
    with pytest.raises(ParameterError, match=message) as info:
        plan_twin(given, CONFIG, environ={}, cwd=tmp_path)
    assert "\n" not in str(info.value)


def test_bad_domain_and_existing_bag(tmp_path):
    with pytest.raises(ParameterError, match="ROS_DOMAIN_ID must be in 0-232"):
        plan_twin({}, CONFIG, environ={"ROS_DOMAIN_ID": "300"})
    (tmp_path / "bag").mkdir()
    with pytest.raises(ParameterError, match=r"^record_out: .*bag exists already, not overwriting$"):
        plan_twin({"record": "true", "record_out": "bag"}, CONFIG, environ={}, cwd=tmp_path)
    with pytest.raises(ParameterError, match=r"^record_out: the directory .*missing does not exist$"):
        plan_twin({"record": "true", "record_out": "missing/bag"}, CONFIG, environ={}, cwd=tmp_path)


def test_plan_is_what_up_starts(tmp_path):
    """The same node parameters as ``sommer-twin up`` for the same choices, plus the
    scenario's values with the overrides applied; a scenario path reaches the recorder whole."""
    path = tmp_path / "mine.yaml"
    path.write_text((CONFIG / "third_kind.yaml").read_text())
    plan = plan_twin({"scenario": str(path), "set": "drive.resistance=4.5, input.command=70", "supervised": "true",
                      "speed_target": "130", "voltage": "60", "real_time_factor": "2", "record": "true",
                      "record_out": str(tmp_path / "b")}, CONFIG, environ={"ROS_DOMAIN_ID": "7"})
    assert plan.domain_id == 7 and plan.supervised and plan.scenario_file == path.resolve()
    params = plan.nodes[0].parameters
    for key, value in twin_node_parameters(2.0, 250.0, 0.0, 60.0, supervised=True).items():
        assert key == "join_wait" or params[key] == value  # respawn:=true: a restarted node rejoins
    assert params["speed_target"] == 130.0 and params["drive.resistance"] == 4.5 and params["input.command"] == 70.0
    assert (params["state_rate_hz"], params["clock_rate_hz"], params["coupling"]) == (0.0, 50.0, "armature")
    rec = plan.nodes[-1].parameters
    assert rec == {"out": str(tmp_path / "b"), "scenario": str(path.resolve()), "use_sim_time": False,
                   "overrides": ["drive.resistance=4.5", "input.command=70"]}


def test_plant_set_reaches_the_motor_and_rotor_only(tmp_path):
    """``plant_set:=``: the machine differs from the model; the detector and supervisor are
    told the scenario and ``set`` only (as ``sommer-twin up --plant-set``)."""
    plan = plan_twin({"set": "drive.resistance=4.5", "plant_set": "drive.torque_constant=0.55",
                      "supervised": "true"}, CONFIG, environ={}, cwd=tmp_path)
    by = {n.executable: n.parameters for n in plan.nodes}
    for name in ("motor_node", "rotor_node"):
        assert by[name]["drive.torque_constant"] == 0.55 and by[name]["drive.resistance"] == 4.5
    for name in ("capture_detector_node", "supervisor_node", "clock_node"):
        assert by[name]["drive.torque_constant"] == 0.5 and by[name]["drive.resistance"] == 4.5
    assert "plant drive.torque_constant=0.55" in plan.summary()
    with pytest.raises(ParameterError, match=r"^unknown key 'drive.torque_konstant'"):
        plan_twin({"plant_set": "drive.torque_konstant=0.55"}, CONFIG, environ={}, cwd=tmp_path)


def test_respawn_false_ends_the_launch_with_any_node_and_use_sim_time_reaches_every_node(launch_file, tmp_path,
                                                                                         monkeypatch):
    _, nodes = _launch(launch_file, tmp_path, monkeypatch, respawn="false", use_sim_time="true", record="true")
    assert all(type(n.kwargs["on_exit"]).__name__ == "Shutdown" and "respawn" not in n.kwargs for n in nodes)
    assert _params(nodes[1])["join_wait"] == 0.0  # a new graph: start at once, as up
    assert all(_params(n)["use_sim_time"] is True for n in nodes)
    with pytest.raises(ParameterError, match="respawn must be true or false"):
        plan_twin({"respawn": "yes"}, CONFIG, environ={}, cwd=tmp_path)


def test_every_argument_has_a_default_the_plan_accepts(tmp_path):
    plan = plan_twin({}, CONFIG, environ={}, cwd=tmp_path)
    assert [n.executable for n in plan.nodes] == [n.executable for n in itf.GRAPH_NODES]
    assert plan.namespace == "" and plan.record_out is None
    assert {a.name for a in launch_arguments(CONFIG)} == {a.name for a in LAUNCH_ARGUMENTS}


# -- installing it ------------------------------------------------------------------------------------
def test_setup_installs_the_launch_file(monkeypatch):
    import setuptools

    seen = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kw: seen.update(kw))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / "setup.py"), run_name="__main__")
    data = dict(seen["data_files"])
    assert sorted(data["share/sommer_twin/launch"]) == ["launch/machine.launch.py", "launch/rig_remaps.yaml",
                                                       "launch/twin.launch.py"]


def test_package_xml_has_the_launch_dependencies():
    depends = {e.text for e in ET.parse(ROOT / "package.xml").getroot().iter("exec_depend")}
    assert {"launch", "launch_ros", "ament_index_python"} <= depends


def test_launch_file_imports_only_launch_its_package_and_the_standard_library():
    tree = ast.parse(LAUNCH_FILE.read_text())
    roots = {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    roots |= {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert roots <= {"launch", "launch_ros", "sommer_twin", "ament_index_python", "pathlib", "shutil", "tempfile"}
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)


# -- launch/machine.launch.py ---------------------------------------------------------------------

def test_the_machine_launch_runs_the_supervision_in_machine_timing_on_the_rigs_names():
    from sommer_twin.tools.launch_plan import plan_machine

    plan = plan_machine({"remaps": str(ROOT / "launch" / "rig_remaps.yaml"), "speed_target": "130"},
                        ROOT / "config", environ={})
    nodes = {n.executable: n for n in plan.nodes}
    assert sorted(nodes) == ["capture_detector_node", "supervisor_node"]
    assert all(n.parameters["timing"] == "machine" and n.parameters["speed_target"] == 130.0 for n in plan.nodes)
    assert dict(nodes["capture_detector_node"].remappings) == {
        "motor/state": "/rig/drive/joint_states", "rotor/state": "/rig/rotor/joint_states",
        "rotor/whirl": "/rig/rotor/proximity"}
    assert dict(nodes["supervisor_node"].remappings) == {"motor/voltage_cmd": "/rig/drive/voltage_cmd"}
    with_standin = plan_machine({"standin": "true", "plant_set": "drive.torque_constant=0.55"}, ROOT / "config",
                                environ={})
    machine = with_standin.nodes[0]
    assert machine.executable == "machine_node" and machine.parameters["drive.torque_constant"] == 0.55
    assert with_standin.nodes[1].parameters["drive.torque_constant"] == 0.5, "the model is not the plant"


@pytest.mark.parametrize("arguments, message", [
    ({"speed_target": "1000"}, "above the machine's rated speed 250 rad/s"),
    ({"plant_set": "drive.resistance=6"}, "plant_set is the stand-in's: add standin:=true"),
    ({"remaps": "/nonexistent/remaps.yaml"}, "remaps: /nonexistent/remaps.yaml"),
    ({"standin": "yes"}, "standin must be true or false"),
])
def test_the_machine_launch_refuses_bad_arguments_in_one_line(arguments, message):
    from sommer_twin.physics.parameter_set import ParameterError
    from sommer_twin.tools.launch_plan import plan_machine

    with pytest.raises(ParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        plan_machine(arguments, ROOT / "config", environ={})


def test_a_remap_file_names_only_the_topics_the_supervision_uses(tmp_path):
    from sommer_twin.physics.parameter_set import ParameterError
    from sommer_twin.tools.launch_plan import read_remaps

    bad = tmp_path / "r.yaml"
    bad.write_text("topics:\n  rotor/samples: /rig/samples\n")
    with pytest.raises(ParameterError, match="not one the detector or supervisor uses"):
        read_remaps(bad)
    good = tmp_path / "g.yaml"
    good.write_text("topics:\n  motor/state: /rig/drive\njoints:\n  armature: winding\n")
    assert read_remaps(good) == ({"motor/state": "/rig/drive"}, {"armature": "winding"})
