"""Node parameters as a ROS user meets them (issue 11): ``ros2 param set`` either takes
effect or is refused with a reason, ``ros2 param describe`` says what each is, ``--help``
answers without starting a node, and the scenario's ``input.command`` is the motor's
start-up command.  Parameter calls go through the parameter services, as ros2param's.
"""
from __future__ import annotations

import math
import subprocess
import sys

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from rosgraph import ROOT, isolate
from sommer_twin.interface.parameters import NODE_PARAMETERS, parameter_spec
from sommer_twin.interface.topics import NODES
from sommer_twin.nodes.graph import InProcessTwin

DOMAIN = 126


class Client:
    """``ros2 param`` through rclpy's parameter client, spun by the twin's executor."""

    def __init__(self, twin, node_name: str):
        self.twin = twin
        self.client = AsyncParameterClient(twin.extra[0], node_name)
        assert twin.spin_until(lambda: self.client.services_are_ready(), 20), f"no parameter services on {node_name}"

    def _wait(self, future):
        assert self.twin.spin_until(future.done, 20)
        return future.result()

    def set(self, name, value):
        return self._wait(self.client.set_parameters([Parameter(name, value=value)])).results[0]

    def get(self, name):
        return self._wait(self.client.get_parameters([name])).values[0]

    def describe(self, name):
        return self._wait(self.client.describe_parameters([name])).descriptors[0]

    def names(self):
        return list(self._wait(self.client.list_parameters()).result.names)


@pytest.fixture(scope="module")
def twin():
    from rclpy.node import Node

    isolate(DOMAIN)
    with InProcessTwin("second_kind", node_parameters={"real_time_factor": 4.0}, domain_id=DOMAIN, supervised=True,
                       extra_nodes=[lambda ctx: Node("param_tool", context=ctx)]) as t:
        assert t.spin_until(lambda: t.motor.motor.k > 100, 60)
        yield t


def _terminal_voltage(twin):
    return twin.motor.motor.voltage


def test_input_command_is_the_start_up_command(twin):
    assert _terminal_voltage(twin) == 60.0  # config/second_kind.yaml: input.command 60 V
    motor = Client(twin, "motor_node")
    assert list(motor.get("voltage_profile").double_array_value) == [0.0, 60.0]


def test_max_voltage_set_at_run_time_limits_the_voltage(twin):
    motor = Client(twin, "motor_node")
    result = motor.set("max_voltage", 40.0)
    assert result.successful, result.reason
    # the schedule in force (60 V) is limited at once: the applied voltage slews down to 40 V
    assert twin.spin_until(lambda: _terminal_voltage(twin) == 40.0, 20)
    twin.motor.motor.supply.command(150.0, "test", twin.motor.motor.clock.time(twin.motor.motor.k))
    assert twin.motor.motor.supply.target(1e9) == 40.0
    bad = motor.set("max_voltage", -5.0)
    assert not bad.successful and "max_voltage must be > 0 V" in bad.reason
    assert motor.get("max_voltage").double_value == 40.0  # the last good value kept
    above = motor.set("max_voltage", 5000.0)  # the machine's supply is 130 V (machine.supply_voltage)
    assert not above.successful and "above the machine's supply limit 130 V" in above.reason, above.reason
    assert motor.get("max_voltage").double_value == 40.0
    assert motor.set("max_voltage", 130.0).successful
    assert motor.set("max_slew_v_per_s", 2.0e4).successful
    assert twin.motor.motor.supply.limits.max_slew_v_per_s == 2.0e4


def test_real_time_factor_and_stop_time_take_effect(twin):
    motor, rotor = Client(twin, "motor_node"), Client(twin, "rotor_node")
    for c in (motor, rotor):
        assert c.set("real_time_factor", 0.0).successful  # as fast as the pair allows
    t0 = twin.motor.motor.clock.time(twin.motor.motor.k)
    assert twin.spin_until(lambda: twin.motor.motor.clock.time(twin.motor.motor.k) > t0 + 1.0, 30)
    now = twin.motor.motor.clock.time(twin.motor.motor.k)
    past = motor.set("stop_time", max(0.001, now - 1.0))
    assert not past.successful and "already" in past.reason
    stop = round(now + 0.5, 3)
    for c in (motor, rotor):
        assert c.set("stop_time", stop).successful
    assert twin.spin_until(lambda: twin.motor.lockstep.finished and twin.rotor.lockstep.finished, 30)
    assert twin.rotor.rotor.clock.time(twin.rotor.rotor.k) == pytest.approx(stop, abs=1e-9)
    for c in (motor, rotor):  # and on again
        assert c.set("stop_time", 0.0).successful
    assert twin.spin_until(lambda: twin.rotor.rotor.clock.time(twin.rotor.rotor.k) > stop + 0.2, 30)


