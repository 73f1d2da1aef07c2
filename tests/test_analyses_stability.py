"""Stability of the asymmetric shaft (Sections 5.2-6.2, Eq. 21, 27; Figs. 15-16, 27-28)."""
import numpy as np
import pytest

from sommer_twin.analyses import (floquet_growth_rate, monodromy, monodromy_solve_ivp, rotating_frame_valid,
                                  rotating_growth_rate, stability)
from sommer_twin.analyses.stability import rotating_frame_matrix
from sommer_twin.physics.jeffcott_shaft import JeffcottParameters
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario

CASES = [
    ("second_kind", [], [89.65, 126.2], None),
    ("second_kind", ["structure.external_damping=0"], [89.44, 126.49], None),
    ("second_kind_kappa04", [], [69.28, 105.8], None),
    ("third_kind", [], [89.7, 126.2, 133.2], 133.2),
    ("third_kind_c100", [], [90.0, 125.7, 151.9], 151.9),
]


@pytest.mark.parametrize("name,overrides,expected,threshold", CASES)
def test_chapter_boundaries_by_floquet(name, overrides, expected, threshold):
    st = load_scenario(name, overrides).structure
    r = stability(st, n_speeds=601, method="floquet")
    assert r.boundaries_rad_s == pytest.approx(expected, abs=0.1)
    if threshold is None:
        assert r.permanent_threshold_rad_s is None
    else:
        assert r.permanent_threshold_rad_s == pytest.approx(threshold, abs=0.1)
        assert r.unstable_intervals_rad_s[-1][1] is None
    d = r.to_dict()
    assert "boundaries_rad_s" in d and "permanent_threshold_rad_s" in d


OWN = [
    JeffcottParameters(disc_mass=4.0, external_damping=25.0, stiffness_eta=30000.0,
                       stiffness_zeta=52000.0, material_damping=0.003),
    JeffcottParameters(disc_mass=15.0, external_damping=5.0, stiffness_eta=210000.0,
                       stiffness_zeta=150000.0, material_damping=0.0),
    JeffcottParameters(disc_mass=2.5, external_damping=0.0, stiffness_eta=9000.0,
                       stiffness_zeta=9800.0, material_damping=0.001),
]


@pytest.mark.parametrize("st", OWN)
def test_own_parameters_floquet_agrees_with_rotating_frame(st):
    assert rotating_frame_valid(st)
    a = stability(st, method="floquet", n_speeds=801)
    b = stability(st, method="rotating", n_speeds=801)
    assert len(a.boundaries_rad_s) == len(b.boundaries_rad_s) >= 1  # c = 0, lambda > 0: one onset
    np.testing.assert_allclose(a.boundaries_rad_s, b.boundaries_rad_s, atol=1e-4)
    np.testing.assert_allclose(a.growth_rate, b.growth_rate, atol=1e-5 * np.sqrt(st.mean_stiffness / st.disc_mass))
    both = stability(st, method="both", n_speeds=401)
    assert both.cross_check["max_difference_rad_s"] < 1e-4


def test_rk4_monodromy_matches_solve_ivp_and_rotating_eigenvalues():
    st = OWN[0]
    p = (st.disc_mass, st.external_damping, st.stiffness_eta, st.stiffness_zeta, st.material_damping)
    for om in (40.0, 95.0, 103.0, 180.0):
        ref = monodromy_solve_ivp(st, om, periods=2.0, rtol=1e-11, atol=1e-13)  # chapter's T = 2 pi / Omega
        ours = monodromy(*p, om, periods=2.0)
        np.testing.assert_allclose(ours, ref, atol=1e-6 * np.abs(ref).max())
        # fixed-frame multipliers over pi/Omega are -exp(s pi/Omega) of the rotating-frame eigenvalues
        sig = np.sort_complex(np.linalg.eigvals(monodromy(*p, om)))
        s = np.linalg.eigvals(rotating_frame_matrix(*p, om))
        expect = np.sort_complex(-np.exp(s * np.pi / om))
        np.testing.assert_allclose(np.sort(np.abs(sig)), np.sort(np.abs(expect)), rtol=1e-6)
    g_f = floquet_growth_rate(*p, np.array([60.0, 100.0]))
    g_r = rotating_growth_rate(*p, np.array([60.0, 100.0]))
    np.testing.assert_allclose(g_f, g_r, atol=1e-5)


def test_undamped_isotropic_shaft_is_neutral():
    st = JeffcottParameters(external_damping=0.0, stiffness_eta=100000.0, stiffness_zeta=100000.0)
    r = stability(st, method="both", n_speeds=201)
    assert r.boundaries_rad_s == []
    assert np.all(np.abs(r.growth_rate) < 1e-6)


def test_rejects_other_structures_and_bad_method():
    with pytest.raises(ParameterError):
        stability(load_scenario("first_kind_lateral").structure)
    with pytest.raises(ParameterError):
        stability(load_scenario("second_kind").structure, method="magic")
