"""Stability of the asymmetric Jeffcott shaft versus spin speed (chapter Sections 5.2, 6.2).

Chapter method (Floquet): at constant speed Omega the fixed-frame equations (Eq. 20,
with material damping Eq. 26) are periodic,

    m z'' + (c I + lambda K~(t)) z' + (K~(t) - lambda Omega K~(t) J) z = 0,
    K~(t) = R(Omega t) diag(k_eta, k_zeta) R(Omega t)^T,   J = [[0, -1], [1, 0]],

whose state-space form is S(t) of Eq. 21 (lambda = 0) and P(t) of Eq. 27.  The
coefficients contain only cos(2 Omega t), sin(2 Omega t), so the minimal period is
``pi / Omega`` (the chapter integrates over ``2 pi / Omega``, whose multipliers are the
squares).  The monodromy matrix is integrated here with a compiled fixed-step RK4 of the
4x4 fundamental matrix; the system is unstable when a multiplier has ``|sigma| > 1``.
Results are reported as Floquet exponents ``Re(mu) = ln|sigma| / T`` in 1/s (the
growth rate), independent of which period is used.

Fast path (rotating frame): with isotropic external damping c, rigid supports and the
material damping acting in the rotating frame, the equations in the shaft-fixed
coordinates (eta, zeta) are time-invariant,

    m (eta'' - 2 Omega zeta' - Omega^2 eta) + c (eta' - Omega zeta) + k_eta (eta + lambda eta') = 0
    m (zeta'' + 2 Omega eta' - Omega^2 zeta) + c (zeta' + Omega eta) + k_zeta (zeta + lambda zeta') = 0,

and since ``z = R(Omega t) t`` with ``R(Omega t + pi) = -R(Omega t)``, the fixed-frame
multipliers over ``pi / Omega`` are ``-exp(s pi / Omega)`` for the rotating-frame
eigenvalues s: both methods give the same growth rates and boundaries.  The rotating
form is valid for every :class:`JeffcottParameters` (the model has isotropic c and no
fixed-frame anisotropy); it would not be for anisotropic supports or anisotropic
external damping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..physics.jeffcott_shaft import JeffcottParameters
from ..physics.parameter_set import ParameterError

__all__ = [
    "StabilityResult",
    "stability",
    "rotating_frame_matrix",
    "rotating_growth_rate",
    "monodromy",
    "monodromy_solve_ivp",
    "floquet_growth_rate",
    "rotating_frame_valid",
    "require_jeffcott",
    "find_boundaries",
]

#: RK4 step as a fraction of the fastest time scale (h * rate <= STEP_FRACTION)
STEP_FRACTION = 0.08


def require_jeffcott(structure, analysis: str) -> JeffcottParameters:
    """Raise :class:`ParameterError` unless ``structure`` is the Section 5/6 shaft."""
    if not isinstance(structure, JeffcottParameters):
        raise ParameterError(
            f"analysis '{analysis}' needs structure.model jeffcott_shaft, got {type(structure).__name__}"
        )
    return structure


def rotating_frame_valid(structure) -> bool:
    """Whether the time-invariant rotating-frame form applies (isotropic c, rigid supports).

    True for every :class:`JeffcottParameters`: the model's external damping is a single
    isotropic c and all anisotropy (k_eta != k_zeta, lambda) lives in the rotating frame.
    """
    return isinstance(structure, JeffcottParameters)


def _params(structure: JeffcottParameters):
    return (structure.disc_mass, structure.external_damping, structure.stiffness_eta,
            structure.stiffness_zeta, structure.material_damping)


# ----------------------------------------------------------------------------- rotating frame

def rotating_frame_matrix(m, c, k_eta, k_zeta, lam, omega) -> np.ndarray:
    """State matrices (n, 4, 4) of the rotating-frame equations, state [eta, zeta, eta', zeta'].

    All arguments broadcast (SI units: kg, N·s/m, N/m, N/m, s, rad/s).
    """
    m, c, ke, kz, lam, om = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in
                                                  (m, c, k_eta, k_zeta, lam, omega)))
    shape = om.shape
    a = np.zeros(shape + (4, 4))
    a[..., 0, 2] = 1.0
    a[..., 1, 3] = 1.0
    a[..., 2, 0] = om**2 - ke / m
    a[..., 2, 1] = c * om / m
    a[..., 2, 2] = -(c + lam * ke) / m
    a[..., 2, 3] = 2.0 * om
    a[..., 3, 0] = -c * om / m
    a[..., 3, 1] = om**2 - kz / m
    a[..., 3, 2] = -2.0 * om
    a[..., 3, 3] = -(c + lam * kz) / m
    return a


def rotating_growth_rate(m, c, k_eta, k_zeta, lam, omega, return_all: bool = False):
    """Largest real part of the rotating-frame eigenvalues in 1/s (batched).

    With ``return_all`` also returns the real parts of all four eigenvalues, sorted.
    """
    ev = np.linalg.eigvals(rotating_frame_matrix(m, c, k_eta, k_zeta, lam, omega))
    re = np.sort(ev.real, axis=-1)
    return (re[..., -1], re) if return_all else re[..., -1]


# ----------------------------------------------------------------------------- Floquet (fixed frame)

@njit(cache=True)
def _rhs(phi, out, m, c, ks, dk, lam, om, t):
    """d phi/dt = S(t) phi for the fixed-frame state [x, y, x', y'] (Eq. 21/27)."""
    th2 = 2.0 * om * t
    c2 = math.cos(th2)
    s2 = math.sin(th2)
    k11 = ks + dk * c2
    k12 = dk * s2
    k22 = ks - dk * c2
    d11 = c + lam * k11
    d12 = lam * k12
    d22 = c + lam * k22
    lo = lam * om
    s11 = k11 - lo * k12
    s12 = k12 + lo * k11
    s21 = k12 - lo * k22
    s22 = k22 + lo * k12
    for j in range(4):
        x = phi[0, j]
        y = phi[1, j]
        vx = phi[2, j]
        vy = phi[3, j]
        out[0, j] = vx
        out[1, j] = vy
        out[2, j] = -(d11 * vx + d12 * vy + s11 * x + s12 * y) / m
        out[3, j] = -(d12 * vx + d22 * vy + s21 * x + s22 * y) / m


@njit(cache=True)
def _monodromy_rk4(m, c, ks, dk, lam, om, period, n_steps):
    phi = np.eye(4)
    k1 = np.empty((4, 4))
    k2 = np.empty((4, 4))
    k3 = np.empty((4, 4))
    k4 = np.empty((4, 4))
    tmp = np.empty((4, 4))
    h = period / n_steps
    t = 0.0
    for _ in range(n_steps):
        _rhs(phi, k1, m, c, ks, dk, lam, om, t)
        for i in range(4):
            for j in range(4):
                tmp[i, j] = phi[i, j] + 0.5 * h * k1[i, j]
        _rhs(tmp, k2, m, c, ks, dk, lam, om, t + 0.5 * h)
        for i in range(4):
            for j in range(4):
                tmp[i, j] = phi[i, j] + 0.5 * h * k2[i, j]
        _rhs(tmp, k3, m, c, ks, dk, lam, om, t + 0.5 * h)
        for i in range(4):
            for j in range(4):
                tmp[i, j] = phi[i, j] + h * k3[i, j]
        _rhs(tmp, k4, m, c, ks, dk, lam, om, t + h)
        for i in range(4):
            for j in range(4):
                phi[i, j] += h / 6.0 * (k1[i, j] + 2.0 * k2[i, j] + 2.0 * k3[i, j] + k4[i, j])
        t += h
    return phi


@njit(cache=True)
def _monodromy_batch(m, c, ks, dk, lam, om, periods, steps, out):
    for n in range(om.shape[0]):
        out[n] = _monodromy_rk4(m[n], c[n], ks[n], dk[n], lam[n], om[n], periods[n], steps[n])


def _steps(m, c, ke, kz, lam, om, period, fraction=STEP_FRACTION):
    kmax = np.maximum(ke, kz)
    rate = np.sqrt(kmax / m) + 2.0 * np.abs(om) + (c + lam * kmax) / m
    return np.maximum(16, np.ceil(period * rate / fraction)).astype(np.int64)


def monodromy(m, c, k_eta, k_zeta, lam, omega, periods: float = 1.0,
              step_fraction: float = STEP_FRACTION) -> np.ndarray:
    """Fixed-frame monodromy matrices (n, 4, 4) by compiled RK4 (Eq. 21 / 27).

    Parameters
    ----------
    m, c, k_eta, k_zeta, lam, omega : array_like (broadcast)
        Disc mass (kg), external damping (N·s/m), principal stiffnesses (N/m), material
        damping lambda (s), spin speed Omega (rad/s, > 0).
    periods : float
        Integration length in units of the minimal period ``pi / Omega``: 1 (default) or
        2 (the chapter's ``T = 2 pi / Omega``).
    step_fraction : float
        RK4 step as a fraction of the fastest time scale of the system.

    Returns
    -------
    ndarray (n, 4, 4)
        Fundamental matrix at the end of the period for the state [x, y, x', y'].
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (m, c, k_eta, k_zeta, lam, omega)))
    m, c, ke, kz, lam, om = (np.ascontiguousarray(a.ravel()) for a in arrays)
    if np.any(om <= 0):
        raise ParameterError("Floquet analysis needs spin speeds > 0 rad/s")
    period = periods * np.pi / om
    steps = _steps(m, c, ke, kz, lam, om, period, step_fraction)
    out = np.empty((om.size, 4, 4))
    _monodromy_batch(m, c, 0.5 * (ke + kz), 0.5 * (ke - kz), lam, om, period, steps, out)
    return out.reshape(arrays[0].shape + (4, 4))


