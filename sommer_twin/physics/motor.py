"""Permanent-magnet DC motor: the non-ideal (limited-power) drive.

Armature circuit (chapter Eq. 17 and 25)::

    L_m di_a/dt = V - k_m * omega - R_m * i_a,        tau = k_m * i_a

With ``inductance == 0`` the circuit is static (Section 3, Eq. 3 with the erratum fixed:
the denominator is R_m), so ``i_a = (V - k_m omega) / R_m`` and

    tau = (k_m / R_m) V - (k_m^2 / R_m) omega.

The drive can also be an ideal torque source (Section 4, open-loop torque), in which
case the input *is* the torque.  All quantities SI: V, A, N·m, rad/s, H, Ω.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from .compile import kernel

from .parameter_set import check, param

__all__ = [
    "MotorParameters",
    "TORQUE_SOURCE",
    "STATIC_MOTOR",
    "INDUCTIVE_MOTOR",
    "motor_derivative",
    "drive_array",
    "steady_current",
]

#: drive kinds (first entry of the drive parameter array)
TORQUE_SOURCE = 0
STATIC_MOTOR = 1
INDUCTIVE_MOTOR = 2


@dataclass(frozen=True)
class MotorParameters:
    """PMDC motor constants (Tables 2, 3 text and 5 of the chapter)."""

    torque_constant: float = param(0.5, "N·m/A", "k_m, torque (= back-emf) constant", "positive")
    resistance: float = param(5.0, "ohm", "R_m, armature resistance", "positive")
    inductance: float = param(0.01, "H", "L_m, armature inductance; 0 = static circuit", "nonnegative")

    def __post_init__(self):
        check(self, "drive.")

    @property
    def kind(self) -> int:
        return STATIC_MOTOR if self.inductance == 0.0 else INDUCTIVE_MOTOR

    @property
    def electrical_time_constant(self) -> float:
        """L_m / R_m in s (0 for the static circuit)."""
        return self.inductance / self.resistance

    @property
    def speed_damping(self) -> float:
        """k_m^2 / R_m in N·m·s: how steeply motor torque falls with speed."""
        return self.torque_constant**2 / self.resistance

    def no_load_speed(self, voltage: float) -> float:
        """Speed in rad/s at which the motor torque vanishes: V / k_m."""
        return voltage / self.torque_constant


def drive_array(motor: MotorParameters | None) -> np.ndarray:
    """Flat float64 array ``[kind, k_m, R_m, L_m]`` for the compiled kernels.

    ``None`` means an ideal torque source.
    """
    if motor is None:
        return np.array([TORQUE_SOURCE, 0.0, 1.0, 0.0])
    return np.array(
        [motor.kind, motor.torque_constant, motor.resistance, motor.inductance], dtype=np.float64
    )


@kernel
def steady_current(drive, voltage, speed):
    """Armature current of the static circuit in A: (V - k_m omega) / R_m."""
    return (voltage - drive[1] * speed) / drive[2]


@kernel
def motor_derivative(drive, current, command, speed):
    """Right-hand side of the armature circuit (Eq. 17/25).

    Parameters
    ----------
    drive : ndarray
        ``[kind, k_m, R_m, L_m]`` from :func:`drive_array`.
    current : float
        Armature current i_a in A (ignored by the static circuit and the torque source).
    command : float
        Terminal voltage V in V, or the torque in N·m for a torque source.
    speed : float
        Shaft speed omega in rad/s.

    Returns
    -------
    (di_dt, torque) : (float, float)
        Current derivative in A/s and electromagnetic torque on the shaft in N·m.
    """
    kind = int(drive[0])
    if kind == TORQUE_SOURCE:
        return 0.0, command
    km = drive[1]
    if kind == STATIC_MOTOR:
        return 0.0, km * (command - km * speed) / drive[2]
    return (command - km * speed - drive[2] * current) / drive[3], km * current
