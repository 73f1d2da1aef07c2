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
from typing import NamedTuple, Protocol

import numpy as np

from ..physics.motor import INDUCTIVE_MOTOR, STATIC_MOTOR, TORQUE_SOURCE, drive_array
from ..physics.parameter_set import ParameterError
from ..physics.integrator import advance_motor_linear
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

    def exchanges(self, period: float, name: str = "control_period") -> int:
        """Exchanges in ``period`` s; a ParameterError naming ``name`` unless it is a whole number >= 1."""
        n = round(float(period) / self.step) if math.isfinite(period) else 0
        if not (n >= 1 and abs(n * self.step - period) <= 1e-9 * max(1.0, period)):
            raise ParameterError(f"{name} must be a whole number (>= 1) of exchange intervals "
                                 f"({self.step:g} s), got {period!r}")
        return int(n)


class Extrapolator:
    """Polynomial extrapolation of an exchanged variable from its last samples.

    ``order`` 0 is a zero-order hold, 1 linear, 2 quadratic through the last three
    exchange instants; fewer samples (at start-up) lower the order.  ``coefficients``
    returns ``(v0, rate, curvature)`` of ``v0 + rate tau + curvature tau^2`` in
    ``tau = t - t_k``.  The last three values are kept in three slots rather than a
    list: this runs twice per exchange on the lockstep's hot path.
    """

    __slots__ = ("order", "h", "_v0", "_v1", "_v2", "_n", "_dropped", "_grew")

    def __init__(self, order: int, step: float):
        if order not in (0, 1, 2):
            raise ParameterError(f"extrapolation_order must be 0, 1 or 2, got {order!r}")
        self.order = order
        self.h = step
        self._v0 = self._v1 = self._v2 = self._dropped = 0.0
        self._n = 0
        self._grew = None  # None: nothing to undo

    @property
    def history(self) -> list[float]:
        """The kept values, newest first (at most three)."""
        return [self._v0, self._v1, self._v2][:self._n]

    def push(self, value: float) -> None:
        self._dropped = self._v2
        self._v2, self._v1, self._v0 = self._v1, self._v0, float(value)
        self._grew = self._n < 3
        if self._grew:
            self._n += 1

    def pop(self) -> None:
        """Undo the last :meth:`push` (a step that failed): the history is as it was before."""
        if self._grew is None:
            raise IndexError("Extrapolator.pop: no push to undo")
        self._v0, self._v1, self._v2 = self._v1, self._v2, self._dropped
        if self._grew:
            self._n -= 1
        self._grew = None

    def clear(self) -> None:
        self._n = 0
        self._grew = None

    def coefficients(self) -> tuple[float, float, float]:
        v0 = self._v0
        order = self.order if self.order < self._n else self._n - 1
        if order <= 0:
            return v0, 0.0, 0.0
        h = self.h
        if order == 1:
            return v0, (v0 - self._v1) / h, 0.0
        v1, v2 = self._v1, self._v2
        curvature = (v0 - 2.0 * v1 + v2) / (2.0 * h * h)
        return v0, (3.0 * v0 - 4.0 * v1 + v2) / (2.0 * h), curvature


def _substeps(scenario: Scenario, h: float) -> int:
    return max(1, int(math.ceil(h / scenario.settings.time_step - 1e-9)))


class MotorSample(NamedTuple):
    """Motor outputs at one exchange instant (SI): what ``motor/state`` carries."""

    k: int
    time: float  #: s
    charge: float  #: C
    shaft_angle: float  #: rad
    current: float  #: A
    shaft_speed: float  #: rad/s, the speed the armature circuit used at this instant
    voltage: float  #: V (or the torque command, N·m, for a torque source)
    torque: float  #: N·m


class ShaftSample(NamedTuple):
    """What the motor needs of the rotor at one exchange instant: the drive-shaft speed
    (the first joint of ``rotor/state``)."""

    k: int
    time: float  #: s
    shaft_speed: float  #: rad/s


