"""Node parameters: declaring them, and the scenario as node parameters.

A scenario file is itself a ROS 2 parameter file (``/**: ros__parameters``), so a node
started with ``--params-file config/<name>.yaml`` holds every dotted scenario key as a
parameter.  :func:`scenario_parameter_values` is the one conversion of a scenario (plus
overrides and node parameters) into flat parameter values; :func:`rclpy_parameters`
(in-process nodes) and :func:`write_params_file` (node processes) are two spellings of it.
"""
from __future__ import annotations

from pathlib import Path

from ..simulation.scenario import SECTIONS, Scenario, build_scenario, load_scenario

__all__ = ["declare", "watch_parameters", "freeze_other_parameters", "scenario_from_parameters", "scenario_parameter_values", "rclpy_parameters",
           "write_params_file", "DEFAULT_SCENARIO"]

#: the scenario a node runs when given neither ``scenario_file`` nor a structure
DEFAULT_SCENARIO = "second_kind"


_SPEC_DEFAULT = object()
#: rclpy's own parameters, left as rclpy declares them
_RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")


def _descriptor(name: str, description: str, read_only: bool, constraint: str = ""):
    from rcl_interfaces.msg import ParameterDescriptor

    return ParameterDescriptor(name=name, description=description, read_only=read_only,
                               dynamic_typing=True, additional_constraints=constraint)


def declare(node, name: str, default=_SPEC_DEFAULT):
    """Declare the node's parameter ``name`` from its spec in
    :data:`sommer_twin.interface.parameters.NODE_PARAMETERS` (``node.EXECUTABLE``): with a
    descriptor (description, unit, constraint, read-only unless the spec is ``runtime``),
    default the spec's unless ``default`` is given.  Returns the value, checked against
    the spec: a value of the wrong kind or out of range (``-p exchange_rate_hz:=abc``) is
    a one-line ParameterError.
    """
    from ..interface.parameters import parameter_spec
    from ..physics.parameter_set import ParameterError

    spec = parameter_spec(node.EXECUTABLE, name)
    if default is _SPEC_DEFAULT:
        default = spec.default
    descriptor = _descriptor(name, spec.describe(), not spec.runtime, spec.constraint)
    if node.has_parameter(name):  # from a parameter file (automatically declared)
        node.set_descriptor(name, descriptor)
    else:
        node.declare_parameter(name, default, descriptor)
    value = node.get_parameter(name).value
    why = spec.check(value)
    if why:
        raise ParameterError(f"parameter {why}")
    return value


def watch_parameters(node, apply: dict) -> None:
    """Take run-time changes of the node's ``runtime`` parameters: ``apply[name](value)``
    runs after a change is accepted; it may raise ParameterError (or ValueError) *before*
    anything changes to refuse the value with a reason (``ros2 param set`` prints it).
    Values are checked against the spec first.  Read-only parameters rclpy refuses itself.
    """
    from rcl_interfaces.msg import SetParametersResult

    from ..interface.parameters import parameter_spec
    from ..physics.parameter_set import ParameterError

    for name in apply:
        if not parameter_spec(node.EXECUTABLE, name).runtime:
            raise ValueError(f"{node.EXECUTABLE}: {name} is not a run-time parameter")

    def on_set(parameters):
        for p in parameters:
            if p.name not in apply:
                continue
            why = parameter_spec(node.EXECUTABLE, p.name).check(p.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
        for p in parameters:  # every value valid: apply (an apply may still refuse first)
            if p.name in apply:
                try:
                    apply[p.name](p.value)
                except (ParameterError, ValueError) as exc:
                    return SetParametersResult(successful=False, reason=f"{p.name}: {exc}")
                node.get_logger().info(f"parameter {p.name} set to {p.value!r}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


def freeze_other_parameters(node) -> None:
    """Make every parameter the node has but did not declare from its spec read-only (the
    scenario's keys, described from the scenario schema, and a shared parameter file's
    entries for other nodes): ``ros2 param set`` on them is refused, never silently
    ignored."""
    from ..interface.parameters import NODE_PARAMETERS

    own = {spec.name for spec in NODE_PARAMETERS[node.EXECUTABLE]}
    for name in list(node.get_parameters_by_prefix("")):
        if name in own or name in _RCLPY_PARAMETERS or node.describe_parameter(name).read_only:
            continue
        section = name.split(".", 1)[0]
        if section in SECTIONS and "." in name:
            text = f"scenario key {name}{scenario_key_unit(name)}: fixes the run; read-only (restart to change)"
        else:
            text = f"not a parameter of {node.EXECUTABLE} (a shared parameter file's entry for another node); read-only"
        node.set_descriptor(name, _descriptor(name, text, True))


def scenario_key_unit(key: str) -> str:
    """`` [unit]: description`` of a dotted scenario key from the scenario schema ('' if unknown)."""
    from ..simulation.scenario import describe_key

    unit, doc = describe_key(key)
    return (f" [{unit}]" if unit else "") + (f", {doc}" if doc else "")


def scenario_from_parameters(node) -> Scenario:
    """The scenario the node runs: ``scenario_file`` (a name in config/ or a path,
    default ``second_kind``) overridden by every scenario-section parameter the node
    was given (as from ``--params-file config/<scenario>.yaml``)."""
    from rclpy.parameter import Parameter

    overrides = {}
    for name, param in node.get_parameters_by_prefix("").items():
        section = name.split(".", 1)[0]
        if section in SECTIONS and "." in name and param.type_ != Parameter.Type.NOT_SET:
            overrides[name] = param.value
    base = declare(node, "scenario_file", "")
    if not base:
        if "structure.model" in overrides:
            return build_scenario(overrides, "parameters")
        base = DEFAULT_SCENARIO
    return load_scenario(base, overrides)


def scenario_parameter_values(scenario: str, overrides=None, extra: dict | None = None) -> dict:
    """Flat parameter values of a validated scenario: ``scenario_file``, every dotted
    scenario key (integers as floats, as ROS parameters of these keys are doubles) and
    the ``extra`` node parameters."""
    sc = load_scenario(scenario, overrides)  # validates before anything starts
    values = {"scenario_file": str(Path(sc.source).resolve())}
    for key, value in sc.values.items():
        if isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        values[key] = value
    values.update(extra or {})
    return values


def rclpy_parameters(values: dict) -> list:
    """rclpy ``Parameter`` objects of flat values (``parameter_overrides`` of in-process nodes)."""
    from rclpy.parameter import Parameter

    return [Parameter(key, value=value) for key, value in values.items()]


def write_params_file(path, values: dict) -> Path:
    """A ``/**: ros__parameters`` file of flat values (``--params-file`` of node processes)."""
    import yaml

    tree: dict = {}
    for key, value in values.items():
        node = tree
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    Path(path).write_text(yaml.safe_dump({"/**": {"ros__parameters": tree}}, sort_keys=False))
    return Path(path)
