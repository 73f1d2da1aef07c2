"""Validated parameter records shared by every physical element.

Each element (motor, rotor, driveline, shaft) declares its parameters as a frozen
dataclass whose fields carry their SI unit, a one-line description and a constraint in
the field metadata.  :func:`check` enforces the constraints and raises
:class:`ParameterError` with a one-line message that names the offending key, so that
the CLI, the scenario loader and the ROS nodes all reject bad input the same way.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

__all__ = ["ParameterError", "param", "check", "describe", "from_mapping"]


class ParameterError(ValueError):
    """A parameter or command value is invalid; the message is one line naming the key."""


_CONSTRAINTS = {
    "positive": (lambda v: v > 0.0, "> 0"),
    "nonnegative": (lambda v: v >= 0.0, ">= 0"),
    "finite": (lambda v: True, "finite"),
    "fraction": (lambda v: 0.0 < v < 1.0, "in (0, 1)"),
    "angle": (lambda v: 0.0 <= v < math.pi / 2, "in [0, pi/2) rad"),
}


def param(default: float, unit: str, doc: str, constraint: str = "finite"):
    """Declare a dataclass field with unit, description and constraint metadata."""
    if constraint not in _CONSTRAINTS:
        raise KeyError(constraint)
    return dataclasses.field(
        default=default, metadata={"unit": unit, "doc": doc, "constraint": constraint}
    )


def check(record: Any, prefix: str = "") -> Any:
    """Validate every field of a parameter dataclass; return the record unchanged.

    Raises
    ------
    ParameterError
        If a value is not a finite real number or violates its field's constraint.
    """
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        key = f"{prefix}{f.name}"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{key} must be a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ParameterError(f"{key} must be finite, got {value!r}")
        rule = f.metadata.get("constraint", "finite")
        ok, text = _CONSTRAINTS[rule]
        if not ok(float(value)):
            unit = f.metadata.get("unit", "")
            raise ParameterError(f"{key} must be {text} {unit}".rstrip() + f", got {value!r}")
    return record


def describe(cls) -> list[tuple[str, float, str, str]]:
    """(name, default, unit, description) for each field of a parameter dataclass."""
    return [
        (f.name, f.default, f.metadata.get("unit", ""), f.metadata.get("doc", ""))
        for f in dataclasses.fields(cls)
    ]


def from_mapping(cls, values: dict, prefix: str = ""):
    """Build and validate ``cls`` from a mapping, rejecting unknown keys by name."""
    names = {f.name for f in dataclasses.fields(cls)}
    for key in values:
        if key not in names:
            known = ", ".join(sorted(names))
            raise ParameterError(f"unknown key '{prefix}{key}' (known: {known})")
    converted = {}
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{prefix}{key} must be a number, got {value!r}")
        converted[key] = float(value)
    return check(cls(**converted), prefix)
