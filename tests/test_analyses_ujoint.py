"""U-joint speed-ratio spectrum (Section 4, Eq. 18)."""
import math

import numpy as np
import pytest

from sommer_twin.analyses import fourier_coefficients, ujoint_spectrum
from sommer_twin.physics.cardan_driveline import CardanParameters
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario


def test_chapter_values():
    r = ujoint_spectrum(load_scenario("first_kind_torsional").structure)
    assert r.natural_frequency == pytest.approx(176.21, abs=0.005)
    assert [round(r.coefficient(i), 4) for i in (0, 2, 4, 6, 8)] == [2.0, 0.5969, 0.1781, 0.0532, 0.0159]
    d = r.to_dict()
    assert d["omega_n0_rad_s"] == pytest.approx(176.21, abs=0.005)
    assert d["zone_a_rad_s"] == pytest.approx(176.21 / 2, abs=0.005)
    assert d["zone_b_rad_s"] == pytest.approx(176.21, abs=0.005)


@pytest.mark.parametrize("beta", [0.0, 0.3, 0.77, 1.3])
def test_own_angles_closed_form_matches_fft(beta):
    n = 1024
    th = 2 * np.pi * np.arange(n) / n
    g = math.cos(beta) / (1 - math.sin(beta) ** 2 * np.cos(th) ** 2)
    fft = 2 * np.fft.rfft(g).real / n  # a_i = (1/pi) int g cos(i th)
    closed = fourier_coefficients(beta, 12)
    np.testing.assert_allclose(closed, fft[:13], atol=1e-12)
    np.testing.assert_allclose(fourier_coefficients(beta, 12, "quadrature"), closed, atol=1e-12)
    assert np.all(closed[1::2] == 0)


def test_own_driveline_omega_n0_and_zones():
    st = CardanParameters(input_inertia=0.5, output_inertia=1.5, torsional_stiffness=12000.0, joint_angle=0.5)
    r = ujoint_spectrum(st, n_harmonics=3)
    wn = math.sqrt(12000.0 * (1 / 0.5 + 1 / 1.5))
    assert r.natural_frequency == pytest.approx(wn)
    speeds = {x["zone"]: x["speed"] for x in r.resonances}
    assert speeds["B"] == pytest.approx(wn)
    assert speeds["A"] == pytest.approx(wn / 2)
    assert speeds["sub-3"] == pytest.approx(wn / 6)
    assert r.coefficients.size == 7


def test_rejects_other_structures():
    with pytest.raises(ParameterError):
        ujoint_spectrum(load_scenario("second_kind").structure)
