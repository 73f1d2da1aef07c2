"""U-joint speed-ratio spectrum and resonance-zone predictions (chapter Section 4, Eq. 18).

The speed ratio of a U-joint at angle beta (Eq. 9),

    g(theta) = cos(beta) / (1 - sin^2(beta) cos^2(theta)),

is even and pi-periodic, so with the output shaft at a mean speed Omega its Fourier
series (Eq. 18) holds only even harmonics:

    theta_oc' = (a_0/2 + sum_i a_2i cos(2 i Omega t)) Omega,
    a_i = (1/pi) int_0^{2 pi} cos(beta) cos(i theta) / (1 - sin^2 beta cos^2 theta) d theta.

In closed form ``a_0 = 2`` and ``a_2i = 2 tan^{2i}(beta/2)`` (expand ``1/(a - b cos 2
theta)`` with ``a = 1 + cos^2 beta``, ``b = sin^2 beta``); the integral is also evaluated
numerically (periodic trapezoid rule, spectrally accurate) and both are reported.

The torsional natural frequency of the straight (beta = 0) line is
``omega_n0 = sqrt(k_t (1/J_m + 1/J_d))``.  The harmonic 2 i Omega meets omega_n0 at
``Omega = omega_n0 / (2 i)``: i = 1 is the chapter's Zone A (sub-critical capture near
half the critical speed); Zone B is the capture near omega_n0 itself, which the
chapter calls the critical speed (Omega = omega_n0).  Higher i give weaker sub-critical
resonances whose forcing scales with a_2i.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..physics.cardan_driveline import CardanParameters
from ..physics.parameter_set import ParameterError

__all__ = ["UJointResult", "ujoint_spectrum", "fourier_coefficients", "speed_ratio"]


def speed_ratio(beta: float, theta) -> np.ndarray:
    """U-joint output/input speed ratio g(theta) of Eq. 9 (dimensionless)."""
    c = np.cos(theta)
    return math.cos(beta) / (1.0 - math.sin(beta) ** 2 * c * c)


def fourier_coefficients(beta: float, n_max: int, method: str = "closed", n_points: int = 4096) -> np.ndarray:
    """Cosine coefficients a_0 ... a_{n_max} of g(theta) (Eq. 18).

    Parameters
    ----------
    beta : float
        Joint angle in rad, in [0, pi/2).
    n_max : int
        Highest harmonic index i.
    method : {"closed", "quadrature"}
        ``a_2i = 2 tan^{2i}(beta/2)`` (odd ones zero), or the integral of Eq. 18 by the
        periodic trapezoid rule on ``n_points`` nodes.
    """
    if not 0.0 <= beta < math.pi / 2:
        raise ParameterError(f"joint angle must be in [0, pi/2) rad, got {beta!r}")
    i = np.arange(n_max + 1)
    if method == "closed":
        t2 = math.tan(beta / 2.0) ** 2
        a = np.where(i % 2 == 0, 2.0 * t2 ** (i // 2), 0.0)
        return a
    if method == "quadrature":
        th = 2 * np.pi * np.arange(n_points) / n_points
        g = speed_ratio(beta, th)
        return (2.0 / n_points) * (np.cos(np.outer(i, th)) @ g)
    raise ParameterError(f"method must be 'closed' or 'quadrature', got {method!r}")


@dataclass
class UJointResult:
    """Speed-ratio spectrum, omega_n0 and the predicted resonance zones.

    Attributes
    ----------
    beta : float
        Joint angle in rad.
    coefficients : ndarray
        a_0, a_1, ... a_{2n} (closed form).
    quadrature : ndarray
        The same by numerical integration of Eq. 18.
    natural_frequency : float
        omega_n0 in rad/s.
    resonances : list of dict
        ``{"zone", "order", "harmonic", "speed", "coefficient"}``; speed in rad/s.
    """

    beta: float
    coefficients: np.ndarray
    quadrature: np.ndarray
    natural_frequency: float
    resonances: list = field(default_factory=list)
    scenario: str = ""

    def coefficient(self, i: int) -> float:
        return float(self.coefficients[i])

    def summary(self) -> str:
        lines = [f"U-joint speed-ratio spectrum{' of ' + self.scenario if self.scenario else ''} "
                 f"(Eq. 18), beta = {self.beta:.4g} rad:"]
        lines.append("  " + ", ".join(f"a{i} = {self.coefficients[i]:.4f}"
                                      for i in range(0, self.coefficients.size, 2)))
        err = float(np.max(np.abs(self.coefficients - self.quadrature)))
        lines.append(f"  closed form vs quadrature of Eq. 18: max difference {err:.1e}")
        lines.append(f"  omega_n0 = sqrt(k_t (1/J_m + 1/J_d)) = {self.natural_frequency:.3f} rad/s")
        lines.append("  predicted resonance speeds of the mean output speed:")
        for r in self.resonances:
            if r["coefficient"] is None:
                lines.append(f"    Zone {r['zone']:6s} Omega = omega_n0     = {r['speed']:8.3f} rad/s  ({r['note']})")
            else:
                lines.append(f"    Zone {r['zone']:6s} {r['harmonic']:>3s} Omega = omega_n0 at {r['speed']:8.3f} rad/s"
                             f"  (a{r['order']} = {r['coefficient']:.4f})")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "analysis": "ujoint",
            "scenario": self.scenario,
            "joint_angle_rad": self.beta,
            "coefficients": {f"a{i}": float(a) for i, a in enumerate(self.coefficients)},
            "coefficients_quadrature": {f"a{i}": float(a) for i, a in enumerate(self.quadrature)},
            "omega_n0_rad_s": self.natural_frequency,
            "resonance_speeds_rad_s": self.resonances,
            "zone_a_rad_s": next((r["speed"] for r in self.resonances if r["zone"] == "A"), None),
            "zone_b_rad_s": next((r["speed"] for r in self.resonances if r["zone"] == "B"), None),
        }

    def plot(self, path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax, axb) = plt.subplots(1, 2, figsize=(11, 4.2))
        th = np.linspace(0, 2 * np.pi, 721)
        ax.plot(np.degrees(th), speed_ratio(self.beta, th), "k-", lw=1.5, label="g(theta), Eq. 9")
        series = np.full_like(th, self.coefficients[0] / 2)
        for i in range(2, self.coefficients.size, 2):
            series += self.coefficients[i] * np.cos(i * th)
        ax.plot(np.degrees(th), series, "r--", lw=1, label=f"Eq. 18, a0..a{self.coefficients.size - 1}")
        ax.set_xlabel(r"input shaft angle $\theta$ (deg)")
        ax.set_ylabel(r"speed ratio $\dot\theta_{oc}/\dot\theta_o$ (-)")
        ax.set_title(rf"U-joint speed ratio, $\beta$ = {self.beta:.3g} rad")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        idx = np.arange(2, self.coefficients.size, 2)
        axb.bar(idx, self.coefficients[idx], width=0.8)
        for i in idx:
            axb.text(i, self.coefficients[i], f"{self.coefficients[i]:.4f}", ha="center", va="bottom", fontsize=8)
        axb.set_xlabel("harmonic order 2i (multiple of the mean speed)")
        axb.set_ylabel(r"Fourier coefficient $a_{2i}$ (-)")
        txt = "\n".join(f"Zone {r['zone']}: {r['harmonic']} = $\\omega_{{n0}}$ at {r['speed']:.1f} rad/s"
                        for r in self.resonances[:4])
        axb.text(0.97, 0.95, f"$\\omega_{{n0}}$ = {self.natural_frequency:.2f} rad/s\n" + txt,
                 transform=axb.transAxes, ha="right", va="top", fontsize=8)
        axb.set_title("Spectrum (Eq. 18) and resonance zones")
        axb.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def ujoint_spectrum(structure: CardanParameters, n_harmonics: int = 4, scenario: str = "") -> UJointResult:
    """Fourier coefficients of the Cardan speed ratio, omega_n0 and the resonance zones.

    Parameters
    ----------
    structure : CardanParameters
        Table 3 driveline (beta in rad, inertias in kg·m², k_t in N·m/rad).
    n_harmonics : int
        Number of even harmonics 2i (i = 1..n) to report (the chapter uses 4: a_2..a_8).

    Returns
    -------
    UJointResult
    """
    if not isinstance(structure, CardanParameters):
        raise ParameterError(
            f"analysis 'ujoint' needs structure.model cardan_driveline, got {type(structure).__name__}"
        )
    if n_harmonics < 1:
        raise ParameterError("--harmonics must be >= 1")
    beta = structure.joint_angle
    n_max = 2 * int(n_harmonics)
    a = fourier_coefficients(beta, n_max, "closed")
    q = fourier_coefficients(beta, n_max, "quadrature")
    wn = structure.natural_frequency
    res = [{"zone": "B", "order": 1, "harmonic": "1x", "speed": wn, "coefficient": None,
            "note": "mean speed at omega_n0, the chapter's critical speed (Zone B)"}]
    for i in range(1, int(n_harmonics) + 1):
        res.append({"zone": "A" if i == 1 else f"sub-{i}", "order": 2 * i, "harmonic": f"{2 * i}x",
                    "speed": wn / (2 * i), "coefficient": float(a[2 * i]),
                    "note": f"harmonic {2 * i} Omega of Eq. 18 meets omega_n0"})
    res.sort(key=lambda r: -r["speed"])
    return UJointResult(beta, a, q, wn, res, scenario)
