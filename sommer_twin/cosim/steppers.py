"""Split stepping of drive and structure for co-simulation (what the nodes run).

The motor and the rotor structure are advanced separately over exchange intervals
[t_k, t_k+1] of length h = 1/exchange_rate_hz; each holds its peer's coupling variable
only at the exchange instants.  The coupling scheme is Jacobi (both sides step
k -> k+1 from the values exchanged at t_k); each extrapolates its peer's variable with
an :class:`Extrapolator` of order ``extrapolation_order`` (2, quadratic through the
last three exchanged values, by default; 1 linear; 0 a zero-order hold).  The
**motor side** is the same in both couplings: it integrates the armature circuit
(Eq. 17/25) with the shaft speed extrapolated from the rotor's exchanged values, and
the terminal voltage linear between its applied values at t_k and t_k+1.  What the
**structure side** takes from the motor is the ``coupling`` (:data:`COUPLINGS`;
:data:`DEFAULT_COUPLING`, ``"armature"``, by default):

``"extrapolated"``
    The drive torque extrapolated from the motor's exchanged torques.  For the static
    circuit (L = 0) the torque is an algebraic function of speed, so the structure uses
    the motor's Norton form instead, tau_k + (k_m/R)(V(t) - V_k) - (k_m^2/R)(omega -
    omega_hat_k), which is exact (the voltage is extrapolated the same way); for an
    ideal torque source the "motor" is the command itself.  A zero-order hold every
    1 ms was measured ~1 % off on the Section 4 motor-driven escapes; quadratic
    extrapolation keeps every scenario's thresholds within 0.07 % of the monolithic
    kernel at 1 kHz, but loses them in proportion to the exchange interval below
    (Section 5 +0.66 %, Zone B beyond 3 % at 250 Hz: ``bench/bench_coupling.py``).

``"armature"`` (the default)
    The Norton form generalised to the inductive circuit: the structure integrates the
    drive's own equation alongside its own (Eq. 17/25, L_m di_a/dt = V - k_m omega -
    R_m i_a, tau = k_m i_a; Eq. 3 for the static circuit; the torque for a torque
    source), with the armature current i_a as a state of its step and the terminal
    voltage V(t) (or the torque command) extrapolated from the motor's exchanged
    values.  The electromagnetic torque then follows the true shaft speed inside the
    interval, so the power the drive delivers is the power the structure receives.
    Under a constant voltage (every threshold search) the split *is* the monolithic
    kernel, bit for bit at the exchange instants, at any exchange rate that is a whole
    number of time steps (:meth:`Extrapolator.difference_coefficients` extrapolates a
    constant exactly); inside a ramp it differs from it by rounding.  A voltage kink (a
    command landing, a ramp's end) costs the structure one or two intervals of
    extrapolated voltage (Jacobi: the motor's sample of t_k cannot hold a command that
    lands at t_k); with linear or quadratic extrapolation the voltage-time errors of those
    intervals sum to zero once the voltage holds again, so the charge they carry through
    the circuit does too (a hold, order 0, delays the step by half an interval).  The
    armature current the structure integrates is the twin's: it is in every
    :class:`RotorSample` (``armature_current``), and a rotor resuming a run resumes it.
    The motor's own integration (its published current and torque) stays a prediction
    from the extrapolated speed.  Starting each
    interval from the motor's current instead was measured to lose Section 4's Zone B at
    250 Hz (+2.9 %): the input shaft's speed oscillates at the torsional mode (~28 Hz)
    and no polynomial of past samples predicts it over 4 ms.

The default exchange rate, :data:`DEFAULT_EXCHANGE_RATE_HZ` (250 Hz), is the fidelity
table's (``docs/timing.md``, ``bench/bench_coupling.py``): in the armature coupling every
escape threshold of the table is within the bisection tolerance (2e-5) of the monolithic
kernel at 250 Hz as at 1 kHz, and the motor's predicted current on ``motor/state`` is
within 0.05 % (RMS) of the twin's in Section 5 (0.36 % at 100 Hz, 8-10 % against 18-46 %
in the driveline's Zones A and B); the scenarios' RK4 steps (0.1 and 0.2 ms) divide its
4 ms interval and the control period (0.02 s) is five intervals of it.

**The record between exchanges.**  With ``records_per_exchange`` m > 1 each stepper also
gives the states of the m - 1 instants t_k + j h/m inside the interval it just stepped
(:attr:`MotorStepper.between`, :attr:`StructureStepper.between`, j = 1 .. m - 1, oldest
first): what the state topics carry at a ``state_rate_hz`` above the exchange rate.  They
are the integration's own states, not interpolations: an instant j h/m is the end of the
first j n/m of the interval's n RK4 sub-steps (m must divide n), and those sub-steps are
the same arithmetic whether a kernel call ends there or runs on to t_k+1 -- so each is
computed by the same kernel from the interval's start, and the exchange samples are bit
for bit those of a run without the record.  What it costs: (m - 1)/2 intervals' RK4 work
per interval on each side, and the messages.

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
from ..physics.integrator import advance_motor_linear, coupled_kernel_for
from ..simulation.scenario import Scenario
from .voltage import SupplyLimits, VoltageSupply

__all__ = ["Extrapolator", "ExchangeClock", "MotorStepper", "StructureStepper", "MotorSample", "RotorSample",
           "ShaftSample", "SimulationDiverged", "Stepper", "COUPLINGS", "DEFAULT_COUPLING", "DEFAULT_EXCHANGE_RATE_HZ",
           "check_coupling"]

#: the structure side's couplings to the drive (module docstring)
COUPLINGS = ("extrapolated", "armature")
#: the coupling of the steppers, the plain loop and the nodes unless another is asked for
DEFAULT_COUPLING = "armature"
#: Hz, the exchange rate of the plain loop and the nodes unless another is asked for (module docstring);
#: ``sommer_twin.interface.parameters``' ``exchange_rate_hz`` default is the same number
DEFAULT_EXCHANGE_RATE_HZ = 250.0


def check_coupling(coupling: str) -> str:
    """``coupling`` if it is one of :data:`COUPLINGS`, else a ParameterError naming them."""
    if coupling not in COUPLINGS:
        raise ParameterError(f"coupling must be one of {', '.join(COUPLINGS)}, got {coupling!r}")
    return coupling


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

    def records(self, state_rate_hz: float) -> int:
        """Record instants per exchange interval, m, of the state topics at ``state_rate_hz``
        (Hz; 0: the exchange rate, m = 1): a ParameterError unless it is a whole multiple of
        the exchange rate whose instants are whole nanoseconds (every exchange is published:
        the peer steps on it, so the state topics never carry fewer instants than the exchange)."""
        rate = float(state_rate_hz)
        if rate == 0.0:
            return 1
        m = round(rate / self.rate_hz) if math.isfinite(rate) and rate > 0 else 0
        if not (m >= 1 and abs(m * self.rate_hz - rate) <= 1e-9 * rate and self.period_ns % m == 0):
            raise ParameterError(f"state_rate_hz must be 0 (the exchange rate) or a whole multiple (x1, x2, ...) of "
                                 f"exchange_rate_hz {self.rate_hz:g} Hz with whole nanoseconds between instants, "
                                 f"got {state_rate_hz!r}")
        return int(m)

    def clock_exchanges(self, clock_rate_hz: float) -> int:
        """Exchanges per ``/clock`` period at ``clock_rate_hz`` (Hz): a ParameterError unless
        the period 1/clock_rate_hz is a whole number (>= 1) of exchange intervals."""
        rate = float(clock_rate_hz)
        n = round(self.rate_hz / rate) if math.isfinite(rate) and rate > 0 else 0
        if not (n >= 1 and abs(n * rate - self.rate_hz) <= 1e-9 * self.rate_hz):
            raise ParameterError(f"clock_rate_hz must divide exchange_rate_hz {self.rate_hz:g} Hz (a /clock period of "
                                 f"a whole number of exchange intervals, {self.step:g} s), got {clock_rate_hz!r}")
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

    def difference_coefficients(self) -> tuple[float, float, float]:
        """:meth:`coefficients` computed from the backward differences d1 = v0 - v1 and
        d2 = v1 - v2 (rate (3 d1 - d2) / 2h, curvature (d1 - d2) / 2h^2): the same
        polynomial, whose rate and curvature are exactly zero for a constant history (the
        sums of :meth:`coefficients` leave a rounding residue, 3 v - 4 v + v != 0)."""
        v0 = self._v0
        order = self.order if self.order < self._n else self._n - 1
        if order <= 0:
            return v0, 0.0, 0.0
        h = self.h
        d1 = v0 - self._v1
        if order == 1:
            return v0, d1 / h, 0.0
        d2 = self._v1 - self._v2
        return v0, (3.0 * d1 - d2) / (2.0 * h), (d1 - d2) / (2.0 * h * h)


def _substeps(scenario: Scenario, h: float) -> int:
    return max(1, int(math.ceil(h / scenario.settings.time_step - 1e-9)))


def _per_record(n_sub: int, records: int, h: float) -> int:
    """RK4 sub-steps between two record instants (module docstring): a ParameterError
    unless ``records`` (m >= 1) divides the interval's ``n_sub`` sub-steps."""
    if int(records) != records or records < 1:
        raise ParameterError(f"records per exchange must be a whole number >= 1, got {records!r}")
    if n_sub % records:
        raise ParameterError(f"state_rate_hz: {records} record instants per exchange interval ({h:g} s) do not fall "
                             f"on its {n_sub} RK4 steps of {h / n_sub:g} s (simulation.time_step): ask for a rate "
                             f"whose instants do")
    return n_sub // int(records)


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
    armature_current : float
        A, the armature current i_a the structure integrates in the ``"armature"``
        coupling (what a resuming rotor needs besides ``state``); NaN in the
        ``"extrapolated"`` coupling, where the rotor holds no drive state.
    """

    __slots__ = ("k", "time", "state", "state_rate", "load_torque", "whirl_magnitude", "armature_current",
                 "_model", "_structure")

    def __init__(self, k: int, time: float, state: tuple, state_rate: tuple, load_torque: float,
                 whirl_magnitude: float, model, structure, armature_current: float = math.nan):
        self.k = k
        self.time = time
        self.state = state
        self.state_rate = state_rate
        self.load_torque = load_torque
        self.whirl_magnitude = whirl_magnitude
        self.armature_current = armature_current
        self._model = model
        self._structure = structure

    def __repr__(self) -> str:
        return (f"RotorSample(k={self.k}, time={self.time!r}, state={self.state!r}, "
                f"load_torque={self.load_torque!r}, whirl_magnitude={self.whirl_magnitude!r}, "
                f"armature_current={self.armature_current!r})")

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
                 extrapolation_order: int = 2, records_per_exchange: int = 1):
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
        #: m, record instants per exchange interval (module docstring), and RK4 sub-steps between two
        self.records_per_exchange = int(records_per_exchange)
        self._per_record = _per_record(self.n_sub, records_per_exchange, clock.step)
        #: the samples of the record instants inside the interval last stepped, oldest first (m > 1)
        self.between: list = []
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
        self.between = []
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
        if self.records_per_exchange > 1:
            self.between = self._between(k, t0, i0, v0, v1, omega, rate, curvature)
        # charge by the trapezoid rule, shaft angle exactly for the speed polynomial
        self.charge += 0.5 * (i0 + i1) * h
        self.shaft_angle += omega * h + rate * h * h / 2.0 + curvature * self._h3 / 3.0
        self.current = i1 = float(i1)
        self.speed = speed_end
        self.voltage = v1
        self.torque = torque = float(torque)
        self.k = k = k + 1
        return MotorSample(k, k * self._period_ns * 1e-9, self.charge, self.shaft_angle, i1, speed_end, v1, torque)

    def _between(self, k, t0, i0, v0, v1, omega, rate, curvature) -> list:
        """The samples at the record instants t_k + j h/m, j = 1 .. m - 1, of the interval
        being stepped (module docstring): the current from the same kernel over the first
        j n/m sub-steps, the speed and angle of the speed polynomial, the voltage linear from
        ``v0`` to ``v1`` (V) as the kernel takes it, the charge by the trapezoid rule from t_k."""
        m, h, out = self.records_per_exchange, self._h, []
        base_ns = k * self._period_ns
        for j in range(1, m):
            tau = j * h / m
            voltage = v0 + (v1 - v0) * (j / m)
            speed = omega + (rate + curvature * tau) * tau
            if self.kind == INDUCTIVE_MOTOR:
                current, torque = advance_motor_linear(i0, t0, self.dt_sub, j * self._per_record, t0 + h, v0, v1,
                                                       omega, rate, curvature, self.pd)
            else:
                torque = self._torque(i0, voltage, speed)
                current = (voltage - self.pd[1] * speed) / self.pd[2] if self.kind == STATIC_MOTOR else 0.0
            angle = self.shaft_angle + omega * tau + rate * tau * tau / 2.0 + curvature * tau ** 3 / 3.0
            out.append(MotorSample(k, (base_ns + j * self._period_ns // m) * 1e-9, self.charge + 0.5 * (i0 + current) * tau,
                                   angle, float(current), speed, voltage, float(torque)))
        return out


class StructureStepper:
    """The structure side: one of the rotor models, driven by the exchanged torque
    (``coupling="extrapolated"``) or by the drive's equation under the exchanged terminal
    voltage (``"armature"``; module docstring).

    ``state`` is the structure state (the model's ``state_names``); in the armature
    coupling it is the leading part of :attr:`drive_state`, the monolithic layout
    (structure states, then the armature current in A) the step advances.
    """

    def __init__(self, scenario: Scenario, clock: ExchangeClock, extrapolation_order: int = 2,
                 coupling: str = DEFAULT_COUPLING, records_per_exchange: int = 1):
        self.scenario = scenario
        self.clock = clock
        self._period_ns = clock.period_ns
        self.model = model = scenario.model
        self.coupling = check_coupling(coupling)
        self._armature = coupling == "armature"
        self._torque = Extrapolator(extrapolation_order, clock.step)
        self._voltage = Extrapolator(extrapolation_order, clock.step)
        self.ps = scenario.structure.to_array()
        self.pd = drive_array(scenario.drive)
        self.kind = int(self.pd[0])
        self._advance = model.kernels.advance_structure
        self._advance_coupled = coupled_kernel_for(model.derivative, self.kind)
        self._derivative = model.derivative
        self.n_sub = _substeps(scenario, clock.step)
        self.dt_sub = clock.step / self.n_sub
        #: m, record instants per exchange interval (module docstring), and RK4 sub-steps between two
        self.records_per_exchange = int(records_per_exchange)
        self._per_record = _per_record(self.n_sub, records_per_exchange, clock.step)
        #: the samples of the record instants inside the interval last stepped, oldest first (m > 1)
        self.between: list = []
        #: structure state and armature current (A), the monolithic layout; ``state`` is a view of its structure part
        self.drive_state = np.array(scenario.initial_state(), dtype=np.float64)
        self.state = self.drive_state[:-1]
        self._n = self.state.shape[0]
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
        current = float(self.drive_state[-1]) if self._armature else math.nan
        return RotorSample(k, k * self._period_ns * 1e-9, tuple(state_list), tuple(ds.tolist()), load,
                           whirl_magnitude, self.model, self.scenario.structure, current)

    def resume(self, k: int, own, earlier_peer=()) -> RotorSample:
        """Continue from this rotor's published state ``own`` at exchange ``k`` (a rotor
        node rejoining).

        ``own`` is the full structure state (exact: every state is on ``rotor/state`` and
        ``rotor/whirl``), followed in the armature coupling by the armature current in A
        (the sample's ``armature_current``: the monolithic layout, ``scenario.state_names``);
        ``earlier_peer`` are the motor's samples just before ``k`` (oldest first), which
        restore the torque (or voltage) extrapolation exactly.
        """
        own = np.asarray(own, dtype=np.float64).ravel()
        n = self._n
        if self._armature:
            if own.shape[0] != n + 1:
                raise ValueError(f"the armature coupling resumes from {n} structure states and the armature "
                                 f"current ({n + 1} values), got {own.shape[0]}")
            self.drive_state[:] = own
        elif own.shape[0] in (n, n + 1):
            self.state[:] = own[:n]
        else:
            raise ValueError(f"a rotor resumes from {n} structure states, got {own.shape[0]}")
        self.k = int(k)
        self.between = []
        self._torque.clear()
        self._voltage.clear()
        for m in earlier_peer:
            if self._armature or self.kind == STATIC_MOTOR:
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
        if self._armature:
            return self._step_armature(k, motor.voltage)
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
        if self.records_per_exchange > 1:
            self.between = self._between(k, last_good, lambda s, n: self._advance(
                s, t0, self.dt_sub, n, motor.torque, torque_rate, torque_curv, admittance, speed_ref, self.ps))
        self.k = k + 1
        return self.sample(mag, state_list)

    def _between(self, k: int, start: np.ndarray, advance) -> list:
        """The samples at the record instants t_k + j h/m, j = 1 .. m - 1, of the interval
        just stepped from ``start`` (module docstring): ``advance(s, n)`` runs the interval's
        kernel over its first ``n`` sub-steps on ``s`` in place; the load torque and rates
        are the model's of each state (as :meth:`sample` reads them)."""
        m, out = self.records_per_exchange, []
        base_ns = k * self._period_ns
        work, n, ds = np.empty_like(start), self._n, np.empty(self._n)
        for j in range(1, m):
            work[:] = start
            advance(work, j * self._per_record)
            state_list = work.tolist()
            current = state_list.pop() if self._armature else math.nan
            if not self._armature:
                state_list = state_list[:n]
            load = float(self._derivative(0.0, work[:n], 0.0, self.ps, ds))
            out.append(RotorSample(k, (base_ns + j * self._period_ns // m) * 1e-9, tuple(state_list),
                                   tuple(ds.tolist()), load, float(self._magnitude(state_list)), self.model,
                                   self.scenario.structure, current))
        return out

    def _step_armature(self, k: int, voltage: float) -> RotorSample:
        """The armature coupling's step t_k -> t_k+1: structure and drive state together
        (:func:`~sommer_twin.physics.integrator.generic_advance_coupled`) under the
        terminal voltage (V, or the torque command in N·m) extrapolated from the motor's
        exchanged values, the newest ``voltage`` of exchange k."""
        history = self._voltage
        history.push(voltage)
        v0, v_rate, v_curv = history.difference_coefficients()
        full = self.drive_state
        last_good = full.copy()
        ds = self._ds
        load = self._advance_coupled(full, k * self._period_ns * 1e-9, self.dt_sub, self.n_sub, v0, v_rate, v_curv,
                                     self.ps, self.pd, ds)
        full_list = full.tolist()
        current = full_list.pop()
        mag = float(self._magnitude(full_list))
        if not (mag <= self.whirl_limit and math.isfinite(load)):  # load is NaN for any non-finite state
            if not (math.isfinite(mag) and math.isfinite(load)):
                problem = f"structure state became non-finite at t = {self.clock.time(k + 1):.6f} s"
            else:
                problem = (f"whirl {mag:.4g} beyond simulation.whirl_limit {self.whirl_limit:g} "
                           f"at t = {self.clock.time(k + 1):.6f} s")
            full[:] = last_good  # keep the last good state; k stays at the last good instant
            history.pop()
            raise SimulationDiverged(problem)
        if self.records_per_exchange > 1:
            t0, rates = k * self._period_ns * 1e-9, np.empty(self._n)
            self.between = self._between(k, last_good, lambda s, n: self._advance_coupled(
                s, t0, self.dt_sub, n, v0, v_rate, v_curv, self.ps, self.pd, rates))
        self.k = k = k + 1
        self.load_torque = load = float(load)
        return RotorSample(k, k * self._period_ns * 1e-9, tuple(full_list), tuple(ds.tolist()), load, mag,
                           self.model, self.scenario.structure, current)