class RotorSample:
    """Structure outputs at one exchange instant (SI): the full state and load torque,
    and what ``rotor/state`` and ``rotor/whirl`` carry.

    The topic arrays are derived from the state when asked for (the plain co-simulation
    loop never asks); :meth:`joint_state` and :meth:`whirl_state` give them in one call
    each, the properties one array each.

    Attributes
    ----------
    k : int
        Exchange index.
    time : float
        t_k, s.
    state : tuple of float
        Structure state in the model's ``state_names`` order.
    state_rate : tuple of float
        Its time derivative at t_k under zero drive torque (what the whirl rates are read from).
    load_torque : float
        N·m on the drive shaft.
    whirl_magnitude : float
        m (radius) or rad (|twist|).
    """

    __slots__ = ("k", "time", "state", "state_rate", "load_torque", "whirl_magnitude", "_model", "_structure")

    def __init__(self, k: int, time: float, state: tuple, state_rate: tuple, load_torque: float,
                 whirl_magnitude: float, model, structure):
        self.k = k
        self.time = time
        self.state = state
        self.state_rate = state_rate
        self.load_torque = load_torque
        self.whirl_magnitude = whirl_magnitude
        self._model = model
        self._structure = structure

    def __repr__(self) -> str:
        return (f"RotorSample(k={self.k}, time={self.time!r}, state={self.state!r}, "
                f"load_torque={self.load_torque!r}, whirl_magnitude={self.whirl_magnitude!r})")

    @property
    def shaft_speed(self) -> float:
        """Drive-shaft speed in rad/s (the first spin joint)."""
        return self.state[self._model.spin_index]

    def joint_state(self) -> tuple[tuple, tuple, tuple]:
        """``rotor/state`` arrays: (angles rad, speeds rad/s, efforts N·m) of the spin joints."""
        return self._model.joint_state(self.state, self.load_torque, self._structure)

    def whirl_state(self) -> tuple[tuple, tuple]:
        """``rotor/whirl`` arrays: coordinates (m, rad) and their rates (m/s, rad/s)."""
        return self._model.whirl_state(self.state, self.state_rate)

    @property
    def joint_position(self) -> tuple:
        """rad, spin joints of ``rotor/state``."""
        return self.joint_state()[0]

    @property
    def joint_velocity(self) -> tuple:
        """rad/s, spin joints of ``rotor/state``."""
        return self.joint_state()[1]

    @property
    def joint_effort(self) -> tuple:
        """N·m, spin joints of ``rotor/state``."""
        return self.joint_state()[2]

    @property
    def whirl_position(self) -> tuple:
        """m or rad, the whirl coordinates of ``rotor/whirl``."""
        return self.whirl_state()[0]

    @property
    def whirl_velocity(self) -> tuple:
        """m/s or rad/s."""
        return self.whirl_state()[1]


class Stepper(Protocol):
    """The stepping contract of both sides of the lockstep pair."""

    k: int

    def start(self): ...

    def step(self, k: int, peer_sample): ...

    def resume(self, k: int, own, earlier_peer=()): ...


