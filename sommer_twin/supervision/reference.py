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

from ..physics.compile import kernel

__all__ = ["FreeRunningModel", "foh_steps", "expm_small"]

#: Taylor terms of :func:`expm_small` once scaled to a norm <= 1/2: the remainder is below
#: 0.5**19 / 19! ~ 2e-23, far under double precision
_TAYLOR_TERMS = 18


def expm_small(m: np.ndarray) -> np.ndarray:
    """exp(m) of a small square matrix (the reference's 2 x 2 to 4 x 4 first-order-hold
    blocks): scaling and squaring with a Taylor series, to double precision (tested against
    ``scipy.linalg.expm``).  It keeps scipy.linalg (~0.2 s to import) out of the start of
    every process that runs a detector -- a quarter of ``sommer-twin detect``'s wall time
    on a 70 s bag."""
    m = np.asarray(m, dtype=float)
    norm = float(np.max(np.sum(np.abs(m), axis=1))) if m.size else 0.0
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    a = m / (2.0 ** squarings)
    term, out = np.eye(m.shape[0]), np.eye(m.shape[0])
    for k in range(1, _TAYLOR_TERMS + 1):
        term = term @ a / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


@kernel
def foh_steps(x, phi, g0, g1, u_prev, commands, out):
    """x_{k+1} = phi x_k + g0 u_k + g1 (u_{k+1} - u_k) over ``commands``; speeds into ``out``."""
    n = x.shape[0]
    tmp = np.empty(n)
    u0 = u_prev
    for k in range(commands.shape[0]):
        u1 = commands[k]
        for i in range(n):
            acc = g0[i] * u0 + g1[i] * (u1 - u0)
            for j in range(n):
                acc += phi[i, j] * x[j]
            tmp[i] = acc
        for i in range(n):
            x[i] = tmp[i]
        out[k] = x[0]
        u0 = u1
    return u0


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
        e = expm_small(m)
        self.phi = np.ascontiguousarray(e[:n, :n])
        self.gamma0 = np.ascontiguousarray(e[:n, n])
        self.gamma1 = np.ascontiguousarray(e[:n, n + 1])
        self.step = step
        #: slowest time constant of the drive + rotor in s (how fast it closes a speed gap)
        self.time_constant = float(1.0 / min(abs(np.linalg.eigvals(a).real)))
        self.x = np.zeros(n)
        self._u = None

    @property
    def last_command(self) -> float | None:
        """The command (V or N·m) of the latest sample, the start of the next interval's
        first-order hold (None before any)."""
        return self._u

    def stepped_to(self, command: float) -> None:
        """The state :attr:`x` was advanced in place through samples whose last command was
        ``command`` (V or N·m) -- by a fused kernel that steps this model inside a larger
        computation (the detector's :func:`~.detector_kernels.period_evidence`)."""
        self._u = float(command)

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
        commands = np.ascontiguousarray(commands, dtype=np.float64)
        out = np.empty(commands.size)
        if commands.size == 0:
            return out
        u0 = float(commands[0]) if self._u is None else self._u
        self._u = float(foh_steps(self.x, self.phi, self.gamma0, self.gamma1, u0, commands, out))
        if not np.all(np.isfinite(out)):
            raise FloatingPointError("reference model became non-finite")
        return out

    def steady_speed(self, command: float) -> float:
        """The speed this model settles at under a constant command (rad/s)."""
        x = np.linalg.solve(np.eye(self.phi.shape[0]) - self.phi, (self.gamma0) * command)
        return float(x[0]) if math.isfinite(float(x[0])) else math.nan
