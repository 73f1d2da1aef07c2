"""A fit that says when it cannot tell (issue 24, items 3 and 4).

ROS-free.  The solver's verdicts (converged against stalled) and the standard errors of
what the data do not determine, on small problems whose answer is known in closed form;
then fits of bags the fit's own model did not write: one integrated by scipy's DOP853 at
487 Hz, the committed ``bags/rig_second_kind``, bags whose current or speed sensor reads
with an offset, and a Section 3 run-up whose static motor the data see only in two
combinations of three constants.
"""
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from sommer_twin.calibration.fit import fit
from sommer_twin.calibration.problem import SegmentedModel, model_channels
from sommer_twin.calibration.recorded import read_run
from sommer_twin.calibration.rig import SAMPLE_RIG_BAG, RigRecipe, record_rig_bag
from sommer_twin.calibration.solver import (CONVERGED, STALLED, ArrowSystem, jacobian, levenberg_marquardt,
                                            parameter_covariance)
from sommer_twin.cli import main
from sommer_twin.simulation.scenario import load_scenario

NO_STATES = np.zeros((1, 0))


def _one_segment(rows):
    return [slice(0, rows)]


# -- the solver's verdict ----------------------------------------------------------------------------
def test_a_kink_where_the_fit_stands_is_a_stall_not_a_convergence():
    """r = |phi| + 1 at phi = 0: the forward difference sees slope +1, so every damped
    step goes to phi < 0, where the cost rises; the Gauss-Newton step promises a decrease
    of (J.r)^2 / (2 J.J) = 1.5^2 / 2.5 = 0.9 (far above the tolerance 1e-3): stalled."""
    def residual(phi, nu):
        return np.array([abs(phi[0]) + 1.0, 0.5 * abs(phi[0]) + 1.0])

    res = levenberg_marquardt(residual, [0.0], NO_STATES, np.array([1e-6]), np.zeros(0), _one_segment(2))
    assert res.status == STALLED and res.stalled and not res.converged
    assert res.iterations == 1 and res.phi[0] == 0.0
    assert "no damped step lowers the cost" in res.message and "decrease of 0.9 " in res.message


def test_no_step_at_the_exact_minimum_is_a_convergence():
    """A linear least-squares problem started at its minimum (values exact in binary): no
    step lowers the cost, and the Gauss-Newton step promises nothing either: converged."""
    def residual(phi, nu):
        return np.array([phi[0] - 2.0 + 0.5, phi[0] - 2.0 - 0.5])

    res = levenberg_marquardt(residual, [2.0], NO_STATES, np.array([2.0 ** -20]), np.zeros(0), _one_segment(2))
    assert res.status == CONVERGED and res.converged and not res.stalled
    assert res.message.startswith("no step lowers the cost")


def test_a_smooth_problem_converges_by_its_cost_decrease():
    t = np.linspace(0.0, 2.0, 50)
    data = 3.0 * np.exp(-1.3 * t) + 0.01 * np.random.default_rng(0).standard_normal(t.size)

    def residual(phi, nu):
        return (phi[0] * np.exp(-phi[1] * t) - data) / 0.01

    res = levenberg_marquardt(residual, [2.0, 1.0], np.zeros((1, 0)), np.array([1e-6, 1e-6]), np.zeros(0),
                              _one_segment(t.size))
    assert res.status == CONVERGED and res.message.startswith("cost decrease")
    assert res.phi == pytest.approx([3.0, 1.3], abs=0.02)


# -- what the data do not determine ------------------------------------------------------------------
def _well_posed():
    rng = np.random.default_rng(1)
    return rng.standard_normal((40, 3))


def test_a_well_posed_covariance_is_the_inverse():
    jp = _well_posed()
    S = jp.T @ jp
    cov, reasons = parameter_covariance(S, 2.0, columns=jp, steps=np.full(3, 1e-6), prediction_norm=10.0,
                                        gauss_newton=S)
    assert reasons == {}
    np.testing.assert_allclose(cov, 2.0 * np.linalg.inv(S))