class MotorStepper:
    """The drive side: armature circuit (or torque source) plus its voltage supply."""

    def __init__(self, scenario: Scenario, clock: ExchangeClock, limits: SupplyLimits | None = None,
                 extrapolation_order: int = 2):
        self.scenario = scenario
        self._speed = Extrapolator(extrapolation_order, clock.step)
        self.clock = clock
        self._period_ns = clock.period_ns
        self._h = clock.step
        self._h3 = self._h**3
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
        #: the drive's overspeed protection (:class:`~sommer_twin.cosim.voltage.OverspeedTrip`,
        #: checked on the rotor's drive-shaft speed at each exchange), None: none
        self.trip = None
        #: ("error" | "info", text) the trip reported, for the node to take
        self.events: list = []

    def start(self) -> MotorSample:
        """Outputs at t_0 from the initial state and the supply's first target."""
        self.voltage = self.supply.start(0.0)
        self.torque = self._torque(self.current, self.voltage, self.speed)
        if self.kind == STATIC_MOTOR:
            self.current = (self.voltage - self.pd[1] * self.speed) / self.pd[2]
        return self.sample()

    def resume(self, k: int, own: MotorSample, earlier_peer=()) -> MotorSample:
        """Continue from this motor's published sample ``own`` of exchange ``k`` (a motor
        node rejoining a running twin).

        ``earlier_peer`` are the rotor's samples (anything with ``shaft_speed``, rad/s) of
        the exchanges just before ``k``, oldest first: with them the speed extrapolation
        carries on exactly as if the stepper had never stopped.  The supply applies the
        sample's voltage and holds it as its target from t_k on: the commands the lost
        process had received are on no topic.
        """
        if int(own.k) != int(k):
            raise ValueError(f"motor sample of exchange {own.k} offered to resume at {k}")
        self.k = int(k)
        self.charge, self.shaft_angle = float(own.charge), float(own.shaft_angle)
        self.current, self.speed = float(own.current), float(own.shaft_speed)
        self.voltage, self.torque = float(own.voltage), float(own.torque)
        self.supply.applied = self.voltage
        self.supply.command(self.voltage, "the rejoin", self.clock.time(self.k))
        self._speed.clear()
        for peer in earlier_peer:
            self._speed.push(peer.shaft_speed)
        return self.sample()

    def _torque(self, current, voltage, speed):
        if self.kind == TORQUE_SOURCE:
            return voltage
        if self.kind == STATIC_MOTOR:
            return self.pd[1] * (voltage - self.pd[1] * speed) / self.pd[2]
        return self.pd[1] * current

    def sample(self) -> MotorSample:
        k = self.k
        return MotorSample(k, k * self._period_ns * 1e-9, self.charge, self.shaft_angle, self.current,
                           self.speed, self.voltage, self.torque)

    def step(self, k: int, rotor) -> MotorSample:
        """Advance t_k -> t_k+1 from the rotor's sample of exchange k (anything with
        ``k`` and ``shaft_speed`` in rad/s: a :class:`RotorSample` or :class:`ShaftSample`).

        Raises :class:`SimulationDiverged` (keeping the last good state and instant) if
        the armature current or torque turns non-finite.
        """
        if k != self.k or rotor.k != k:
            raise ValueError(f"motor at exchange {self.k} got the rotor's sample {rotor.k} for exchange {k}")
        h = self._h
        t0 = k * self._period_ns * 1e-9
        speed = self._speed
        speed.push(rotor.shaft_speed)
        omega, rate, curvature = speed.coefficients()
        v0 = self.voltage
        supply = self.supply
        if self.trip is not None:
            event = self.trip.check(rotor.shaft_speed, supply, t0)
            if event is not None:
                self.events.append(event)
        applied = supply.applied
        v1 = supply.advance(t0 + h, h)
        i0 = self.current
        speed_end = omega + (rate + curvature * h) * h
        if self.kind == INDUCTIVE_MOTOR:
            i1, torque = advance_motor_linear(i0, t0, self.dt_sub, self.n_sub, t0 + h, v0, v1, omega, rate,
                                              curvature, self.pd)
        else:
            torque = self._torque(i0, v1, speed_end)
            i1 = (v1 - self.pd[1] * speed_end) / self.pd[2] if self.kind == STATIC_MOTOR else 0.0
        if not (math.isfinite(i1) and math.isfinite(torque)):
            speed.pop()  # forget this step's speed: the state stays at t_k
            supply.applied = applied
            raise SimulationDiverged(f"armature state became non-finite at t = {self.clock.time(k + 1):.6f} s")
        # charge by the trapezoid rule, shaft angle exactly for the speed polynomial
        self.charge += 0.5 * (i0 + i1) * h
        self.shaft_angle += omega * h + rate * h * h / 2.0 + curvature * self._h3 / 3.0
        self.current = i1 = float(i1)
        self.speed = speed_end
        self.voltage = v1
        self.torque = torque = float(torque)
        self.k = k = k + 1
        return MotorSample(k, k * self._period_ns * 1e-9, self.charge, self.shaft_angle, i1, speed_end, v1, torque)