def floquet_growth_rate(m, c, k_eta, k_zeta, lam, omega, return_all: bool = False,
                        step_fraction: float = STEP_FRACTION):
    """Largest Floquet exponent ``ln|sigma| / T`` in 1/s from the fixed-frame monodromy.

    With ``return_all`` also the four exponents (sorted) and the multipliers' moduli over
    the chapter's period ``2 pi / Omega``.
    """
    om = np.asarray(omega, dtype=float)
    mono = monodromy(m, c, k_eta, k_zeta, lam, omega, 1.0, step_fraction)
    sig = np.abs(np.linalg.eigvals(mono))
    period = np.pi / np.broadcast_to(om, mono.shape[:-2])
    expo = np.sort(np.log(np.maximum(sig, 1e-300)) / period[..., None], axis=-1)
    if return_all:
        return expo[..., -1], expo, np.sort(sig, axis=-1) ** 2
    return expo[..., -1]


def monodromy_solve_ivp(structure: JeffcottParameters, omega: float, periods: float = 2.0,
                        rtol: float = 1e-9, atol: float = 1e-12) -> np.ndarray:
    """Reference monodromy by ``scipy.integrate.solve_ivp`` (DOP853), one point at a time.

    Integrates the chapter's Eq. 21/27 literally, over ``T = periods * pi / Omega``
    (default the chapter's ``2 pi / Omega``).  Slow; for checks and benchmarks.
    """
    m, c, ke, kz, lam = _params(structure)
    ks, dk = 0.5 * (ke + kz), 0.5 * (ke - kz)
    om = float(omega)

    def rhs(t, y):
        phi = y.reshape(4, 4)
        out = np.empty((4, 4))
        c2, s2 = math.cos(2 * om * t), math.sin(2 * om * t)
        k11, k12, k22 = ks + dk * c2, dk * s2, ks - dk * c2
        d = np.array([[c + lam * k11, lam * k12], [lam * k12, c + lam * k22]])
        kt = np.array([[k11, k12], [k12, k22]])
        s = kt - lam * om * kt @ np.array([[0.0, -1.0], [1.0, 0.0]])
        out[:2] = phi[2:]
        out[2:] = -(d @ phi[2:] + s @ phi[:2]) / m
        return out.ravel()

    sol = solve_ivp(rhs, (0.0, periods * np.pi / om), np.eye(4).ravel(), method="DOP853",
                    rtol=rtol, atol=atol)
    return sol.y[:, -1].reshape(4, 4)


