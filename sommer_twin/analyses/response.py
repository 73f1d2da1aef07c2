"""Unbalance frequency response of the Section 3 rotor at constant spin speed.

Eq. 2 with the unbalance forcing ``m e omega^2 [cos(omega t + varphi), sin(omega t +
varphi), 0, 0]``.  With ``q = Re(Q e^{i omega t})`` the complex amplitudes solve

    (K - omega^2 M + i omega C(omega)) Q = m e omega^2 e^{i varphi} [1, -i, 0, 0],

which is the chapter's eight real equations for the four amplitudes and phases in one
complex 4x4 solve.  The chapter's harmonic forms (Section 3.1)

    x = A cos(omega t + alpha),   y = B sin(omega t + beta),
    phi_x = -C sin(omega t + gamma),   phi_y = D cos(omega t + delta)

give ``A = |Q_x|, alpha = arg Q_x``, ``B = |Q_y|, beta = arg(i Q_y)``,
``C = |Q_phx|, gamma = arg(-i Q_phx)``, ``D = |Q_phy|, delta = arg Q_phy``.
Normalised amplitudes (Fig. 4): ``x* = 0.33 omega_cr1^2 A / g``, ``y* = 0.4 omega_cr1^2
B / g``, ``phi_x* = 100 C``, ``phi_y* = 120 D`` and ``omega* = omega / omega_cr1`` with
omega_cr1 the first (1BW) critical speed (the chapter's 48.97 is a transposition of
48.79, see physics notes).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics.lateral_rotor import LateralRotorParameters
from ..physics.parameter_set import ParameterError
from .campbell import critical_speeds, require_lateral

__all__ = ["ResponseResult", "unbalance_response", "complex_amplitudes", "dissipated_power",
           "GRAVITY", "COORDINATES"]

#: standard gravity in m/s^2 used by the chapter's normalisation
GRAVITY = 9.81
COORDINATES = ("x", "y", "phi_x", "phi_y")
_NORMALISATION = (0.33, 0.4, 100.0, 120.0)


def _system(structure: LateralRotorParameters, speeds: np.ndarray):
    m, c0, k = structure.matrices(0.0)
    n = speeds.size
    c = np.broadcast_to(c0, (n, 4, 4)).copy()
    ip = structure.polar_inertia
    c[:, 2, 3] = speeds * ip
    c[:, 3, 2] = -speeds * ip
    w = speeds[:, None, None]
    return k[None] - w**2 * m[None] + 1j * w * c, c0


def complex_amplitudes(structure: LateralRotorParameters, speeds) -> np.ndarray:
    """Complex steady-state amplitudes ``Q`` (n, 4) of ``[x, y, phi_x, phi_y]`` (m, rad).

    ``q(t) = Re(Q e^{i omega t})`` at each constant speed omega (rad/s), Eq. 2 with the
    unbalance forcing; vectorised over speeds.
    """
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    z, _ = _system(structure, speeds)
    f = np.zeros((speeds.size, 4), dtype=complex)
    force = structure.disc_mass * structure.eccentricity * speeds**2 * np.exp(1j * structure.unbalance_phase)
    f[:, 0] = force
    f[:, 1] = -1j * force
    return np.linalg.solve(z, f[..., None])[..., 0]


def dissipated_power(structure: LateralRotorParameters, speeds, amplitudes=None) -> np.ndarray:
    """Cycle-averaged whirl power dissipated by R_x, R_y, R_e, R_ephi in W (Eq. 4-5).

    ``P = 0.5 Re(conj(i omega Q)^T C_d (i omega Q))`` with ``C_d`` the damping matrix of
    Eq. 2 without the gyroscopic terms (gyroscopic forces do no work).  The spin
    resistance ``R_b omega^2`` is not included.
    """
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    q = complex_amplitudes(structure, speeds) if amplitudes is None else amplitudes
    _, cd, _ = structure.matrices(0.0)
    v = 1j * speeds[:, None] * q
    return 0.5 * np.real(np.einsum("ni,ij,nj->n", v.conj(), cd, v))


@dataclass
class ResponseResult:
    """Unbalance frequency response (Section 3.1, Fig. 4).

    Attributes
    ----------
    speeds : ndarray (n,)
        Spin speeds omega in rad/s.
    complex_amplitude : ndarray (n, 4)
        ``Q`` with ``q = Re(Q e^{i omega t})``; m for x, y and rad for phi_x, phi_y.
    amplitude : ndarray (n, 4)
        A, B, C, D of the chapter's harmonic forms (m, m, rad, rad).
    phase : ndarray (n, 4)
        alpha, beta, gamma, delta in rad (chapter's forms, in (-pi, pi]).
    normalised : ndarray (n, 4)
        x*, y*, phi_x*, phi_y* (dimensionless).
    reference_speed : float
        omega_cr1 in rad/s used for the normalisation.
    """

    speeds: np.ndarray
    complex_amplitude: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    normalised: np.ndarray
    reference_speed: float
    scenario: str = ""

    @property
    def normalised_speed(self) -> np.ndarray:
        return self.speeds / self.reference_speed

    def peaks(self) -> list[dict]:
        """Local maxima of each normalised amplitude: coordinate, speed (rad/s), value."""
        out = []
        for j, name in enumerate(COORDINATES):
            a = self.normalised[:, j]
            idx = np.nonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
            for i in idx:
                out.append({"coordinate": name, "speed_rad_s": float(self.speeds[i]),
                            "normalised_amplitude": float(a[i]),
                            "amplitude": float(self.amplitude[i, j])})
        return out

    def summary(self) -> str:
        lines = [f"Unbalance response{' of ' + self.scenario if self.scenario else ''}: "
                 f"{self.speeds.size} speeds, {self.speeds[0]:.4g}-{self.speeds[-1]:.4g} rad/s; "
                 f"omega_cr1 = {self.reference_speed:.3f} rad/s"]
        lines.append("  peaks of the normalised amplitudes (x* = 0.33 w_cr1^2 A/g, y* = 0.4 w_cr1^2 B/g, "
                     "phi_x* = 100 C, phi_y* = 120 D):")
        top = float(self.normalised.max()) if self.normalised.size else 0.0
        for p in self.peaks():
            if p["normalised_amplitude"] < 0.1 * top:
                continue  # the JSON keeps every peak; the summary shows the large ones
            unit = "m" if p["coordinate"] in ("x", "y") else "rad"
            lines.append(f"    {p['coordinate']:5s}* = {p['normalised_amplitude']:8.3f} at "
                         f"{p['speed_rad_s']:8.2f} rad/s (omega* = {p['speed_rad_s'] / self.reference_speed:.3f}), "
                         f"amplitude {p['amplitude']:.3e} {unit}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "analysis": "response",
            "scenario": self.scenario,
            "reference_speed_rad_s": float(self.reference_speed),
            "speeds_rad_s": self.speeds.tolist(),
            "normalised_speed": self.normalised_speed.tolist(),
            "amplitudes": {n: self.amplitude[:, j].tolist() for j, n in enumerate(COORDINATES)},
            "amplitude_units": {"x": "m", "y": "m", "phi_x": "rad", "phi_y": "rad"},
            "phases_rad": {n: self.phase[:, j].tolist() for j, n in enumerate(COORDINATES)},
            "normalised_amplitudes": {n + "*": self.normalised[:, j].tolist()
                                      for j, n in enumerate(COORDINATES)},
            "peaks": self.peaks(),
        }

    def plot(self, path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax, axp) = plt.subplots(2, 1, figsize=(7, 7), sharex=True,
                                      gridspec_kw={"height_ratios": [2, 1]})
        ws = self.normalised_speed
        styles = ("b-", "r--", "g-.", "k:")
        labels = (r"$x^*$", r"$y^*$", r"$\phi_x^*$", r"$\phi_y^*$")
        for j in range(4):
            ax.plot(ws, self.normalised[:, j], styles[j], label=labels[j])
            axp.plot(ws, np.degrees(self.phase[:, j]), styles[j], label=labels[j])
        ax.set_ylabel("normalised whirl amplitude (-)")
        ax.set_title("Unbalance response (Eq. 2, Fig. 4)")
        ax.legend()
        ax.grid(True, alpha=0.3)
        axp.set_ylabel("phase (deg)")
        axp.set_xlabel(r"normalised spin speed $\omega^* = \omega/\omega_{cr1}$ (-), "
                       rf"$\omega_{{cr1}}$ = {self.reference_speed:.2f} rad/s")
        axp.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def unbalance_response(structure: LateralRotorParameters, speeds=None, speed_max: float | None = None,
                       n_speeds: int = 800, reference_speed: float | None = None,
                       scenario: str = "") -> ResponseResult:
    """Steady unbalance response at constant speed (Section 3.1, Eq. 2, Fig. 4).

    Parameters
    ----------
    structure : LateralRotorParameters
    speeds : array_like, optional
        Spin speeds in rad/s (> 0); default ``linspace(speed_max/n, speed_max, n)``.
    speed_max : float, optional
        Default 3 x omega_cr1 (the chapter plots omega* up to 3).
    reference_speed : float, optional
        omega_cr1 in rad/s for the normalisation; default the first critical speed.

    Returns
    -------
    ResponseResult
    """
    require_lateral(structure, "response")
    if reference_speed is None:
        crit = critical_speeds(structure)
        if crit:
            reference_speed = crit[0].speed
        else:
            from .campbell import whirl_modes
            reference_speed = float(np.hypot(*whirl_modes(structure, [0.0])[:2])[0, 0])
    if speeds is None:
        if speed_max is None:
            speed_max = 3.0 * reference_speed
        speeds = np.linspace(speed_max / n_speeds, speed_max, int(n_speeds))
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or speeds.size < 1 or np.any(speeds <= 0):
        raise ParameterError("speeds must be positive (rad/s)")
    q = complex_amplitudes(structure, speeds)
    amp = np.abs(q)
    phase = np.stack([np.angle(q[:, 0]), np.angle(1j * q[:, 1]),
                      np.angle(-1j * q[:, 2]), np.angle(q[:, 3])], axis=1)
    scale = np.array(_NORMALISATION) * np.array([reference_speed**2 / GRAVITY,
                                                 reference_speed**2 / GRAVITY, 1.0, 1.0])
    return ResponseResult(speeds, q, amp, phase, amp * scale, float(reference_speed), scenario)
