"""Stability maps of the asymmetric shaft over (kappa, Omega*) and (kappa, xi, Omega*).

Chapter Section 5.3 (Figs. 17-19) and 5.5 (Figs. 25-26).  In the chapter's
normalisation

    kappa = |Delta k_s| / k_s,  Omega* = Omega / Omega_avg,  Omega_avg^2 = k_s / m,
    xi = c / (2 m Omega_avg),   lambda* = lambda Omega_avg,

with time scaled by Omega_avg the rotating-frame equations (see
:mod:`~sommer_twin.analyses.stability`) depend on these numbers only:

    eta''  - 2 Omega* zeta' - Omega*^2 eta  + 2 xi (eta'  - Omega* zeta) + (1 - kappa)(eta  + lambda* eta')  = 0
    zeta'' + 2 Omega* eta'  - Omega*^2 zeta + 2 xi (zeta' + Omega* eta)  + (1 + kappa)(zeta + lambda* zeta') = 0.

The default (``method="rotating"``) evaluates the batched 4x4 eigenvalues of this
time-invariant form; ``method="floquet"`` integrates the chapter's fixed-frame
monodromy (Eq. 21/27) at every point with the compiled RK4.  Both mark a point unstable
when the largest growth rate (Floquet exponent, in units of Omega_avg) exceeds
``tol``.  A motor voltage-speed path (coast-up / coast-down) can be overlaid (Figs.
25-26): pass any sequence of (voltage, speed) points, a pair of arrays, a mapping with
``voltage`` and ``speed`` keys or an object with such attributes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.jeffcott_shaft import JeffcottParameters
from ..physics.parameter_set import ParameterError
from .stability import floquet_growth_rate, require_jeffcott, rotating_growth_rate

__all__ = ["StabilityMapResult", "stability_map", "stability_map_for", "as_path",
           "critical_damping_ratio", "DEFAULT_TOL"]

#: nondimensional growth rate (units of Omega_avg) above which a point is unstable (the
#: same threshold as :func:`~sommer_twin.analyses.stability.stability` uses in 1/s)
DEFAULT_TOL = 1e-6


def as_path(path):
    """Normalise a voltage-speed path to two float arrays ``(voltage V, speed rad/s)``.

    Accepts an (N, 2) sequence of (voltage, speed) pairs, a pair ``(voltages, speeds)``
    of equal-length sequences, a mapping with ``voltage``/``speed`` keys, or an object
    with ``voltage``/``speed`` (or ``command``/``mean_speed``) attributes.
    """
    if path is None:
        return None
    for vk, sk in (("voltage", "speed"), ("command", "mean_speed"), ("voltage", "mean_speed"),
                   ("command", "speed")):
        if isinstance(path, dict) and vk in path and sk in path:
            return np.asarray(path[vk], float).ravel(), np.asarray(path[sk], float).ravel()
        if hasattr(path, vk) and hasattr(path, sk):
            return np.asarray(getattr(path, vk), float).ravel(), np.asarray(getattr(path, sk), float).ravel()
    arr = np.asarray(path, dtype=float)
    if arr.ndim == 2 and arr.shape[1] == 2:
        return arr[:, 0].copy(), arr[:, 1].copy()
    if arr.ndim == 2 and arr.shape[0] == 2:
        return arr[0].copy(), arr[1].copy()
    raise ParameterError("path must be (voltage, speed) points, two arrays, or have voltage/speed fields")


def _growth(kappa, omega_star, xi, lambda_star, method):
    """Growth rates on the grid: shape (n_xi, n_kappa, n_omega), units of Omega_avg."""
    x, k, w = np.meshgrid(xi, kappa, omega_star, indexing="ij")
    ke, kz = 1.0 - k, 1.0 + k
    if method == "rotating":
        return rotating_growth_rate(1.0, 2.0 * x, ke, kz, lambda_star, w)
    if method == "floquet":
        return floquet_growth_rate(1.0, 2.0 * x, ke, kz, lambda_star, w)
    raise ParameterError(f"--method must be rotating or floquet, got {method!r}")


def _intervals_1d(grid, g, tol):
    """Unstable intervals of a sampled growth curve, ends by linear interpolation."""
    u = g > tol
    out, i, n = [], 0, grid.size
    while i < n:
        if not u[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and u[j + 1]:
            j += 1

        def edge(a, b):
            ga, gb = g[a] - tol, g[b] - tol
            return float(grid[a] + (grid[b] - grid[a]) * ga / (ga - gb)) if ga != gb else float(grid[a])

        lo = float(grid[0]) if i == 0 else edge(i - 1, i)
        hi = float(grid[-1]) if j == n - 1 else edge(j, j + 1)
        out.append([lo, hi])
        i = j + 1
    return out


@dataclass
class StabilityMapResult:
    """Unstable region over (kappa, Omega*) for one or more damping ratios xi.

    Attributes
    ----------
    kappa, omega_star, xi : ndarray
        Grid axes (dimensionless).
    growth : ndarray (n_xi, n_kappa, n_omega)
        Largest growth rate in units of Omega_avg (negative = stable).
    unstable : ndarray of bool, same shape
    reference_speed : float or None
        Omega_avg in rad/s for converting Omega* to rad/s (from a scenario).
    marked_kappa : float or None
        The scenario's kappa, drawn as a horizontal line.
    path : (voltage, speed) arrays or None
        Motor voltage-speed path to overlay (V, rad/s).
    """

    kappa: np.ndarray
    omega_star: np.ndarray
    xi: np.ndarray
    growth: np.ndarray
    unstable: np.ndarray
    lambda_star: float
    method: str
    tolerance: float
    reference_speed: float | None = None
    marked_kappa: float | None = None
    path: tuple | None = None
    path_label: str = "motor path"
    scenario: str = ""
    elapsed_s: float = 0.0

    def intervals(self, i_xi: int = 0, i_kappa: int | None = None, kappa: float | None = None):
        """Unstable Omega* intervals at one kappa (index or nearest value)."""
        if i_kappa is None:
            i_kappa = int(np.argmin(np.abs(self.kappa - (kappa if kappa is not None else 0.0))))
        return _intervals_1d(self.omega_star, self.growth[i_xi, i_kappa], self.tolerance)

    def refined_intervals(self, kappa: float, i_xi: int = 0) -> list:
        """Unstable Omega* intervals at an exact kappa, ends refined by Brent's method."""
        from .stability import find_boundaries, _intervals

        x = float(self.xi[i_xi])
        args = (1.0, 2.0 * x, 1.0 - kappa, 1.0 + kappa, self.lambda_star)
        grid = np.linspace(max(self.omega_star[0], 1e-6), self.omega_star[-1], 4 * self.omega_star.size)
        g = rotating_growth_rate(*args, grid)
        b = find_boundaries(lambda w: float(rotating_growth_rate(*args, w)), grid, g, self.tolerance)
        return [[lo, float(grid[-1]) if hi is None else hi]
                for lo, hi in _intervals(b, g[0] > self.tolerance, grid[0])]

    def unstable_region(self) -> list[dict]:
        """Per xi: for each kappa the unstable Omega* intervals (grid resolution)."""
        out = []
        for ix, x in enumerate(self.xi):
            rows = []
            for ik, k in enumerate(self.kappa):
                iv = self.intervals(ix, ik)
                if iv:
                    rows.append({"kappa": float(k), "omega_star": iv})
            out.append({"xi": float(x), "rows": rows,
                        "unstable_fraction": float(self.unstable[ix].mean())})
        return out

    def summary(self) -> str:
        lines = [f"Stability map{' of ' + self.scenario if self.scenario else ''} ({self.method}): "
                 f"{self.kappa.size} kappa x {self.omega_star.size} Omega* x {self.xi.size} xi points, "
                 f"lambda* = {self.lambda_star:g}"
                 + (f", {self.elapsed_s:.2f} s" if self.elapsed_s else "")]
        if self.reference_speed:
            lines.append(f"  Omega_avg = {self.reference_speed:.3f} rad/s")
        for ix, x in enumerate(self.xi):
            un = self.unstable[ix]
            rows = np.nonzero(un.any(axis=1))[0]
            if rows.size == 0:
                lines.append(f"  xi = {x:.4g}: stable everywhere on the grid")
                continue
            lines.append(f"  xi = {x:.4g}: unstable for kappa >= {self.kappa[rows[0]]:.4g} "
                         f"({100 * un.mean():.1f} % of the grid)")
            if self.marked_kappa is not None:
                iv = self.refined_intervals(self.marked_kappa, ix)
                desc = ", ".join(f"{a:.4f}-{b:.4f}" for a, b in iv) or "none"
                extra = ""
                if self.reference_speed and iv:
                    extra = "  (" + ", ".join(f"{a * self.reference_speed:.2f}-{b * self.reference_speed:.2f}"
                                              for a, b in iv) + " rad/s)"
                lines.append(f"    at kappa = {self.marked_kappa:.4g}: Omega* {desc}{extra}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        d = {
            "analysis": "stability-map",
            "scenario": self.scenario,
            "method": self.method,
            "lambda_star": self.lambda_star,
            "growth_tolerance": self.tolerance,
            "reference_speed_rad_s": self.reference_speed,
            "marked_kappa": self.marked_kappa,
            "kappa": self.kappa.tolist(),
            "omega_star": self.omega_star.tolist(),
            "xi": self.xi.tolist(),
            "unstable_region": self.unstable_region(),
            "unstable": self.unstable.astype(int).tolist(),
            "elapsed_s": self.elapsed_s,
        }
        if self.marked_kappa is not None:
            d["marked_kappa_intervals_omega_star"] = [self.refined_intervals(self.marked_kappa, i)
                                                      for i in range(self.xi.size)]
        if self.path is not None:
            d["path"] = {"voltage_V": self.path[0].tolist(), "speed_rad_s": self.path[1].tolist()}
        return d

    def plot(self, path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        w, k = self.omega_star, self.kappa
        if self.xi.size == 1:
            fig, ax = plt.subplots(figsize=(7.5, 5.5))
            ax.contourf(w, k, self.unstable[0].astype(float), levels=[0.5, 1.5], colors=["0.8"],
                        hatches=["//"])
            ax.contour(w, k, self.growth[0], levels=[self.tolerance], colors="b", linewidths=1.2)
            ax.set_title(f"Unstable region (hatched), xi = {self.xi[0]:.3g} (Figs. 17, 25-26)")
        else:
            fig = plt.figure(figsize=(12, 5.5))
            ax = fig.add_subplot(1, 2, 1)
            cmap = plt.get_cmap("viridis")
            for ix, x in enumerate(self.xi):
                if self.unstable[ix].any():
                    ax.contour(w, k, self.growth[ix], levels=[self.tolerance],
                               colors=[cmap(ix / max(1, self.xi.size - 1))], linewidths=1.1)
                ax.plot([], [], color=cmap(ix / max(1, self.xi.size - 1)), label=f"xi = {x:.3g}")
            ax.legend(fontsize=7, loc="upper left")
            ax.set_title("Boundaries of the unstable region for each xi (Fig. 19 sections)")
            ax3 = fig.add_subplot(1, 2, 2, projection="3d")
            for ix, x in enumerate(self.xi):
                kk, ww = np.nonzero(self.unstable[ix])
                if kk.size:
                    step = max(1, kk.size // 1500)
                    ax3.scatter(w[ww[::step]], k[kk[::step]], np.full(kk[::step].size, x), s=2,
                                color=cmap(ix / max(1, self.xi.size - 1)))
            ax3.set_xlabel(r"$\Omega^*$ (-)")
            ax3.set_ylabel(r"$\kappa$ (-)")
            ax3.set_zlabel(r"$\xi$ (-)")
            ax3.set_title("Unstable region over (kappa, xi, Omega*) (Fig. 19)")
        ax.set_xlabel(r"normalised spin speed $\Omega^* = \Omega/\Omega_{avg}$ (-)")
        ax.set_ylabel(r"shaft non-circularity $\kappa = |\Delta k_s|/k_s$ (-)")
        ax.set_xlim(w[0], w[-1])
        ax.set_ylim(k[0], k[-1])
        if self.marked_kappa is not None:
            ax.axhline(self.marked_kappa, color="k", ls="--", lw=0.8)
        if self.reference_speed:
            ref = self.reference_speed
            top = ax.secondary_xaxis("top", functions=(lambda s: s * ref, lambda s: s / ref))
            top.set_xlabel(r"spin speed $\Omega$ (rad/s)")
        if self.path is not None and self.reference_speed:
            volt, speed = self.path
            axv = ax.twinx()
            axv.plot(speed / self.reference_speed, volt, "r-", lw=1.5, label=self.path_label)
            axv.plot(speed[:1] / self.reference_speed, volt[:1], "ro", ms=4)
            axv.set_ylabel("motor voltage (V)", color="r")
            axv.legend(loc="lower right", fontsize=8)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def stability_map(kappa=None, omega_star=None, xi=0.0, lambda_star: float = 0.0,
                  method: str = "rotating", tol: float = DEFAULT_TOL, reference_speed=None,
                  marked_kappa=None, path=None, path_label: str = "motor path",
                  scenario: str = "") -> StabilityMapResult:
    """Unstable region of the asymmetric shaft in the chapter's normalisation.

    Parameters
    ----------
    kappa : array_like, optional
        Non-circularity values in [0, 1); default 200 points in [0, 0.9].
    omega_star : array_like, optional
        Normalised spin speeds (> 0 for ``floquet``); default 200 points in (0, 2].
    xi : float or array_like
        Damping ratio(s) c / (2 m Omega_avg); several values give the 3-D map (Fig. 19).
    lambda_star : float
        Material damping lambda * Omega_avg (Section 6); 0 for Section 5.
    method : {"rotating", "floquet"}
    tol : float
        Growth rate (units of Omega_avg) above which a point is unstable.
    reference_speed : float, optional
        Omega_avg in rad/s, for the rad/s axis and for overlaying ``path``.
    path : optional
        Motor voltage-speed path (V, rad/s) to overlay; see :func:`as_path`.

    Returns
    -------
    StabilityMapResult
    """
    import time

    kappa = np.linspace(0.0, 0.9, 200) if kappa is None else np.atleast_1d(np.asarray(kappa, float))
    omega_star = (np.linspace(0.01, 2.0, 200) if omega_star is None
                  else np.atleast_1d(np.asarray(omega_star, float)))
    xi = np.atleast_1d(np.asarray(xi, float))
    if np.any(kappa < 0) or np.any(kappa >= 1):
        raise ParameterError("kappa must be in [0, 1)")
    if np.any(xi < 0):
        raise ParameterError("xi must be >= 0")
    if lambda_star < 0:
        raise ParameterError("lambda* must be >= 0")
    if np.any(omega_star < 0) or (method == "floquet" and np.any(omega_star <= 0)):
        raise ParameterError("Omega* must be > 0")
    t0 = time.perf_counter()
    g = _growth(kappa, omega_star, xi, float(lambda_star), method)
    elapsed = time.perf_counter() - t0
    return StabilityMapResult(
        kappa=kappa, omega_star=omega_star, xi=xi, growth=g, unstable=g > tol,
        lambda_star=float(lambda_star), method=method, tolerance=tol,
        reference_speed=reference_speed, marked_kappa=marked_kappa,
        path=as_path(path), path_label=path_label, scenario=scenario, elapsed_s=elapsed,
    )


def stability_map_for(structure: JeffcottParameters, kappa=None, omega_star=None, xi=None,
                      method: str = "rotating", path=None, path_label: str = "motor path",
                      scenario: str = "") -> StabilityMapResult:
    """Stability map in the normalisation of a given shaft (its m, k_s, c, lambda).

    ``xi`` defaults to the shaft's own damping ratio; pass several values for the 3-D
    map.  The shaft's kappa is marked and Omega_avg = sqrt(k_s/m) sets the rad/s axis.
    """
    require_jeffcott(structure, "stability-map")
    w_avg = math.sqrt(structure.mean_stiffness / structure.disc_mass)
    if xi is None:
        xi = structure.external_damping / (2.0 * structure.disc_mass * w_avg)
    return stability_map(kappa, omega_star, xi, structure.material_damping * w_avg, method,
                         reference_speed=w_avg, marked_kappa=structure.non_circularity,
                         path=path, path_label=path_label, scenario=scenario)


def critical_damping_ratio(kappa: float, lambda_star: float = 0.0, omega_star=None,
                           xi_max: float = 2.0) -> float:
    """Smallest xi at which the parametric zone at ``kappa`` vanishes (Fig. 18).

    Bisection on xi of the largest growth rate over Omega* (rotating-frame form, Omega*
    refined around the maximum).  Only meaningful for lambda* = 0 (otherwise the
    permanent instability never vanishes); returns ``nan`` if not found below xi_max.
    """
    from scipy.optimize import brentq, minimize_scalar

    lo_w, hi_w = math.sqrt(max(1e-12, 1 - kappa)), math.sqrt(1 + kappa)
    grid = np.linspace(lo_w, hi_w, 201) if omega_star is None else np.asarray(omega_star, float)

    def peak(x):
        g = rotating_growth_rate(1.0, 2 * x, 1 - kappa, 1 + kappa, lambda_star, grid)
        i = int(np.argmax(g))
        a, b = grid[max(0, i - 1)], grid[min(grid.size - 1, i + 1)]
        r = minimize_scalar(lambda w: -float(rotating_growth_rate(1.0, 2 * x, 1 - kappa, 1 + kappa,
                                                                  lambda_star, w)),
                            bounds=(a, b), method="bounded", options={"xatol": 1e-10})
        return -r.fun

    if peak(0.0) <= 0:
        return 0.0
    if peak(xi_max) > 0:
        return float("nan")
    return float(brentq(peak, 0.0, xi_max, xtol=1e-10))
