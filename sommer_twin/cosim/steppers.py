"""Split stepping of drive and structure for co-simulation (what the nodes run).

The motor and the rotor structure are advanced separately over exchange intervals
[t_k, t_k+1] of length h = 1/exchange_rate_hz; each holds its peer's coupling variable
only at the exchange instants.  The coupling scheme (Jacobi, both sides step k -> k+1
from the values exchanged at t_k), with an :class:`Extrapolator` of order
``extrapolation_order`` (2, quadratic through the last three exchanged values, by
default; 1 linear; 0 a zero-order hold):

* **motor side** integrates the armature circuit with the shaft speed extrapolated
  from the rotor's exchanged values, and the terminal voltage linear between its
  applied values at t_k and t_k+1;
* **structure side** sees the drive torque extrapolated from the motor's exchanged
  torques.  For the static circuit (L = 0) the torque is an algebraic function of
  speed, so the structure uses the motor's Norton form instead,
  tau_k + (k_m/R)(V(t) - V_k) - (k_m^2/R)(omega - omega_hat_k), which is exact (the
  voltage is extrapolated the same way);
* for an ideal torque source the "motor" is the command itself.

A zero-order hold of the same variables every 1 ms was measured ~1 % off on the
Section 4 motor-driven escapes; quadratic extrapolation keeps every scenario's
thresholds within 0.06 % of the monolithic kernel (docs/timing.md, tests/test_cosim.py).

The contract both steppers keep (:class:`Stepper`): ``start() -> sample`` gives the
outputs at t_0; ``step(k, peer_sample) -> sample`` advances t_k -> t_k+1 from the peer's
sample of exchange k and returns the outputs at t_k+1; a non-finite or (structure)
over-limit state raises :class:`SimulationDiverged` and keeps the last good state and
instant.  Both are plain Python over the compiled kernels and import no ROS; the nodes
call exactly these methods, so a co-simulated run here and on the ROS graph produce
identical numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..physics.motor import INDUCTIVE_MOTOR, STATIC_MOTOR, TORQUE_SOURCE, drive_array
from ..physics.parameter_set import ParameterError
from ..physics.integrator import advance_motor
from ..simulation.scenario import Scenario
from .voltage import SupplyLimits, VoltageSupply

__all__ = ["Extrapolator", "ExchangeClock", "MotorStepper", "StructureStepper", "MotorSample", "RotorSample",
           "ShaftSample", "SimulationDiverged", "Stepper"]


class SimulationDiverged(RuntimeError):
    """A stepper's state became non-finite (or the whirl exceeded its limit); the
    stepper keeps its last good state and instant."""


@dataclass(frozen=True)
class ExchangeClock:
    """Exchange instants t_k = k h in integer nanoseconds (no drift, exact stamps)."""

    rate_hz: float
    period_ns: int

    @classmethod
    def from_rate(cls, rate_hz: float) -> "ExchangeClock":
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ParameterError(f"exchange_rate_hz must be > 0, got {rate_hz!r}")
        period = 1e9 / rate_hz
        if abs(period - round(period)) > 1e-6 or round(period) < 1000:
            raise ParameterError(
                f"exchange_rate_hz must give a whole number of nanoseconds per exchange (<= 1 MHz), got {rate_hz!r}"
            )
        return cls(float(rate_hz), int(round(period)))

    @property
    def step(self) -> float:
        return self.period_ns * 1e-9

    def time(self, k: int) -> float:
        return k * self.period_ns * 1e-9

    def ns(self, k: int) -> int:
        return k * self.period_ns


class Extrapolator:
    """Polynomial extrapolation of an exchanged variable from its last samples.

    ``order`` 0 is a zero-order hold, 1 linear, 2 quadratic through the last three
    exchange instants; fewer samples (at start-up) lower the order.  ``coefficients``
    returns ``(v0, rate, curvature)`` of ``v0 + rate tau + curvature tau^2`` in
    ``tau = t - t_k``.
    """

    def __init__(self, order: int, step: float):
        if order not in (0, 1, 2):
            raise ParameterError(f"extrapolation_order must be 0, 1 or 2, got {order!r}")
        self.order = order
        self.h = step
        self.history: list[float] = []

    def push(self, value: float):
        self.history.insert(0, float(value))
        del self.history[3:]

    def coefficients(self) -> tuple[float, float, float]:
        v = self.history
        h = self.h
        order = min(self.order, len(v) - 1)
        if order <= 0:
            return v[0], 0.0, 0.0
        if order == 1:
            return v[0], (v[0] - v[1]) / h, 0.0
        curvature = (v[0] - 2.0 * v[1] + v[2]) / (2.0 * h * h)
        return v[0], (3.0 * v[0] - 4.0 * v[1] + v[2]) / (2.0 * h), curvature


def _substeps(scenario: Scenario, h: float) -> int:
    return max(1, int(math.ceil(h / scenario.settings.time_step - 1e-9)))


@dataclass(frozen=True)
class MotorSample:
    """Motor outputs at one exchange instant (SI): what ``motor/state`` carries."""

    k: int
    time: float
    charge: float  #: C
    shaft_angle: float  #: rad
    current: float  #: A
    shaft_speed: float  #: rad/s, the speed the armature circuit used at this instant
    voltage: float  #: V (or the torque command, N·m, for a torque source)
    torque: float  #: N·m


@dataclass(frozen=True)
class ShaftSample:
    """What the motor needs of the rotor at one exchange instant: the drive-shaft speed
    (the first joint of ``rotor/state``)."""

    k: int
    time: float
    shaft_speed: float  #: rad/s


@dataclass(frozen=True)
class RotorSample:
    """Structure outputs at one exchange instant (SI): what ``rotor/state`` and
    ``rotor/whirl`` carry, plus the full state."""

    k: int
    time: float
    state: tuple  #: structure state in the model's ``state_names`` order
    load_torque: float  #: N·m
    joint_position: tuple  #: rad, spin joints of ``rotor/state``
    joint_velocity: tuple  #: rad/s
    joint_effort: tuple  #: N·m
    whirl_position: tuple  #: m or rad, the whirl coordinates of ``rotor/whirl``
    whirl_velocity: tuple  #: m/s or rad/s
    whirl_magnitude: float  #: m (radius) or rad (|twist|)

    @property
    def shaft_speed(self) -> float:
        """Drive-shaft speed in rad/s (the first spin joint)."""
        return self.joint_velocity[0]


class Stepper(Protocol):
    """The stepping contract of both sides of the lockstep pair."""

    k: int

    def start(self): ...

    def step(self, k: int, peer_sample): ...


class MotorStepper:
    """The drive side: armature circuit (or torque source) plus its voltage supply."""

    def __init__(self, scenario: Scenario, clock: ExchangeClock, limits: SupplyLimits | None = None,
                 extrapolation_order: int = 2):
        self.scenario = scenario
        self._speed = Extrapolator(extrapolation_order, clock.step)
        self.clock = clock
        self.pd = drive_array(scenario.drive)
        self.kind = int(self.pd[0])
        self.n_sub = _substeps(scenario, clock.step)
        self.dt_sub = clock.step / self.n_sub
        self.supply = VoltageSupply(limits or SupplyLimits(max_voltage=1e300, max_slew_v_per_s=1e300))
        init = scenario.initial_state()
        self.k = 0
        self.current = float(init[-1])
        self.charge = 0.0
        self.shaft_angle = float(init[scenario.model.shaft_angle_index])
        self.speed = float(init[scenario.model.spin_index])
        self.voltage = 0.0
        self.torque = 0.0
        self._interval_t = np.zeros(2)
        self._interval_v = np.zeros(2)

    def start(self) -> MotorSample:
        """Outputs at t_0 from the initial state and the supply's first target."""
        self.voltage = self.supply.start(0.0)
        self.torque = self._torque(self.current, self.voltage, self.speed)
        if self.kind == STATIC_MOTOR:
            self.current = (self.voltage - self.pd[1] * self.speed) / self.pd[2]
        return self.sample()

    def resume(self, sample: MotorSample, earlier_speeds=()) -> MotorSample:
        """Continue from a published sample (a motor node rejoining a running twin).

        ``earlier_speeds`` are the rotor's shaft speeds at the exchanges just before
        ``sample.k`` (oldest first): with them the speed extrapolation carries on exactly
        as if the stepper had never stopped.  The supply's applied voltage is the
        sample's; its target schedule is whatever was set on it (the commands the lost
        process had received are not on any topic).
        """
        self.k = int(sample.k)
        self.charge, self.shaft_angle = float(sample.charge), float(sample.shaft_angle)
        self.current, self.speed = float(sample.current), float(sample.shaft_speed)
        self.voltage, self.torque = float(sample.voltage), float(sample.torque)
        self.supply.applied = self.voltage
        self._speed.history.clear()
        for w in earlier_speeds:
            self._speed.push(w)
        return self.sample()

    def _torque(self, current, voltage, speed):
        if self.kind == TORQUE_SOURCE:
            return voltage
        if self.kind == STATIC_MOTOR:
            return self.pd[1] * (voltage - self.pd[1] * speed) / self.pd[2]
        return self.pd[1] * current

    def sample(self) -> MotorSample:
        return MotorSample(self.k, self.clock.time(self.k), self.charge, self.shaft_angle, self.current,
                           self.speed, self.voltage, self.torque)

    def step(self, k: int, rotor) -> MotorSample:
        """Advance t_k -> t_k+1 from the rotor's sample of exchange k (anything with
        ``k`` and ``shaft_speed`` in rad/s: a :class:`RotorSample` or :class:`ShaftSample`).

        Raises :class:`SimulationDiverged` (keeping the last good state and instant) if
        the armature current or torque turns non-finite.
        """
        if k != self.k or rotor.k != k:
            raise ValueError(f"motor at exchange {self.k} got the rotor's sample {rotor.k} for exchange {k}")
        h = self.clock.step
        t0 = self.clock.time(self.k)
        self._speed.push(rotor.shaft_speed)
        omega, rate, curvature = self._speed.coefficients()
        v0 = self.voltage
        applied = self.supply.applied
        v1 = self.supply.advance(t0 + h, h)
        i0 = self.current
        if self.kind == INDUCTIVE_MOTOR:
            times, volts = self._interval_t, self._interval_v
            times[0], times[1] = t0, t0 + h
            volts[0], volts[1] = v0, v1
            i1, torque = advance_motor(i0, t0, self.dt_sub, self.n_sub, times, volts, omega, rate, curvature,
                                       self.pd)
            speed_end = omega + (rate + curvature * h) * h
        else:
            speed_end = omega + (rate + curvature * h) * h
            torque = self._torque(i0, v1, speed_end)
            i1 = (v1 - self.pd[1] * speed_end) / self.pd[2] if self.kind == STATIC_MOTOR else 0.0
        if not (math.isfinite(i1) and math.isfinite(torque)):
            self._speed.history.pop(0)  # forget this step's speed: the state stays at t_k
            self.supply.applied = applied
            raise SimulationDiverged(f"armature state became non-finite at t = {self.clock.time(self.k + 1):.6f} s")
        # charge by the trapezoid rule, shaft angle exactly for the speed polynomial
        self.charge += 0.5 * (i0 + i1) * h
        self.shaft_angle += omega * h + rate * h * h / 2.0 + curvature * h**3 / 3.0
        self.current = float(i1)
        self.speed = speed_end
        self.voltage = v1
        self.torque = float(torque)
        self.k += 1
        return self.sample()


