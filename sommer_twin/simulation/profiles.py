"""Input profiles: the drive command (V, or N·m for a torque source) versus time.

A profile is a piecewise-linear schedule of ``(time s, command)`` points, held constant
before the first and after the last point.  A repeated time encodes a step.  The
compiled kernels evaluate it at every RK4 stage, so steps, ramps (coast-up, coast-down)
and arbitrary piecewise profiles share one mechanism.

Profile files (``--profile FILE``) are YAML::

    # time in s, command in V (or N·m for a torque drive)
    points:
      - [0.0, 0.0]
      - [80.0, 4000.0]

or CSV with two columns ``time,command`` (a header line is allowed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..physics.integrator import schedule_value
from ..physics.parameter_set import ParameterError

__all__ = ["InputProfile"]


@dataclass(frozen=True)
class InputProfile:
    """Piecewise-linear command schedule; ``times`` in s, ``values`` in V or N·m."""

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.times, dtype=np.float64).ravel()
        v = np.asarray(self.values, dtype=np.float64).ravel()
        if t.size == 0 or t.size != v.size:
            raise ParameterError("profile needs matching, non-empty time and command lists")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ParameterError("profile times and commands must be finite")
        if np.any(np.diff(t) < 0):
            raise ParameterError("profile times must be non-decreasing")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    # -- constructors ---------------------------------------------------------------
    @classmethod
    def constant(cls, value: float) -> "InputProfile":
        """A step from rest: ``value`` applied from t = 0."""
        return cls(np.array([0.0]), np.array([float(value)]))

    @classmethod
    def step(cls, before: float, after: float, at: float = 0.0) -> "InputProfile":
        """``before`` until ``at`` s, then ``after`` (a step up or a step down)."""
        return cls(np.array([0.0, at, at]), np.array([before, before, after]))

    @classmethod
    def ramp(cls, rate: float, to: float, start: float = 0.0, at: float = 0.0,
             hold: float = 0.0, back_to: float | None = None) -> "InputProfile":
        """Ramp from ``start`` at ``rate`` per s to ``to``, optionally hold and ramp back.

        ``rate`` is in V/s (or N·m/s); coast-down ramps are written with ``back_to``.
        """
        if not (rate > 0 and math.isfinite(rate)):
            raise ParameterError(f"ramp rate must be > 0, got {rate!r}")
        t_up = at + abs(to - start) / rate
        times = [0.0, at, t_up]
        values = [start, start, to]
        if back_to is not None:
            times += [t_up + hold, t_up + hold + abs(to - back_to) / rate]
            values += [to, back_to]
        return cls(np.array(times), np.array(values))

    @classmethod
    def from_points(cls, points) -> "InputProfile":
        arr = np.asarray(points, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ParameterError("profile points must be [time, command] pairs")
        return cls(arr[:, 0], arr[:, 1])

    @classmethod
    def from_file(cls, path: str | Path) -> "InputProfile":
        """Read a YAML (``points:``) or CSV (``time,command``) profile file."""
        path = Path(path)
        if not path.is_file():
            raise ParameterError(f"profile file '{path}' not found")
        text = path.read_text()
        try:
            if path.suffix.lower() in (".yaml", ".yml"):
                doc = yaml.safe_load(text)
                if not isinstance(doc, dict) or "points" not in doc:
                    raise ParameterError(f"{path.name}: expected a 'points:' list of [time, command]")
                return cls.from_points(doc["points"])
            rows = []
            for line in text.splitlines():
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                cells = [c.strip() for c in line.replace(";", ",").split(",")]
                try:
                    rows.append([float(cells[0]), float(cells[1])])
                except (ValueError, IndexError):
                    if rows:
                        raise ParameterError(f"{path.name}: bad row '{line}'") from None
            return cls.from_points(rows)
        except (ValueError, TypeError, yaml.YAMLError) as exc:
            raise ParameterError(f"{path.name}: {str(exc).splitlines()[0]}") from None

    # -- queries --------------------------------------------------------------------
    def value(self, t: float) -> float:
        """Command at time ``t`` in s: the kernels' own schedule evaluation (a repeated
        time is a step; the later value applies at that instant)."""
        return float(schedule_value(self.times, self.values, float(t)))

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def final_value(self) -> float:
        return float(self.values[-1])

    def to_dict(self) -> dict:
        return {"points": [[float(t), float(v)] for t, v in zip(self.times, self.values)]}
