"""Rigid rotor on anisotropic bearings with an unbalanced disc (chapter Section 3).

A rigid shaft of length ``l`` rests on two identical anisotropic bearings (stiffness
K_x, K_y and damping R_x, R_y at each end) and carries a disc at l_1 from the left
bearing (l_2 from the right).  Four whirl coordinates (x, y: disc centre in m;
phi_x, phi_y: tilts in rad) plus the spin angle theta.  Equations of motion are Eq. 8
(Eq. 2 at constant speed) with the erratum that the gyroscopic terms use theta_dot.
The geometric factors are written with l_2 - l_1 (the chapter's l/3) and
l_1^2 + l_2^2 (its 5 l^2 / 9), so other disc positions work too.

The unbalance terms couple x_ddot, y_ddot and theta_ddot.  Eliminating x_ddot and
y_ddot from the spin equation of Eq. 8 gives the exact, closed form

    I_p theta_ddot = tau - R_b theta_dot + e (F_x sin(theta+phi) - F_y cos(theta+phi))

where F_x, F_y are the bearing and damping forces on the disc; x_ddot and y_ddot
follow from it.  This is the consistent 3x3 solve, done once by hand.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from .compile import kernel

from .structure import StructureModel
from .parameter_set import check, param

__all__ = ["LateralRotorParameters", "derivative", "MODEL"]



@dataclass(frozen=True)
class LateralRotorParameters:
    """Table 1 of the chapter (SI units)."""

    left_span: float = param(0.3, "m", "l_1, left bearing to disc", "positive")
    right_span: float = param(0.6, "m", "l_2, disc to right bearing", "positive")
    disc_mass: float = param(15.0, "kg", "m, disc mass", "positive")
    polar_inertia: float = param(0.48, "kg·m²", "I_p, disc polar moment of inertia", "positive")
    diametral_inertia: float = param(0.24, "kg·m²", "I_d, disc diametral moment of inertia", "positive")
    eccentricity: float = param(0.001, "m", "e, disc mass-centre eccentricity", "nonnegative")
    unbalance_phase: float = param(0.0, "rad", "varphi, initial phase of the mass centre")
    disc_damping: float = param(20.0, "N·s/m", "R_e, translational aerial damping on the disc", "nonnegative")
    disc_tilt_damping: float = param(1.0, "N·m·s/rad", "R_ephi, rotational aerial damping", "nonnegative")
    bearing_damping_x: float = param(5.0, "N·s/m", "R_x, bearing damping in x (each end)", "nonnegative")
    bearing_damping_y: float = param(10.0, "N·s/m", "R_y, bearing damping in y (each end)", "nonnegative")
    bearing_stiffness_x: float = param(20000.0, "N/m", "K_x, bearing stiffness in x (each end)", "positive")
    bearing_stiffness_y: float = param(40000.0, "N/m", "K_y, bearing stiffness in y (each end)", "positive")
    spin_damping: float = param(0.0005, "N·m·s/rad", "R_b, spin (bearing/motor) viscous resistance", "nonnegative")

    def __post_init__(self):
        check(self, "structure.")

    @property
    def shaft_length(self) -> float:
        return self.left_span + self.right_span

    @property
    def coupling_arm(self) -> float:
        """l_2 - l_1 in m (the chapter's l/3)."""
        return self.right_span - self.left_span

    @property
    def tilt_arm_squared(self) -> float:
        """l_1^2 + l_2^2 in m^2 (the chapter's 5 l^2 / 9)."""
        return self.left_span**2 + self.right_span**2

    @property
    def spin_inertia(self) -> float:
        return self.polar_inertia

    @property
    def spin_damping_coefficient(self) -> float:
        return self.spin_damping

    def to_array(self) -> np.ndarray:
        return np.array([
            self.disc_mass, self.polar_inertia, self.diametral_inertia, self.eccentricity,
            self.unbalance_phase, self.disc_damping, self.disc_tilt_damping,
            self.bearing_damping_x, self.bearing_damping_y,
            self.bearing_stiffness_x, self.bearing_stiffness_y, self.spin_damping,
            self.coupling_arm, self.tilt_arm_squared,
        ], dtype=np.float64)

    def matrices(self, spin_speed: float):
        """Mass, damping+gyroscopic and stiffness matrices of Eq. 2 at constant speed.

        Coordinates ``q = [x, y, phi_x, phi_y]``; returns ``(M, C(omega), K)`` so that
        ``M q'' + C q' + K q = f``.
        """
        a, b = self.coupling_arm, self.tilt_arm_squared
        kx, ky = self.bearing_stiffness_x, self.bearing_stiffness_y
        rx, ry = self.bearing_damping_x, self.bearing_damping_y
        re, rp = self.disc_damping, self.disc_tilt_damping
        ip = self.polar_inertia
        m = np.diag([self.disc_mass, self.disc_mass, self.diametral_inertia, self.diametral_inertia])
        k = np.array([
            [2 * kx, 0.0, 0.0, a * kx],
            [0.0, 2 * ky, -a * ky, 0.0],
            [0.0, -a * ky, b * ky, 0.0],
            [a * kx, 0.0, 0.0, b * kx],
        ])
        c = np.array([
            [2 * rx + re, 0.0, 0.0, a * rx],
            [0.0, 2 * ry + re, -a * ry, 0.0],
            [0.0, -a * ry, b * ry + rp, spin_speed * ip],
            [a * rx, 0.0, -spin_speed * ip, b * rx + rp],
        ])
        return m, c, k


@kernel
def derivative(t, s, drive_torque, p, ds):
    """Eq. 8: fill ``ds`` with the state derivative; return the load torque in N·m.

    The load torque is what the structure takes from the drive shaft beyond the spin
    inertia: spin resistance plus the unbalance reaction.
    """
    m = p[0]; ip = p[1]; idm = p[2]; e = p[3]; phase = p[4]
    re = p[5]; rp = p[6]; rx = p[7]; ry = p[8]; kx = p[9]; ky = p[10]; rb = p[11]
    a = p[12]; b = p[13]
    x = s[0]; y = s[1]; phx = s[2]; phy = s[3]
    xd = s[4]; yd = s[5]; phxd = s[6]; phyd = s[7]
    th = s[8]; thd = s[9]
    fx = -(2.0 * kx * x + a * kx * phy + (2.0 * rx + re) * xd + a * rx * phyd)
    fy = -(2.0 * ky * y - a * ky * phx + (2.0 * ry + re) * yd - a * ry * phxd)
    my = -(a * kx * x + b * kx * phy + a * rx * xd + (b * rx + rp) * phyd) + thd * ip * phxd
    mx = -(-a * ky * y + b * ky * phx - a * ry * yd + (b * ry + rp) * phxd) - thd * ip * phyd
    sn = math.sin(th + phase)
    cs = math.cos(th + phase)
    load = rb * thd - e * (fx * sn - fy * cs)
    thdd = (drive_torque - load) / ip
    ds[0] = xd
    ds[1] = yd
    ds[2] = phxd
    ds[3] = phyd
    ds[4] = (fx + m * e * (thd * thd * cs + thdd * sn)) / m
    ds[5] = (fy + m * e * (thd * thd * sn - thdd * cs)) / m
    ds[6] = mx / idm
    ds[7] = my / idm
    ds[8] = thd
    ds[9] = thdd
    return load


MODEL = StructureModel(
    name="lateral_rotor", parameters=LateralRotorParameters, derivative=derivative,
    state_names=("x", "y", "phi_x", "phi_y", "x_dot", "y_dot", "phi_x_dot", "phi_y_dot", "spin_angle", "spin_speed"),
    spin_index=9, reported_speed_index=9,
    spin_joints=("spin",), spin_joint_index=((8, 9),),
    joint_efforts=lambda state, load, structure: (load,),
    whirl_names=("x", "y", "phi_x", "phi_y"), whirl_index=(0, 1, 2, 3), whirl_rate_index=(4, 5, 6, 7),
)
