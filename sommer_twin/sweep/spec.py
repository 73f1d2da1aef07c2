"""What a sweep computes: the scenario, the grid of overrides and the quantity per point.

A :class:`SweepSpec` is validated once, on the client, before anything is written or
any cluster is contacted; it then travels to the workers with each task.  It carries
the scenario's flat dotted-key values (the file's content with ``--set`` applied), not
its path, so a worker on another machine needs the package but not the same files.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field

import numpy as np

from ..physics.parameter_set import ParameterError
from ..simulation.scenario import Scenario, SimulationSettings, load_scenario
try:  # values -> Scenario without a file (public since the CLI refactor, private before)
    from ..simulation.scenario import build_scenario as _build_scenario
except ImportError:  # pragma: no cover - the pre-refactor name
    from ..simulation.scenario import _build as _build_scenario

__all__ = ["GridAxis", "SweepPoint", "SweepSpec", "QUANTITIES", "parse_grid", "parse_range"]

#: quantity -> what one grid point computes
QUANTITIES = {
    "outcome": "step from rest at input.command: captured / escaped / diverged",
    "mean_speed": "step from rest at input.command: mean speed over the final summary window (rad/s)",
    "escape_windows": "every command interval in --range whose step from rest escapes (V or N·m)",
    "critical_speeds": "Campbell critical speeds of the lateral rotor (rad/s; --range: speed search range)",
    "stability_boundaries": "stability boundaries of the asymmetric shaft (rad/s; --range: speed range)",
}

_NEEDS_MODEL = {"critical_speeds": "lateral_rotor", "stability_boundaries": "jeffcott_shaft"}


@dataclass(frozen=True)
class GridAxis:
    """One grid axis: ``n`` equally spaced values of a dotted scenario key (SI units)."""

    key: str
    start: float
    stop: float
    n: int

    @property
    def values(self) -> tuple[float, ...]:
        return tuple(float(v) for v in np.linspace(self.start, self.stop, self.n))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SweepPoint:
    """One grid point: its flat index (C order, last axis fastest) and axis values."""

    index: int
    values: tuple[float, ...]


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(f"{what} must be a number, got '{text}'") from None
    if not math.isfinite(v):
        raise ParameterError(f"{what} must be finite, got '{text}'")
    return v


def parse_grid(text: str) -> GridAxis:
    """``KEY=START:STOP:N`` -> :class:`GridAxis` (N >= 1; N = 1 needs START == STOP)."""
    if "=" not in text:
        raise ParameterError(f"--grid expects KEY=START:STOP:N, got '{text}'")
    key, spec = text.split("=", 1)
    key = key.strip()
    parts = spec.split(":")
    if len(parts) != 3 or not key:
        raise ParameterError(f"--grid expects KEY=START:STOP:N, got '{text}'")
    start = _number(parts[0], f"--grid {key} START")
    stop = _number(parts[1], f"--grid {key} STOP")
    try:
        n = int(parts[2])
    except ValueError:
        raise ParameterError(f"--grid {key} N must be an integer, got '{parts[2]}'") from None
    if n < 1:
        raise ParameterError(f"--grid {key} N must be >= 1, got {n}")
    if stop < start:
        raise ParameterError(f"--grid {key} range is reversed: STOP {stop:g} < START {start:g}")
    if n > 1 and stop == start:
        raise ParameterError(f"--grid {key} range is empty: START = STOP = {start:g} with N = {n}")
    if n == 1 and stop != start:
        raise ParameterError(f"--grid {key} with N = 1 needs START = STOP, got {start:g}:{stop:g}")
    return GridAxis(key, start, stop, n)


def parse_range(text: str) -> tuple[float, float]:
    """``LO:HI`` -> (lo, hi) with lo < hi."""
    parts = text.split(":")
    if len(parts) != 2:
        raise ParameterError(f"--range expects LO:HI, got '{text}'")
    lo = _number(parts[0], "--range LO")
    hi = _number(parts[1], "--range HI")
    if hi < lo:
        raise ParameterError(f"--range is reversed: HI {hi:g} < LO {lo:g}")
    if hi == lo:
        raise ParameterError(f"--range is empty: LO = HI = {lo:g}")
    return lo, hi


def key_unit(scenario: Scenario, key: str) -> str:
    """SI unit of a dotted scenario key (from the parameter dataclasses)."""
    section, _, name = key.partition(".")
    if section == "input":
        return scenario.command_unit
    if section == "initial":
        return "SI"
    cls = {"structure": scenario.model.parameters, "simulation": SimulationSettings}.get(section)
    if section == "drive":
        from ..physics.motor import MotorParameters

        cls = MotorParameters
    for f in dataclasses.fields(cls) if cls else ():
        if f.name == name:
            return f.metadata.get("unit", "")
    return ""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: scenario values, grid axes, quantity and its settings.

    Attributes
    ----------
    scenario : str
        Scenario name or path as given.
    base_values : dict
        Flat dotted-key values of the scenario with ``--set`` applied.
    axes : tuple of GridAxis
        Grid axes; the points are their Cartesian product.
    quantity : str
        One of :data:`QUANTITIES`.
    command_range : (float, float) or None
        ``escape_windows``: step commands in V (N·m for a torque drive);
        ``critical_speeds`` / ``stability_boundaries``: spin speeds in rad/s.
    scan_points : int
        ``escape_windows``: commands of the coarse scan.
    tolerance : float
        ``escape_windows``: bracket width each edge is bisected to (V or N·m).
    """

    scenario: str
    base_values: dict
    axes: tuple
    quantity: str
    command_range: tuple | None = None
    scan_points: int = 41
    tolerance: float = 0.01
    overrides: dict = field(default_factory=dict)
    source: str = ""

    # -- construction ----------------------------------------------------------------
    @classmethod
    def create(cls, scenario: str, grid, quantity: str, overrides=(), command_range=None,
               scan_points: int = 41, tolerance: float = 0.01) -> "SweepSpec":
        """Parse and validate; every problem is a one-line :class:`ParameterError`.

        ``grid`` holds ``KEY=START:STOP:N`` strings or :class:`GridAxis`;
        ``command_range`` a ``LO:HI`` string or a pair.
        """
        if quantity not in QUANTITIES:
            raise ParameterError(f"unknown --quantity '{quantity}' (known: {', '.join(QUANTITIES)})")
        base = load_scenario(scenario, list(overrides) if not isinstance(overrides, dict) else overrides)
        axes = tuple(a if isinstance(a, GridAxis) else parse_grid(a) for a in grid)
        if not axes:
            raise ParameterError("a sweep needs at least one --grid KEY=START:STOP:N")
        keys = [a.key for a in axes]
        for k in keys:
            if keys.count(k) > 1:
                raise ParameterError(f"--grid {k} given more than once")
        for a in axes:
            current = base.values.get(a.key)
            if current is not None and (isinstance(current, (str, bool)) or not isinstance(current, (int, float))):
                raise ParameterError(f"--grid {a.key}: the key is not numeric (value {current!r})")
            for v in a.values:  # each value alone must make a valid scenario
                base.replace({a.key: v})
        if isinstance(command_range, str):
            command_range = parse_range(command_range)
        elif command_range is not None:
            command_range = parse_range(f"{command_range[0]!r}:{command_range[1]!r}")
        if quantity == "escape_windows":
            if command_range is None:
                raise ParameterError(f"--quantity escape_windows needs --range LO:HI ({base.command_unit})")
            if "input.command" in keys:
                raise ParameterError("--quantity escape_windows scans the command itself (--range): "
                                     "do not --grid input.command")
            if int(scan_points) != scan_points or scan_points < 2:
                raise ParameterError(f"--scan must be an integer >= 2, got {scan_points!r}")
            if not (tolerance > 0 and math.isfinite(tolerance)):
                raise ParameterError(f"--tol must be > 0, got {tolerance!r}")
        elif quantity in ("outcome", "mean_speed") and command_range is not None:
            raise ParameterError(f"--quantity {quantity} takes no --range (grid input.command instead)")
        model = _NEEDS_MODEL.get(quantity)
        if model and base.model.name != model:
            raise ParameterError(f"--quantity {quantity} needs a {model} scenario; "
                                 f"{base.name} is {base.model.name}")
        if quantity == "stability_boundaries" and command_range is not None and command_range[0] <= 0:
            raise ParameterError("--quantity stability_boundaries needs --range LO > 0 rad/s")
        if quantity == "critical_speeds" and command_range is not None and command_range[0] < 0:
            raise ParameterError("--quantity critical_speeds needs --range LO >= 0 rad/s")
        ov = dict(overrides) if isinstance(overrides, dict) else _parse_sets(overrides)
        return cls(scenario=str(scenario), base_values=dict(base.values), axes=axes, quantity=quantity,
                   command_range=command_range, scan_points=int(scan_points), tolerance=float(tolerance),
                   overrides=ov, source=base.source)

    # -- the grid --------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.n for a in self.axes)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.axes)

    def points(self) -> list[SweepPoint]:
        """Every grid point in C order (the last axis varies fastest)."""
        return [SweepPoint(i, tuple(vals))
                for i, vals in enumerate(itertools.product(*(a.values for a in self.axes)))]

    def point_overrides(self, point: SweepPoint) -> dict:
        return dict(zip(self.keys, point.values))

    def base_scenario(self) -> Scenario:
        return _build_scenario(dict(self.base_values), self.source)

    def scenario_at(self, point: SweepPoint) -> Scenario:
        """The scenario of one grid point (raises ParameterError if it is invalid)."""
        values = dict(self.base_values)
        values.update(self.point_overrides(point))
        return _build_scenario(values, self.source)

    # -- identity ------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "scenario": self.scenario,
            "quantity": self.quantity,
            "grid": [a.to_dict() for a in self.axes],
            "overrides": self.overrides,
            "range": list(self.command_range) if self.command_range else None,
            "scan_points": self.scan_points,
            "tolerance": self.tolerance,
            "scenario_values": self.base_values,
        }

    @property
    def digest(self) -> str:
        """sha256 of everything that decides the results (not of the file path)."""
        d = self.to_dict()
        d.pop("scenario")
        d.pop("overrides")  # already in scenario_values
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=repr).encode()).hexdigest()


def _parse_sets(items) -> dict:
    from ..simulation.scenario import parse_overrides

    return parse_overrides(items)
