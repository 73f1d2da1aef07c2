"""Evaluation rows of the calibration: bags of mismatched plants, true values recovered.

Each case records a plant that differs from the model (``plant`` overrides) as the twin
would (:func:`~.rig.record_rig_bag`: every field with 1 % Gaussian noise, the input
included, at 500 Hz and 1 kHz), fits the model's ``free`` keys from their nominal
(or ``model``) values and passes when every estimate is within 3 standard errors and
within its tolerance (3 %; k_m 1 %) of the plant's true value and the fit converged.

:func:`fit_rows` returns rows ``{"id", "scenario", "what", "expected", "measured",
"pass", "figures"}``; the verdict follows from ``figures`` alone
(:func:`verdict`), so a consumer can recompute it.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analyses.zones import predict_zones
from ..simulation.scenario import load_scenario
from ..supervision.harness import run_supervised
from ..supervision.sensors import SensorSettings
from ..supervision.verdicts import plant_holds, plant_state
from .fit import fit
from .rig import RigRecipe, record_rig_bag

__all__ = ["FitCase", "FIT_CASES", "fit_rows", "fit_case", "verdict", "table", "RATES", "NOISE", "Z_LIMIT",
           "TOLERANCE", "LoopCase", "LOOP_CASES", "loop_row", "loop_rows", "loop_verdict", "loop_table"]

#: sample rates of the evaluation bags, Hz
RATES = (500.0, 1000.0)
#: sensor noise of the evaluation bags (fraction of each field's RMS)
NOISE = 0.01
#: an estimate may be this many standard errors from the true value
Z_LIMIT = 3.0
#: relative tolerance of an estimate (k_m: 1 %)
TOLERANCE = 0.03
_KM = "drive.torque_constant"


@dataclass(frozen=True)
class FitCase:
    """One evaluation case (SI units).

    ``free`` maps each estimated key to the plant's true value; ``plant`` makes the plant
    (scenario overrides), ``model`` sets the model's starting values (``--set``).
    """

    id: str
    scenario: str
    what: str
    plant: tuple
    free: dict
    profile: tuple
    duration: float
    model: tuple = ()
    tolerance: dict = field(default_factory=dict)

    def tolerance_of(self, key: str) -> float:
        return self.tolerance.get(key, 0.01 if key == _KM else TOLERANCE)


_R_PLUS = 5.0 / 1.1   # k_m/R_m +10 % at k_m = 0.5
_R_MINUS = 5.0 / 0.9  # k_m/R_m -10 %

FIT_CASES = (
    FitCase("s5_drive", "second_kind", "Section 5, 60 V run-up of a plant with k_m 0.55 (model 0.5): k_m, R_m, "
            "L_m, J", ("drive.torque_constant=0.55",),
            {_KM: 0.55, "drive.resistance": 5.0, "drive.inductance": 0.01, "structure.spin_inertia": 0.02},
            (60.0,), 12.0),
    FitCase("s5_km_r_plus10", "second_kind", "Section 5: k_m/R_m +10 % (R_m 4.545 ohm): k_m, R_m",
            (f"drive.resistance={_R_PLUS!r}",), {_KM: 0.5, "drive.resistance": _R_PLUS}, (60.0,), 12.0),
    FitCase("s5_km_r_minus10", "second_kind", "Section 5: k_m/R_m -10 % (R_m 5.556 ohm): k_m, R_m",
            (f"drive.resistance={_R_MINUS!r}",), {_KM: 0.5, "drive.resistance": _R_MINUS}, (60.0,), 12.0),
    FitCase("s5_c_60_to_80", "second_kind", "Section 5: plant c 80 N·s/m, model 60: c",
            ("structure.external_damping=80",), {"structure.external_damping": 80.0}, (60.0,), 12.0),
    FitCase("s5_c_80_to_60", "second_kind", "Section 5: plant c 60 N·s/m, model 80: c", (),
            {"structure.external_damping": 60.0}, (60.0,), 12.0, model=("structure.external_damping=80",)),
    FitCase("s5_kzeta_190k", "second_kind", "Section 5: plant k_zeta 190 kN/m, model 160: k_zeta",
            ("structure.stiffness_zeta=190000",), {"structure.stiffness_zeta": 190000.0}, (60.0,), 12.0),
    FitCase("s3_plus", "first_kind_lateral", "Section 3, 50 V run-up through 1BW and 1FW: e +20 %, R_a +10 %, "
            "K_y +10 %", ("structure.eccentricity=0.0012", "drive.resistance=5.467",
                          "structure.bearing_stiffness_y=44000"),
            {"structure.eccentricity": 0.0012, "drive.resistance": 5.467, "structure.bearing_stiffness_y": 44000.0},
            (50.0,), 20.0),
    FitCase("s3_minus", "first_kind_lateral", "Section 3, 50 V run-up: e -20 %, R_a -10 %, K_y -10 %",
            ("structure.eccentricity=0.0008", "drive.resistance=4.473", "structure.bearing_stiffness_y=36000"),
            {"structure.eccentricity": 0.0008, "drive.resistance": 4.473, "structure.bearing_stiffness_y": 36000.0},
            (50.0,), 20.0),
    FitCase("s3_drive", "first_kind_lateral", "Section 3, 50 V run-up, static motor k_m 0.52, R_a 5.2, I_p 0.5 "
            "(model 0.497, 4.97, 0.48): k_m, R_a, I_p",
            ("drive.torque_constant=0.52", "drive.resistance=5.2", "structure.polar_inertia=0.5"),
            {_KM: 0.52, "drive.resistance": 5.2, "structure.polar_inertia": 0.5}, (50.0,), 20.0),
    FitCase("s4_damping_plus20", "first_kind_torsional", "Section 4, 300 N·m from rest: R_d and lambda +20 %",
            ("structure.load_damping=3.6", "structure.material_damping=0.0024"),
            {"structure.load_damping": 3.6, "structure.material_damping": 0.0024}, (300.0,), 10.0),
    FitCase("s4_damping_minus20", "first_kind_torsional", "Section 4, 300 N·m from rest: R_d and lambda -20 %",
            ("structure.load_damping=2.4", "structure.material_damping=0.0016"),
            {"structure.load_damping": 2.4, "structure.material_damping": 0.0016}, (300.0,), 10.0),
    FitCase("s4_motor", "first_kind_torsional", "Section 4, geared motor, 1000 V from rest: k_m +10 %, R_d -20 %, "
            "lambda +20 %: k_m, R_m, R_d, lambda",
            ("drive.kind=motor", "drive.torque_constant=5.5", "structure.load_damping=2.4",
             "structure.material_damping=0.0024"),
            {_KM: 5.5, "drive.resistance": 10.0, "structure.load_damping": 2.4, "structure.material_damping": 0.0024},
            (1000.0,), 10.0, model=("drive.kind=motor",)),
    FitCase("s4_motor_drive", "first_kind_torsional", "Section 4, geared motor, 1000 V from rest: k_m +10 %, L_m "
            "+20 %, J_m +10 %: k_m, R_m, L_m, J_m",
            ("drive.kind=motor", "drive.torque_constant=5.5", "drive.inductance=0.012", "structure.input_inertia=0.22"),
            {_KM: 5.5, "drive.resistance": 10.0, "drive.inductance": 0.012, "structure.input_inertia": 0.22},
            (1000.0,), 10.0, model=("drive.kind=motor",)),
)


def verdict(figures: dict) -> bool:
    """Pass/fail of a row from its figures: converged, and every estimate within
    ``z_limit`` standard errors and its tolerance of the true value."""
    if not figures.get("converged"):
        return False
    limit = figures.get("z_limit", Z_LIMIT)
    for f in figures["parameters"].values():
        err = f["fitted"] - f["true"]
        if not (abs(err) <= limit * f["std"] and abs(err) <= f["tolerance"] * abs(f["true"])):
            return False
    return True


def _fmt(key: str, f: dict) -> str:
    z = (f["fitted"] - f["true"]) / f["std"] if f["std"] > 0 else math.inf
    return (f"{key.split('.')[-1]} {f['fitted']:.6g} ± {f['std']:.2g} (true {f['true']:.6g}, "
            f"{100 * f['relative_error']:+.3f} %, {z:+.1f} std)")


def fit_case(case: FitCase, rate_hz: float, noise: float = NOISE, seed: int = 1, workdir=None) -> dict:
    """Record ``case``'s plant at ``rate_hz``, fit it, and return the row."""
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        recipe = RigRecipe(case.scenario, case.plant, case.profile, case.duration, rate_hz, noise, seed=seed)
        bag = record_rig_bag(Path(tmp) / case.id, recipe)
        result = fit(bag, case.scenario, list(case.free), overrides=list(case.model))
    params = {}
    for e in result.parameters:
        true = case.free[e.key]
        params[e.key] = {"true": true, "fitted": e.value, "std": e.std, "initial": e.initial, "unit": e.unit,
                         "relative_error": e.value / true - 1.0, "tolerance": case.tolerance_of(e.key),
                         "z": (e.value - true) / e.std if e.std > 0 else math.inf}
    figures = {"rate_hz": rate_hz, "noise": noise, "duration_s": case.duration, "seed": seed, "z_limit": Z_LIMIT,
               "converged": result.converged, "status": result.status, "evaluations": result.evaluations,
               "seconds": result.seconds,
               "segments": len(result.segments), "parameters": params, "warnings": list(result.warnings)}
    rate = f"{rate_hz / 1000:g}khz" if rate_hz >= 1000 else f"{rate_hz:g}hz"
    return {"id": f"fit_{case.id}_{rate}", "scenario": case.scenario,
            "what": f"{case.what} ({rate_hz:g} Hz, {100 * noise:g} % noise)",
            "expected": f"each true value within {Z_LIMIT:g} standard errors and "
                        + ", ".join(f"{100 * case.tolerance_of(k):g} %" for k in case.free),
            "measured": "; ".join(_fmt(k, f) for k, f in params.items()),
            "pass": verdict(figures), "figures": figures}


