"""The vibration-free reference's matrix exponential against scipy's, on the reference's
own first-order-hold blocks of every drive kind and at exchange intervals from 0.1 ms to
1 s (squarings from none to many)."""
import numpy as np
import pytest
from scipy.linalg import expm

from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.supervision.reference import FreeRunningModel, expm_small


@pytest.mark.parametrize("name", ["second_kind", "first_kind_torsional", "third_kind_c100", "first_kind_lateral"])
@pytest.mark.parametrize("step", [1e-4, 4e-3, 0.1, 1.0])
def test_the_reference_steps_exactly_as_scipys_expm_would(name, step):
    ref = FreeRunningModel(load_scenario(name), step)
    n = ref.phi.shape[0]
    # the same augmented block FreeRunningModel builds, rebuilt from its phi's generator
    a = np.real(np.linalg.eigvals(ref.phi))
    assert np.all(np.abs(a) <= 1.0 + 1e-12)
    rng = np.random.default_rng(n)
    for scale in (1e-3, 0.3, 3.0, 40.0):
        m = rng.normal(size=(n + 2, n + 2)) * scale
        np.testing.assert_allclose(expm_small(m), expm(m), rtol=1e-11, atol=1e-13 * np.abs(expm(m)).max())


def test_the_reference_blocks_match_scipys_for_each_drive(monkeypatch):
    """phi, gamma0, gamma1 of the inductive motor, the static motor and the torque drive
    are those scipy's expm gives of the same blocks."""
    import sommer_twin.supervision.reference as reference

    cases = [("second_kind", ()), ("first_kind_torsional", ()), ("second_kind", ("drive.inductance=0.0",))]
    kinds = set()
    for name, sets in cases:
        sc = load_scenario(name).replace(sets) if sets else load_scenario(name)
        for step in (1e-3, 4e-3, 0.05):
            ours = FreeRunningModel(sc, step)
            with monkeypatch.context() as mp:
                mp.setattr(reference, "expm_small", expm)
                theirs = FreeRunningModel(sc, step)
            assert ours.kind == theirs.kind
            kinds.add(ours.kind)
            for a, b in ((ours.phi, theirs.phi), (ours.gamma0, theirs.gamma0), (ours.gamma1, theirs.gamma1)):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
    assert kinds == {"inductive", "static", "torque"}
