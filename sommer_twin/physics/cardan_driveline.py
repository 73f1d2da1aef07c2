"""Double Cardan (Z-configuration) torsional driveline (chapter Section 4).

A rigid input shaft (inertia J_m, motor rotor included) drives a flexible, massless
coupler shaft through a U-joint at angle beta; a second, in-phase U-joint drives the
rigid output shaft carrying the large disc J_d with load damping R_d.  Only torsion is
modelled.  With the U-joint speed ratio (Eq. 9)

    g(theta) = cos(beta) / (1 - sin(beta)^2 cos(theta)^2)

the coupler twist rate is theta_t_dot = g(theta_i) theta_i_dot - g(theta_o) theta_o_dot
(Eq. 13/16), the transmitted torque T_c = k_t theta_t + c_t theta_t_dot with
c_t = lambda k_t, and (Eq. 11-12, 14-15)

    J_m theta_i_ddot = T - g(theta_i) T_c
    J_d theta_o_ddot = g(theta_o) T_c - R_d theta_o_dot.

The twist theta_t is integrated as a state.  The load torque on the drive is
g(theta_i) T_c (Eq. 10).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from .compile import kernel

from .structure import StructureModel
from .parameter_set import check, param

__all__ = ["CardanParameters", "derivative", "speed_ratio", "MODEL"]



@dataclass(frozen=True)
class CardanParameters:
    """Table 3 of the chapter (SI units)."""

    input_inertia: float = param(0.2, "kg·m²", "J_m, motor rotor + input shaft inertia", "positive")
    output_inertia: float = param(2.8, "kg·m²", "J_d, output rotor disc inertia", "positive")
    torsional_stiffness: float = param(5796.0, "N·m/rad", "k_t, coupler shaft torsional stiffness", "positive")
    material_damping: float = param(0.002, "s", "lambda, c_t = lambda k_t (the chapter writes s^-1)", "nonnegative")
    load_damping: float = param(3.0, "N·m·s/rad", "R_d, load damping on the output disc", "nonnegative")
    joint_angle: float = param(1.0, "rad", "beta, U-joint angle", "angle")

    def __post_init__(self):
        check(self, "structure.")

    @property
    def torsional_damping(self) -> float:
        """c_t = lambda k_t in N·m·s/rad (11.592 for Table 3)."""
        return self.material_damping * self.torsional_stiffness

    @property
    def natural_frequency(self) -> float:
        """omega_n0 = sqrt(k_t (1/J_m + 1/J_d)) in rad/s, the beta = 0 torsional mode."""
        return math.sqrt(self.torsional_stiffness * (1 / self.input_inertia + 1 / self.output_inertia))

    @property
    def spin_inertia(self) -> float:
        return self.input_inertia + self.output_inertia

    @property
    def spin_damping_coefficient(self) -> float:
        return self.load_damping

    def to_array(self) -> np.ndarray:
        return np.array([
            self.input_inertia, self.output_inertia, self.torsional_stiffness,
            self.torsional_damping, self.load_damping,
            math.cos(self.joint_angle), math.sin(self.joint_angle) ** 2,
        ], dtype=np.float64)


@kernel
def speed_ratio(cos_beta, sin2_beta, angle):
    """U-joint output/input speed ratio g(theta) of Eq. 9 (dimensionless)."""
    c = math.cos(angle)
    return cos_beta / (1.0 - sin2_beta * c * c)


@kernel
def derivative(t, s, drive_torque, p, ds):
    """Eq. 11-13: fill ``ds``; return the load torque g(theta_i) T_c in N·m."""
    jm = p[0]; jd = p[1]; kt = p[2]; ct = p[3]; rd = p[4]; cb = p[5]; sb2 = p[6]
    gi = speed_ratio(cb, sb2, s[0])
    go = speed_ratio(cb, sb2, s[2])
    twist_rate = gi * s[1] - go * s[3]
    tc = kt * s[4] + ct * twist_rate
    load = gi * tc
    ds[0] = s[1]
    ds[1] = (drive_torque - load) / jm
    ds[2] = s[3]
    ds[3] = (go * tc - rd * s[3]) / jd
    ds[4] = twist_rate
    return load


def _joint_efforts(state, load, structure):
    """Input shaft: the load torque g(theta_i) T_c; output shaft: its load damping R_d theta_o_dot."""
    return (load, structure.load_damping * float(state[3]))


#: the chapter's headline speed is the (mean) output shaft speed (state 3)
MODEL = StructureModel(
    name="cardan_driveline", parameters=CardanParameters, derivative=derivative,
    state_names=("input_angle", "input_speed", "output_angle", "output_speed", "twist"),
    spin_index=1, reported_speed_index=3,
    spin_joints=("input_shaft", "output_shaft"), spin_joint_index=((0, 1), (2, 3)),
    joint_efforts=_joint_efforts,
    whirl_names=("twist",), whirl_index=(4,), whirl_rate_index=(None,),
)