def _pool_map(fn, args, workers: int):
    """``fn`` over ``args`` in ``workers`` forked processes (in order), or here."""
    if workers <= 1 or len(args) <= 1:
        return [fn(*a) for a in args]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        return list(pool.map(fn, *zip(*args)))


def fit_rows(rates=RATES, noise: float = NOISE, cases=FIT_CASES, ids=None, workdir=None, progress=None,
             workers: int = 1) -> list:
    """The evaluation rows: every case (or those whose id is in ``ids``) at every rate.

    Parameters
    ----------
    rates : sequence of float
        Sample rates in Hz of the recorded bags.
    noise : float
        Sensor noise, fraction of each field's RMS.
    cases : sequence of FitCase
    ids : collection of str, optional
        Case ids to run (default all).
    workdir : path, optional
        Where the temporary bags go.
    progress : callable, optional
        ``progress(row)`` after each row.
    workers : int
        Processes to run the rows in (``progress`` is then called once each is back).

    Returns
    -------
    list of dict
    """
    args = [(case, float(rate), noise, k + 1, workdir) for k, case in enumerate(cases)
            if ids is None or case.id in ids for rate in rates]
    rows = _pool_map(fit_case, args, workers)
    for row in rows:
        if progress is not None:
            progress(row)
    return rows


