"""Calibration (``sommer-twin fit``): bags the twin did not write, the numerics, the command.

ROS-free.  Bags are made by :func:`sommer_twin.calibration.rig.record_rig_bag` from a
perturbed plant; fits use short windows so the file stays within ~30 s.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from sommer_twin.calibration.conditioning import (condition_input, local_estimate, noise_level,
                                                  total_variation_denoise)
from sommer_twin.calibration.evaluation import FitCase, fit_case, verdict
from sommer_twin.calibration.fit import fit
from sommer_twin.calibration.problem import SegmentedModel, free_parameters, model_channels
from sommer_twin.calibration.recorded import parse_remaps, parse_window, read_run
from sommer_twin.calibration.rig import RigRecipe, SAMPLE_RIG_BAG, record_rig_bag
from sommer_twin.cli import main
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.transient import simulate

ROOT = Path(__file__).resolve().parents[1]

RIG_TOPICS = {"motor/state": "/rig/drive", "rotor/state": "/rig/rotor", "rotor/whirl": "/rig/probes"}
RIG_JOINTS = {"armature": "coil", "shaft": "motor_shaft", "spin": "disc"}
REMAP = [f"{k}:={v}" for k, v in {**RIG_TOPICS, **RIG_JOINTS}.items()]


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """Section 5 plants recorded as a rig would (6 s, 1 % noise on every field)."""
    d = tmp_path_factory.mktemp("fit_bags")
    out = {}
    # the twin's names, 1 kHz, even stamps: k_m 0.55, R_m 5.2 (the model has 0.5, 5)
    out["twin"] = record_rig_bag(d / "twin", RigRecipe("second_kind", ("drive.torque_constant=0.55",
                                                                        "drive.resistance=5.2"),
                                                       (60.0,), 6.0, 1000.0, 0.01, seed=3))
    # a rig's: its own topic and joint names, 500 Hz with jittered stamps, a gap, an extra
    # topic, wall-clock stamps, no /clock, no custom_data
    out["rig"] = record_rig_bag(d / "rig", RigRecipe("second_kind", ("drive.torque_constant=0.55",), (60.0,), 6.0,
                                                     500.0, 0.01, jitter=0.3, gaps=((3.0, 3.2),), topics=RIG_TOPICS,
                                                     joints=RIG_JOINTS, extra_topic=True, twin_metadata=False,
                                                     origin=1.7e9, seed=4))
    # noise-free, for the model's exactness
    out["clean"] = record_rig_bag(d / "clean", RigRecipe("second_kind", ("drive.torque_constant=0.55",), (60.0,),
                                                         2.0, 500.0, 0.0, jitter=0.3, seed=5))
    return out


@pytest.fixture(scope="module")
def twin_fit(bags):
    return fit(bags["twin"], "second_kind", ["drive.torque_constant", "drive.resistance"])


# -- conditioning ----------------------------------------------------------------------------------
@pytest.mark.parametrize("lam", [0.0, 0.3, 2.0, 30.0])
def test_total_variation_is_the_exact_minimiser(lam):
    """Condat's algorithm against the dual box-constrained least squares, x = y - D^T u, |u| <= lam."""
    rng = np.random.default_rng(2)
    y = np.r_[np.zeros(60), np.full(50, 3.0), np.linspace(3, -1, 40)] + rng.standard_normal(150)
    d = np.diff(np.eye(y.size), axis=0)
    x = total_variation_denoise(y, lam)
    if lam == 0:
        np.testing.assert_array_equal(x, y)
        return
    dual = lsq_linear(d.T, y, bounds=(-lam, lam), tol=1e-13, lsq_solver="exact").x
    np.testing.assert_allclose(x, y - d.T @ dual, atol=1e-7)