@pytest.mark.parametrize("case", ["zero column", "rounding column", "diverged", "combination"])
def test_an_undetermined_parameter_gets_nan_never_zero(case):
    """Where the pseudo-inverse would put 0 (a standard error of 0: perfectly known), the
    covariance has NaN, and the reason; the determined ones keep their covariance with the
    undetermined ones held fixed."""
    jp = _well_posed()
    diverged = ()
    if case == "zero column":
        jp[:, 1] = 0.0
        undetermined = {1}
    elif case == "rounding column":
        jp[:, 1] = 1e-9  # a residual change of 1e-15 over the step 1e-6: rounding of a prediction of norm 10
        undetermined = {1}
    elif case == "diverged":
        jp[:, 1] = 0.0
        diverged = (1,)
        undetermined = {1}
    else:  # columns 0 and 2 enter only through their sum
        jp[:, 2] = 2.0 * jp[:, 0]
        undetermined = {0, 2}
    S = jp.T @ jp
    cov, reasons = parameter_covariance(S, 1.0, columns=jp, steps=np.full(3, 1e-6), prediction_norm=10.0,
                                        diverged=diverged, gauss_newton=S)
    assert set(reasons) == undetermined
    text = {"zero column": "do not change", "rounding column": "do not change", "diverged": "diverges on both sides",
            "combination": "only in a combination"}[case]
    assert all(text in r for r in reasons.values())
    keep = [j for j in range(3) if j not in undetermined]
    for j in undetermined:
        assert np.all(np.isnan(cov[j, :])) and np.all(np.isnan(cov[:, j]))
    np.testing.assert_allclose(cov[np.ix_(keep, keep)], np.linalg.inv(S[np.ix_(keep, keep)]))
    # what the pseudo-inverse would have said: a standard error of (nearly) 0, or a finite one
    if case != "combination":
        assert np.linalg.pinv(S)[1, 1] < 1e-6 or case == "rounding column"


def test_a_parameter_the_segment_starts_absorb_is_undetermined():
    """A parameter whose column the segments' starting states reproduce exactly carries no
    information once the starts are estimated too (its Schur diagonal vanishes)."""
    rng = np.random.default_rng(3)
    js = rng.standard_normal((60, 2))
    jp = np.column_stack([rng.standard_normal(60), js @ [0.3, -1.2]])
    r = rng.standard_normal(60)
    system = ArrowSystem(jp, js, r, _one_segment(60))
    cov, reasons = parameter_covariance(system.schur(), 1.0, gauss_newton=system.A)
    assert set(reasons) == {1} and "absorb" in reasons[1]
    assert math.isfinite(cov[0, 0]) and np.isnan(cov[1, 1])


def test_the_jacobian_names_a_parameter_whose_model_diverges_both_ways():
    def residual(phi, nu):
        if phi[1] != 0.0:
            return None  # the model diverges for any change of the second parameter
        return np.array([phi[0] - 1.0, 2.0 * phi[0]])

    jac = jacobian(residual, np.zeros(2), NO_STATES, residual(np.zeros(2), NO_STATES), np.full(2, 1e-6),
                   np.zeros(0), _one_segment(2))
    assert jac.diverged == (1,)
    assert np.all(jac.jp[:, 1] == 0.0) and jac.jp[:, 0] == pytest.approx([1.0, 2.0])
    # and exact columns of offsets are taken as given, without evaluations
    linear = np.array([[0.5], [0.0]])
    calls = []

    def counted(phi, nu):
        calls.append(1)
        return np.array([phi[0] - 1.0 + 0.5 * phi[1], 2.0 * phi[0]])

    jac = jacobian(counted, np.zeros(2), NO_STATES, counted(np.zeros(2), NO_STATES), np.full(2, 1e-6),
                   np.zeros(0), _one_segment(2), linear=linear)
    assert len(calls) == 2 and jac.jp[:, 1].tolist() == [0.5, 0.0]


# -- fits of bags the fit's own model did not write ---------------------------------------------------
ROOT = Path(__file__).resolve().parents[1]
PLANT = ("drive.torque_constant=0.55", "drive.resistance=5.2")  # the model: 0.5 N·m/A, 5 ohm
DRIVE = ["drive.torque_constant", "drive.resistance"]
Z_LIMIT = 3.0  # a true value within 3 reported standard errors (0.3 % of honest estimates fall outside)


def _truth(plant) -> dict:
    return {k: float(v) for k, v in (item.split("=", 1) for item in plant)}


def _within_std(estimates: dict, truth: dict, limit: float = Z_LIMIT) -> dict:
    """key -> z = (estimate - truth) / std for ``estimates`` = {key: (value, std)}; asserts
    every std is finite and positive and every |z| <= limit."""
    z = {}
    for key, true in truth.items():
        value, std = estimates[key]
        assert math.isfinite(std) and std > 0, (key, value, std)
        z[key] = (value - true) / std
    assert all(abs(v) <= limit for v in z.values()), z
    return z


