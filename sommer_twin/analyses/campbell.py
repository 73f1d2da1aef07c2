"""Campbell diagram and critical speeds of the rigid rotor on anisotropic bearings.

Chapter Section 3.1: the free equations of Eq. 2 (``M q'' + C(omega) q' + K q = 0``
with ``q = [x, y, phi_x, phi_y]``, C including the gyroscopic ``+-omega I_p`` terms)
are written in state-space form; the imaginary parts of the eigenvalues at each spin
speed omega are the whirl frequencies (Fig. 3).  A critical speed is a spin speed at
which a whirl frequency equals the synchronous (1x) excitation of the unbalance.

Forward / backward whirl is decided from the mode shape: the complex amplitudes of the
disc centre ``x + i y`` and of the disc normal ``n_x + i n_y = phi_y - i phi_x`` are
split into co-rotating (forward, ``e^{+i omega t}``) and counter-rotating (backward)
circular components, weighted by the kinetic energies ``m`` and ``I_d``.  The whirl
frequency of a mode with eigenvalue s is by default its undamped natural frequency
``|s|`` (what MATLAB's ``damp`` reports, and what reproduces the chapter's 48.8 / 68.9 /
132.8 rad/s); ``definition="damped"`` uses ``Im(s)`` instead (about 0.05 rad/s lower
here).  A mode is
forward when the co-rotating part carries more than half of that energy.  Modes are
labelled ``1BW, 2BW, ...`` and ``1FW, 2FW, ...`` by ascending frequency within each
whirl sense at the speed considered, as in the chapter.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ..physics.lateral_rotor import LateralRotorParameters
from ..physics.parameter_set import ParameterError

__all__ = [
    "CampbellResult",
    "CriticalSpeed",
    "campbell_diagram",
    "critical_speeds",
    "whirl_modes",
    "require_lateral",
]


def require_lateral(structure, analysis: str) -> LateralRotorParameters:
    """Raise :class:`ParameterError` unless ``structure`` is the Section 3 rotor."""
    if not isinstance(structure, LateralRotorParameters):
        raise ParameterError(
            f"analysis '{analysis}' needs structure.model lateral_rotor, "
            f"got {type(structure).__name__}"
        )
    return structure


def _state_matrices(structure: LateralRotorParameters, speeds: np.ndarray) -> np.ndarray:
    """Stack of 8x8 state matrices ``[[0, I], [-M^-1 K, -M^-1 C(omega)]]`` (Eq. 2)."""
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    m, c0, k = structure.matrices(0.0)
    minv = np.diag(1.0 / np.diag(m))
    n = speeds.size
    a = np.zeros((n, 8, 8))
    a[:, :4, 4:] = np.eye(4)
    a[:, 4:, :4] = -(minv @ k)
    c = np.broadcast_to(c0, (n, 4, 4)).copy()
    ip = structure.polar_inertia
    c[:, 2, 3] = speeds * ip
    c[:, 3, 2] = -speeds * ip
    a[:, 4:, 4:] = -np.einsum("ij,njk->nik", minv, c)
    return a


def whirl_modes(structure: LateralRotorParameters, speeds):
    """Whirl frequencies, decay rates and whirl sense at each spin speed.

    Parameters
    ----------
    structure : LateralRotorParameters
        Table 1 rotor (SI units).
    speeds : array_like
        Spin speeds omega in rad/s.

    Returns
    -------
    frequency : ndarray (n, 4)
        Damped whirl frequencies Im(s) in rad/s, ascending at each speed.
    decay : ndarray (n, 4)
        Real parts Re(s) in 1/s (negative = decaying).
    forwardness : ndarray (n, 4)
        Fraction of the mode's kinetic energy in the co-rotating circular component
        minus the counter-rotating one, in [-1, 1]; > 0 means forward whirl.
    """
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    lam, vec = np.linalg.eig(_state_matrices(structure, speeds))
    # the four oscillatory modes: largest imaginary parts (Im > 0 for underdamped modes)
    order = np.argsort(-lam.imag, axis=1)[:, :4]
    lam4 = np.take_along_axis(lam, order, axis=1)
    vec4 = np.take_along_axis(vec, order[:, None, :], axis=2)[:, :4, :]  # (n, 4 coords, 4 modes)
    asc = np.argsort(lam4.imag, axis=1)
    lam4 = np.take_along_axis(lam4, asc, axis=1)
    vec4 = np.take_along_axis(vec4, asc[:, None, :], axis=2)
    x, y, px, py = vec4[:, 0, :], vec4[:, 1, :], vec4[:, 2, :], vec4[:, 3, :]
    md, idia = structure.disc_mass, structure.diametral_inertia
    fwd = md * np.abs(x + 1j * y) ** 2 + idia * np.abs(py - 1j * px) ** 2
    bwd = md * np.abs(x - 1j * y) ** 2 + idia * np.abs(py + 1j * px) ** 2
    forwardness = (fwd - bwd) / np.maximum(fwd + bwd, 1e-300)
    return lam4.imag, lam4.real, forwardness


def _labels(forwardness_row: np.ndarray) -> list[str]:
    labels, nf, nb = [], 0, 0
    for f in forwardness_row:
        if f > 0:
            nf += 1
            labels.append(f"{nf}FW")
        else:
            nb += 1
            labels.append(f"{nb}BW")
    return labels


@dataclass
class CriticalSpeed:
    """A spin speed at which a whirl frequency meets the 1x line."""

    mode: str
    speed: float  # rad/s
    branch: int  # index of the frequency-ordered branch (0 = lowest)
    forwardness: float

    def to_dict(self) -> dict:
        return {"mode": self.mode, "speed": float(self.speed), "branch": int(self.branch),
                "forwardness": float(self.forwardness)}


def _frequency(structure, speeds, definition):
    im, re, fwd = whirl_modes(structure, speeds)
    if definition == "natural":
        return np.hypot(im, re), re, fwd
    if definition == "damped":
        return im, re, fwd
    raise ParameterError(f"frequency definition must be 'natural' or 'damped', got {definition!r}")


def critical_speeds(structure: LateralRotorParameters, speed_max: float | None = None,
                    speeds: np.ndarray | None = None, xtol: float = 1e-10,
                    definition: str = "natural") -> list[CriticalSpeed]:
    """Critical speeds: roots of ``omega_k(omega) - omega`` for each whirl branch.

    Parameters
    ----------
    structure : LateralRotorParameters
    speed_max : float, optional
        Upper end of the search in rad/s (default: 1.5 x the highest natural frequency
        at rest).
    speeds : array_like, optional
        Search grid in rad/s (overrides ``speed_max``); sign changes are refined with
        Brent's method.
    definition : {"natural", "damped"}
        Whirl frequency as ``|s|`` (default) or ``Im(s)`` of the eigenvalue s.

    Returns
    -------
    list of CriticalSpeed, ascending in speed.
    """
    require_lateral(structure, "campbell")
    if speeds is None:
        if speed_max is None:
            f0, _, _ = whirl_modes(structure, [0.0])
            speed_max = 1.5 * float(f0.max())
        speeds = np.linspace(0.0, speed_max, 801)
    speeds = np.asarray(speeds, dtype=float)
    freq, _, fwd = _frequency(structure, speeds, definition)
    out = []
    for k in range(4):
        g = freq[:, k] - speeds
        idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
        for i in idx:
            root = brentq(lambda w: _frequency(structure, [w], definition)[0][0, k] - w,
                          speeds[i], speeds[i + 1], xtol=xtol, rtol=1e-14)
            _, _, fr = whirl_modes(structure, [root])
            label = _labels(fr[0])[k]
            out.append(CriticalSpeed(label, root, k, float(fr[0, k])))
    out.sort(key=lambda c: c.speed)
    return out


@dataclass
class CampbellResult:
    """Campbell diagram of Eq. 2 (Fig. 3).

    Attributes
    ----------
    speeds : ndarray (n,)
        Spin speeds omega in rad/s.
    frequency : ndarray (n, 4)
        Whirl frequencies in rad/s (``|s|`` or ``Im(s)``, see ``definition``).
    decay : ndarray (n, 4)
        Real parts of the eigenvalues in 1/s.
    forwardness : ndarray (n, 4)
        > 0 forward whirl, < 0 backward whirl.
    critical : list of CriticalSpeed
    """

    speeds: np.ndarray
    frequency: np.ndarray
    decay: np.ndarray
    forwardness: np.ndarray
    critical: list = field(default_factory=list)
    scenario: str = ""
    definition: str = "natural"

    @property
    def critical_speeds_rad_s(self) -> list[dict]:
        return [{"mode": c.mode, "speed": float(c.speed)} for c in self.critical]

    def critical_speed(self, mode: str) -> float:
        """Speed in rad/s of the named critical speed (e.g. ``'1BW'``)."""
        for c in self.critical:
            if c.mode == mode:
                return c.speed
        raise KeyError(mode)

    def summary(self) -> str:
        lines = [f"Campbell diagram{' of ' + self.scenario if self.scenario else ''}: "
                 f"{self.speeds.size} speeds, {self.speeds[0]:.4g}-{self.speeds[-1]:.4g} rad/s"]
        f0 = self.frequency[0]
        lines.append("  whirl frequencies at the lowest speed: "
                     + ", ".join(f"{f:.2f}" for f in f0) + " rad/s")
        if self.critical:
            lines.append("  critical speeds (whirl frequency = 1x):")
            for c in self.critical:
                lines.append(f"    {c.mode:4s} {c.speed:9.3f} rad/s  ({c.speed * 30 / np.pi:8.1f} rpm)")
        else:
            lines.append("  no critical speed in range")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        labels = [_labels(row) for row in self.forwardness]
        return {
            "analysis": "campbell",
            "scenario": self.scenario,
            "critical_speeds_rad_s": self.critical_speeds_rad_s,
            "speeds_rad_s": self.speeds.tolist(),
            "frequency_definition": self.definition,
            "whirl_frequencies_rad_s": self.frequency.tolist(),
            "decay_rates_1_s": self.decay.tolist(),
            "forwardness": self.forwardness.tolist(),
            "mode_labels": labels,
        }

    def plot(self, path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 5))
        w = self.speeds
        for k in range(self.frequency.shape[1]):
            f = self.frequency[:, k]
            fw = np.where(self.forwardness[:, k] > 0, f, np.nan)
            bw = np.where(self.forwardness[:, k] <= 0, f, np.nan)
            ax.plot(w, fw, "b-", lw=1.5, label="forward whirl" if k == 0 else None)
            ax.plot(w, bw, "r--", lw=1.5, label="backward whirl" if k == 0 else None)
        ax.plot(w, w, "k:", lw=1, label="1x (synchronous)")
        for c in self.critical:
            ax.plot([c.speed], [c.speed], "ko", ms=5)
            ax.annotate(f"{c.mode} {c.speed:.2f}", (c.speed, c.speed), textcoords="offset points",
                        xytext=(6, -12), fontsize=8)
        ax.set_xlabel(r"spin speed $\omega$ (rad/s)")
        ax.set_ylabel(r"whirl frequency (rad/s)")
        ax.set_title("Campbell diagram (Eq. 2, Fig. 3)")
        ax.set_xlim(w[0], w[-1])
        ax.set_ylim(0, max(float(np.nanmax(self.frequency)), w[-1]) * 1.05)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def campbell_diagram(structure: LateralRotorParameters, speeds=None, speed_max: float | None = None,
                     n_speeds: int = 400, scenario: str = "",
                     definition: str = "natural") -> CampbellResult:
    """Whirl frequencies versus spin speed and the critical speeds (Section 3.1, Fig. 3).

    Parameters
    ----------
    structure : LateralRotorParameters
        Rotor of Eq. 2 (SI units).
    speeds : array_like, optional
        Spin speeds in rad/s; default ``linspace(0, speed_max, n_speeds)``.
    speed_max : float, optional
        Default 1.2 x the highest critical speed below 1.5 x the highest natural
        frequency at rest.
    n_speeds : int
    definition : {"natural", "damped"}
        Whirl frequency of an eigenvalue s: ``|s|`` (default) or ``Im(s)``.

    Returns
    -------
    CampbellResult
    """
    require_lateral(structure, "campbell")
    if speeds is None:
        if speed_max is None:
            crit = critical_speeds(structure, definition=definition)
            f0, _, _ = whirl_modes(structure, [0.0])
            top = crit[-1].speed if crit else float(f0.max())
            speed_max = 1.2 * max(top, float(f0.min()))
        speeds = np.linspace(0.0, speed_max, int(n_speeds))
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or speeds.size < 2 or np.any(np.diff(speeds) <= 0) or speeds[0] < 0:
        raise ParameterError("speeds must be an increasing sequence of >= 2 nonnegative values (rad/s)")
    freq, decay, fwd = _frequency(structure, speeds, definition)
    # refine critical speeds on a grid no coarser than 0.5 rad/s
    n_grid = max(speeds.size, int(np.ceil((speeds[-1] - speeds[0]) / 0.5)) + 1)
    crit = critical_speeds(structure, speeds=np.linspace(speeds[0], speeds[-1], n_grid),
                           definition=definition)
    return CampbellResult(speeds, freq, decay, fwd, crit, scenario, definition)
