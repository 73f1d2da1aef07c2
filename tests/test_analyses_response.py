"""Unbalance frequency response (Section 3.1, Fig. 4), checked against a long transient."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sommer_twin.analyses import critical_speeds, unbalance_response, whirl_modes
from sommer_twin.physics.lateral_rotor import LateralRotorParameters
from sommer_twin.simulation.scenario import load_scenario


def test_chapter_dominant_amplitudes():
    st = load_scenario("first_kind_lateral").structure
    crit = {c.mode: c.speed for c in critical_speeds(st)}
    r = unbalance_response(st, speeds=[crit["1BW"], crit["1FW"]])
    x, y, px, py = r.normalised[0]
    assert min(x, py) > max(y, px)  # x*, phi_y* dominate at 1BW
    x, y, px, py = r.normalised[1]
    assert min(y, px) > max(x, py)  # y*, phi_x* dominate at 1FW
    assert r.reference_speed == pytest.approx(crit["1BW"])
    d = r.to_dict()
    assert set(d["normalised_amplitudes"]) == {"x*", "y*", "phi_x*", "phi_y*"}


def test_normalisation_definitions():
    st = load_scenario("first_kind_lateral").structure
    r = unbalance_response(st, speeds=[30.0, 60.0])
    w = r.reference_speed
    np.testing.assert_allclose(r.normalised[:, 0], 0.33 * w**2 * r.amplitude[:, 0] / 9.81)
    np.testing.assert_allclose(r.normalised[:, 1], 0.4 * w**2 * r.amplitude[:, 1] / 9.81)
    np.testing.assert_allclose(r.normalised[:, 2], 100 * r.amplitude[:, 2])
    np.testing.assert_allclose(r.normalised[:, 3], 120 * r.amplitude[:, 3])


OWN = LateralRotorParameters(left_span=0.35, right_span=0.55, disc_mass=12.0, polar_inertia=0.3,
                             diametral_inertia=0.2, eccentricity=0.002, unbalance_phase=0.4,
                             disc_damping=150.0, disc_tilt_damping=6.0, bearing_damping_x=60.0,
                             bearing_damping_y=90.0, bearing_stiffness_x=25000.0,
                             bearing_stiffness_y=45000.0)


@pytest.mark.parametrize("omega", [40.0, 75.0])
def test_own_parameters_match_long_constant_speed_transient(omega):
    """Integrate Eq. 2 at constant speed with scipy until transients die; fit the harmonics."""
    m, c, k = OWN.matrices(omega)
    minv = np.linalg.inv(m)
    me = OWN.disc_mass * OWN.eccentricity
    ph = OWN.unbalance_phase

    def rhs(t, s):
        q, v = s[:4], s[4:]
        f = np.array([me * omega**2 * np.cos(omega * t + ph), me * omega**2 * np.sin(omega * t + ph), 0, 0])
        return np.concatenate([v, minv @ (f - c @ v - k @ q)])

    slowest = -np.max(whirl_modes(OWN, [omega])[1])
    t_end = 25.0 / slowest
    period = 2 * np.pi / omega
    t_fit = np.linspace(t_end - 4 * period, t_end, 400)
    sol = solve_ivp(rhs, (0.0, t_end), np.zeros(8), method="DOP853", rtol=1e-10, atol=1e-13,
                    t_eval=t_fit)
    basis = np.stack([np.cos(omega * t_fit), np.sin(omega * t_fit)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, sol.y[:4].T, rcond=None)  # q = a cos + b sin
    q_transient = coef[0] - 1j * coef[1]  # q = Re(Q e^{i w t})
    r = unbalance_response(OWN, speeds=[omega])
    np.testing.assert_allclose(r.complex_amplitude[0], q_transient, rtol=1e-5,
                               atol=1e-9 * np.abs(q_transient).max())
    # the chapter's harmonic forms reproduce the signal
    a, b, cc, dd = r.amplitude[0]
    al, be, ga, de = r.phase[0]
    t = t_fit
    np.testing.assert_allclose(sol.y[0], a * np.cos(omega * t + al), atol=1e-5 * a)
    np.testing.assert_allclose(sol.y[1], b * np.sin(omega * t + be), atol=1e-5 * b)
    np.testing.assert_allclose(sol.y[2], -cc * np.sin(omega * t + ga), atol=1e-5 * cc)
    np.testing.assert_allclose(sol.y[3], dd * np.cos(omega * t + de), atol=1e-5 * dd)
