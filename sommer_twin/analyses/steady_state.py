"""Steady-state energy balance of the non-ideally driven Section 3 rotor.

Chapter Section 3.2, Eq. 3-7 with the errata fixed (Eq. 3's denominator is R_m; Eq. 7
pairs C^2 with R_y and D^2 with R_x, which the matrix form below does automatically).
At a constant speed omega the whirl is the unbalance response of Eq. 2
(:func:`~sommer_twin.analyses.response.complex_amplitudes`).  Per revolution
(``2 pi / omega``) the motor delivers and the structure dissipates

    W_m = 2 pi k_m (V - k_m omega) / R_m,
    W_d = 2 pi (P(omega) / omega + R_b omega),

with ``P`` the cycle-averaged whirl power in R_x, R_y, R_e, R_ephi (Eq. 4-5).
``W_m = W_d`` (Eq. 6) gives the voltage that holds each speed,

    V(omega) = k_m omega + (R_m / k_m) (P / omega + R_b omega)            (Eq. 7),

or, for an ideal torque source, ``T(omega) = P / omega + R_b omega``.  A steady state
is attainable when ``d(W_m - W_d)/d omega < 0`` at fixed V; since ``dW_m/dV = 2 pi
k_m / R_m > 0`` that is the same as ``dV/d omega > 0`` along the curve.  Local maxima of
V(omega) are coast-up jump points, local minima coast-down jump points; speeds that
neither a slow coast-up nor a slow coast-down visit are unreachable.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ..physics.lateral_rotor import LateralRotorParameters
from ..physics.motor import MotorParameters
from ..physics.parameter_set import ParameterError
from .campbell import critical_speeds, require_lateral
from .response import complex_amplitudes

__all__ = ["SteadyStateResult", "steady_state", "command_curve", "operating_points"]


def _power_and_slope(structure: LateralRotorParameters, speeds: np.ndarray):
    """Whirl power P (W) and dP/d omega (W·s/rad), analytically from dQ/d omega."""
    m, cd, k = structure.matrices(0.0)
    q = complex_amplitudes(structure, speeds)
    ip = structure.polar_inertia
    g = np.zeros((4, 4))
    g[2, 3] = ip
    g[3, 2] = -ip
    w = speeds[:, None, None]
    z = k[None] - w**2 * m[None] + 1j * w * cd[None] + 1j * w**2 * g[None]
    dz = -2 * w * m[None] + 1j * cd[None] + 2j * w * g[None]
    force = np.zeros_like(q)
    f0 = structure.disc_mass * structure.eccentricity * speeds**2 * np.exp(1j * structure.unbalance_phase)
    force[:, 0] = f0
    force[:, 1] = -1j * f0
    dforce = 2.0 * force / speeds[:, None]
    rhs = dforce - np.einsum("nij,nj->ni", dz, q)
    dq = np.linalg.solve(z, rhs[..., None])[..., 0]
    quad = np.real(np.einsum("ni,ij,nj->n", q.conj(), cd, q))
    dquad = 2.0 * np.real(np.einsum("ni,ij,nj->n", q.conj(), cd, dq))
    p = 0.5 * speeds**2 * quad
    dp = speeds * quad + 0.5 * speeds**2 * dquad
    return p, dp


def command_curve(structure: LateralRotorParameters, drive: MotorParameters | None, speeds):
    """Steady command that holds each speed, and its slope (Eq. 7).

    Parameters
    ----------
    structure : LateralRotorParameters
    drive : MotorParameters or None
        PMDC motor (the command is a voltage in V) or ``None`` for an ideal torque
        source (the command is a torque in N·m).  The inductance plays no role in a
        steady state.
    speeds : array_like
        Spin speeds in rad/s (> 0).

    Returns
    -------
    command, slope, whirl_power : ndarray
        V (or N·m), dV/d omega (V·s/rad or N·m·s/rad) and P in W at each speed.
    """
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    if np.any(speeds <= 0):
        raise ParameterError("steady-state speeds must be > 0 rad/s")
    p, dp = _power_and_slope(structure, speeds)
    rb = structure.spin_damping
    torque = p / speeds + rb * speeds
    dtorque = dp / speeds - p / speeds**2 + rb
    if drive is None:
        return torque, dtorque, p
    km, r = drive.torque_constant, drive.resistance
    return km * speeds + (r / km) * torque, km + (r / km) * dtorque, p


def _roots(fun, grid, values, xtol=1e-11):
    """Roots of a scalar function bracketed by sign changes of ``values`` on ``grid``."""
    s = np.sign(values)
    out = []
    for i in np.nonzero(s[:-1] * s[1:] < 0)[0]:
        out.append(brentq(fun, grid[i], grid[i + 1], xtol=xtol, rtol=1e-14))
    for i in np.nonzero(s == 0)[0]:
        out.append(float(grid[i]))
    return sorted(out)


@dataclass
class SteadyStateResult:
    """Energy balance W_m = W_d as a command-speed curve (Eq. 6-7, Figs. 5-6).

    Attributes
    ----------
    speeds : ndarray
        Spin speeds in rad/s.
    command : ndarray
        Voltage in V (motor) or torque in N·m (torque source) that holds each speed.
    slope : ndarray
        d command / d omega.
    whirl_power : ndarray
        Cycle-averaged whirl dissipation P in W.
    energy_slope : ndarray
        d(W_m - W_d)/d omega at fixed command in J·s/rad; < 0 means attainable.
    attainable : ndarray of bool
    turning_points : list of dict
        ``{"kind": "max"|"min", "speed": rad/s, "command": V}``.
    jumps : list of dict
        ``{"direction", "voltage" (or "torque"), "speed_before", "speed_after", "near"}``.
    unreachable_bands_rad_s : list of [low, high]
    operating : dict
        Command value -> list of ``{"speed", "attainable", "energy_slope"}``.
    reference_speed : float
        omega_cr1 in rad/s for omega* (the first critical speed).
    """

    speeds: np.ndarray
    command: np.ndarray
    slope: np.ndarray
    whirl_power: np.ndarray
    energy_slope: np.ndarray
    attainable: np.ndarray
    turning_points: list
    jumps: list
    unreachable_bands_rad_s: list
    operating: dict
    reference_speed: float
    command_name: str = "voltage"
    command_unit: str = "V"
    spin_damping: float = 0.0
    drive: MotorParameters | None = None
    scenario: str = ""
    critical: list = field(default_factory=list)

    @property
    def dissipated_energy(self) -> np.ndarray:
        """W_d per revolution in J (Eq. 4)."""
        return 2 * np.pi * (self.whirl_power / self.speeds + self.spin_damping * self.speeds)

    def motor_energy(self, command: float) -> np.ndarray:
        """W_m per revolution in J at the given voltage (or torque), Eq. 3/6."""
        if self.drive is None:
            return np.full_like(self.speeds, 2 * np.pi * command)
        km, r = self.drive.torque_constant, self.drive.resistance
        return 2 * np.pi * km * (command - km * self.speeds) / r

    def branches(self) -> list[dict]:
        """Stretches of the curve between turning points, attainable or unstable."""
        name = self.command_name
        edges = [float(self.speeds[0])] + [t["speed"] for t in self.turning_points] + [float(self.speeds[-1])]
        values = ([float(self.command[0])] + [t[name] for t in self.turning_points]
                  + [float(self.command[-1])])
        out = []
        for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
            sel = (self.speeds >= lo) & (self.speeds <= hi)
            if not np.any(sel):
                continue
            mid = np.interp(0.5 * (lo + hi), self.speeds, self.energy_slope)
            c = np.concatenate([self.command[sel], values[i:i + 2]])
            out.append({
                "label": "attainable" if mid < 0 else "unstable",
                "speed_range_rad_s": [lo, hi],
                f"{self.command_name}_range": [float(c.min()), float(c.max())],
            })
        return out

    def summary(self) -> str:
        u = self.command_unit
        lines = [f"Steady-state energy balance W_m = W_d{' of ' + self.scenario if self.scenario else ''}: "
                 f"{self.speeds.size} speeds, {self.speeds[0]:.4g}-{self.speeds[-1]:.4g} rad/s"]
        lines.append("  branches (attainable where d(W_m - W_d)/d omega < 0):")
        for b in self.branches():
            lo, hi = b["speed_range_rad_s"]
            clo, chi = b[f"{self.command_name}_range"]
            lines.append(f"    {b['label']:10s} {lo:8.3f}-{hi:8.3f} rad/s   {clo:8.3f}-{chi:8.3f} {u}")
        lines.append("  jumps:")
        for j in self.jumps:
            after = "beyond range" if j["speed_after"] is None else f"{j['speed_after']:.3f} rad/s"
            lines.append(f"    {j['direction']:10s} at {j[self.command_name]:8.3f} {u}: "
                         f"{j['speed_before']:.3f} rad/s -> {after}"
                         + (f"  (near {j['near']})" if j.get("near") else ""))
        if not self.jumps:
            lines.append("    none")
        bands = ", ".join(f"{a:.3f}-{b:.3f}" for a, b in self.unreachable_bands_rad_s) or "none"
        lines.append(f"  unreachable speed bands: {bands} rad/s")
        for c, pts in self.operating.items():
            desc = ", ".join(f"{p['speed']:.3f} rad/s ({'attainable' if p['attainable'] else 'unstable'})"
                             for p in pts) or "none in range"
            lines.append(f"  operating points at {c:g} {u}: {len(pts)}: {desc}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "analysis": "steady-state",
            "scenario": self.scenario,
            "command": self.command_name,
            "command_unit": self.command_unit,
            "reference_speed_rad_s": float(self.reference_speed),
            "jumps": self.jumps,
            "unreachable_bands_rad_s": self.unreachable_bands_rad_s,
            "turning_points": self.turning_points,
            "branches": self.branches(),
            "operating_points": {f"{c:g}": pts for c, pts in self.operating.items()},
            "speeds_rad_s": self.speeds.tolist(),
            f"{self.command_name}_{self.command_unit.replace('·', '')}": self.command.tolist(),
            "attainable": self.attainable.tolist(),
            "energy_slope_J_s_per_rad": self.energy_slope.tolist(),
            "dissipated_energy_J": self.dissipated_energy.tolist(),
            "whirl_power_W": self.whirl_power.tolist(),
        }

    def plot(self, path, voltages=None) -> None:
        """Fig. 5 (command vs omega*) above Fig. 6 (W_m, W_d per revolution vs omega*)."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        ws = self.speeds / self.reference_speed
        fig, (ax, axe) = plt.subplots(2, 1, figsize=(7, 8.5))
        v = self.command
        ax.plot(ws, np.where(self.attainable, v, np.nan), "b-", lw=1.6, label="attainable")
        ax.plot(ws, np.where(~self.attainable, v, np.nan), "r--", lw=1.4, label="unstable")
        for j in self.jumps:
            if j["speed_after"] is None:
                continue
            c = j[self.command_name]
            style = "g" if j["direction"] == "coast-up" else "m"
            ax.annotate("", xy=(j["speed_after"] / self.reference_speed, c),
                        xytext=(j["speed_before"] / self.reference_speed, c),
                        arrowprops=dict(arrowstyle="->", color=style, lw=1.2))
            ax.text(j["speed_before"] / self.reference_speed, c, f" {c:.2f} {self.command_unit}",
                    fontsize=7, color=style, va="bottom" if j["direction"] == "coast-up" else "top")
        for lo, hi in self.unreachable_bands_rad_s:
            ax.axvspan(lo / self.reference_speed, hi / self.reference_speed, color="0.85", zorder=0)
        ax.set_xlabel(rf"normalised spin speed $\omega^* = \omega/\omega_{{cr1}}$ (-), "
                      rf"$\omega_{{cr1}}$ = {self.reference_speed:.2f} rad/s")
        ax.set_ylabel(f"steady {self.command_name} ({self.command_unit})")
        ax.set_title("Steady states from W_m = W_d (Eq. 6-7, Fig. 5); grey: unreachable")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")

        if voltages is None:
            voltages = sorted({round(j[self.command_name], 2) for j in self.jumps} | set(self.operating))
        wd = self.dissipated_energy
        axe.plot(ws, wd, "k-", lw=1.8, label="$W_d$")
        for c in voltages:
            axe.plot(ws, self.motor_energy(c), lw=1, label=f"$W_m$, {c:g} {self.command_unit}")
        axe.set_ylim(0, 1.3 * float(np.nanmax(wd[ws < 2.5])) if np.any(ws < 2.5) else None)
        axe.set_xlabel(r"normalised spin speed $\omega^*$ (-)")
        axe.set_ylabel("energy per revolution (J)")
        axe.set_title("Energy balance (Fig. 6)")
        axe.grid(True, alpha=0.3)
        axe.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def operating_points(structure: LateralRotorParameters, drive: MotorParameters | None, command: float,
                     speeds) -> list[dict]:
    """All steady operating points at a given voltage (or torque) within ``speeds``.

    Returns
    -------
    list of dict
        ``{"speed": rad/s, "attainable": bool, "energy_slope": J·s/rad}``, ascending.
    """
    speeds = np.asarray(speeds, dtype=float)
    v, _, _ = command_curve(structure, drive, speeds)
    fun = lambda w: command_curve(structure, drive, [w])[0][0] - command
    out = []
    for root in _roots(fun, speeds, v - command):
        _, dv, _ = command_curve(structure, drive, [root])
        es = -_dwm_dv(drive) * float(dv[0])
        out.append({"speed": float(root), "attainable": bool(es < 0), "energy_slope": es})
    return out


