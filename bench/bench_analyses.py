"""Benchmark of the analyses (prints times and ratios; asserts nothing about time).

    PYTHONPATH=. .venv/bin/python bench/bench_analyses.py [--sample N]

* 200 x 200 (kappa x Omega*) stability map: rotating-frame fast path and the compiled
  RK4 Floquet map, beside a plain per-point ``solve_ivp`` monodromy loop (the chapter's
  Eq. 21/27 over T = 2 pi / Omega, DOP853) on a random sample of the same points,
  extrapolated to the full map.  The sample's stability verdicts are compared too.
* Campbell diagram and steady-state curve of 2,000 speeds.

Targets of the issue: map <= 10 s, 2,000-speed curve <= 2 s.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from sommer_twin.analyses import campbell_diagram, stability_map, steady_state
from sommer_twin.analyses.stability import monodromy_solve_ivp
from sommer_twin.analyses.stability_map import DEFAULT_TOL
from sommer_twin.physics.jeffcott_shaft import JeffcottParameters
from sommer_twin.simulation.scenario import load_scenario


def timed(fn, *a, repeat=1, **kw):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*a, **kw)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=60, help="points for the solve_ivp reference loop")
    ap.add_argument("--n", type=int, default=200, help="map size n x n")
    args = ap.parse_args(argv)
    n = args.n
    kappa = np.linspace(0.0, 0.9, n)
    omega = np.linspace(0.01, 2.0, n)
    xi = 60.0 / (2 * 10.0 * np.sqrt(12000.0))  # Table 4: c = 60 N·s/m

    # warm up the compiled kernels (numba compile / cache load is not part of the timing)
    stability_map(kappa[:3], omega[:3], xi=xi, method="floquet")
    t_rot, m_rot = timed(stability_map, kappa, omega, xi=xi, method="rotating", repeat=3)
    t_flo, m_flo = timed(stability_map, kappa, omega, xi=xi, method="floquet")
    agree = np.mean(m_rot.unstable == m_flo.unstable)

    rng = np.random.default_rng(1)
    ik = rng.integers(0, n, args.sample)
    iw = rng.integers(0, n, args.sample)
    t0 = time.perf_counter()
    verdict = []
    for a, b in zip(ik, iw):
        k, w = kappa[a], omega[b]
        # dimensionless shaft: m = 1, k_s = 1, c = 2 xi (Omega_avg = 1 rad/s)
        st = JeffcottParameters(disc_mass=1.0, external_damping=2 * xi, stiffness_eta=1.0 - k,
                                stiffness_zeta=1.0 + k)
        mono = monodromy_solve_ivp(st, w, periods=2.0, rtol=1e-8, atol=1e-11)
        g = np.log(np.max(np.abs(np.linalg.eigvals(mono)))) / (2 * np.pi / w)
        verdict.append(g > DEFAULT_TOL)
    t_ivp = time.perf_counter() - t0
    per_point = t_ivp / args.sample
    t_ivp_full = per_point * n * n
    same = np.mean(np.array(verdict) == m_rot.unstable[0][ik, iw])

    print(f"stability map {n} x {n} (kappa x Omega*), xi = {xi:.4f}:")
    print(f"  rotating-frame eigenvalues (fast path) : {t_rot:8.3f} s")
    print(f"  compiled RK4 Floquet monodromy         : {t_flo:8.3f} s   (verdicts agree on {100 * agree:.2f} %)")
    print(f"  per-point solve_ivp monodromy, {args.sample} pts : {t_ivp:8.3f} s = {1e3 * per_point:.1f} ms/point"
          f" -> {t_ivp_full:.0f} s for the full map (extrapolated); verdicts agree on {100 * same:.1f} % of the sample")
    print(f"  ratio solve_ivp / rotating : {t_ivp_full / t_rot:10.0f} x")
    print(f"  ratio solve_ivp / Floquet  : {t_ivp_full / t_flo:10.0f} x")
    print(f"  target <= 10 s: rotating {'met' if t_rot <= 10 else 'MISSED'}, Floquet {'met' if t_flo <= 10 else 'MISSED'}")

    lat = load_scenario("first_kind_lateral")
    campbell_diagram(lat.structure, n_speeds=10)
    steady_state(lat.structure, lat.drive, n_speeds=10)
    t_c, _ = timed(campbell_diagram, lat.structure, n_speeds=2000, repeat=3)
    t_s, _ = timed(steady_state, lat.structure, lat.drive, n_speeds=2000, voltages=(25.0, 35.0, 40.0), repeat=3)
    print("curves of 2,000 speeds (Section 3):")
    print(f"  Campbell diagram + critical speeds     : {t_c:8.3f} s")
    print(f"  steady state + jumps + operating points: {t_s:8.3f} s")
    print(f"  target <= 2 s: {'met' if max(t_c, t_s) <= 2 else 'MISSED'}")


if __name__ == "__main__":
    main()