def test_what_fixes_the_run_is_read_only_and_says_why(twin):
    motor, rotor = Client(twin, "motor_node"), Client(twin, "rotor_node")
    for client, name, value in ((motor, "exchange_rate_hz", 10.0), (rotor, "model", "lateral_rotor"),
                                (rotor, "structure.external_damping", 100.0), (motor, "supervised", False),
                                (motor, "voltage_profile", [0.0, 30.0])):
        result = client.set(name, value)
        assert not result.successful and "read-only" in result.reason.lower(), (name, result.reason)
        assert client.describe(name).read_only, name
    assert twin.motor.clock_grid.rate_hz == parameter_spec("motor_node", "exchange_rate_hz").default  # unchanged
    d = motor.describe("max_voltage")
    assert not d.read_only and "[V]" in d.description and "> 0" in d.additional_constraints
    d = rotor.describe("structure.external_damping")
    assert d.read_only and "N·s/m" in d.description


def test_every_parameter_either_runs_or_is_read_only(twin):
    """No parameter of any node accepts a value and ignores it."""
    nodes = {"motor_node": twin.motor, "rotor_node": twin.rotor, "clock_node": twin.clock,
             "capture_detector_node": twin.detector, "supervisor_node": twin.supervisor}
    for name, node in nodes.items():
        client = Client(twin, name)
        runtime = {s.name for s in NODE_PARAMETERS[name] if s.runtime}
        for pname in client.names():
            if pname in ("use_sim_time", "start_type_description_service"):
                continue
            d = client.describe(pname)
            assert d.description, (name, pname)
            assert d.read_only == (pname not in runtime), (name, pname)
        assert runtime <= set(client.names()), name


def test_a_speed_target_set_as_a_parameter_is_taken(twin):
    sup = Client(twin, "supervisor_node")
    result = sup.set("speed_target", 130.0)
    assert result.successful, result.reason
    assert twin.supervisor.supervisor.target == 130.0
    bad = sup.set("speed_target", 1.0e9)
    assert not bad.successful and "above the machine's rated speed 250 rad/s (machine.rated_speed)" in bad.reason
    assert twin.supervisor.supervisor.target == 130.0


def test_help_answers_without_starting_a_node():
    env = isolate(DOMAIN + 1)
    procs = {}
    for node in NODES:  # concurrently: each is a Python start-up
        exe = ROOT / ".venv" / "bin" / node.executable
        cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", node.module]
        procs[node.executable] = subprocess.Popen([*cmd, "--help"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                  text=True, env=env)
    for executable, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, (executable, err)
        assert out.startswith(f"{executable}: ") and "parameters (SI units" in out and "example:" in out, out
        for spec in NODE_PARAMETERS[executable]:
            assert spec.name in out, (executable, spec.name)
        assert "[INFO]" not in err, (executable, err)  # no node was created


def test_one_naming_convention_with_the_old_names_kept():
    """Executable = the node's default name = the module under sommer_twin.nodes, ending in
    _node; the names before the convention stay installed as aliases of the same node."""
    from sommer_twin.interface.topics import console_scripts

    scripts = dict(line.split(" = ") for line in console_scripts())
    for node in NODES:
        assert node.executable.endswith("_node") and node.module == f"sommer_twin.nodes.{node.executable}"
        for name in (node.executable, *node.aliases):
            assert scripts[name] == f"{node.module}:main"
    assert {a for n in NODES for a in n.aliases} == {"capture_detector", "supervisor", "recorder", "rerun_bridge"}
    import importlib

    for node in NODES:
        module = importlib.import_module(node.module)
        cls = next(v for v in vars(module).values() if getattr(v, "EXECUTABLE", None) == node.executable)
        assert cls.EXECUTABLE == node.executable
    alias = ROOT / ".venv" / "bin" / "supervisor"
    if alias.exists():  # an installed alias answers as the node it names
        out = subprocess.run([str(alias), "--help"], capture_output=True, text=True, timeout=120).stdout
        assert out.startswith("supervisor_node: ")


def test_specs_are_consistent():
    for executable, specs in NODE_PARAMETERS.items():
        names = [s.name for s in specs]
        assert len(names) == len(set(names)), executable
        for s in specs:
            if s.value_kind == "number" and s.default is not None and not (isinstance(s.default, float)
                                                                            and math.isnan(s.default)):
                assert s.check(s.default) is None, (executable, s.name)


def test_params_files_as_launch_ros_writes_them_are_accepted(tmp_path):
    """launch_ros writes a list given in a ``parameters=[{...}]`` dict as ``!!python/tuple``;
    rcl reads it as a sequence, so the nodes' up-front check must too (and still refuse a
    file that is not a parameter mapping)."""
    from sommer_twin.physics.parameter_set import ParameterError
    from sommer_twin.ros.session import _check_arguments

    good = tmp_path / "launch_ros.yaml"
    good.write_text("/**:\n  ros__parameters:\n    voltage_profile: !!python/tuple\n    - 0.0\n    - 42.0\n")
    _check_arguments(["--ros-args", "--params-file", str(good)])
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ParameterError, match="list.yaml"):
        _check_arguments(["--ros-args", "--params-file", str(bad)])
