"""The twin as a plant for ROS-free supervised runs: the monolithic kernel, a control period at a time.

:class:`MonolithicPlant` integrates structure + drive with the compiled RK4 kernel (the
reference solution the node set matches to <= 0.06 %) and hands out the samples the
state topics would carry at each exchange instant, as :class:`~.detector.SampleBlock`
rows.  The terminal voltage goes through the motor node's own
:class:`~sommer_twin.cosim.voltage.VoltageSupply` (limits, slew, profile semantics):
applied at the exchange instants and linear in between, exactly as the motor stepper
applies it.  It also keeps the run's record (speed, whirl, command, energy drawn).
"""
from __future__ import annotations

import math

import numpy as np

from ..cosim.steppers import ExchangeClock
from ..cosim.voltage import OverspeedTrip, SupplyLimits, VoltageSupply
from ..physics.integrator import STATUS_NONFINITE
from ..physics.motor import drive_array
from .detector import SampleBlock

__all__ = ["MonolithicPlant", "PlantRecord"]


class PlantRecord:
    """What a supervised run did, sampled at the exchange instants (SI): time s, reported
    speed rad/s, whirl magnitude m or rad, applied command V or N·m, supply power W, drive
    (electromagnetic) torque N·m."""

    def __init__(self):
        self._t, self._w, self._a, self._u, self._p, self._q = [], [], [], [], [], []

    def add(self, t, speed, whirl, command, power, torque):
        self._t.append(t)
        self._w.append(speed)
        self._a.append(whirl)
        self._u.append(command)
        self._p.append(power)
        self._q.append(torque)

    def arrays(self):
        """(time, speed, whirl, command, power, torque) arrays."""
        cat = np.concatenate
        return cat(self._t), cat(self._w), cat(self._a), cat(self._u), cat(self._p), cat(self._q)


class MonolithicPlant:
    """The scenario's structure and drive, stepped one block of exchanges at a time.

    Parameters
    ----------
    scenario : Scenario
    exchange_rate_hz : float
        Sample (and command) rate in Hz; 1/rate must be a whole number of RK4 steps.
    limits : SupplyLimits, optional
        The motor's ``max_voltage`` and ``max_slew_v_per_s``.
    """

    def __init__(self, scenario, exchange_rate_hz: float = 1000.0, limits: SupplyLimits | None = None):
        self.scenario = scenario
        self.model = scenario.model
        self.clock = ExchangeClock.from_rate(exchange_rate_hz)
        h, dt = self.clock.step, scenario.settings.time_step
        self.substeps = max(1, int(round(h / dt)))
        self.dt = h / self.substeps
        self.supply = VoltageSupply(limits or SupplyLimits.for_machine(scenario))
        #: the drive's overspeed protection, checked at the end of each block (None: no rated speed)
        self.trip = OverspeedTrip.for_machine(scenario)
        #: ("error" | "info", text) the trip reported
        self.events: list = []
        self.state = scenario.initial_state()
        self.k = 0
        self.ps = scenario.structure.to_array()
        self.pd = drive_array(scenario.drive)
        self._run = self.model.kernels.run
        self._speed_idx = [w for _, w in self.model.spin_joint_index]
        self._whirl_idx = list(self.model.whirl_index)
        self.record = PlantRecord()
        self.energy = 0.0  #: J drawn from the supply (V i, or T w for a torque drive)
        self.diverged = False
        self._applied = self.supply.start(0.0)
        self.first_block = self._block(np.array([0.0]), self.state[None, :], np.array([self._applied]))

    @property
    def time(self) -> float:
        return self.clock.time(self.k)

    def _block(self, t, states, command) -> SampleBlock:
        current = states[:, -1] if self.scenario.drive is not None else np.zeros(t.size)
        return SampleBlock(t, command, current, states[:, self._speed_idx], states[:, self._whirl_idx])

    def advance(self, n_exchanges: int) -> SampleBlock:
        """Integrate ``n_exchanges`` exchange intervals; the samples at their ends."""
        h = self.clock.step
        t0 = self.time
        times = t0 + h * np.arange(n_exchanges + 1)
        volts = np.empty(n_exchanges + 1)
        volts[0] = self._applied
        for j in range(1, n_exchanges + 1):
            volts[j] = self.supply.advance(times[j], h)
        self._applied = float(volts[-1])
        t, s, u, tq, _, n, status = self._run(self.state, t0, self.dt, n_exchanges * self.substeps, self.substeps,
                                              times, volts, self.ps, self.pd)
        if status == STATUS_NONFINITE or n < n_exchanges + 1:
            self.diverged = True
            n = max(n, 1)
        t, s, u, tq = t[1:n], s[1:n], u[1:n], tq[1:n]
        #: (time s, composite states, applied command, drive torque N·m) of this advance's instants
        self.last = (t, s, u, tq)
        if t.size:
            self.state = s[-1].copy()
            self.k += t.size
            block = self._block(t, s, u)
            power = u * (block.current if self.scenario.drive is not None else block.joint_speed[:, 0])
            self.energy += float(np.sum(power)) * h
            self.record.add(t, s[:, self.model.reported_speed_index], self.model.whirl_magnitude(s[:, :-1]), u, power,
                            tq)
        else:
            block = self._block(t, s.reshape(0, self.state.size), u)
        mag = float(self.model.whirl_magnitude(self.state[:-1]))
        if not math.isfinite(mag) or mag > self.scenario.settings.whirl_limit:
            self.diverged = True
        if self.trip is not None:
            event = self.trip.check(float(self.state[self.model.spin_index]), self.supply, self.time)
            if event is not None:
                self.events.append(event)
        return block