@pytest.fixture(scope="module")
def bag_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cannot_tell")


def test_a_dop853_bag_at_487_hz_is_fitted_within_its_standard_errors(bag_dir):
    """A Section 5 plant (k_m 0.55, R_m 5.2) integrated by scipy's DOP853 (rtol 1e-9), not
    the fit's RK4, and sampled at 487 Hz: no stamp but the first lies on the model's
    0.2 ms grid, so the model is read through its interpolation.  The estimates land
    within 3 of their standard errors (over seeds 11-16 of such bags the z-scores of k_m
    and R_m had RMS 0.75 and 1.07, none beyond 1.8), and the residuals are the sensor
    noise."""
    recipe = RigRecipe("second_kind", PLANT, (60.0,), 6.0, 487.0, 0.01, integrator="dop853", seed=11)
    bag = record_rig_bag(bag_dir / "dop853", recipe)
    run = read_run(bag)
    steps = run.channel("spin_speed").time / 2e-4
    assert np.mean(np.abs(steps - np.round(steps)) > 1e-3) > 0.9  # off the model's grid
    res = fit(bag, "second_kind", DRIVE)
    assert res.converged and res.status == "converged"
    z = _within_std({e.key: (e.value, e.std) for e in res.parameters}, _truth(PLANT))
    assert not res.warnings, res.warnings
    for c in res.channels:  # nothing left for the model to explain: residual = the noise sigma of the data
        assert c.residual_rms == pytest.approx(c.sigma, rel=1e-6)
    assert res.estimate("drive.torque_constant").std < 2e-4 and z


