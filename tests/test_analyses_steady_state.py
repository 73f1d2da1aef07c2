"""Steady-state energy balance W_m = W_d (Section 3.2, Eq. 6-7, Figs. 5-6)."""
import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from sommer_twin.analyses import command_curve, operating_points, steady_state
from sommer_twin.physics.lateral_rotor import LateralRotorParameters
from sommer_twin.physics.motor import MotorParameters
from sommer_twin.simulation.scenario import load_scenario


@pytest.fixture(scope="module")
def chapter():
    sc = load_scenario("first_kind_lateral")
    return sc, steady_state(sc.structure, sc.drive, voltages=(25.0, 35.0, 40.0))


def test_chapter_jump_voltages_and_speeds(chapter):
    _, r = chapter
    up = [j for j in r.jumps if j["direction"] == "coast-up"]
    down = sorted((j for j in r.jumps if j["direction"] == "coast-down"), key=lambda j: j["speed_before"])
    assert [j["voltage"] for j in up] == pytest.approx([28.81, 44.83], abs=0.05)
    assert [j["voltage"] for j in down] == pytest.approx([26.43, 37.77], abs=0.05)
    assert [j["speed_after"] for j in up] == pytest.approx([57.07, 89.1], abs=0.1)
    assert [j["near"] for j in up] == ["1BW", "1FW"]


def test_chapter_unreachable_bands(chapter):
    _, r = chapter
    assert len(r.unreachable_bands_rad_s) == 2
    assert r.unreachable_bands_rad_s[0] == pytest.approx([48.79, 51.1], abs=0.3)
    assert r.unreachable_bands_rad_s[1] == pytest.approx([68.9, 72.7], abs=0.3)


def test_chapter_operating_points(chapter):
    _, r = chapter
    assert [len(r.operating[v]) for v in (25.0, 35.0, 40.0)] == [1, 1, 3]
    labels = [p["attainable"] for p in r.operating[40.0]]
    assert labels == [True, False, True]  # the middle solution is unstable
    d = r.to_dict()
    assert {"jumps", "unreachable_bands_rad_s", "branches", "operating_points"} <= set(d)
    assert [b["label"] for b in d["branches"]] == ["attainable", "unstable"] * 2 + ["attainable"]


def test_known_value_of_the_curve(chapter):
    sc, _ = chapter
    v, _, _ = command_curve(sc.structure, sc.drive, [57.07])
    assert v[0] == pytest.approx(28.81, abs=0.01)


def test_attainable_sign_matches_energy_slope(chapter):
    """d(W_m - W_d)/d omega at fixed V by finite differences of the per-cycle energies."""
    from sommer_twin.analyses import dissipated_power

    sc, _ = chapter
    st, km, rm = sc.structure, sc.drive.torque_constant, sc.drive.resistance
    ws = np.array([30.0, 48.5, 50.0, 60.0, 68.0, 71.0, 100.0])
    r = steady_state(st, sc.drive, speeds=ws)
    h = 1e-5
    for w, attainable, es in zip(ws, r.attainable, r.energy_slope):
        v = command_curve(st, sc.drive, [w])[0][0]

        def balance(x):
            wm = 2 * np.pi * km * (v - km * x) / rm
            wd = 2 * np.pi * (dissipated_power(st, [x])[0] / x + st.spin_damping * x)
            return wm - wd

        slope = (balance(w + h) - balance(w - h)) / (2 * h)
        assert slope == pytest.approx(es, rel=1e-5)
        assert (slope < 0) == bool(attainable)
    assert list(r.attainable) == [True, True, False, True, True, False, True]


