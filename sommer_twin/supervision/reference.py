"""The vibration-free twin of a scenario: the speed its drive would give a rigid rotor.

The capture detector compares the measured speed with this reference, run on the same
applied command: what is missing is what the vibration swallows.  A static "speed for
this voltage" (V/k_m) would also call a rotor that is merely still accelerating
"captured"; the reference has the drive's own dynamics and the rotor's inertia, so a
fast ramp or the run-up after a step shows no deficit.

The model is the scenario's drive on a rigid rotor of the structure's spin inertia J
and spin damping b (Eq. 3, 17, 25 without the structure's load torque):

* inductive PMDC motor:  J w' = k_m i - b w,   L i' = V - k_m w - R i
* static PMDC motor:     J w' = (k_m / R)(V - k_m w) - b w
* ideal torque source:   J w' = T - b w

It is linear, so each exchange interval (the command linear between its values at the
ends, as the motor applies it) is stepped exactly with matrix exponentials (a
first-order hold).  Speeds rad/s, current A, commands V or N·m, times s.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

__all__ = ["FreeRunningModel"]


class FreeRunningModel:
    """Exact first-order-hold stepping of the vibration-free drive + rigid rotor.

    Parameters
    ----------
    scenario : Scenario
        Supplies the drive and the structure's ``spin_inertia`` and
        ``spin_damping_coefficient``.
    step : float
        Exchange interval h in s (the spacing of the samples it is fed).
    """

    def __init__(self, scenario, step: float):
        st, drive = scenario.structure, scenario.drive
        j, b = float(st.spin_inertia), float(st.spin_damping_coefficient)
        if drive is None:
            a = np.array([[-b / j]])
            bu = np.array([[1.0 / j]])
            self.kind = "torque"
        elif drive.inductance == 0.0:
            km, r = drive.torque_constant, drive.resistance
            a = np.array([[-(km * km / r + b) / j]])
            bu = np.array([[km / (r * j)]])
            self.kind = "static"
        else:
            km, r, ind = drive.torque_constant, drive.resistance, drive.inductance
            a = np.array([[-b / j, km / j], [-km / ind, -r / ind]])
            bu = np.array([[0.0], [1.0 / ind]])
            self.kind = "inductive"
        n = a.shape[0]
        m = np.zeros((n + 2, n + 2))
        m[:n, :n] = a * step
        m[:n, n:n + 1] = bu * step
        m[n, n + 1] = 1.0
        e = expm(m)
        self.phi = e[:n, :n]
        self.gamma0 = e[:n, n]
        self.gamma1 = e[:n, n + 1]
        self.step = step
        #: slowest time constant of the drive + rotor in s (how fast it closes a speed gap)
        self.time_constant = float(1.0 / min(abs(np.linalg.eigvals(a).real)))
        self.x = np.zeros(n)
        self._u = None

    @property
    def speed(self) -> float:
        """Vibration-free speed in rad/s at the latest sample."""
        return float(self.x[0])

    def reset(self, speed: float, current: float, command: float) -> None:
        """Start from a measured speed (rad/s), armature current (A) and command."""
        self.x[0] = speed
        if self.x.size > 1:
            self.x[1] = current
        self._u = float(command)

    def advance(self, commands) -> np.ndarray:
        """Step through the applied commands of successive exchange instants.

        Returns the reference speed (rad/s) at each of them.
        """
        out = np.empty(len(commands))
        x, phi, g0, g1 = self.x, self.phi, self.gamma0, self.gamma1
        u0 = self._u
        for k, u1 in enumerate(commands):
            u1 = float(u1)
            if u0 is None:
                u0 = u1
            x = phi @ x + g0 * u0 + g1 * (u1 - u0)
            out[k] = x[0]
            u0 = u1
        self.x, self._u = x, u0
        if not np.all(np.isfinite(out)):
            raise FloatingPointError("reference model became non-finite")
        return out

    def steady_speed(self, command: float) -> float:
        """The speed this model settles at under a constant command (rad/s)."""
        x = np.linalg.solve(np.eye(self.phi.shape[0]) - self.phi, (self.gamma0) * command)
        return float(x[0]) if math.isfinite(float(x[0])) else math.nan