def test_the_committed_rig_bag_against_its_recipe(tmp_path, capsys):
    """README's example on bags/rig_second_kind (written by SAMPLE_RIG_BAG: k_m 0.55, R_m
    5.2 where the model says 0.5 and 5): each estimate within 3 standard errors of the
    recipe's value, the fit converged, exit status 0, no warning."""
    js = tmp_path / "fit.json"
    rc = main(["fit", str(ROOT / "bags" / "rig_second_kind"), "--scenario", SAMPLE_RIG_BAG.scenario,
               "--free", "drive.torque_constant", "--free", "drive.resistance",
               *sum((["--remap", f"{k}:={v}"] for k, v in SAMPLE_RIG_BAG.topics.items()), []), "--json", str(js)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    doc = json.loads(js.read_text())
    assert doc["status"] == "converged" and doc["converged"] is True and doc["stalled"] is False
    truth = _truth(SAMPLE_RIG_BAG.plant)
    assert set(truth) == set(doc["parameters"])
    _within_std({k: (v["value"], v["std"]) for k, v in doc["parameters"].items()}, truth)
    assert doc["warnings"] == [] and doc["offsets"] == {}
    assert "converged (cost decrease" in out.out


def test_an_offset_on_current_and_speed_is_estimated_not_absorbed(bag_dir, tmp_path, capsys):
    """A rig whose current probe reads 0.1 A high (5 % of the 2 A it draws captured, 4x
    its noise) and whose motor tachometer 2 rad/s high.  Fitted without offsets, k_m and
    R_m buy the offsets back (Eq. 25: R_m i_a and k_m i_a) and land tens of standard
    errors off, and the fit names both channels; with --bias for both, the physical
    estimates and the offsets are each within 3 standard errors of the truth."""
    offsets = {"armature_current": 0.1, "shaft_speed": 2.0}
    recipe = RigRecipe("second_kind", PLANT, (60.0,), 6.0, 500.0, 0.01, seed=12, offsets=offsets)
    bag = record_rig_bag(bag_dir / "offsets", recipe)
    truth = _truth(PLANT)
    plain = fit(bag, "second_kind", DRIVE)
    worst = max(abs(plain.estimate(k).value - v) / plain.estimate(k).std for k, v in truth.items())
    assert worst > 10
    for name in offsets:
        assert any(w.startswith(f"{name}: the samples read +") and f"--bias {name}" in w for w in plain.warnings), \
            plain.warnings
    js = tmp_path / "bias.json"
    rc = main(["fit", str(bag), "--scenario", "second_kind", "--free", DRIVE[0], "--free", DRIVE[1],
               "--bias", "armature_current", "--bias", "shaft_speed", "--json", str(js)])
    text = capsys.readouterr().out
    assert rc == 0
    doc = json.loads(js.read_text())
    _within_std({k: (v["value"], v["std"]) for k, v in doc["parameters"].items()}, truth)
    _within_std({k: (v["value"], v["std"]) for k, v in doc["offsets"].items()}, offsets)
    assert doc["offsets"]["armature_current"]["unit"] == "A" and doc["offsets"]["shaft_speed"]["unit"] == "rad/s"
    assert doc["warnings"] == []
    assert "bias.armature_current" in doc["correlation"]["drive.torque_constant"]
    assert "offsets (measured = model + offset):" in text and "bias.shaft_speed" in text


def test_the_static_motor_seen_only_through_speed_is_not_constrained():
    """Section 3's static motor without the current: the speeds see k_m, R_a and R_b only
    through k_m/R_a and k_m^2/R_a + R_b (Eq. 2-3), two combinations of three constants.
    Each of the three gets NaN and a warning naming it (a pseudo-inverse would have put
    the undetermined direction at 0).  With the current measured the same fit determines
    all three."""
    recipe = RigRecipe("first_kind_lateral", ("drive.torque_constant=0.52",), (50.0,), 4.0, 500.0, 0.01, seed=2)
    with tempfile.TemporaryDirectory() as tmp:
        bag = record_rig_bag(Path(tmp) / "s3", recipe)
        free = ["drive.torque_constant", "drive.resistance", "structure.spin_damping"]
        speeds = [c for c in model_channels(load_scenario("first_kind_lateral")) if c != "armature_current"]
        blind = fit(bag, "first_kind_lateral", free, channels=speeds, input_draws=0)
        seeing = fit(bag, "first_kind_lateral", free, input_draws=0)
    assert blind.converged
    for key in free:
        e = blind.estimate(key)
        assert math.isnan(e.std) and math.isnan(e.std_measurement) and not e.constrained
        assert any(w.startswith(f"{key} is not constrained by these data: the data determine it only in a "
                                "combination") for w in blind.warnings), blind.warnings
        assert blind.to_dict()["parameters"][key]["std"] != blind.to_dict()["parameters"][key]["std"]  # NaN
    assert f"{'drive.resistance':<22}" in blind.text() and "± NaN ohm  (not constrained" in blind.text()
    assert seeing.converged and all(math.isfinite(e.std) and e.std > 0 for e in seeing.parameters)
    assert not any("not constrained" in w for w in seeing.warnings)


def test_a_fit_that_stalls_says_so_and_exits_1(bags_s5, tmp_path, capsys, monkeypatch):
    """A model with a kink at the starting k_m (as a dead zone or a switching law would
    give it): the forward differences see one side of it, every damped step goes to the
    other, where the cost rises.  The fit reports it stalled -- the text, the JSON, the
    fitted file's header -- and ``sommer-twin fit`` exits 1 with one line on stderr, the
    outputs written all the same."""
    kink = math.log(0.5)
    smooth = SegmentedModel.residuals

    def kinked(self, phi, nuisance, input_values=None):
        r = smooth(self, phi, nuisance, input_values)
        return None if r is None else r + 1000.0 * abs(float(phi[0]) - kink)

    monkeypatch.setattr(SegmentedModel, "residuals", kinked)
    js, out = tmp_path / "fit.json", tmp_path / "fitted.yaml"
    rc = main(["fit", str(bags_s5), "--scenario", "second_kind", "--free", "drive.torque_constant", "--window", "0:2",
               "--input-draws", "0", "--json", str(js), "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 1
    assert captured.err.count("\n") == 1 and "the fit stalled" in captured.err and "exit status 1" in captured.err
    doc = json.loads(js.read_text())
    assert doc["status"] == "stalled" and doc["stalled"] is True and doc["converged"] is False
    assert any(w.startswith("the fit stalled: no damped step lowers the cost") for w in doc["warnings"])
    assert "STALLED (no damped step lowers the cost, though the gradient promises" in captured.out
    assert "# fit STALLED: no damped step" in out.read_text()


@pytest.fixture(scope="module")
def bags_s5(bag_dir):
    return record_rig_bag(bag_dir / "s5", RigRecipe("second_kind", PLANT, (60.0,), 2.0, 500.0, 0.01, seed=5))