def _eq7_voltage(st, drive, w):
    """Independent route: the chapter's eight real equations and Eq. 7 (errata fixed)."""
    m, c, k = st.matrices(w)
    z = k - w**2 * m
    big = np.block([[z, w * c], [-w * c, z]])
    f = st.disc_mass * st.eccentricity * w**2
    fc = np.array([f, 0, 0, 0])
    fs = np.array([0, f, 0, 0])
    sol = np.linalg.solve(big, np.concatenate([fc, fs]))
    qc, qs = sol[:4], sol[4:]
    a, alpha = np.hypot(qc[0], qs[0]), np.arctan2(-qs[0], qc[0])      # x = A cos(wt + alpha)
    b, beta = np.hypot(qc[1], qs[1]), np.arctan2(qc[1], qs[1])        # y = B sin(wt + beta)
    cc, gamma = np.hypot(qc[2], qs[2]), np.arctan2(-qc[2], -qs[2])    # phi_x = -C sin(wt + gamma)
    d, delta = np.hypot(qc[3], qs[3]), np.arctan2(-qs[3], qc[3])      # phi_y = D cos(wt + delta)
    rx, ry, re, rp, rb = (st.bearing_damping_x, st.bearing_damping_y, st.disc_damping,
                          st.disc_tilt_damping, st.spin_damping)
    arm, arm2 = st.coupling_arm, st.tilt_arm_squared
    bracket = ((2 * rx + re) * a**2 + (2 * ry + re) * b**2 + (arm2 * ry + rp) * cc**2
               + (arm2 * rx + rp) * d**2 + 2 * arm * rx * a * d * np.cos(alpha - delta)
               + 2 * arm * ry * b * cc * np.cos(beta - gamma) + 2 * rb)
    km, rm = drive.torque_constant, drive.resistance
    return km * w + rm * bracket * w / (2 * km)


OWN = LateralRotorParameters(left_span=0.28, right_span=0.62, disc_mass=18.0, polar_inertia=0.5,
                             diametral_inertia=0.27, eccentricity=0.0015, disc_damping=25.0,
                             disc_tilt_damping=1.5, bearing_damping_x=7.0, bearing_damping_y=12.0,
                             bearing_stiffness_x=24000.0, bearing_stiffness_y=38000.0,
                             spin_damping=0.001)
OWN_DRIVE = MotorParameters(torque_constant=0.6, resistance=3.5, inductance=0.0)


def test_own_parameters_curve_matches_eq7_eight_equations():
    ws = np.linspace(5.0, 150.0, 97)
    v, _, _ = command_curve(OWN, OWN_DRIVE, ws)
    ref = np.array([_eq7_voltage(OWN, OWN_DRIVE, w) for w in ws])
    np.testing.assert_allclose(v, ref, rtol=1e-10)


def test_own_parameters_jumps_match_turning_points_found_by_optimisation():
    r = steady_state(OWN, OWN_DRIVE, speed_max=150.0)
    up = [j for j in r.jumps if j["direction"] == "coast-up"]
    down = [j for j in r.jumps if j["direction"] == "coast-down"]
    assert len(up) >= 1 and len(down) >= 1
    for j in up:  # local maximum of the independent Eq. 7 curve
        w0 = j["speed_before"]
        res = minimize_scalar(lambda w: -_eq7_voltage(OWN, OWN_DRIVE, w), bounds=(w0 - 1.0, w0 + 1.0),
                              method="bounded", options={"xatol": 1e-9})
        assert -res.fun == pytest.approx(j["voltage"], abs=1e-6)
        assert res.x == pytest.approx(w0, abs=1e-3)
        # landing speed: the independent curve returns to the same voltage there
        land = brentq(lambda w: _eq7_voltage(OWN, OWN_DRIVE, w) - j["voltage"],
                      j["speed_after"] - 0.5, j["speed_after"] + 0.5)
        assert land == pytest.approx(j["speed_after"], abs=1e-6)
    for j in down:
        w0 = j["speed_before"]
        res = minimize_scalar(lambda w: _eq7_voltage(OWN, OWN_DRIVE, w), bounds=(w0 - 1.0, w0 + 1.0),
                              method="bounded", options={"xatol": 1e-9})
        assert res.fun == pytest.approx(j["voltage"], abs=1e-6)
    # operating points just above a coast-up jump voltage: only the post-jump branch
    # and the lower branch below the fold disappear -> fewer solutions than just below
    vj = up[0]["voltage"]
    below = operating_points(OWN, OWN_DRIVE, vj - 1e-3, r.speeds)
    above = operating_points(OWN, OWN_DRIVE, vj + 1e-3, r.speeds)
    assert len(below) == len(above) + 2


def test_torque_source_curve():
    sc = load_scenario("first_kind_lateral")
    t, _, p = command_curve(sc.structure, None, [40.0, 60.0])
    np.testing.assert_allclose(t, p / np.array([40.0, 60.0]) + sc.structure.spin_damping * np.array([40.0, 60.0]))
    r = steady_state(sc.structure, None, n_speeds=500)
    assert r.command_unit == "N·m"
    assert len([j for j in r.jumps if j["direction"] == "coast-up"]) == 2
