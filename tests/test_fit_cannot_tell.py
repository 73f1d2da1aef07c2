"""A fit that says when it cannot tell (issue 24, items 3 and 4).

ROS-free.  The solver's verdicts (converged against stalled) and the standard errors of
what the data do not determine, on small problems whose answer is known in closed form;
then fits of bags the fit's own model did not write: one integrated by scipy's DOP853 at
487 Hz, the committed ``bags/rig_second_kind``, bags whose current or speed sensor reads
with an offset, and a Section 3 run-up whose static motor the data see only in two
combinations of three constants.
"""
import math

import numpy as np
import pytest

from sommer_twin.calibration.solver import (CONVERGED, STALLED, ArrowSystem, jacobian, levenberg_marquardt,
                                            parameter_covariance)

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