def test_noise_level_and_input_conditioning():
    rng = np.random.default_rng(0)
    t = np.arange(20000) * 0.002
    clean = np.where(t < 20.0, 60.0, 30.0)
    noisy = clean + 0.6 * rng.standard_normal(t.size)
    sigma = noise_level(noisy)
    assert sigma == pytest.approx(0.6, rel=0.03)
    out = condition_input(noisy, sigma)
    assert np.std(out - clean) < 0.05  # 12x less than the sensor noise
    step = int(np.argmax(np.abs(np.diff(out))))
    assert step == int(np.argmax(np.abs(np.diff(clean))))  # the step stays on its sample
    np.testing.assert_array_equal(condition_input(clean, 0.0), clean)  # a clean input is left alone
    # order 4 sees through a 30 Hz oscillation sampled at 500 Hz that fools first differences
    wave = 0.01 * np.sin(2 * np.pi * 30 * t) + 1e-4 * rng.standard_normal(t.size)
    assert noise_level(wave, order=4) == pytest.approx(1e-4, rel=0.2)
    assert noise_level(wave, order=1) > 10 * 1e-4
    value, rate = local_estimate(t, 3.0 + 2.0 * t, 1.0, 0.02)
    assert value == pytest.approx(5.0) and rate == pytest.approx(2.0)


# -- reading bags the twin did not write ------------------------------------------------------------
def test_rig_bag_channels_after_remapping(bags):
    run = read_run(bags["rig"], REMAP)
    for name in ("terminal_voltage", "armature_current", "shaft_speed", "shaft_angle", "spin_speed", "whirl_x",
                 "whirl_y", "whirl_x_rate"):
        assert name in run.channels, name
    ch = run.channel("spin_speed")
    assert ch.topic == "/rig/rotor" and ch.joint == "disc"
    assert ch.time[0] == 0.0 and 5.9 < ch.time[-1] <= 6.0  # wall-clock stamps, from the first sample
    dt = np.diff(ch.time)
    assert dt.min() < 0.0016 and dt.max() > 0.0024  # uneven stamps
    assert 0.19 < dt.max() < 0.21 + 0.003  # the 3.0-3.2 s gap
    assert "/rig/motor/winding_temperature" in run.topics  # an extra topic, read past
    assert run.custom_data == {}
    assert abs(float(np.median(run.channel("terminal_voltage").values)) - 60.0) < 0.1
    # a window keeps its span
    part = read_run(bags["rig"], REMAP, window=(1.0, 2.0))
    assert part.channel("whirl_x").time.min() >= 1.0 and part.channel("whirl_x").time.max() <= 2.0


def test_bag_reading_errors(bags, tmp_path):
    with pytest.raises(ParameterError, match="no state topic"):
        read_run(bags["rig"])
    with pytest.raises(ParameterError, match="has no topic /nowhere"):
        read_run(bags["rig"], ["motor/state:=/nowhere"])
    with pytest.raises(ParameterError, match="neither a state topic"):
        parse_remaps(["bogus:=x"])
    with pytest.raises(ParameterError, match="TWIN_NAME:=BAG_NAME"):
        parse_remaps(["motor/state=/x"])
    with pytest.raises(ParameterError, match="outside the recording"):
        read_run(bags["twin"], window=(10.0, 12.0))
    with pytest.raises(ParameterError, match="outside the recording"):
        read_run(bags["twin"], window=(0.0, 50.0))
    with pytest.raises(ParameterError, match="0 <= T0 < T1"):
        parse_window("5:2")
    assert parse_window("2:") == (2.0, math.inf)
    # a bag whose drive topic is not mapped: motor/state missing -> no voltage
    with pytest.raises(ParameterError, match="no terminal voltage"):
        fit(bags["rig"], "second_kind", ["drive.torque_constant"],
            remap=[f"rotor/state:={RIG_TOPICS['rotor/state']}", f"rotor/whirl:={RIG_TOPICS['rotor/whirl']}",
                   "spin:=disc"])


def test_free_parameter_errors():
    sc = load_scenario("second_kind")
    cases = {"structure.model": "not a number", "initial.x_dot": "initial state", "input.command": "recorded input",
             "simulation.time_step": "not a model parameter", "structure.bogus": "unknown key",
             "structure.material_damping_torque": "switch", "structure.material_damping": "starting value is 0"}
    for key, text in cases.items():
        with pytest.raises(ParameterError, match=text):
            free_parameters(sc, [key])
    with pytest.raises(ParameterError, match="given twice"):
        free_parameters(sc, ["drive.resistance", "drive.resistance"])
    with pytest.raises(ParameterError, match="torque source"):
        free_parameters(load_scenario("first_kind_torsional"), ["drive.torque_constant"])
    p, = free_parameters(load_scenario("first_kind_torsional"), ["structure.joint_angle"])
    assert p.transform == "angle" and p.from_internal(p.to_internal(1.0)) == pytest.approx(1.0)