def _dwm_dv(drive):
    return 2 * np.pi if drive is None else 2 * np.pi * drive.torque_constant / drive.resistance


def steady_state(structure: LateralRotorParameters, drive: MotorParameters | None, speeds=None,
                 speed_max: float | None = None, n_speeds: int = 2000, voltages=(),
                 scenario: str = "") -> SteadyStateResult:
    """Command-speed curve of the energy balance with jumps and operating points.

    Parameters
    ----------
    structure : LateralRotorParameters
        Section 3 rotor (Table 1).
    drive : MotorParameters or None
        The scenario's drive (Table 2); ``None`` for an ideal torque source.
    speeds : array_like, optional
        Increasing spin speeds in rad/s (> 0); default ``linspace(speed_max/n, speed_max,
        n_speeds)``.
    speed_max : float, optional
        Default 1.2 x the highest critical speed (or 3 x the first).
    voltages : sequence of float
        Commands (V, or N·m for a torque source) at which to list all operating points.

    Returns
    -------
    SteadyStateResult
    """
    require_lateral(structure, "steady-state")
    crit = critical_speeds(structure)
    ref = crit[0].speed if crit else None
    if speeds is None:
        if speed_max is None:
            speed_max = 1.2 * crit[-1].speed if crit else 160.0
        speeds = np.linspace(speed_max / n_speeds, speed_max, int(n_speeds))
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or speeds.size < 3 or np.any(np.diff(speeds) <= 0) or speeds[0] <= 0:
        raise ParameterError("speeds must be an increasing sequence of >= 3 positive values (rad/s)")
    if ref is None:
        ref = float(speeds[-1])
    v, dv, p = command_curve(structure, drive, speeds)
    name, unit = ("torque", "N·m") if drive is None else ("voltage", "V")
    energy_slope = -_dwm_dv(drive) * dv

    # turning points: roots of dV/d omega
    dfun = lambda w: command_curve(structure, drive, [w])[1][0]
    vfun = lambda w: command_curve(structure, drive, [w])[0][0]
    turning = []
    for root in _roots(dfun, speeds, dv):
        if root <= speeds[0] or root >= speeds[-1]:
            continue
        kind = "max" if dfun(root * (1 - 1e-6)) > 0 else "min"
        turning.append({"kind": kind, "speed": float(root), name: float(vfun(root))})

    def near(speed):
        if not crit:
            return ""
        c = min(crit, key=lambda c: abs(c.speed - speed))
        return c.mode if abs(c.speed - speed) < 0.1 * c.speed else ""

    def crossing(level, lo, hi, upward):
        """First (upward) or last (downward) speed in (lo, hi) where V crosses level."""
        sel = (speeds > lo) & (speeds < hi)
        idx = np.nonzero(sel)[0]
        if idx.size == 0:
            return None
        g = v[idx] - level
        if upward:
            hit = np.nonzero(g >= 0)[0]
            if hit.size == 0:
                return None
            i = idx[hit[0]]
            a, b = (speeds[i - 1] if i > 0 else lo), speeds[i]
        else:
            hit = np.nonzero(g <= 0)[0]
            if hit.size == 0:
                return None
            i = idx[hit[-1]]
            a, b = speeds[i], (speeds[i + 1] if i + 1 < speeds.size else hi)
        a, b = max(a, lo), min(b, hi)
        fa, fb = vfun(a) - level, vfun(b) - level
        if fa == 0:
            return float(a)
        if fb == 0 or fa * fb > 0:
            return float(b if upward else a)
        return float(brentq(lambda w: vfun(w) - level, a, b, xtol=1e-11, rtol=1e-14))

    jumps = []
    visited = []
    # quasi-static coast-up: follow rising branches, jump at each local maximum
    w0 = float(speeds[0])
    maxima = [t for t in turning if t["kind"] == "max"]
    minima = [t for t in turning if t["kind"] == "min"]
    cur = w0
    while True:
        nxt = next((t for t in maxima if t["speed"] > cur), None)
        if nxt is None:
            visited.append((cur, float(speeds[-1])))
            break
        visited.append((cur, nxt["speed"]))
        land = crossing(nxt[name], nxt["speed"] * (1 + 1e-9), float(speeds[-1]), upward=True)
        jumps.append({"direction": "coast-up", name: nxt[name], "speed_before": nxt["speed"],
                      "speed_after": land, "near": near(nxt["speed"])})
        if land is None:
            break
        cur = land
    # quasi-static coast-down: follow rising branches downwards, jump at each local minimum
    cur = float(speeds[-1])
    while True:
        nxt = next((t for t in reversed(minima) if t["speed"] < cur), None)
        if nxt is None:
            visited.append((w0, cur))
            break
        visited.append((nxt["speed"], cur))
        land = crossing(nxt[name], w0, nxt["speed"] * (1 - 1e-9), upward=False)
        jumps.append({"direction": "coast-down", name: nxt[name], "speed_before": nxt["speed"],
                      "speed_after": land, "near": near(nxt["speed"])})
        if land is None:
            break
        cur = land
    # unreachable = scanned range minus everything a coast-up or coast-down visits
    visited.sort()
    bands, reach = [], w0
    for a, b in visited:
        if a > reach:
            bands.append([float(reach), float(a)])
        reach = max(reach, b)
    if reach < speeds[-1]:
        bands.append([float(reach), float(speeds[-1])])
    bands = [b for b in bands if b[1] - b[0] > 1e-9]

    operating = {float(c): operating_points(structure, drive, float(c), speeds) for c in voltages}
    return SteadyStateResult(
        speeds=speeds, command=v, slope=dv, whirl_power=p, energy_slope=energy_slope,
        attainable=energy_slope < 0, turning_points=turning, jumps=jumps,
        unreachable_bands_rad_s=bands, operating=operating, reference_speed=float(ref),
        command_name=name, command_unit=unit, spin_damping=structure.spin_damping, drive=drive,
        scenario=scenario, critical=crit,
    )
