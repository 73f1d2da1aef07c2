"""Campbell diagram and critical speeds (Section 3.1, Eq. 2, Fig. 3)."""
import dataclasses

import numpy as np
import pytest
from scipy.optimize import brentq

from sommer_twin.analyses import campbell_diagram, critical_speeds, whirl_modes
from sommer_twin.physics.lateral_rotor import LateralRotorParameters
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario


@pytest.fixture(scope="module")
def chapter():
    return load_scenario("first_kind_lateral").structure


def test_chapter_critical_speeds(chapter):
    crit = {c.mode: c.speed for c in critical_speeds(chapter)}
    assert crit["1BW"] == pytest.approx(48.8, abs=0.2)
    assert crit["1FW"] == pytest.approx(68.9, abs=0.1)
    assert crit["2BW"] == pytest.approx(132.8, abs=0.1)
    assert "2FW" not in crit  # forward conical mode rises ~ (I_p/I_d) omega, never meets 1x


def test_campbell_result_json_and_modes(chapter):
    r = campbell_diagram(chapter, n_speeds=300)
    d = r.to_dict()
    assert [c["mode"] for c in d["critical_speeds_rad_s"]] == ["1BW", "1FW", "2BW"]
    assert r.frequency.shape == (300, 4)
    # at speed, the forward conical mode rises and the backward one falls (gyroscopic effect)
    assert r.frequency[-1, 3] > r.frequency[1, 3]
    assert r.forwardness[-1, 3] > 0.5
    assert r.critical_speed("1FW") == pytest.approx(68.876, abs=1e-2)


def test_isotropic_bearings_give_pure_circular_whirl():
    st = LateralRotorParameters(bearing_stiffness_x=30000.0, bearing_stiffness_y=30000.0,
                                bearing_damping_x=0.0, bearing_damping_y=0.0, disc_damping=0.0,
                                disc_tilt_damping=0.0)
    _, _, fwd = whirl_modes(st, [50.0])
    assert np.allclose(np.abs(fwd), 1.0, atol=1e-8)
    assert sorted(np.sign(fwd[0])) == [-1, -1, 1, 1]


def _det_root_critical_speeds(st, w_max):
    """Independent route: roots of det(K - w^2 M + i w C(w)) for the undamped rotor.

    Without damping the matrix is Hermitian (gyroscopic part i w^2 I_p * antisymmetric),
    so its determinant is real and a critical speed is a sign change.
    """
    def det(w):
        m, c, k = st.matrices(w)
        return np.linalg.det(k - w**2 * m + 1j * w * c).real

    grid = np.linspace(1.0, w_max, 4000)
    vals = np.array([det(w) for w in grid])
    idx = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    return [brentq(det, grid[i], grid[i + 1], xtol=1e-12) for i in idx]


@pytest.mark.parametrize("overrides", [
    dict(left_span=0.25, right_span=0.75, disc_mass=22.0, polar_inertia=0.7, diametral_inertia=0.4,
         bearing_stiffness_x=35000.0, bearing_stiffness_y=52000.0),
    dict(left_span=0.4, right_span=0.5, disc_mass=8.0, polar_inertia=0.2, diametral_inertia=0.15,
         bearing_stiffness_x=15000.0, bearing_stiffness_y=60000.0),
])
def test_own_parameters_match_direct_determinant_roots(overrides):
    st = LateralRotorParameters(**overrides, bearing_damping_x=0.0, bearing_damping_y=0.0,
                                disc_damping=0.0, disc_tilt_damping=0.0)
    w_max = 400.0
    ours = [c.speed for c in critical_speeds(st, speed_max=w_max)]
    ref = _det_root_critical_speeds(st, w_max)
    assert len(ours) == len(ref) >= 2
    assert np.allclose(ours, ref, atol=1e-6)
    # the damped definition coincides without damping
    damped = [c.speed for c in critical_speeds(st, speed_max=w_max, definition="damped")]
    assert np.allclose(damped, ref, atol=1e-6)


def test_light_damping_moves_critical_speeds_little(chapter):
    undamped = dataclasses.replace(chapter, bearing_damping_x=0.0, bearing_damping_y=0.0,
                                   disc_damping=0.0, disc_tilt_damping=0.0)
    a = [c.speed for c in critical_speeds(chapter)]
    b = _det_root_critical_speeds(undamped, 160.0)
    assert np.allclose(a, b, atol=0.1)


def test_rejects_other_structures():
    with pytest.raises(ParameterError):
        campbell_diagram(load_scenario("second_kind").structure)
