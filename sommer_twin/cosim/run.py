"""Plain (ROS-free) co-simulation loop: the node protocol in one Python loop.

Used to measure the fidelity of the exchange scheme against the monolithic kernel,
and as the reference the ROS node set must reproduce value for value (at the nodes'
defaults: the armature coupling at 250 Hz, ``docs/timing.md``).
"""
from __future__ import annotations

import numpy as np

from ..physics.motor import STATIC_MOTOR, TORQUE_SOURCE
from ..simulation.profiles import InputProfile
from ..simulation.scenario import Scenario
from ..simulation.transient import TransientResult
from .steppers import (DEFAULT_COUPLING, DEFAULT_EXCHANGE_RATE_HZ, ExchangeClock, MotorStepper, SimulationDiverged,
                       StructureStepper)
from .voltage import SupplyLimits

__all__ = ["cosimulate"]


def cosimulate(scenario: Scenario, profile: InputProfile | float | None = None, duration: float | None = None,
               exchange_rate_hz: float = DEFAULT_EXCHANGE_RATE_HZ, limits: SupplyLimits | None = None,
               extrapolation_order: int = 2, coupling: str = DEFAULT_COUPLING,
               state_rate_hz: float = 0.0) -> TransientResult:
    """Run motor and structure steppers in lockstep; return the record of the state instants.

    The result has the same layout as :func:`~sommer_twin.simulation.transient.simulate`
    (states sampled at the exchange instants, or at ``state_rate_hz``), so summaries
    compare directly.

    Parameters
    ----------
    scenario : Scenario
    profile : InputProfile or float, optional
        The supply's target schedule (V, or N·m for a torque drive); the scenario's
        command by default.
    duration : float, optional
        s of simulated time (the scenario's by default).
    exchange_rate_hz : float
        Exchanges per simulated second (Hz; 250 by default, the nodes' default:
        :data:`~sommer_twin.cosim.steppers.DEFAULT_EXCHANGE_RATE_HZ`).
    limits : SupplyLimits, optional
        The supply's voltage and slew limits (none by default).
    extrapolation_order : int
        0, 1 or 2: the polynomial both sides extrapolate their peer's variable with.
    coupling : str
        What the structure takes from the drive, one of
        :data:`~sommer_twin.cosim.steppers.COUPLINGS` (see there).  In the
        ``"armature"`` coupling the record's armature current is the structure's (the
        current the shaft was driven with) and its drive torque follows from it and
        the applied voltage (Eq. 3/17/25); in ``"extrapolated"`` both are the motor's.
        ``"armature"`` by default.
    state_rate_hz : float
        Hz, the record's rate: 0 (default) the exchange instants; a whole multiple m of
        ``exchange_rate_hz`` adds the m - 1 instants inside each interval, the steppers'
        own states there (:attr:`~sommer_twin.cosim.steppers.StructureStepper.between`):
        what the nodes' state topics carry at that ``state_rate_hz``.  The exchange
        instants' values do not depend on it.
    """
    if profile is None:
        profile = InputProfile.constant(scenario.command)
    elif not isinstance(profile, InputProfile):
        profile = InputProfile.constant(float(profile))
    duration = scenario.settings.duration if duration is None else float(duration)
    clock = ExchangeClock.from_rate(exchange_rate_hz)
    records = clock.records(state_rate_hz)
    n = int(round(duration / clock.step))
    motor = MotorStepper(scenario, clock, limits, extrapolation_order, records)
    motor.supply.schedule(profile.times, profile.values)
    rotor = StructureStepper(scenario, clock, extrapolation_order, coupling, records)
    armature = rotor.coupling == "armature"
    m, r = motor.start(), rotor.start()
    n_states = len(scenario.state_names)
    size = n * records + 1
    states = np.empty((size, n_states))
    time = np.empty(size)
    command = np.empty(size)
    torque = np.empty(size)
    load = np.empty(size)
    # the record goes through Python lists, written to the arrays in blocks: one numpy
    # assignment per exchange and column costs more than the rest of the loop's Python
    columns = ([], [], [], [], [], [])  # time, structure state, current, command, drive torque, load torque
    t_col, s_col, i_col, u_col, tq_col, ld_col = (c.append for c in columns)
    written = 0

    def record(m, r):
        t_col(r.time)
        s_col(r.state)
        i_col(m.current)
        u_col(m.voltage)
        tq_col(m.torque)
        ld_col(r.load_torque)

    def record_armature(m, r):  # the drive torque follows after the loop, from the current
        t_col(r.time)
        s_col(r.state)
        i_col(r.armature_current)
        u_col(m.voltage)
        tq_col(0.0)
        ld_col(r.load_torque)

    if armature:
        record = record_armature

    def flush():
        nonlocal written
        end = written + len(columns[0])
        rows = slice(written, end)
        if end > written:
            time[rows] = columns[0]
            states[rows, :-1] = columns[1]
            states[rows, -1] = columns[2]
            command[rows] = columns[3]
            torque[rows] = columns[4]
            load[rows] = columns[5]
        for c in columns:
            c.clear()
        written = end

    record(m, r)
    status = 0
    j = 0
    motor_step, rotor_step = motor.step, rotor.step
    try:
        for j in range(1, n + 1):
            k = j - 1
            m_next = motor_step(k, r)  # Jacobi: both step from the samples of exchange k
            r = rotor_step(k, m)
            m = m_next
            if records > 1:  # the record instants inside the interval, before its end
                for mb, rb in zip(motor.between, rotor.between):
                    record(mb, rb)
            record(m, r)
            if j % 1024 == 0:
                flush()
    except SimulationDiverged:
        status = 1
        j -= 1
    flush()
    k = j * records + 1
    if armature:
        _armature_drive_torque(scenario, rotor.pd, command[:k], states[:k], torque[:k])
    return TransientResult(scenario=scenario, profile=profile, time=time[:k], states=states[:k],
                           command=command[:k], drive_torque=torque[:k], load_torque=load[:k], status=status)


def _armature_drive_torque(scenario: Scenario, pd: np.ndarray, command: np.ndarray, states: np.ndarray,
                           torque: np.ndarray) -> None:
    """Fill ``torque`` (N·m) with the drive torque of each recorded instant from the
    structure's armature current (the last column of ``states``, A), the applied command
    and the shaft speed: k_m i_a (Eq. 17/25), the command itself for a torque source.  The
    static circuit's current is its steady value under the applied voltage (Eq. 3), set
    in ``states`` as the monolithic record has it."""
    kind, km, resistance = int(pd[0]), pd[1], pd[2]
    if kind == TORQUE_SOURCE:
        torque[:] = command
        return
    if kind == STATIC_MOTOR:  # the kernels' own arithmetic (steady_current, motor_derivative)
        emf_drop = command - km * states[:, scenario.model.spin_index]
        states[:, -1] = emf_drop / resistance
        torque[:] = km * emf_drop / resistance
        return
    torque[:] = km * states[:, -1]