class StructureStepper:
    """The structure side: one of the rotor models, driven by the exchanged torque."""

    def __init__(self, scenario: Scenario, clock: ExchangeClock, extrapolation_order: int = 2):
        self.scenario = scenario
        self.clock = clock
        self.model = scenario.model
        self._torque = Extrapolator(extrapolation_order, clock.step)
        self._voltage = Extrapolator(extrapolation_order, clock.step)
        self.ps = scenario.structure.to_array()
        self.pd = drive_array(scenario.drive)
        self.kind = int(self.pd[0])
        self._advance = self.model.kernels.advance_structure
        self.n_sub = _substeps(scenario, clock.step)
        self.dt_sub = clock.step / self.n_sub
        self.state = np.array(scenario.initial_state()[:-1], dtype=np.float64)
        self.k = 0
        self.load_torque = 0.0
        self._ds = np.zeros_like(self.state)
        self.whirl_limit = scenario.settings.whirl_limit

    def start(self) -> RotorSample:
        """Outputs at t_0 (the load torque does not depend on the drive torque)."""
        return self.sample()

    def sample(self, whirl_magnitude: float | None = None) -> RotorSample:
        """The outputs at the present instant t_k (also fills the load torque)."""
        model, s = self.model, self.state
        ds = self._ds
        self.load_torque = float(model.derivative(0.0, s, 0.0, self.ps, ds))
        pos, vel, eff = model.joint_state(s, self.load_torque, self.scenario.structure)
        wpos, wvel = model.whirl_state(s, ds)
        mag = model.whirl_magnitude(s) if whirl_magnitude is None else whirl_magnitude
        return RotorSample(self.k, self.clock.time(self.k), tuple(s.tolist()), self.load_torque,
                           pos, vel, eff, wpos, wvel, float(mag))

    def resume(self, k: int, state, earlier_motor=()) -> RotorSample:
        """Continue from a published state at exchange ``k`` (a rotor node rejoining).

        ``state`` is the full structure state (exact: every state is on ``rotor/state`` and
        ``rotor/whirl``); ``earlier_motor`` are the motor's samples just before ``k`` (oldest
        first), which restore the torque (or voltage) extrapolation exactly.
        """
        self.k = int(k)
        self.state[:] = np.asarray(state, dtype=np.float64)
        self._torque.history.clear()
        self._voltage.history.clear()
        for m in earlier_motor:
            if self.kind == STATIC_MOTOR:
                self._voltage.push(m.voltage)
            else:
                self._torque.push(m.torque)
        return self.sample()

    @property
    def spin_speed(self) -> float:
        """Drive-shaft speed in rad/s (what the motor needs)."""
        return float(self.state[self.model.spin_index])

    def step(self, k: int, motor: MotorSample) -> RotorSample:
        """Advance t_k -> t_k+1 from the motor's sample of exchange k.

        Raises :class:`SimulationDiverged`, keeping the last good state and instant.
        """
        if k != self.k or motor.k != k:
            raise ValueError(f"rotor at exchange {self.k} got motor sample {motor.k} for exchange {k}")
        t0 = self.clock.time(self.k)
        if self.kind == STATIC_MOTOR:
            # Norton form of the static circuit: exact speed dependence, voltage extrapolated
            km, r = self.pd[1], self.pd[2]
            history = self._voltage
            history.push(motor.voltage)
            _, v_rate, v_curv = history.coefficients()
            torque_rate, torque_curv = km / r * v_rate, km / r * v_curv
            admittance = km * km / r
            speed_ref = motor.shaft_speed
        else:
            history = self._torque
            history.push(motor.torque)
            _, torque_rate, torque_curv = history.coefficients()
            admittance = 0.0
            speed_ref = 0.0
        last_good = self.state.copy()
        load = self._advance(self.state, t0, self.dt_sub, self.n_sub, motor.torque, torque_rate, torque_curv,
                             admittance, speed_ref, self.ps)
        mag = float(self.model.whirl_magnitude(self.state))
        problem = None
        if not (math.isfinite(mag) and math.isfinite(load)):  # load is NaN for any non-finite state
            problem = f"structure state became non-finite at t = {self.clock.time(self.k + 1):.6f} s"
        elif mag > self.whirl_limit:
            problem = (f"whirl {mag:.4g} beyond simulation.whirl_limit {self.whirl_limit:g} "
                       f"at t = {self.clock.time(self.k + 1):.6f} s")
        if problem:
            self.state[:] = last_good  # keep the last good state; k stays at the last good instant
            history.history.pop(0)
            raise SimulationDiverged(problem)
        self.k += 1
        return self.sample(mag)
