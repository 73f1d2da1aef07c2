"""Asymmetric (rectangular) Jeffcott shaft on rigid supports (chapter Sections 5 and 6).

A central disc (mass m, spin inertia J including motor rotor and shaft) on a massless
shaft whose bending stiffness is k_eta, k_zeta along the principal axes of its cross
section.  Fixed-frame disc-centre coordinates (x, y); rotating-frame coordinates
eta = x cos(theta) + y sin(theta), zeta = -x sin(theta) + y cos(theta).  External
viscous damping c acts in the fixed frame.

Material damping (Section 6, Eq. 26) acts in the rotating frame with c_eta = lambda
k_eta, c_zeta = lambda k_zeta on the rotating-frame velocities

    eta_dot_rot = x_dot cos + y_dot sin + theta_dot zeta,
    zeta_dot_rot = -x_dot sin + y_dot cos - theta_dot eta,

so the shaft force in the rotating frame is F_eta = -k_eta (eta + lambda eta_dot_rot),
F_zeta = -k_zeta (zeta + lambda zeta_dot_rot).  With lambda = 0 this is exactly
Eq. 22-23.  The load torque on the drive is the generalised force on theta,
Gamma = -(F_eta zeta - F_zeta eta), which reduces to Eq. 24's
(k_eta - k_zeta) eta zeta without material damping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from .compile import kernel

from .structure import StructureModel
from .parameter_set import ParameterError, check, param

__all__ = ["JeffcottParameters", "derivative", "MODEL"]



@dataclass(frozen=True)
class JeffcottParameters:
    """Table 4 (and Section 6's lambda) of the chapter, SI units."""

    disc_mass: float = param(10.0, "kg", "m, disc mass including referred shaft mass", "positive")
    spin_inertia: float = param(0.02, "kg·m²", "J, spin inertia of disc, shaft and motor rotor", "positive")
    external_damping: float = param(60.0, "N·s/m", "c, external viscous damping at the disc", "nonnegative")
    stiffness_eta: float = param(80000.0, "N/m", "k_eta, bending stiffness along eta", "positive")
    stiffness_zeta: float = param(160000.0, "N/m", "k_zeta, bending stiffness along zeta", "positive")
    material_damping: float = param(0.0, "s", "lambda, rotating-frame damping c = lambda k (Eq. 26)", "nonnegative")
    material_damping_torque: float = param(1.0, "-", "1 to include the material-damping load torque, 0 to omit", "nonnegative")

    def __post_init__(self):
        check(self, "structure.")
        if self.material_damping_torque not in (0.0, 1.0):
            raise ParameterError(
                f"structure.material_damping_torque must be 0 or 1, got {self.material_damping_torque!r}"
            )

    @property
    def mean_stiffness(self) -> float:
        """k_s = (k_eta + k_zeta) / 2 in N/m."""
        return 0.5 * (self.stiffness_eta + self.stiffness_zeta)

    @property
    def deviatoric_stiffness(self) -> float:
        """Delta k_s = (k_eta - k_zeta) / 2 in N/m."""
        return 0.5 * (self.stiffness_eta - self.stiffness_zeta)

    @property
    def non_circularity(self) -> float:
        """kappa = |Delta k_s| / k_s (dimensionless)."""
        return abs(self.deviatoric_stiffness) / self.mean_stiffness

    @property
    def principal_frequencies(self) -> tuple[float, float]:
        """Non-rotating natural frequencies sqrt(k_eta/m), sqrt(k_zeta/m) in rad/s, ascending."""
        a = math.sqrt(self.stiffness_eta / self.disc_mass)
        b = math.sqrt(self.stiffness_zeta / self.disc_mass)
        return (min(a, b), max(a, b))

    @property
    def spin_damping_coefficient(self) -> float:
        return 0.0

    def to_array(self) -> np.ndarray:
        return np.array([
            self.disc_mass, self.spin_inertia, self.external_damping,
            self.stiffness_eta, self.stiffness_zeta, self.material_damping,
            self.material_damping_torque,
        ], dtype=np.float64)


@kernel
def derivative(t, s, drive_torque, p, ds):
    """Eq. 22-24 (Eq. 26 with lambda > 0): fill ``ds``; return the load torque in N·m."""
    m = p[0]; jspin = p[1]; c = p[2]; ke = p[3]; kz = p[4]; lam = p[5]; with_torque = p[6]
    x = s[0]; y = s[1]; xd = s[2]; yd = s[3]; th = s[4]; thd = s[5]
    cs = math.cos(th)
    sn = math.sin(th)
    eta = x * cs + y * sn
    zeta = -x * sn + y * cs
    f_eta_elastic = -ke * eta
    f_zeta_elastic = -kz * zeta
    f_eta = f_eta_elastic
    f_zeta = f_zeta_elastic
    if lam != 0.0:
        eta_rate = xd * cs + yd * sn + thd * zeta
        zeta_rate = -xd * sn + yd * cs - thd * eta
        f_eta -= lam * ke * eta_rate
        f_zeta -= lam * kz * zeta_rate
    fx = f_eta * cs - f_zeta * sn
    fy = f_eta * sn + f_zeta * cs
    if with_torque != 0.0:
        load = -(f_eta * zeta - f_zeta * eta)
    else:
        load = -(f_eta_elastic * zeta - f_zeta_elastic * eta)
    ds[0] = xd
    ds[1] = yd
    ds[2] = (fx - c * xd) / m
    ds[3] = (fy - c * yd) / m
    ds[4] = thd
    ds[5] = (drive_torque - load) / jspin
    return load


MODEL = StructureModel(
    name="jeffcott_shaft", parameters=JeffcottParameters, derivative=derivative,
    state_names=("x", "y", "x_dot", "y_dot", "spin_angle", "spin_speed"),
    spin_index=5, reported_speed_index=5,
    spin_joints=("spin",), spin_joint_index=((4, 5),),
    joint_efforts=lambda state, load, structure: (load,),
    whirl_names=("x", "y"), whirl_index=(0, 1), whirl_rate_index=(2, 3),
)