class StructureStepper:
    """The structure side: one of the rotor models, driven by the exchanged torque."""

    def __init__(self, scenario: Scenario, clock: ExchangeClock, extrapolation_order: int = 2):
        self.scenario = scenario
        self.clock = clock
        self._period_ns = clock.period_ns
        self.model = model = scenario.model
        self._torque = Extrapolator(extrapolation_order, clock.step)
        self._voltage = Extrapolator(extrapolation_order, clock.step)
        self.ps = scenario.structure.to_array()
        self.pd = drive_array(scenario.drive)
        self.kind = int(self.pd[0])
        self._advance = model.kernels.advance_structure
        self._derivative = model.derivative
        self.n_sub = _substeps(scenario, clock.step)
        self.dt_sub = clock.step / self.n_sub
        self.state = np.array(scenario.initial_state()[:-1], dtype=np.float64)
        self.k = 0
        self.load_torque = 0.0
        self._ds = np.zeros_like(self.state)
        self.whirl_limit = scenario.settings.whirl_limit
        w = model.whirl_index
        #: whirl magnitude from the state as a list: |twist| or the radius of the first two coordinates
        self._magnitude = ((lambda s, i=w[0]: abs(s[i])) if len(w) == 1
                           else (lambda s, i=w[0], j=w[1]: math.hypot(s[i], s[j])))

    def start(self) -> RotorSample:
        """Outputs at t_0 (the load torque does not depend on the drive torque)."""
        return self.sample()

    def sample(self, whirl_magnitude: float | None = None, state_list=None) -> RotorSample:
        """The outputs at the present instant t_k (also fills the load torque).

        ``whirl_magnitude`` and ``state_list`` (the state as a list of floats), when the
        caller has them already, save recomputing them.
        """
        s, ds = self.state, self._ds
        self.load_torque = load = float(self._derivative(0.0, s, 0.0, self.ps, ds))
        if state_list is None:
            state_list = s.tolist()
        if whirl_magnitude is None:
            whirl_magnitude = float(self._magnitude(state_list))
        k = self.k
        return RotorSample(k, k * self._period_ns * 1e-9, tuple(state_list), tuple(ds.tolist()), load,
                           whirl_magnitude, self.model, self.scenario.structure)

    def resume(self, k: int, own, earlier_peer=()) -> RotorSample:
        """Continue from this rotor's published state ``own`` at exchange ``k`` (a rotor
        node rejoining).

        ``own`` is the full structure state (exact: every state is on ``rotor/state`` and
        ``rotor/whirl``); ``earlier_peer`` are the motor's samples just before ``k`` (oldest
        first), which restore the torque (or voltage) extrapolation exactly.
        """
        self.k = int(k)
        self.state[:] = np.asarray(own, dtype=np.float64)
        self._torque.clear()
        self._voltage.clear()
        for m in earlier_peer:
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
        t0 = k * self._period_ns * 1e-9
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
        state = self.state
        last_good = state.copy()
        load = self._advance(state, t0, self.dt_sub, self.n_sub, motor.torque, torque_rate, torque_curv,
                             admittance, speed_ref, self.ps)
        state_list = state.tolist()
        mag = float(self._magnitude(state_list))
        if not (mag <= self.whirl_limit and math.isfinite(load)):  # load is NaN for any non-finite state
            if not (math.isfinite(mag) and math.isfinite(load)):
                problem = f"structure state became non-finite at t = {self.clock.time(k + 1):.6f} s"
            else:
                problem = (f"whirl {mag:.4g} beyond simulation.whirl_limit {self.whirl_limit:g} "
                           f"at t = {self.clock.time(k + 1):.6f} s")
            state[:] = last_good  # keep the last good state; k stays at the last good instant
            history.pop()
            raise SimulationDiverged(problem)
        self.k = k + 1
        return self.sample(mag, state_list)
