"""Terminal-voltage supply of the motor: command validation, limits and schedules.

Commands arrive from tools at arbitrary wall-clock moments; the supply turns them into
the voltage applied at each exchange instant t_k (simulated time):

* a constant command (``motor/voltage_cmd``) or a piecewise-linear profile
  (``motor/voltage_profile``, times relative to the next exchange) sets the *target*,
  which starts at the next exchange;
* the applied voltage follows the target, clipped to ``+-max_voltage`` and slewed at
  most ``max_slew_v_per_s`` per second;
* non-finite commands are rejected and the last valid target is kept;
* a profile longer than :data:`MAX_PROFILE_POINTS` points is rejected (one line), and
  the limiting of a profile's values is one warning with a count, not one per value:
  no single message costs more than a vectorised pass over it.

Inside an exchange interval the voltage is linear between the applied values at its
ends, so a profile whose breakpoints fall on exchange instants is reproduced exactly.
Every rejection or limitation is reported through ``warnings`` (one line each).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..physics.integrator import schedule_value
from ..physics.parameter_set import ParameterError

__all__ = ["VoltageSupply", "SupplyLimits", "OverspeedTrip", "MAX_PROFILE_POINTS"]

#: the longest voltage profile accepted, points (t, v): 10,000 (2.8 h at one point per second)
MAX_PROFILE_POINTS = 10_000


@dataclass(frozen=True)
class SupplyLimits:
    """Voltage limits of the supply (V, V/s)."""

    max_voltage: float = 5000.0
    max_slew_v_per_s: float = 1.0e5

    def __post_init__(self):
        if not (self.max_voltage > 0 and math.isfinite(self.max_voltage)):
            raise ParameterError(f"max_voltage must be > 0 V, got {self.max_voltage!r}")
        if not (self.max_slew_v_per_s > 0 and math.isfinite(self.max_slew_v_per_s)):
            raise ParameterError(f"max_slew_v_per_s must be > 0 V/s, got {self.max_slew_v_per_s!r}")

    @classmethod
    def for_machine(cls, scenario, max_voltage: float | None = None,
                    max_slew_v_per_s: float = 1.0e5) -> "SupplyLimits":
        """The limits of ``scenario``'s machine: ``max_voltage`` (default: the machine's
        supply limit, :attr:`~sommer_twin.simulation.scenario.Scenario.supply_limit`), which
        may be lower than the supply but never above it (a one-line ParameterError)."""
        supply = scenario.supply_limit
        value = supply if max_voltage is None else float(max_voltage)
        if value > supply * (1 + 1e-12):
            raise ParameterError(f"max_voltage {value:g} {scenario.command_unit} is above the machine's supply "
                                 f"limit {supply:g} {scenario.command_unit} ({scenario.supply_limit_key})")
        return cls(value, float(max_slew_v_per_s))


@dataclass
class VoltageSupply:
    """Target schedule plus the applied voltage at the latest exchange (V)."""

    limits: SupplyLimits = field(default_factory=SupplyLimits)
    applied: float = 0.0
    #: target schedule in absolute simulated time (s -> V), held outside its span
    _times: np.ndarray = field(default_factory=lambda: np.array([0.0]))
    _values: np.ndarray = field(default_factory=lambda: np.array([0.0]))
    warnings: list = field(default_factory=list)
    _slewing: bool = False
    #: (times, values, single, t_first, v_first, t_last, v_last) of the schedule last evaluated: the
    #: held ends as floats, so an exchange outside the schedule's ramps (a constant command,
    #: nearly always) costs no kernel call.  Every writer assigns new arrays, which renews it.
    _ends: tuple = field(default=(None, None, True, 0.0, 0.0, 0.0, 0.0), repr=False, compare=False)

    #: why commands are refused (an overspeed trip holds the supply at its safe command); None: taken
    locked: str | None = None

    def _warn(self, text: str):
        self.warnings.append(text)

    def command(self, volts, source: str, now: float) -> bool:
        """Constant target from the next exchange after ``now``; False if rejected."""
        if self.locked:
            self._warn(f"rejected voltage command {volts!r} from {source}: {self.locked}")
            return False
        try:
            v = float(volts)
        except (TypeError, ValueError):
            self._warn(f"rejected voltage command {volts!r} from {source}: not a number; keeping {self.target(now):g} V")
            return False
        if not math.isfinite(v):
            self._warn(f"rejected non-finite voltage command {v} from {source}; keeping {self.target(now):g} V")
            return False
        self._times = np.array([now])
        self._values = np.array([self._clip(v, source)])
        return True

    def profile(self, flat, source: str, now: float) -> bool:
        """Piecewise-linear target ``[t0, v0, t1, v1, ...]``, times relative to ``now``."""
        if self.locked:
            self._warn(f"rejected voltage profile from {source}: {self.locked}")
            return False
        try:
            if len(flat) // 2 > MAX_PROFILE_POINTS:  # before any work on it
                self._warn(f"rejected voltage profile from {source}: {len(flat) // 2} points, more than the "
                           f"{MAX_PROFILE_POINTS} accepted; keeping {self.target(now):g} V")
                return False
            arr = np.asarray(flat, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            self._warn(f"rejected voltage profile from {source}: not numbers")
            return False
        if arr.size == 0 or arr.size % 2:
            self._warn(f"rejected voltage profile from {source}: expected [t0, v0, t1, v1, ...], got {arr.size} numbers")
            return False
        t, v = arr[0::2], arr[1::2]
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            self._warn(f"rejected voltage profile from {source}: non-finite values; keeping {self.target(now):g} V")
            return False
        if np.any(np.diff(t) < 0) or t[0] < 0:
            self._warn(f"rejected voltage profile from {source}: times must be >= 0 and non-decreasing")
            return False
        self._times = now + t
        self._values = self._clip_all(v, source)
        return True
    def set_limits(self, limits: SupplyLimits) -> None:
        """New limits (a node's ``max_voltage``/``max_slew_v_per_s`` set at run time): the
        stored target schedule is limited to the new ``max_voltage`` at once, so the
        applied voltage slews down to it from the next exchange."""
        self.limits = limits
        self._values = self._clip_all(self._values, "the schedule in force")

    def schedule(self, times, values):
        """Set an absolute-time target schedule (from parameters or the scenario)."""
        t = np.asarray(times, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        if t.size == 0 or t.size != v.size or not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ParameterError("voltage schedule needs matching finite times and values")
        if np.any(np.diff(t) < 0):
            raise ParameterError("voltage schedule times must be non-decreasing")
        self._times, self._values = t, self._clip_all(v, "parameters")

    def _clip_all(self, values: np.ndarray, source: str) -> np.ndarray:
        """Limit an array of commands to +-max_voltage with one warning for all of them."""
        vmax = self.limits.max_voltage
        over = np.abs(values) > vmax
        if not over.any():
            return values.astype(np.float64, copy=True)
        n = int(over.sum())
        worst = float(values[over][np.argmax(np.abs(values[over]))])
        self._warn(f"{n} voltage value{'s' if n > 1 else ''} from {source} beyond max_voltage {vmax:g} V "
                   f"(up to {worst:g} V): limited to +-{vmax:g} V")
        return np.clip(values, -vmax, vmax)

    def _clip(self, v: float, source: str) -> float:
        vmax = self.limits.max_voltage
        if abs(v) > vmax:
            clipped = math.copysign(vmax, v)
            self._warn(f"voltage command {v:g} V from {source} beyond max_voltage: limited to {clipped:g} V")
            return clipped
        return v

    def target(self, t: float) -> float:
        """Target voltage at simulated time ``t`` (held outside the schedule; the kernels'
        own piecewise-linear evaluation)."""
        times, values, single, t_first, v_first, t_last, v_last = self._ends
        if times is not self._times or values is not self._values:
            times, values = self._times, self._values
            single = times.shape[0] == 1
            t_first, v_first, t_last, v_last = float(times[0]), float(values[0]), float(times[-1]), float(values[-1])
            self._ends = (times, values, single, t_first, v_first, t_last, v_last)
        # the kernel's own first two cases (schedule_value), then its interpolation
        if single or t <= t_first:
            return v_first
        if t >= t_last:
            return v_last
        return float(schedule_value(times, values, float(t)))

    def advance(self, t_next: float, step: float) -> float:
        """Applied voltage at exchange instant ``t_next`` after an interval ``step`` s."""
        want = self.target(t_next)
        max_change = self.limits.max_slew_v_per_s * step
        change = want - self.applied
        if abs(change) > max_change * (1 + 1e-12):
            limited = self.applied + math.copysign(max_change, change)
            if not self._slewing:
                self._warn(
                    f"voltage change {change:+g} V in {step:g} s exceeds max_slew_v_per_s "
                    f"{self.limits.max_slew_v_per_s:g}: slewing to {want:g} V"
                )
            self._slewing = True
            self.applied = limited
        else:
            self._slewing = False
            self.applied = want
        return self.applied

    def start(self, t0: float = 0.0) -> float:
        """Applied voltage at the first instant: the target there, unslewed from rest."""
        want = self.target(t0)
        self.applied = want
        return want


class OverspeedTrip:
    """The drive's overspeed protection, as a real drive has it.

    Above ``trip_speed`` (rad/s, the machine's ``(1 + overspeed_margin) x rated_speed``)
    the supply goes to ``safe_command`` (V or N·m; 0 by default: the drive's output off)
    and refuses every command until the speed is back below ``reset_speed`` (the rated
    speed); then commands are taken again, the safe command standing until one comes.
    :meth:`check` is called with the drive-shaft speed at each exchange (the motor node)
    or each control period (the ROS-free plant) and returns what to report: an ERROR when
    it trips, an INFO when it resets.
    """

    def __init__(self, trip_speed: float, reset_speed: float, safe_command: float = 0.0):
        if not (trip_speed > 0 and reset_speed > 0 and reset_speed <= trip_speed):
            raise ParameterError(f"overspeed trip at {trip_speed!r} rad/s needs 0 < reset {reset_speed!r} <= trip")
        if not math.isfinite(safe_command):
            raise ParameterError(f"safe command must be finite, got {safe_command!r}")
        self.trip_speed, self.reset_speed, self.safe_command = float(trip_speed), float(reset_speed), float(safe_command)
        self.tripped = False
        self.trips = 0

    @classmethod
    def for_machine(cls, scenario, safe_command: float = 0.0) -> "OverspeedTrip | None":
        """The trip of ``scenario``'s machine (None if it states no rated speed)."""
        if not math.isfinite(scenario.rated_speed):
            return None
        return cls(scenario.overspeed_trip, scenario.rated_speed, safe_command)

    def check(self, speed: float, supply: VoltageSupply, now: float) -> tuple[str, str] | None:
        """The drive-shaft ``speed`` (rad/s) at ``now`` (s): trip or reset ``supply``;
        returns ``("error" | "info", text)`` when the state changes, else None."""
        if not self.tripped:
            if not speed > self.trip_speed:
                return None
            self.tripped = True
            self.trips += 1
            supply.locked = None
            supply.command(self.safe_command, "the overspeed trip", now)
            supply.locked = (f"the drive tripped on overspeed ({speed:.1f} rad/s above {self.trip_speed:g} rad/s) "
                             f"and holds its safe command {self.safe_command:g} until the speed is below the rated "
                             f"{self.reset_speed:g} rad/s")
            return "error", (f"overspeed trip at t = {now:.3f} s: {speed:.1f} rad/s above the trip speed "
                             f"{self.trip_speed:g} rad/s (machine.rated_speed x (1 + machine.overspeed_margin)): "
                             f"the supply goes to its safe command {self.safe_command:g} and refuses commands until "
                             f"the speed is below {self.reset_speed:g} rad/s")
        if speed < self.reset_speed:
            self.tripped = False
            supply.locked = None
            return "info", (f"overspeed trip reset at t = {now:.3f} s: {speed:.1f} rad/s is below the rated "
                            f"{self.reset_speed:g} rad/s; commands are taken again (the safe command "
                            f"{self.safe_command:g} stands until one comes)")
        return None
