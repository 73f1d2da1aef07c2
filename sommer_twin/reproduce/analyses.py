"""Reproduction-report rows for the analyses: one :class:`Check` per chapter number.

:func:`analysis_checks` runs every analysis on the chapter's scenarios, compares with
the chapter's values (errata of ``docs/physics.md`` applied) and saves the
figures (Figs. 3, 4, 5-6, 15-16, 17, 19, 25, 27-28 and Eq. 18) into ``out_dir``.
It takes a few seconds (plus numba compilation on a cold cache).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..analyses.campbell import campbell_diagram
from ..analyses.response import unbalance_response
from ..analyses.stability import stability
from ..analyses.stability_map import critical_damping_ratio, stability_map, stability_map_for
from ..analyses.steady_state import steady_state
from ..analyses.ujoint import ujoint_spectrum
from ..simulation.scenario import load_scenario
from .report import Check

__all__ = ["analysis_checks"]


def _num(id, section, quantity, chapter, twin, tol, unit="rad/s", note="", figure=""):
    ok = twin is not None and math.isfinite(twin) and abs(twin - chapter) <= tol
    return Check(id=id, section=section, quantity=quantity, chapter=chapter,
                 twin=float("nan") if twin is None else float(twin), tolerance=tol, passed=bool(ok),
                 unit=unit, note=note, figure=figure)


def analysis_checks(out_dir: Path, quick: bool = False) -> list[Check]:
    """Run the analyses, save figures into ``out_dir`` and return the report rows.

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG figures (created if needed).
    quick : bool
        Coarser grids and no 3-D map (for smoke tests).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    checks: list[Check] = []

    # ---------------------------------------------------------------- Section 3.1: Campbell
    lat = load_scenario("first_kind_lateral")
    fig = "fig03_campbell.png"
    camp = campbell_diagram(lat.structure, n_speeds=200 if quick else 600, scenario=lat.name)
    camp.plot(out / fig)
    crit = {c.mode: c.speed for c in camp.critical}
    for mode, value, tol, note in (
        ("1BW", 48.8, 0.2, "chapter prints 48.97 (transposition); 48.77-48.79 per notes"),
        ("1FW", 68.9, 0.1, ""),
        ("2BW", 132.8, 0.2, "no Sommerfeld jump there (too little damping energy)"),
    ):
        checks.append(_num(f"S3-crit-{mode}", "3.1", f"{mode} critical speed", value, crit.get(mode), tol,
                           note=note, figure=fig))

    # ---------------------------------------------------------------- Section 3.1: response
    fig = "fig04_response.png"
    resp = unbalance_response(lat.structure, n_speeds=400 if quick else 1200, scenario=lat.name)
    resp.plot(out / fig)
    names = ("x*", "y*", "phi_x*", "phi_y*")

    def dominant(speed):
        i = int(np.argmin(np.abs(resp.speeds - speed)))
        order = np.argsort(-resp.normalised[i])
        return {names[order[0]], names[order[1]]}

    for mode, expect in (("1BW", {"x*", "phi_y*"}), ("1FW", {"y*", "phi_x*"})):
        got = dominant(crit.get(mode, float("nan"))) if mode in crit else set()
        checks.append(Check(id=f"S3-dominant-{mode}", section="3.1",
                            quantity=f"dominant normalised amplitudes at {mode}",
                            chapter=", ".join(sorted(expect)), twin=", ".join(sorted(got)),
                            tolerance="same pair", passed=got == expect, figure=fig))

    # ---------------------------------------------------------------- Section 3.2: energy balance
    fig = "fig05_06_steady_state.png"
    ss = steady_state(lat.structure, lat.drive, n_speeds=1000 if quick else 2000,
                      voltages=(25.0, 35.0, 40.0), scenario=lat.name)
    ss.plot(out / fig, voltages=[25.0, 26.43, 28.81, 35.0, 37.77, 40.0, 44.83])
    up = [j for j in ss.jumps if j["direction"] == "coast-up"]
    down = [j for j in ss.jumps if j["direction"] == "coast-down"]
    down.sort(key=lambda j: j["speed_before"])

    def get(lst, i, key):
        return lst[i][key] if len(lst) > i and lst[i][key] is not None else None

    rows = (
        ("S3-V-1BW-up", "coast-up jump voltage at 1BW (end of capture)", 28.81, get(up, 0, "voltage")),
        ("S3-V-1BW-down", "coast-down jump voltage at 1BW (start of capture)", 26.43, get(down, 0, "voltage")),
        ("S3-V-1FW-down", "coast-down jump voltage at 1FW (start of capture)", 37.77, get(down, 1, "voltage")),
        ("S3-V-1FW-up", "coast-up jump voltage at 1FW (end of capture)", 44.83, get(up, 1, "voltage")),
    )
    for id_, q, value, twin in rows:
        checks.append(_num(id_, "3.2", q, value, twin, 0.05, unit="V", figure=fig))
    checks.append(_num("S3-jump-1BW", "3.2", "speed after the 1BW coast-up jump", 57.07,
                       get(up, 0, "speed_after"), 0.1, figure=fig))
    checks.append(_num("S3-jump-1FW", "3.2", "speed after the 1FW coast-up jump", 89.1,
                       get(up, 1, "speed_after"), 0.1, figure=fig))
    bands = ss.unreachable_bands_rad_s
    for i, (lo, hi) in enumerate(((48.79, 51.1), (68.9, 72.7))):
        b = bands[i] if len(bands) > i else [None, None]
        checks.append(_num(f"S3-band{i + 1}-low", "3.2", f"unreachable band {i + 1}, lower end", lo, b[0], 0.3,
                           figure=fig))
        checks.append(_num(f"S3-band{i + 1}-high", "3.2", f"unreachable band {i + 1}, upper end", hi, b[1], 0.3,
                           figure=fig))
    for v, n in ((25.0, 1), (35.0, 1), (40.0, 3)):
        got = len(ss.operating[v])
        checks.append(Check(id=f"S3-oppoints-{v:g}V", section="3.2",
                            quantity=f"number of operating points at {v:g} V", chapter=n, twin=got,
                            tolerance=0, passed=got == n, unit="", figure=fig))

    # ---------------------------------------------------------------- Sections 5-6: stability
    n_speeds = 401 if quick else 1201
    cases = (
        ("S5-c60", "5.3", "second_kind", [], (89.65, 126.2), "fig15_16_stability_c60.png",
         "c = 60 N·s/m"),
        ("S5-c0", "5.3", "second_kind", ["structure.external_damping=0"], (89.44, 126.49), "",
         "c = 0"),
        ("S5-k04", "5.5", "second_kind_kappa04", [], (69.28, 105.8), "", "kappa = 0.4, c = 0"),
        ("S6-c60", "6.2", "third_kind", [], (89.7, 126.2, 133.2), "fig27_28_stability_lambda_c60.png",
         "lambda = 0.002 s, c = 60"),
        ("S6-c100", "6.2", "third_kind_c100", [], (90.0, 125.7, 151.9), "fig28_stability_lambda_c100.png",
         "lambda = 0.002 s, c = 100"),
    )
    worst = 0.0
    for id_, sec, name, ov, expect, fig, desc in cases:
        sc = load_scenario(name, ov)
        res = stability(sc.structure, n_speeds=n_speeds, method="both", scenario=name)
        if fig:
            res.plot(out / fig)
        worst = max(worst, res.cross_check.get("max_difference_rad_s", float("inf")))
        b = res.boundaries_rad_s
        labels = ("lower boundary", "upper boundary", "permanent threshold")
        for i, value in enumerate(expect):
            twin = b[i] if len(b) > i else None
            if i == 2:
                twin = res.permanent_threshold_rad_s
            checks.append(_num(f"{id_}-{('u1', 'u2', 'th')[i]}", sec, f"{labels[i]}, {desc}", value, twin, 0.1,
                               note="Floquet monodromy (compiled RK4)", figure=fig))
        if len(expect) == 2:
            ok = res.permanent_threshold_rad_s is None
            checks.append(Check(id=f"{id_}-nothreshold", section=sec, quantity=f"no permanent instability, {desc}",
                                chapter="none", twin="none" if ok else f"{res.permanent_threshold_rad_s:.2f}",
                                tolerance="", passed=ok, figure=fig))
    checks.append(Check(id="S5-floquet-vs-rotating", section="5.2/6.2",
                        quantity="largest boundary difference, Floquet vs rotating frame",
                        chapter=0.0, twin=worst, tolerance=1e-3, passed=worst <= 1e-3, unit="rad/s"))

    # ---------------------------------------------------------------- stability maps
    nk, nw = (60, 80) if quick else (200, 200)
    fig = "fig17_map_c0.png"
    m17 = stability_map(np.linspace(0, 0.9, nk), np.linspace(0.01, 2.0, nw), xi=0.0,
                        reference_speed=None, marked_kappa=1 / 3)
    m17.plot(out / fig)
    iv = m17.refined_intervals(1 / 3)
    checks.append(_num("S5-map-c0-low", "5.3", "map at kappa = 1/3, c = 0: lower Omega*",
                       math.sqrt(2 / 3), iv[0][0] if iv else None, 1e-3, unit="-",
                       note="Omega* = sqrt(1 - kappa) (89.44 / 109.54 rad/s)", figure=fig))
    checks.append(_num("S5-map-c0-high", "5.3", "map at kappa = 1/3, c = 0: upper Omega*",
                       math.sqrt(4 / 3), iv[0][1] if iv else None, 1e-3, unit="-", figure=fig))
    sc = load_scenario("second_kind")
    w_avg = math.sqrt(sc.structure.mean_stiffness / sc.structure.disc_mass)
    xi_c = critical_damping_ratio(1 / 3)
    c_vanish = xi_c * 2 * sc.structure.disc_mass * w_avg
    checks.append(_num("S5-map-vanish", "5.3", "damping at which the kappa = 1/3 zone vanishes (Fig. 18)",
                       370.0, c_vanish, 5.0, unit="N·s/m",
                       note="chapter prints 365; the notes' erratum gives ~370"))
    if not quick:
        fig = "fig19_map_3d.png"
        m19 = stability_map(np.linspace(0, 0.9, 60), np.linspace(0.01, 2.0, 100), xi=np.linspace(0, 0.3, 7))
        m19.plot(out / fig)
        checks.append(Check(id="S5-map-3d", section="5.3", quantity="unstable region shrinks as xi grows (Fig. 19)",
                            chapter="monotone", twin="monotone" if np.all(np.diff(m19.unstable.mean(axis=(1, 2))) <= 0)
                            else "not monotone", tolerance="", passed=bool(
                                np.all(np.diff(m19.unstable.mean(axis=(1, 2))) <= 0)), figure=fig))
    k04 = load_scenario("second_kind_kappa04")
    st = k04.structure
    km = k04.drive.torque_constant
    lo_b = math.sqrt(st.stiffness_eta / st.disc_mass)
    # coast-up path of Fig. 25 from the twin's own step transients (mean speed per voltage)
    from ..simulation.transient import step_response_path

    volts = np.arange(10.0, 125.0, 10.0 if quick else 5.0)
    path = step_response_path(k04, volts, duration=60.0)
    fig = "fig25_map_kappa04_path.png"
    m25 = stability_map_for(st, np.linspace(0, 0.9, nk), np.linspace(0.01, 2.4, nw), path=path,
                            path_label="coast-up: step transients from rest (mean speed)",
                            scenario=k04.name)
    m25.plot(out / fig)
    iv = m25.refined_intervals(st.non_circularity)
    checks.append(_num("S5-map-k04-low", "5.5", "map at kappa = 0.4, c = 0: lower boundary", 69.28,
                       iv[0][0] * m25.reference_speed if iv else None, 0.1, figure=fig))
    checks.append(_num("S5-map-k04-high", "5.5", "map at kappa = 0.4, c = 0: upper boundary", 105.8,
                       iv[0][1] * m25.reference_speed if iv else None, 0.1, figure=fig))
    checks.append(_num("S5-map-k04-capture-V", "5.5", "voltage at the lower boundary, V = k_m Omega", 34.6,
                       km * lo_b, 0.05, unit="V", figure=fig))

    # ---------------------------------------------------------------- Section 4: U-joint
    tor = load_scenario("first_kind_torsional")
    fig = "eq18_ujoint.png"
    uj = ujoint_spectrum(tor.structure, n_harmonics=4, scenario=tor.name)
    uj.plot(out / fig)
    checks.append(_num("S4-omega-n0", "4.1", "omega_n0 = sqrt(k_t (1/J_m + 1/J_d))", 176.21,
                       uj.natural_frequency, 0.005, figure=fig))
    for i, value in ((2, 0.5969), (4, 0.1781), (6, 0.0532), (8, 0.0159)):
        checks.append(_num(f"S4-a{i}", "4.1", f"Fourier coefficient a{i} (Eq. 18)", value,
                           round(uj.coefficient(i), 4), 5e-5, unit="-",
                           note=f"unrounded {uj.coefficient(i):.6f}", figure=fig))
    zone_a = uj.to_dict()["zone_a_rad_s"]
    checks.append(_num("S4-zoneA", "4.1", "Zone A prediction omega_n0 / 2 (harmonic 2 Omega)", 88.1, zone_a, 0.05,
                       note="chapter's Zone A capture is at 94.7 rad/s mean output speed", figure=fig))
    return checks