def table(rows) -> str:
    """A markdown table of rows: id, what, true / fitted / std / relative error, verdict."""
    lines = ["| id | key | true | fitted | std | error | z | pass |", "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        for key, f in row["figures"]["parameters"].items():
            lines.append(f"| `{row['id']}` | `{key}` | {f['true']:.6g} | {f['fitted']:.6g} | {f['std']:.2g} | "
                         f"{100 * f['relative_error']:+.3f} % | {f['z']:+.2f} | {'yes' if row['pass'] else 'NO'} |")
    return "\n".join(lines)


# -- the loop closed: record, fit, supervise with the fit ------------------------------------------

@dataclass(frozen=True)
class LoopCase:
    """Record a run-up of ``plant``, fit ``free`` from it, then supervise ``target`` (rad/s)
    on that plant twice: with the nominal model and with the fitted one (SI units)."""

    id: str
    scenario: str
    what: str
    plant: tuple
    free: tuple
    profile: tuple
    record_s: float
    target: float
    duration: float


LOOP_CASES = (
    LoopCase("loop_s5_km055", "second_kind", "Section 5, plant k_m 0.55 (model 0.5): fit k_m and R_m from a 60 V "
             "run-up, then target 130 rad/s", ("drive.torque_constant=0.55",),
             (_KM, "drive.resistance"), (60.0,), 12.0, 130.0, 40.0),
    LoopCase("loop_s3_ky09_70", "first_kind_lateral", "Section 3, plant K_y -10 % (1FW 65.5-69.0 rad/s; the model "
             "says 69.0-72.8): fit K_y and e from a 50 V run-up, then target 70 rad/s",
             ("structure.bearing_stiffness_y=36000",), ("structure.bearing_stiffness_y", "structure.eccentricity"),
             (50.0,), 40.0, 70.0, 150.0),
)


def loop_verdict(figures: dict) -> bool:
    """Pass/fail from the figures: the plant holds the target; with the fitted model the
    plant's final mean is within 1 % of it and free, in no more boosts than with the nominal
    one; and the fitted model did better than the nominal one -- it reached a target the
    nominal one missed or refused, or reached it in fewer boosts, or (the supervisor learns
    the plant's gain, so the nominal model may reach it too) it predicted the command the
    plant holds the target with to within 1 %, closer than the nominal model did."""
    fitted, nominal = figures["fitted"], figures["nominal"]
    if not (figures["holdable"] and fitted["reached"]):
        return False
    if not nominal["reached"]:
        return True
    if fitted["attempts"] > nominal["attempts"]:
        return False
    if fitted["attempts"] < nominal["attempts"]:
        return True
    return (fitted["hold_error"] <= 0.01 and fitted["hold_error"] < nominal["hold_error"])


def _supervised(model, plant, case, sensors) -> dict:
    run = run_supervised(model, case.target, case.duration, plant=plant, sensors=sensors)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    reached = abs(state.mean_speed - case.target) <= 0.01 * case.target and state.free
    # what the plant's own record says holds the target, against what the model predicted
    last = run.time >= run.time[-1] - 2.0
    held_with = float(np.mean(run.command[last]))
    predicted = float(predict_zones(model).hold_command(case.target))
    return {"outcome": run.outcome, "attempts": run.attempts, "mean_speed_rad_s": state.mean_speed,
            "free": state.free, "reached": bool(reached and run.outcome not in ("refused", "failed")),
            "time_to_target_s": run.time_to_target, "energy_j": run.energy_j, "reason": run.reason,
            "plant_hold_command": held_with, "model_hold_command": predicted,
            "hold_error": abs(predicted - held_with) / abs(held_with) if held_with else math.inf}


def loop_row(case: LoopCase, rate_hz: float = 500.0, noise: float = NOISE, seed: int = 11, workdir=None) -> dict:
    """Record ``case``'s plant as a rig would, fit the model from the bag, and supervise the
    target with the nominal and the fitted model on the same plant (sensors with the same
    noise); returns the row."""
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        recipe = RigRecipe(case.scenario, case.plant, case.profile, case.record_s, rate_hz, noise, seed=seed)
        bag = record_rig_bag(Path(tmp) / case.id, recipe)
        result = fit(bag, case.scenario, list(case.free))
    nominal = load_scenario(case.scenario)
    fitted = nominal.replace({e.key: e.value for e in result.parameters})
    plant = nominal.replace(list(case.plant))
    sensors = SensorSettings(noise=noise, seed=seed)
    scan = plant_holds(plant, case.target, case.duration)
    figures = {"rate_hz": rate_hz, "noise": noise, "holdable": scan.holdable,
               "fit": {e.key: {"value": e.value, "std": e.std, "initial": e.initial} for e in result.parameters},
               "nominal": _supervised(nominal, plant, case, sensors),
               "fitted": _supervised(fitted, plant, case, sensors)}

    def said(f):
        return (f"{f['outcome']} after {f['attempts']} boost{'s' if f['attempts'] != 1 else ''}, plant "
                f"{f['mean_speed_rad_s']:.2f} rad/s held with {f['plant_hold_command']:.2f} "
                f"(model predicted {f['model_hold_command']:.2f}, {100 * f['hold_error']:.1f} % off)")

    return {"id": case.id, "scenario": case.scenario, "what": case.what,
            "expected": f"the fitted model reaches {case.target:g} rad/s on the plant, where the nominal one "
                        f"misses it or needs more boosts, or in as many boosts with the plant's hold "
                        f"command predicted to 1 %",
            "measured": f"nominal model: {said(figures['nominal'])}; fitted model ("
                        + ", ".join(f"{k.split('.')[-1]} {v['value']:.5g}" for k, v in figures["fit"].items())
                        + f"): {said(figures['fitted'])}",
            "pass": loop_verdict(figures), "figures": figures}


def loop_rows(cases=LOOP_CASES, ids=None, workdir=None, progress=None, workers: int = 1) -> list:
    """The loop-closing rows (:data:`LOOP_CASES`, or those whose id is in ``ids``)."""
    args = [(case, 500.0, NOISE, 11, workdir) for case in cases if ids is None or case.id in ids]
    rows = _pool_map(loop_row, args, workers)
    for row in rows:
        if progress is not None:
            progress(row)
    return rows


def loop_table(rows) -> str:
    """A markdown table of the loop-closing rows."""
    lines = ["| id | what | nominal model | fitted model | pass |", "|---|---|---|---|---|"]
    for row in rows:
        f = row["figures"]

        def cell(x):
            hold = (f"; hold predicted {x['model_hold_command']:.2f} V, the plant's {x['plant_hold_command']:.2f} V"
                    if "model_hold_command" in x else "")
            return (f"{x['outcome']} after {x['attempts']} boost{'s' if x['attempts'] != 1 else ''}, "
                    f"{x['mean_speed_rad_s']:.2f} rad/s{hold}")

        lines.append(f"| `{row['id']}` | {row['what']} | {cell(f['nominal'])} | {cell(f['fitted'])} | "
                     f"{'yes' if row['pass'] else 'NO'} |")
    return "\n".join(lines)
