"""Stepping-kernel benchmark: Section 5 transient, 100 s simulated, three ways.

1. the twin's compiled RK4 (numba, dt = 1e-4 s, with recording at 1 kHz),
2. scipy ``solve_ivp`` (DOP853, rtol 1e-8, atol 1e-10) on the same equations,
3. a plain C RK4 of the same equations (bench/rk4_section5.c, gcc -O2), if gcc exists.

Prints wall times, ns per step and the ratios.  Figures only: nothing is asserted.
Run: ``make bench`` or ``.venv/bin/python bench/bench_kernel.py [--voltage V]``.
"""
from __future__ import annotations

import argparse
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sommer_twin.simulation.scenario import load_scenario  # noqa: E402
from sommer_twin.simulation.transient import simulate  # noqa: E402


def scipy_rhs(sc, volts):
    p = sc.structure
    m, jspin, c, ke, kz = p.disc_mass, p.spin_inertia, p.external_damping, p.stiffness_eta, p.stiffness_zeta
    km, r, ind = sc.drive.torque_constant, sc.drive.resistance, sc.drive.inductance

    def f(t, s):
        x, y, xd, yd, th, thd, i = s
        cs, sn = math.cos(th), math.sin(th)
        eta, zeta = x * cs + y * sn, -x * sn + y * cs
        fe, fz = -ke * eta, -kz * zeta
        load = -(fe * zeta - fz * eta)
        return [xd, yd, (fe * cs - fz * sn - c * xd) / m, (fe * sn + fz * cs - c * yd) / m,
                thd, (km * i - load) / jspin, (volts - km * thd - r * i) / ind]

    return f


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voltage", type=float, default=60.0)
    ap.add_argument("--duration", type=float, default=100.0)
    args = ap.parse_args()
    sc = load_scenario("second_kind")
    dt = sc.settings.time_step  # the scenario's step (knife-edges converged, see reproduce)
    n_steps = int(round(args.duration / dt))
    dt_c = 1e-4  # the C baseline's step, for a like-for-like ns/step
    n_c = int(round(args.duration / dt_c))

    simulate(sc, args.voltage, duration=0.01)  # compile outside the timing
    t0 = time.perf_counter()
    res = simulate(sc, args.voltage, duration=args.duration, time_step=dt)
    t_kernel = time.perf_counter() - t0
    ns_kernel = t_kernel / n_steps * 1e9
    t0 = time.perf_counter()
    res_c = simulate(sc, args.voltage, duration=args.duration, time_step=dt_c)
    ns_kernel_c = (time.perf_counter() - t0) / n_c * 1e9

    t0 = time.perf_counter()
    sol = solve_ivp(scipy_rhs(sc, args.voltage), (0.0, args.duration), sc.initial_state(),
                    method="DOP853", rtol=1e-8, atol=1e-10)
    t_scipy = time.perf_counter() - t0

    print(f"Section 5 transient, {args.voltage:g} V, {args.duration:g} s simulated")
    print(f"  twin kernel, dt {dt:g} s : {t_kernel:8.3f} s  {ns_kernel:7.1f} ns/step   "
          f"final speed {res.spin_speed[-1]:.6f} rad/s")
    print(f"  twin kernel, dt {dt_c:g} s : {ns_kernel_c * n_c * 1e-9:8.3f} s  {ns_kernel_c:7.1f} ns/step   "
          f"final speed {res_c.spin_speed[-1]:.6f} rad/s")
    print(f"  solve_ivp DOP853 1e-8   : {t_scipy:8.3f} s  ({sol.t.size} accepted steps)   "
          f"final speed {sol.y[5, -1]:.6f} rad/s")
    print(f"  ratio solve_ivp / kernel: {t_scipy / t_kernel:8.1f} x  "
          f"(|speed difference| at the end {abs(res.spin_speed[-1] - sol.y[5, -1]):.2e} rad/s)")

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc:
        with tempfile.TemporaryDirectory() as tmp:
            exe = Path(tmp) / "rk4"
            src = Path(__file__).with_name("rk4_section5.c")
            subprocess.run([cc, "-O2", "-o", str(exe), str(src), "-lm"], check=True)
            best = min(
                (subprocess.run([str(exe), str(args.voltage), str(args.duration)], capture_output=True,
                                text=True, check=True).stdout.split() for _ in range(3)),
                key=lambda row: float(row[1]),
            )
        ns_c = float(best[1])
        print(f"  C RK4 (gcc -O2)         : {ns_c * n_c * 1e-9:8.3f} s  {ns_c:7.1f} ns/step   "
              f"final speed {float(best[0]):.6f} rad/s")
        print(f"  ratio kernel / C (ns/step, both dt {dt_c:g} s): {ns_kernel_c / ns_c:6.2f} x")
    else:
        print("  (no C compiler: C baseline skipped)")


if __name__ == "__main__":
    main()