# -- the model and the numerics ----------------------------------------------------------------------
@pytest.mark.parametrize("time_step, stride, tolerance", [(2e-4, 1, 1e-6), (1.5e-4, 2, 3e-4)])
def test_segments_reproduce_the_plant(bags, time_step, stride, tolerance):
    """At the plant's parameters and its true states at each segment start, the segmented
    model reproduces a noise-free bag with jittered stamps: exactly when the stamps lie on
    its RK4 grid (the plant's step), to a few 1e-4 of the signal through the 4-point
    interpolation when they do not (3 % of 1 % noise, at the armature current's 2 ms rise)."""
    plant = load_scenario("second_kind", ["drive.torque_constant=0.55"])
    model_sc = plant.replace({"simulation.time_step": time_step})
    run = read_run(bags["clean"])
    chans = [c for c in model_channels(plant) if run.channel(c)]
    model = SegmentedModel(model_sc, free_parameters(model_sc, ["drive.torque_constant"]), run,
                           run.channel("terminal_voltage").values, chans, {c: 1.0 for c in chans})
    assert len(model.segments) == 4 and model.stride == stride
    dt = plant.settings.time_step
    truth = simulate(plant.replace({"simulation.record_rate_hz": 1.0 / dt}), 60.0, duration=2.0)
    starts = np.array([truth.states[int(round(s.start / dt))] for s in model.segments])
    pred = model.predict(model.initial_internal(), starts[:, model.nuisance_states])
    scale = np.array([np.sqrt(np.mean(run.channel(c).values ** 2)) for c in chans])[model.row_channel]
    assert np.max(np.abs(pred - model.measured) / scale) < tolerance
    if time_step == dt:  # and the segment before carries over onto the next start
        nxt = model.propagate(model.initial_internal(), starts[:, model.nuisance_states], 1)
        np.testing.assert_allclose(nxt, starts[2, model.nuisance_states], rtol=1e-7, atol=1e-9)


def test_stamps_on_the_step_grid_are_read_exactly(bags):
    plant = load_scenario("second_kind", ["drive.torque_constant=0.55", "drive.resistance=5.2"])
    run = read_run(bags["twin"], window=(0.0, 1.0))
    chans = [c for c in model_channels(plant) if run.channel(c)]
    model = SegmentedModel(plant, free_parameters(plant, ["drive.torque_constant"]), run,
                           run.channel("terminal_voltage").values, chans, {c: 1.0 for c in chans})
    assert model.stride == 5  # 1 kHz on a 0.2 ms step: every fifth step is a stamp
    assert np.all(model.w4[:, 0] == 1.0) and np.all(model.w4[:, 1:] == 0.0)


def test_fit_recovers_the_plant(twin_fit):
    res = twin_fit
    assert res.converged
    for key, true, tol in (("drive.torque_constant", 0.55, 0.01), ("drive.resistance", 5.2, 0.03)):
        e = res.estimate(key)
        assert abs(e.value - true) <= 3 * e.std, (key, e)
        assert abs(e.value / true - 1) <= tol
        assert e.initial == {"drive.torque_constant": 0.5, "drive.resistance": 5.0}[key]
        assert e.std == pytest.approx(math.hypot(e.std_measurement, e.std_input))
        assert e.std_input > 0  # the input's own noise is in the standard error
    assert res.correlation.shape == (2, 2) and abs(res.correlation[0, 1]) < 0.98
    assert not res.warnings
    rms = res.residual_rms
    assert set(rms) == {"armature_current", "shaft_speed", "spin_speed", "whirl_x", "whirl_y", "whirl_x_rate",
                        "whirl_y_rate"}
    assert rms["spin_speed"] == pytest.approx(0.01 * 89.6, rel=0.15)  # the sensor noise, nothing more


def test_fit_of_the_rig_bag_window(bags):
    """Renamed topics and joints, uneven stamps, a gap: the same answer."""
    res = fit(bags["rig"], "second_kind", ["drive.torque_constant"], remap=REMAP, window=(0.0, 4.0))
    e = res.estimate("drive.torque_constant")
    assert res.converged and abs(e.value - 0.55) <= 3 * e.std and abs(e.value / 0.55 - 1) < 0.01
    assert res.window == (0.0, 4.0)
    assert all(s[0] < 3.0 or s[0] >= 3.2 for s in res.segments)  # a segment starts after the gap


