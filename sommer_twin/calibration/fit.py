"""Calibrate a scenario from a recorded run: :func:`fit` (``sommer-twin fit``).

The estimate is weighted least squares over every measured channel the model predicts
(armature current, shaft and spin speeds, whirl coordinates and rates; all that the
bag has), with the model driven by the recorded terminal voltage (or torque):

1. the input is conditioned (:func:`~.conditioning.condition_input`: total variation,
   then a straight line per flat piece) so its sensor noise does not become an error
   in the variables;
2. the window is cut into shooting segments (:mod:`.problem`), each started from
   fitted initial states;
3. Levenberg-Marquardt on the arrow-structured normal equations (:mod:`.solver`),
   parameters through log/logit transforms, weights 1/sigma per channel -- first from
   the data's own differences (:func:`~.conditioning.noise_level`), then re-estimated
   from the residuals until they settle (maximum likelihood with unknown channel noise);
4. standard errors: the Jacobian at the optimum with the initial states projected out
   (the Schur complement), scaled by the residual, plus the input's own noise carried
   through the model by ``input_draws`` linearised draws (without it the input noise
   left k_m, R_m and J 3-10 standard errors off in Section 5);
5. warnings by name for a parameter the data do not constrain (NaN standard error:
   :func:`~.solver.parameter_covariance`; or a relative standard error over 50 %) or
   cannot separate from another (correlation above 0.98), and for a fit that stalled or
   ran out of iterations rather than converged.

Offsets (``bias``): channels read with a constant offset (a current probe's zero, a
tachometer's calibration) get it estimated with the parameters (:mod:`.problem`), so the
offset does not bias the physical estimates.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..physics.parameter_set import ParameterError
from ..simulation.scenario import Scenario, load_scenario
from .conditioning import INPUT_SMOOTHING, condition_input, noise_level
from .problem import DEFAULT_SEGMENT, SegmentedModel, free_parameters, model_channels
from .recorded import INPUT_CHANNEL, RecordedRun, read_run
from .result import BIAS_PREFIX, CORRELATION_LIMIT, RELATIVE_STD_LIMIT, ChannelFit, FitResult, ParameterEstimate
from .solver import MAX_ITERATIONS, ArrowSystem, Jacobians, jacobian, levenberg_marquardt, parameter_covariance

__all__ = ["fit", "INPUT_DRAWS"]

#: draws of input noise carried through the model for the standard errors
INPUT_DRAWS = 16
#: noise sigma floor, relative to a channel's RMS (a noise-free bag still gets finite weights)
_SIGMA_FLOOR = 1e-7
#: residual RMS beyond this multiple of a channel's sensor noise: the model does not follow the data
_ADEQUACY = 3.0
#: ... unless it is below this fraction of the channel's RMS (a noise-free bag of the twin's own
#: co-simulation differs from the monolithic model by ~3e-5 of the speed: not worth a warning)
_NEGLIGIBLE = 1e-3
#: a channel whose residuals average more than this fraction of its sensor noise, the mean being
#: most of their power beyond the noise, reads with an offset the model cannot have (a fit with
#: every channel explained averages ~sigma / sqrt(samples))
_OFFSET_SUSPECT = 0.25
#: a segment whose mean squared weighted residual exceeds this multiple of the median is re-seeded
_MISFIT = 4.0
#: iterations of the first pass before stuck segments are looked for
_FIRST_PASS = 10
#: rounds of re-seeding
_REPAIRS = 3
#: reweighting passes of the channel sigmas (stop once all change by < 5 %)
_REWEIGHTS = 2


def _sigma_floor(values) -> float:
    return _SIGMA_FLOOR * float(np.sqrt(np.mean(np.square(values)))) + 1e-300


def fit(bag, scenario, free, *, overrides=(), window=None, remap=(), segment: float = DEFAULT_SEGMENT,
        channels=None, bias=(), input_draws: int = INPUT_DRAWS, input_smoothing: float = INPUT_SMOOTHING,
        max_iterations: int = 60, seed: int = 0, progress=None) -> FitResult:
    """Estimate the ``free`` scenario keys from a recorded run.

    Parameters
    ----------
    bag : str, Path or RecordedRun
        A rosbag2 bag (directory or ``.mcap``) of JointState topics, or a run already read.
    scenario : str, Path or Scenario
        The model: a scenario name or file; ``overrides`` (``KEY=VALUE``) apply to it and
        its values of the free keys are the starting values.
    free : sequence of str
        Dotted ``structure.*`` / ``drive.*`` keys to estimate.
    window : (float, float), optional
        Fit ``[t0, t1]`` s from the bag's first sample (default: all of it).
    remap : sequence of str
        ``TWIN:=BAG`` topic and joint names (:func:`~.recorded.parse_remaps`).
    segment : float
        Shooting segment length in s (0: one segment over the whole window).
    channels : sequence of str, optional
        Fit only these channels (default: every measured channel the model predicts).
    bias : sequence of str
        Fitted channels read with a constant offset (e.g. ``armature_current`` in A,
        ``shaft_speed`` in rad/s): each offset is estimated with the parameters and
        reported with its standard error (``FitResult.offsets``).
    input_draws : int
        Draws of input noise for the standard errors (0: measurement part only).
    input_smoothing : float
        Total-variation weight of the input conditioning, in units of its noise sigma.
    max_iterations : int
        Levenberg-Marquardt iterations per reweighting pass.
    seed : int
        Seed of the input-noise draws.
    progress : callable, optional
        ``progress(text)`` receives one line per iteration.

    Returns
    -------
    FitResult

    Raises
    ------
    ParameterError
        One line: a bad key or value, no input in the bag, nothing to fit, a window
        outside the recording, a ``bias`` channel that is not fitted, a model that
        diverges at the starting values.
    """
    wall = time.perf_counter()
    if isinstance(scenario, Scenario):
        sc = scenario.replace(list(overrides)) if overrides else scenario
    else:
        sc = load_scenario(scenario, list(overrides))
    params = free_parameters(sc, free)
    if not (segment >= 0 and math.isfinite(segment)):
        raise ParameterError(f"--segment must be >= 0 s, got {segment!r}")
    run = bag if isinstance(bag, RecordedRun) else read_run(bag, remap, window)
    if isinstance(bag, RecordedRun) and window is not None:
        run = run.between(*window)
    inp = run.channel(INPUT_CHANNEL)
    what = "torque (N·m)" if sc.drive is None else "terminal voltage (V)"
    if inp is None or len(inp) < 2:
        raise ParameterError(f"the bag has no {what}: motor/state, joint armature, field effort "
                             f"(topics in the bag: {', '.join(sorted(run.topics)) or 'none'}; "
                             "map yours with --remap motor/state:=TOPIC --remap armature:=JOINT)")
    predicted = model_channels(sc)
    present = [c for c in predicted if run.channel(c) is not None and len(run.channel(c)) > 0]
    if channels:
        unknown = [c for c in channels if c not in predicted]
        if unknown:
            raise ParameterError(f"--channel {unknown[0]}: not a channel of {sc.model.name} "
                                 f"(known: {', '.join(predicted)})")
        missing = [c for c in channels if c not in present]
        if missing:
            raise ParameterError(f"--channel {missing[0]}: the bag does not measure it "
                                 f"(measured: {', '.join(present) or 'none'})")
        present = [c for c in present if c in channels]
    if not present:
        raise ParameterError(f"the bag measures nothing the {sc.model.name} model predicts "
                             f"({', '.join(predicted)}); measured: {', '.join(run.channels) or 'none'}")
    bias = [str(c).strip() for c in (bias or ())]
    for k, name in enumerate(bias):
        if name in bias[:k]:
            raise ParameterError(f"--bias {name} given twice")
        if name not in predicted:
            raise ParameterError(f"--bias {name}: not a channel of {sc.model.name} (known: {', '.join(predicted)})")
        if name not in present:
            raise ParameterError(f"--bias {name}: not a fitted channel (fitted: {', '.join(present)})")

    # 1. the input, without its sensor noise
    input_noise = noise_level(inp.values, order=1)
    if input_noise < 1e-9 * float(np.max(np.abs(inp.values)) + 1e-300):
        input_noise = 0.0
    conditioned = condition_input(inp.values, input_noise, input_smoothing)
    sigma = {c: max(noise_level(run.channel(c).values, order=4), _sigma_floor(run.channel(c).values))
             for c in present}
    sensor_noise = dict(sigma)  # what the data's own differences say, for the adequacy check

    # 2. the segments and their starting states
    model = SegmentedModel(sc, params, run, conditioned, present, sigma, segment, offsets=bias)
    notes = []
    if model.unmeasured:
        notes.append(f"the bag does not measure {', '.join(model.unmeasured)}: one segment, "
                     "those states start from the scenario's initial values")
    phi0 = model.initial_internal()
    guess = model.initial_guess()
    scales = model.nuisance_scales(guess)
    steps = np.array([p.step for p in params] + [0.0] * len(bias))  # an offset's column is exact
    if model.residuals(phi0, guess) is None:
        raise ParameterError(f"the model {sc.name} diverges at the starting values over the window "
                             "(check --set values and the bag's units)")

    def report(it, cost, phi):
        if progress is not None:
            vals = ", ".join(f"{p.key.split('.')[-1]}={p.from_internal(v):.6g}" for p, v in zip(params, phi))
            progress(f"iteration {it}: cost {cost:.6g}  {vals}")

    def solve(phi_start, nu_start, iterations, mu0):
        # the offsets' exact columns carry the weights of the moment
        return levenberg_marquardt(model.residuals, phi_start, nu_start, steps, scales, model.seg_rows,
                                   max_iterations=iterations, mu0=mu0, linear=model.offset_jacobian(),
                                   callback=report)

    # 3. Levenberg-Marquardt, reweighting the channels from their residuals
    # a first pass of few iterations: segments stuck in another basin show by then, and
    # re-seeding them early saves the iterations Levenberg-Marquardt would crawl through
    res = solve(phi0, guess, min(max_iterations, _FIRST_PASS), 1.0)
    phi, nu = res.phi, res.nuisance
    iterations = res.iterations
    repaired = 0
    for _ in range(_REPAIRS):
        # a segment the model does not follow started in the wrong basin (the Cardan line's
        # response hangs on its shaft angles to 1e-5 rad): start it where the segment before ends
        misfit = model.segment_misfit(res.residuals)
        typical = float(np.median(misfit))
        bad = [k for k in range(1, misfit.size) if misfit[k] > max(_MISFIT * typical, 3.0)]
        if not bad:
            break
        trial = nu.copy()
        for k in bad:
            start = model.propagate(phi, trial, k - 1)
            if start is not None:
                trial[k] = start
        r_trial = model.residuals(phi, trial)
        if r_trial is None or 0.5 * float(r_trial @ r_trial) >= res.cost:
            break
        repaired += len(bad)
        res = solve(phi, trial, max_iterations, 1e-2)
        phi, nu = res.phi, res.nuisance
        iterations += res.iterations
    if res.status == MAX_ITERATIONS:  # the first pass ran out of iterations without stuck segments
        res = solve(phi, nu, max_iterations, 1e-2)
        phi, nu = res.phi, res.nuisance
        iterations += res.iterations
    if repaired:
        notes.append(f"{repaired} segment start(s) re-seeded from the segment before (the model had settled "
                     "into another basin there)")
    for rounds in range(_REWEIGHTS + 1):
        if rounds:  # after a reweighting the estimate is already close: start nearly Gauss-Newton
            res = solve(phi, nu, max_iterations, 1e-3)
            phi, nu = res.phi, res.nuisance
            iterations += res.iterations
        raw = res.residuals * model.sigma_rows
        new = {}
        for ci, name in enumerate(present):
            rows = model.row_channel == ci
            rms = float(np.sqrt(np.mean(raw[rows] ** 2))) if rows.any() else sigma[name]
            new[name] = max(rms, _sigma_floor(run.channel(name).values))
        settled = all(abs(new[c] / sigma[c] - 1.0) < 0.05 for c in present)
        sigma = new
        weights_before = model.sigma_rows.copy()
        model.set_sigma(sigma)
        if settled or not res.converged:
            break
    r = model.residuals(phi, nu)
    cost = 0.5 * float(r @ r)
    raw_final = r * model.sigma_rows  # fitted - measured, in each channel's unit

    # 4. standard errors: measurement part, then the input's noise through the model.  The
    # last iteration's Jacobian serves (its step changed the cost by < 1e-3), rescaled to the
    # final weights; a fit that did not converge gets a fresh one
    if res.converged and res.jacobians is not None:
        scale = (weights_before / model.sigma_rows)[:, None]
        jac = Jacobians(res.jacobians.jp * scale, res.jacobians.js * scale, res.jacobians.diverged)
    else:
        jac = jacobian(model.residuals, phi, nu, r, steps, scales, model.seg_rows, model.offset_jacobian())
    system = ArrowSystem(jac.jp, jac.js, r, model.seg_rows)
    n = phi.size
    dof = max(1, r.size - n - nu.size)
    s2 = 2.0 * cost / dof
    # what the data cannot tell gets NaN, never the 0 a pseudo-inverse gives a direction without information
    cov_meas, undetermined = parameter_covariance(
        system.schur(), s2, columns=jac.jp, steps=steps, prediction_norm=float(np.linalg.norm(r + model.measured /
                                                                                              model.sigma_rows)),
        diverged=jac.diverged, gauss_newton=system.A)
    keep = [j for j in range(n) if j not in undetermined]
    cov_in = np.zeros_like(cov_meas)
    bad = sorted(undetermined)
    cov_in[bad, :] = np.nan
    cov_in[:, bad] = np.nan
    draws = int(input_draws) if input_noise > 0 and keep else 0
    if draws:
        rng = np.random.default_rng(seed)
        shifts = []
        for _ in range(draws):
            noisy = condition_input(conditioned + input_noise * rng.standard_normal(conditioned.size), input_noise,
                                    input_smoothing)
            r_m = model.residuals(phi, nu, noisy)
            if r_m is None:
                continue
            shifts.append(system.parameter_shift(r_m - r, keep)[keep])
        if shifts:
            d = np.array(shifts)
            cov_in[np.ix_(keep, keep)] = d.T @ d / d.shape[0]
    total = cov_meas + cov_in
    deriv = np.array([p.derivative(v) for p, v in zip(params, phi)] + [1.0] * len(bias))
    std_m = np.abs(deriv) * np.sqrt(np.clip(np.diag(cov_meas), 0, None))
    std_i = np.abs(deriv) * np.sqrt(np.clip(np.diag(cov_in), 0, None))
    std = np.abs(deriv) * np.sqrt(np.clip(np.diag(total), 0, None))
    d = np.sqrt(np.clip(np.diag(total), 1e-300, None))
    corr = total / np.outer(d, d)
    np.fill_diagonal(corr, 1.0)

    values = model.values(phi)
    estimates = [ParameterEstimate(p.key, values[p.key], float(s), p.initial, p.unit, float(sm), float(si))
                 for p, s, sm, si in zip(params, std, std_m, std_i)]
    offset_values = model.offset_values(phi)
    offsets = [ParameterEstimate(BIAS_PREFIX + c, offset_values[c], float(s), 0.0, run.channel(c).unit, float(sm),
                                 float(si))
               for c, s, sm, si in zip(bias, std[len(params):], std_m[len(params):], std_i[len(params):])]
    unknowns = estimates + offsets
    # 5. what the data cannot tell
    warnings = []
    for j in sorted(undetermined):
        what = "drop its --bias" if j >= len(params) else "fix it with --set, or drop its --free"
        warnings.append(f"{unknowns[j].key} is not constrained by these data: {undetermined[j]} "
                        f"(standard error NaN; {what})")
    for e in estimates:
        if math.isfinite(e.std) and not e.relative_std <= RELATIVE_STD_LIMIT:
            warnings.append(f"{e.key} is not constrained by these data: standard error {e.std:.3g} {e.unit} is "
                            f"{e.relative_std * 100:.0f} % of its value")
    for i in range(len(unknowns)):
        for j in range(i + 1, len(unknowns)):
            if abs(corr[i, j]) > CORRELATION_LIMIT:
                warnings.append(f"{unknowns[i].key} and {unknowns[j].key} are correlated {corr[i, j]:+.3f}: "
                                "the data does not separate them (fix one with --set)")
    if res.stalled:
        warnings.append(f"the fit stalled: {res.message}; the estimates are not a minimum")
    elif not res.converged:
        warnings.append(f"{res.message}; the estimates are not a minimum")
    for name in present:
        ratio = sigma[name] / sensor_noise[name]
        signal = float(np.sqrt(np.mean(np.square(run.channel(name).values))))
        if ratio > _ADEQUACY and sigma[name] > _NEGLIGIBLE * signal:
            warnings.append(f"{name}: the model misses the data by {ratio:.1f}x the sensor noise estimated from "
                            "the samples (a shorter --segment, more free keys, a --bias, or a different model)")
        if name not in bias:
            rows = model.row_channel == present.index(name)
            mean = float(np.mean(raw_final[rows])) if rows.any() else 0.0
            excess = sigma[name] ** 2 - sensor_noise[name] ** 2  # residual power beyond the noise
            # an offset when the mean is most of what the model misses (a shape error is not one)
            if abs(mean) > _OFFSET_SUSPECT * sensor_noise[name] and mean ** 2 > 0.5 * excess:
                warnings.append(f"{name}: the samples read {-mean:+.3g} {run.channel(name).unit} off the model on "
                                f"average ({abs(mean) / sensor_noise[name]:.1f}x their noise): the sensor may read "
                                f"with an offset, which the parameters then absorb (--bias {name} estimates it)")

    fitted_scenario = sc.replace({**values, "scenario.name": f"{sc.name}_fitted",
                                  "scenario.description": f"{sc.name} fitted to {Path(str(run.path)).name}: "
                                  + ", ".join(f"{k}={v:.6g}" for k, v in values.items())})
    pred = model.measured_prediction(phi, nu)
    chans = []
    for ci, name in enumerate(present):
        rows = model.row_channel == ci
        chans.append(ChannelFit(name, run.channel(name).unit, model.row_time[rows], model.measured[rows],
                                pred[rows], float(sigma[name])))
    return FitResult(
        scenario=fitted_scenario, bag=str(run.path), window=(float(run.window[0]), float(run.window[1])),
        parameters=estimates, offsets=offsets, correlation=corr, channels=chans, converged=bool(res.converged),
        status=res.status,
        evaluations=model.evaluations, seconds=time.perf_counter() - wall, iterations=iterations,
        message=res.message, segments=[(s.start, s.end) for s in model.segments],
        segment_length=model.segment_length, input_noise=float(input_noise), input_unit=sc.command_unit,
        input_draws=draws, cost=cost, degrees_of_freedom=dof, warnings=warnings, notes=notes, model_name=sc.name)