# ----------------------------------------------------------------------------- boundaries

def find_boundaries(fun, grid, values, tol):
    """Speeds where ``fun`` (growth rate) crosses ``tol``, bracketed on ``grid``.

    Returns a list of ``(speed, kind)`` with kind ``'onset'`` (stable -> unstable with
    increasing speed) or ``'end'``.
    """
    g = np.asarray(values) - tol
    out = []
    for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
        root = brentq(lambda w: fun(w) - tol, grid[i], grid[i + 1], xtol=1e-10, rtol=1e-13)
        out.append((float(root), "onset" if g[i] < 0 else "end"))
    return out


@dataclass
class StabilityResult:
    """Stability of the asymmetric shaft versus spin speed (Figs. 15, 16, 27, 28).

    Attributes
    ----------
    speeds : ndarray
        Spin speeds Omega in rad/s.
    growth_rate : ndarray
        Largest Floquet exponent (= largest rotating-frame real part) in 1/s.
    exponents : ndarray (n, 4)
        Real parts of all four exponents in 1/s.
    multiplier_abs : ndarray (n, 4) or None
        |sigma| of the chapter's monodromy over ``2 pi / Omega`` (Floquet method only).
    boundaries_rad_s : list of float
        All stability boundaries in the range, ascending.
    unstable_intervals_rad_s : list of [low, high or None]
        ``None`` as upper end: unstable to the top of the range.
    permanent_threshold_rad_s : float or None
        Onset of an instability that persists to the top of the range (Section 6).
    method : str
        ``'floquet'`` or ``'rotating'``; with ``'both'`` the boundaries of the second
        method are in ``cross_check`` together with the largest difference.
    """

    speeds: np.ndarray
    growth_rate: np.ndarray
    exponents: np.ndarray
    multiplier_abs: np.ndarray | None
    boundaries_rad_s: list
    unstable_intervals_rad_s: list
    permanent_threshold_rad_s: float | None
    method: str
    tolerance: float
    cross_check: dict = field(default_factory=dict)
    scenario: str = ""
    parameters: dict = field(default_factory=dict)

    def summary(self) -> str:
        lines = [f"Stability of the asymmetric shaft{' ' + self.scenario if self.scenario else ''} "
                 f"({self.method}): {self.speeds.size} speeds, {self.speeds[0]:.4g}-{self.speeds[-1]:.4g} rad/s"]
        p = self.parameters
        if p:
            lines.append(f"  kappa = {p['kappa']:.4f}, c = {p['c']:g} N·s/m, lambda = {p['lambda']:g} s, "
                         f"Omega_eta = {p['omega_eta']:.3f}, Omega_zeta = {p['omega_zeta']:.3f} rad/s")
        if not self.unstable_intervals_rad_s:
            lines.append("  stable over the whole range")
        for lo, hi in self.unstable_intervals_rad_s:
            hi_s = "top of range" if hi is None else f"{hi:.3f} rad/s"
            lines.append(f"  unstable {lo:.3f} rad/s - {hi_s}")
        if self.permanent_threshold_rad_s is not None:
            lines.append(f"  permanent instability threshold: {self.permanent_threshold_rad_s:.3f} rad/s")
        if self.cross_check:
            cc = self.cross_check
            lines.append(f"  cross-check ({cc['method']}): boundaries "
                         + ", ".join(f"{b:.3f}" for b in cc["boundaries_rad_s"])
                         + f" rad/s, max difference {cc['max_difference_rad_s']:.2e} rad/s")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        d = {
            "analysis": "stability",
            "scenario": self.scenario,
            "method": self.method,
            "parameters": self.parameters,
            "boundaries_rad_s": self.boundaries_rad_s,
            "unstable_intervals_rad_s": self.unstable_intervals_rad_s,
            "permanent_threshold_rad_s": self.permanent_threshold_rad_s,
            "growth_tolerance_1_s": self.tolerance,
            "speeds_rad_s": self.speeds.tolist(),
            "growth_rate_1_s": self.growth_rate.tolist(),
            "exponents_real_1_s": self.exponents.tolist(),
        }
        if self.multiplier_abs is not None:
            d["multiplier_abs_period_2pi_over_omega"] = self.multiplier_abs.tolist()
        if self.cross_check:
            d["cross_check"] = self.cross_check
        return d

    def plot(self, path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = 2 if self.multiplier_abs is not None else 1
        fig, axes = plt.subplots(n, 1, figsize=(7, 3.4 * n + 0.6), sharex=True, squeeze=False)
        ax = axes[0, 0]
        for j in range(self.exponents.shape[1]):
            ax.plot(self.speeds, self.exponents[:, j], lw=1.2)
        ax.axhline(0.0, color="k", lw=0.8)
        for lo, hi in self.unstable_intervals_rad_s:
            ax.axvspan(lo, self.speeds[-1] if hi is None else hi, color="r", alpha=0.12)
        for b in self.boundaries_rad_s:
            ax.axvline(b, color="r", ls=":", lw=0.8)
            ax.text(b, ax.get_ylim()[1], f"{b:.2f}", rotation=90, va="top", ha="right", fontsize=7)
        ax.set_ylabel(r"Re of Floquet exponents $\ln|\sigma|/T$ (1/s)")
        ax.set_title("Stability vs spin speed (Eq. 21/27; Figs. 15, 27, 28); red: unstable")
        ax.grid(True, alpha=0.3)
        if n == 2:
            ax2 = axes[1, 0]
            for j in range(4):
                ax2.plot(self.speeds, self.multiplier_abs[:, j], lw=1.2)
            ax2.axhline(1.0, color="k", lw=0.8)
            ax2.set_ylabel(r"$|\sigma|$ over $T = 2\pi/\Omega$ (-)")
            ax2.set_title(r"Floquet multipliers (Fig. 16): unstable where $|\sigma| > 1$")
            ax2.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel(r"spin speed $\Omega$ (rad/s)")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def _intervals(boundaries, first_unstable, low):
    """Unstable intervals from sorted boundaries (onset/end kinds); ``low`` = range start."""
    out, start = [], (float(low) if first_unstable else None)
    for speed, kind in boundaries:
        if kind == "onset":
            start = speed
        elif start is not None:
            out.append([start, speed])
            start = None
    if start is not None:
        out.append([start, None])
    return out


def default_speed_range(structure: JeffcottParameters) -> tuple[float, float]:
    """(low, high) spin speeds in rad/s covering the parametric zone and a threshold."""
    lo_f, hi_f = structure.principal_frequencies
    w_avg = math.sqrt(structure.mean_stiffness / structure.disc_mass)
    low = 0.3 * lo_f
    high = 1.6 * hi_f
    if structure.material_damping > 0:
        th = w_avg * (1.0 + structure.external_damping
                      / (structure.material_damping * structure.mean_stiffness))
        high = max(high, min(1.3 * th, 20.0 * hi_f))
    return low, high


def stability(structure: JeffcottParameters, speeds=None, speed_min: float | None = None,
              speed_max: float | None = None, n_speeds: int = 1201, method: str = "floquet",
              scenario: str = "") -> StabilityResult:
    """Stability boundaries of the asymmetric shaft versus spin speed (Eq. 21, 27).

    Parameters
    ----------
    structure : JeffcottParameters
        Table 4 shaft (and Section 6's lambda), SI units.
    speeds : array_like, optional
        Increasing spin speeds in rad/s (> 0); default ``linspace(speed_min, speed_max,
        n_speeds)`` with a range from :func:`default_speed_range`.
    method : {"floquet", "rotating", "both"}
        ``floquet``: the chapter's monodromy (compiled RK4); ``rotating``: eigenvalues of
        the time-invariant rotating-frame form; ``both``: Floquet, cross-checked by the
        rotating form.

    Returns
    -------
    StabilityResult
        Boundaries refined by Brent's method to ~1e-8 rad/s in the chosen method.
    """
    require_jeffcott(structure, "stability")
    if method not in ("floquet", "rotating", "both"):
        raise ParameterError(f"--method must be floquet, rotating or both, got {method!r}")
    if speeds is None:
        lo, hi = default_speed_range(structure)
        speeds = np.linspace(speed_min if speed_min is not None else lo,
                             speed_max if speed_max is not None else hi, int(n_speeds))
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or speeds.size < 2 or np.any(np.diff(speeds) <= 0) or speeds[0] <= 0:
        raise ParameterError("speeds must be an increasing sequence of >= 2 positive values (rad/s)")
    p = _params(structure)
    w_avg = math.sqrt(structure.mean_stiffness / structure.disc_mass)
    tol = 1e-6 * w_avg  # growth rates below this (1/s) count as neutral (c = 0 case)

    def run(kind):
        if kind == "rotating":
            g, expo = rotating_growth_rate(*p, speeds, return_all=True)
            sig = None
            fun = lambda w: float(rotating_growth_rate(*p, w))
        else:
            g, expo, sig = floquet_growth_rate(*p, speeds, return_all=True)
            fun = lambda w: float(floquet_growth_rate(*p, np.array([w]))[0])
        b = find_boundaries(fun, speeds, g, tol)
        return g, expo, sig, b

    primary = "floquet" if method in ("floquet", "both") else "rotating"
    g, expo, sig, b = run(primary)
    intervals = _intervals(b, g[0] > tol, speeds[0])
    onsets = [x for x, kind in b if kind == "onset"]
    threshold = (intervals[-1][0] if intervals and intervals[-1][1] is None
                 and onsets and intervals[-1][0] == onsets[-1] else None)
    cross = {}
    if method == "both":
        _, _, _, b2 = run("rotating")
        s1 = [x for x, _ in b]
        s2 = [x for x, _ in b2]
        diff = (max(abs(x - y) for x, y in zip(s1, s2)) if len(s1) == len(s2) and s1 else
                (0.0 if not s1 and not s2 else float("inf")))
        cross = {"method": "rotating", "boundaries_rad_s": s2, "max_difference_rad_s": diff}
    lo_f, hi_f = structure.principal_frequencies
    params = {"m": p[0], "c": p[1], "k_eta": p[2], "k_zeta": p[3], "lambda": p[4],
              "kappa": structure.non_circularity, "omega_eta": math.sqrt(p[2] / p[0]),
              "omega_zeta": math.sqrt(p[3] / p[0]), "omega_avg": w_avg,
              "xi": p[1] / (2 * p[0] * w_avg)}
    return StabilityResult(
        speeds=speeds, growth_rate=g, exponents=expo,
        multiplier_abs=sig, boundaries_rad_s=[x for x, _ in b],
        unstable_intervals_rad_s=[[lo, hi] for lo, hi in intervals],
        permanent_threshold_rad_s=threshold, method=method, tolerance=tol,
        cross_check=cross, scenario=scenario, parameters=params,
    )
