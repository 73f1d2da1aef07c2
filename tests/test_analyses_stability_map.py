"""Stability maps over (kappa, Omega*) and (kappa, xi, Omega*) (Figs. 17-19, 25-26)."""
import math

import numpy as np
import pytest

from sommer_twin.analyses import as_path, critical_damping_ratio, stability, stability_map, stability_map_for
from sommer_twin.physics.jeffcott_shaft import JeffcottParameters
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario


def test_undamped_map_boundaries_are_principal_frequencies():
    kap = np.array([0.1, 1 / 3, 0.4, 0.7])
    r = stability_map(kap, np.linspace(0.01, 2.0, 300), xi=0.0)
    for k in kap:
        (lo, hi), = r.refined_intervals(k)
        assert lo == pytest.approx(math.sqrt(1 - k), abs=1e-6)
        assert hi == pytest.approx(math.sqrt(1 + k), abs=1e-6)


def test_chapter_kappa04_map_in_rad_s():
    st = load_scenario("second_kind_kappa04").structure
    r = stability_map_for(st, np.linspace(0, 0.9, 50), np.linspace(0.01, 2.0, 120))
    (lo, hi), = r.refined_intervals(st.non_circularity)
    assert lo * r.reference_speed == pytest.approx(69.28, abs=0.1)
    assert hi * r.reference_speed == pytest.approx(105.8, abs=0.1)


def test_zone_vanishes_near_370_Ns_per_m():
    st = load_scenario("second_kind").structure
    w_avg = math.sqrt(st.mean_stiffness / st.disc_mass)
    c = critical_damping_ratio(1 / 3) * 2 * st.disc_mass * w_avg
    assert c == pytest.approx(370.0, abs=5.0)


def test_floquet_map_agrees_with_rotating_map():
    kap = np.linspace(0.0, 0.8, 25)
    om = np.linspace(0.05, 2.0, 40)
    a = stability_map(kap, om, xi=[0.0, 0.08], lambda_star=0.15, method="rotating")
    b = stability_map(kap, om, xi=[0.0, 0.08], lambda_star=0.15, method="floquet")
    np.testing.assert_allclose(a.growth, b.growth, atol=1e-6)
    near = np.abs(a.growth) < 1e-4  # points on a boundary may flip
    assert np.all((a.unstable == b.unstable) | near)


@pytest.mark.parametrize("st", [
    JeffcottParameters(disc_mass=6.0, external_damping=40.0, stiffness_eta=45000.0, stiffness_zeta=75000.0,
                       material_damping=0.0015),
    JeffcottParameters(disc_mass=20.0, external_damping=10.0, stiffness_eta=300000.0, stiffness_zeta=180000.0),
])
def test_own_parameters_map_matches_one_dimensional_stability(st):
    r = stability_map_for(st, np.linspace(0, 0.9, 40), np.linspace(0.05, 2.5, 200))
    iv = r.refined_intervals(st.non_circularity)
    b = stability(st, speed_min=0.05 * r.reference_speed, speed_max=2.5 * r.reference_speed, method="floquet")
    flat = [x * r.reference_speed for pair in iv for x in pair if x < 2.5 - 1e-9]
    np.testing.assert_allclose(flat, b.boundaries_rad_s, atol=1e-4)


def test_three_dimensional_map_shrinks_with_damping():
    r = stability_map(np.linspace(0, 0.9, 30), np.linspace(0.05, 2.0, 60), xi=np.linspace(0, 0.3, 5))
    frac = r.unstable.mean(axis=(1, 2))
    assert np.all(np.diff(frac) < 0)
    d = r.to_dict()
    assert len(d["unstable_region"]) == 5 and len(d["unstable"]) == 5


def test_path_forms():
    pts = [(0.0, 0.0), (34.6, 69.3), (60.0, 69.3)]
    v, s = as_path(pts)
    assert list(v) == [0.0, 34.6, 60.0] and list(s) == [0.0, 69.3, 69.3]
    assert list(as_path({"voltage": [1, 2], "speed": [3, 4]})[1]) == [3.0, 4.0]

    class Run:
        voltage = np.array([1.0, 2.0])
        speed = np.array([5.0, 6.0])

    assert list(as_path(Run())[0]) == [1.0, 2.0]
    assert list(as_path((np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0])))[1]) == [4.0, 5.0, 6.0]
    with pytest.raises(ParameterError):
        as_path([1.0, 2.0, 3.0])


def test_map_plot_with_path(tmp_path):
    st = load_scenario("second_kind_kappa04").structure
    r = stability_map_for(st, np.linspace(0, 0.9, 20), np.linspace(0.05, 2.4, 30),
                          path=[(0, 0), (34.64, 69.28), (102, 69.28), (102, 204)])
    r.plot(tmp_path / "m.png")
    assert (tmp_path / "m.png").stat().st_size > 1000
    assert "path" in r.to_dict()
