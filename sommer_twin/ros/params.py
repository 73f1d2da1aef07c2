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

__all__ = ["declare", "scenario_from_parameters", "scenario_parameter_values", "rclpy_parameters",
           "write_params_file", "DEFAULT_SCENARIO"]

#: the scenario a node runs when given neither ``scenario_file`` nor a structure
DEFAULT_SCENARIO = "second_kind"


def declare(node, name: str, default):
    """Declare ``name`` unless a parameter file already did; return its value, which must
    be of the default's kind (a number for a number, ...) -- else a one-line ParameterError
    (``-p exchange_rate_hz:=abc`` reaches the node as a string)."""
    from ..physics.parameter_set import ParameterError

    if not node.has_parameter(name):
        node.declare_parameter(name, default)
    value = node.get_parameter(name).value
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, (int, float)):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, (list, tuple)):
        ok = isinstance(value, (list, tuple)) or hasattr(value, "__len__")
    else:
        ok = True
    if not ok:
        kind = {bool: "true or false", str: "a string"}.get(type(default), "a number" if isinstance(
            default, (int, float)) else "a list")
        raise ParameterError(f"parameter {name} must be {kind}, got {value!r}")
    return value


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