def test_unconstrained_and_correlated_parameters_are_named(bags):
    """Section 5's shaft stiffness along eta and the disc mass enter a captured run-up
    almost only through their ratio: the fit says so by name."""
    res = fit(bags["twin"], "second_kind", ["structure.stiffness_eta", "structure.disc_mass"], window=(0.0, 3.0),
              input_draws=0)
    text = " ".join(res.warnings)
    assert "structure.stiffness_eta and structure.disc_mass are correlated" in text


def test_single_segment_when_the_whirl_is_not_measured(bags):
    res = fit(bags["twin"], "second_kind", ["drive.torque_constant"], channels=["armature_current", "shaft_speed"],
              window=(0.0, 1.0), input_draws=0)
    assert res.converged and len(res.segments) > 1  # the bag measures the whirl: it still restarts it
    run = read_run(bags["twin"], window=(0.0, 1.0))
    del run.channels["whirl_x"], run.channels["whirl_y"], run.channels["whirl_x_rate"], run.channels["whirl_y_rate"]
    res = fit(run, "second_kind", ["drive.torque_constant"], input_draws=0)
    assert len(res.segments) == 1 and any("does not measure" in n for n in res.notes)


# -- the command ---------------------------------------------------------------------------------
def test_cli_fit_json_out_plot(bags, tmp_path, capsys):
    js, out, png = tmp_path / "fit.json", tmp_path / "fitted.yaml", tmp_path / "fit.png"
    rc = main(["fit", str(bags["rig"]), "--scenario", "second_kind", "--free", "drive.torque_constant",
               "--window", "0:2", *sum((["--remap", r] for r in REMAP), []), "--set", "drive.inductance=0.0101",
               "--json", str(js), "--out", str(out), "--plot", str(png)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "drive.torque_constant" in text and "residual rms" in text
    doc = json.loads(js.read_text())
    p = doc["parameters"]["drive.torque_constant"]
    assert set(p) >= {"value", "std", "initial"} and p["initial"] == 0.5
    assert doc["correlation"]["drive.torque_constant"]["drive.torque_constant"] == 1.0
    assert set(doc["residual_rms"]) >= {"armature_current", "spin_speed", "whirl_x"}
    assert doc["converged"] is True and doc["evaluations"] > 0 and doc["seconds"] > 0
    fitted = load_scenario(out)  # the parameter file is a scenario: --scenario PATH, --params-file
    assert fitted.drive.torque_constant == pytest.approx(p["value"])
    assert fitted.drive.inductance == pytest.approx(0.0101)  # the --set values are part of the model
    assert fitted.name == "second_kind_fitted" and out.read_text().startswith("# Scenario second_kind_fitted")
    assert png.stat().st_size > 20_000


@pytest.mark.parametrize("args, message", [
    (["--free", "drive.torque_constant", "--window", "30:40"], "outside the recording"),
    (["--free", "structure.model"], "not a number"),
    (["--free", "drive.torque_constant", "--set", "drive.resistance=abc"], "drive.resistance must be a number"),
    (["--free", "drive.torque_constant", "--remap", "motor/state:=/nothing"], "no topic /nothing"),
    (["--free", "drive.torque_constant", "--segment", "-1"], "--segment"),
    (["--free", "drive.torque_constant", "--bias", "whirl_z"], "--bias whirl_z: not a channel of jeffcott_shaft"),
    (["--free", "drive.torque_constant", "--channel", "spin_speed", "--bias", "armature_current"],
     "--bias armature_current: not a fitted channel (fitted: spin_speed)"),
    (["--free", "drive.torque_constant", "--bias", "shaft_speed", "--bias", "shaft_speed"], "given twice"),
])
def test_cli_fit_bad_input_one_line_exit_2(bags, capsys, args, message):
    try:
        rc = main(["fit", str(bags["twin"]), "--scenario", "second_kind", *args])
    except SystemExit as exc:  # argparse's own errors (OneLineParser: one line, status 2)
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err


def test_cli_fit_without_voltage_exit_2(bags, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fit", str(bags["rig"]), "--scenario", "second_kind"])  # --free missing: argparse
    assert exc.value.code == 2
    capsys.readouterr()
    rc = main(["fit", str(bags["rig"]), "--scenario", "second_kind", "--free", "drive.torque_constant",
               "--remap", "rotor/state:=/rig/rotor", "--remap", "spin:=disc"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "no terminal voltage" in err


# -- evaluation rows ---------------------------------------------------------------------------------
def test_evaluation_row_verdict_follows_its_figures(tmp_path):
    case = FitCase("s5_quick", "second_kind", "Section 5, 4 s: k_m", ("drive.torque_constant=0.55",),
                   {"drive.torque_constant": 0.55}, (60.0,), 4.0)
    row = fit_case(case, 500.0, workdir=tmp_path)
    assert set(row) == {"id", "scenario", "what", "expected", "measured", "pass", "figures"}
    assert row["id"] == "fit_s5_quick_500hz" and row["pass"] is True
    assert verdict(row["figures"]) is row["pass"]
    f = row["figures"]["parameters"]["drive.torque_constant"]
    assert f["tolerance"] == 0.01 and abs(f["z"]) <= 3
    # the verdict is the figures': a true value 4 standard errors away, or beyond tolerance, fails
    bad = json.loads(json.dumps(row["figures"]))
    bad["parameters"]["drive.torque_constant"]["true"] = f["fitted"] + 4 * f["std"]
    assert verdict(bad) is False
    bad = json.loads(json.dumps(row["figures"]))
    bad["parameters"]["drive.torque_constant"]["std"] = 1.0
    bad["parameters"]["drive.torque_constant"]["true"] = f["fitted"] * 1.02
    assert verdict(bad) is False
    bad = json.loads(json.dumps(row["figures"]))
    bad["converged"] = False
    assert verdict(bad) is False


def test_sample_rig_bag_is_the_recipes():
    """bags/rig_second_kind is what its recipe writes (topics, rate, length)."""
    bag = ROOT / "bags" / "rig_second_kind"
    run = read_run(bag, [f"{k}:={v}" for k, v in SAMPLE_RIG_BAG.topics.items()])
    assert set(run.topics) == {*SAMPLE_RIG_BAG.topics.values(), "/rig/motor/winding_temperature"}
    v = run.channel("spin_speed")
    assert abs(1.0 / v.period - SAMPLE_RIG_BAG.rate_hz) < 5 and abs(v.time[-1] - SAMPLE_RIG_BAG.duration) < 0.01
    assert run.custom_data == {}


def test_the_loop_closes_record_fit_supervise(tmp_path):
    """Issue 16's loop: a rig-like run-up of a Section 5 plant whose k_m is 10 % above the
    model's, fitted, then 130 rad/s supervised on that plant with the nominal and with the
    fitted model. The supervisor learns the plant's gain, so the nominal model reaches it
    too (in one boost); the fitted one reaches it on the plant's record in no more boosts
    and predicted the command the plant holds it with (71.5 V) where the nominal model
    said 65 V."""
    from sommer_twin.calibration.evaluation import LOOP_CASES, loop_row, loop_verdict

    row = loop_row(next(c for c in LOOP_CASES if c.id == "loop_s5_km055"), workdir=tmp_path)
    f = row["figures"]
    assert row["pass"] and loop_verdict(f)
    assert f["fit"]["drive.torque_constant"]["value"] == pytest.approx(0.55, rel=0.01)
    assert f["fitted"]["reached"] and abs(f["fitted"]["mean_speed_rad_s"] - 130.0) <= 1.3
    assert f["fitted"]["attempts"] <= f["nominal"]["attempts"]
    assert f["fitted"]["hold_error"] <= 0.01 < f["nominal"]["hold_error"]
    # the verdict is the figures': a fitted model that needed more boosts, mispredicted the
    # hold command as badly, or missed, fails
    worse = json.loads(json.dumps(f))
    worse["fitted"]["attempts"] = worse["nominal"]["attempts"] + 1
    assert not loop_verdict(worse)
    worse = json.loads(json.dumps(f))
    worse["nominal"]["reached"] = True
    worse["fitted"]["attempts"] = worse["nominal"]["attempts"]
    worse["fitted"]["hold_error"] = worse["nominal"]["hold_error"]
    assert not loop_verdict(worse)
    worse["fitted"]["reached"] = False
    worse["nominal"]["reached"] = False
    assert not loop_verdict(worse)
