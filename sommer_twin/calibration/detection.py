"""Detection on rig-like bags: the capture detector on recordings the twin's loop did not make.

Each case writes a rig-like bag of a plant apart from the model (:func:`~.rig.record_rig_bag`:
1 % Gaussian noise on every field, the input included), one of them by an independent
integrator -- scipy's DOP853 on the same equations, stamped at 487 Hz, which is no
multiple of any time step of the twin -- and runs the capture detector over it offline,
through the sensor front-end, given the model as shipped: what ``sommer-twin detect``
runs (:func:`sommer_twin.cli.detect.detect_bag`: the bag's three JointState topics
decoded by :class:`~sommer_twin.recording.bag_reader.RecordedBag`, then
:func:`~sommer_twin.supervision.timeline.detect_streams`).  The timeline is judged by
the detection rows' own rules (:func:`~sommer_twin.supervision.evaluation.judge_detection`,
:func:`~sommer_twin.supervision.evaluation.judge_false_alarms`): the lasting ``captured``
with the right kind and zone at most 2 s after the capture is in place, no ``captured``
while the plant runs free.

**The plant's record of a bag** is the integration that wrote it, read without its
sensors: the same recipe -- plant, input, integrator, seed -- written again with no noise
and no stamp jitter, at the recipe's rate, and read back from that bag.  It is the very
solution the bag's samples are noisy readings of (the RK4 plant is recorded at every step
and read at the rate's instants; DOP853's dense output is read there: where a solution is
read does not change it), not a re-simulation: judging the DOP853 bag by the twin's own
RK4 transient would judge it by the solution it was written to differ from.  Its fields
are the ones a verdict takes: the drive's command (``motor/state`` armature effort, V or
N·m) and torque (shaft effort, N·m), the reported speed (the model's reported spin joint,
rad/s) and the whirl (``rotor/whirl`` positions, m or rad).  Times are s from the bag's
first sample (the front-end's origin).
"""
from __future__ import annotations

import dataclasses
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..interface.topics import MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL
from ..physics.parameter_set import ParameterError
from ..recording.bag_reader import RecordedBag
from ..simulation.scenario import load_scenario
from ..supervision.evaluation import EvaluationRow, judge_detection, judge_false_alarms
from ..supervision.frontend import STREAMS, StreamNames
from ..supervision.timeline import detect_streams
from .rig import RigRecipe, record_rig_bag

__all__ = ["BagCase", "BAG_CASES", "BagRun", "bag_row", "bag_rows", "bag_table", "plant_record", "detect_recipe_bag"]


@dataclass(frozen=True)
class BagCase:
    """One bag row: ``recipe`` writes the bag (its ``scenario`` is the model, its ``plant``
    how the machine differs); ``kind`` and ``zone`` the capture expected ("": the plant
    ends free, a false-alarm row)."""

    id: str
    what: str
    recipe: RigRecipe
    kind: str = ""
    zone: str = ""


_RIG_PLANT = ("drive.torque_constant=0.55", "drive.resistance=5.2")
BAG_CASES = (
    BagCase("bag_s5_dop853", "Section 5, the rig's plant (k_m 0.55, R 5.2), 60 V step, written by DOP853: "
            "captured at the parametric bound",
            RigRecipe("second_kind", _RIG_PLANT, (60.0,), 20.0, rate_hz=487.0, jitter=0.2, seed=21,
                      integrator="dop853"), kind="second", zone="parametric"),
    BagCase("bag_fa_s5_ramp_dop853", "Section 5, the rig's plant, ramp to 100 V in 0.5 s through the zone, written "
            "by DOP853: runs free", RigRecipe("second_kind", _RIG_PLANT, (0.0, 0.0, 0.5, 100.0), 10.0, rate_hz=487.0,
                                             jitter=0.2, seed=22, integrator="dop853")),
    BagCase("bag_s3_e12_1fw", "Section 3, plant e +20 %, 47 V step: captured below 1FW",
            RigRecipe("first_kind_lateral", ("structure.eccentricity=0.0012",), (47.0,), 100.0, rate_hz=500.0,
                      jitter=0.2, seed=23), kind="first", zone="1FW"),
    BagCase("bag_s4_rd36_a", "Section 4, plant R_d +20 %, 640 N·m: captured in Zone A",
            RigRecipe("first_kind_torsional", ("structure.load_damping=3.6",), (640.0,), 40.0, rate_hz=1000.0,
                      seed=24), kind="first", zone="A"),
    BagCase("bag_s6_c100_l25", "Section 6 c = 100, plant lambda 0.0025 (model 0.002), 80 V: permanently captured "
            "below the model's threshold",
            RigRecipe("third_kind_c100", ("structure.material_damping=0.0025",), (80.0,), 40.0, rate_hz=1000.0,
                      seed=25), kind="third", zone="permanent"),
)


@dataclass
class BagRun:
    """A bag row's records: the plant's (time s, reported speed rad/s, whirl m or rad,
    command V or N·m, drive torque N·m) and the detector's timeline of the noisy bag."""

    time: np.ndarray
    speed: np.ndarray
    whirl: np.ndarray
    command: np.ndarray
    torque: np.ndarray
    timeline: object = field(repr=False)   #: :class:`~sommer_twin.supervision.timeline.CaptureTimeline`


def _names(recipe: RigRecipe) -> StreamNames:
    return StreamNames({k: v for k, v in recipe.topics.items() if k in STREAMS}, dict(recipe.joints))


def detect_recipe_bag(bag, model, recipe: RigRecipe):
    """The capture timeline of ``bag`` (written from ``recipe``), the detector given
    ``model``: its three topics decoded and fed through the front-end, as ``sommer-twin
    detect`` feeds them."""
    names = _names(recipe)
    recorded = RecordedBag.read(bag)
    streams = {s: recorded.joint_states(names.topic(s)) for s in STREAMS}
    return detect_streams(model, streams, names)


def plant_record(bag, plant, recipe: RigRecipe) -> tuple:
    """(time s, reported speed rad/s, whirl m or rad, command V or N·m, drive torque N·m)
    of a noise-free, jitter-free bag of ``plant`` (module docstring)."""
    names = _names(recipe)
    recorded = RecordedBag.read(bag)
    motor, rotor, whirl = (recorded.joint_states(names.topic(s)) for s in (MOTOR_STATE.name, ROTOR_STATE.name,
                                                                            ROTOR_WHIRL.name))
    if not (np.array_equal(motor.stamp_ns, rotor.stamp_ns) and np.array_equal(motor.stamp_ns, whirl.stamp_ns)):
        raise ParameterError(f"{bag}: the plant's record needs one instant for every topic (a bag without jitter)")
    m = plant.model
    t = (motor.stamp_ns - motor.stamp_ns[0]) * 1e-9
    joint = next(j for j, (_, w) in zip(m.spin_joints, m.spin_joint_index) if w == m.reported_speed_index)
    speed = rotor.column("velocity", names.joint(joint))
    states = np.zeros((t.size, m.n_states))
    for q, name in zip(m.whirl_index, m.whirl_names):
        states[:, q] = whirl.column("position", names.joint(name))
    command = motor.column("effort", names.joint("armature"))
    torque = motor.column("effort", names.joint("shaft"))
    return t, speed, np.asarray(m.whirl_magnitude(states)), command, torque


def describe(recipe: RigRecipe) -> str:
    """The bag's sensors and integrator, in words."""
    parts = [recipe.integrator.upper(), f"{recipe.rate_hz:g} Hz", f"{recipe.noise * 100:g} % noise"]
    if recipe.jitter:
        parts.append(f"+-{recipe.jitter:g} periods jitter")
    return ", ".join(parts)


def bag_row(case: BagCase, plant_set=(), directory=None, keep_run: bool = True) -> EvaluationRow:
    """Write ``case``'s bag (and the plant's noise-free record) under ``directory`` (default:
    a temporary one, removed after), detect on it and judge it on the plant's record.
    ``plant_set`` (KEY=VALUE) makes the plant differ further from the model."""
    recipe = case.recipe
    if plant_set:
        recipe = dataclasses.replace(recipe, plant=tuple(recipe.plant) + tuple(plant_set))
    model = load_scenario(recipe.scenario)
    plant = load_scenario(recipe.scenario, list(recipe.plant))
    exact = dataclasses.replace(recipe, noise=0.0, jitter=0.0, gaps=(), offsets={}, extra_topic=False)
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(directory) if directory is not None else Path(tmp)
        bag = record_rig_bag(where / case.id, recipe)
        timeline = detect_recipe_bag(bag, model, recipe)
        t, speed, whirl, command, torque = plant_record(record_rig_bag(where / f"{case.id}_plant", exact), plant,
                                                        exact)
    flags = [(d["t"], d["state"], d["kind"], d["zone"], d["t"]) for d in timeline.transitions]
    if case.kind:
        ok, expected, measured, figures = judge_detection(plant, t, speed, whirl, command, torque, flags, case.kind,
                                                          case.zone)
    else:
        ok, expected, measured, figures = judge_false_alarms(plant, t, speed, whirl, command, torque, flags)
    figures["bag"] = {"integrator": recipe.integrator, "rate_hz": recipe.rate_hz, "noise": recipe.noise,
                      "jitter_periods": recipe.jitter, "duration_s": recipe.duration, "plant": list(recipe.plant),
                      "profile": list(recipe.profile), "statuses": int(timeline.time.size),
                      "captured_intervals_s": [list(x) for x in timeline.captured_intervals],
                      "warnings": list(timeline.warnings)}
    row_id = case.id + ("+plant" if plant_set else "")
    what = case.what + (f" [plant {' '.join(plant_set)}]" if plant_set else "")
    run = BagRun(t, speed, whirl, command, torque, timeline) if keep_run else None
    return EvaluationRow(row_id, recipe.scenario, what, expected, measured, ok, figures, run, "bag",
                         describe(recipe))


def _accepts(case: BagCase, plant_set) -> bool:
    try:
        load_scenario(case.recipe.scenario, list(case.recipe.plant) + list(plant_set))
    except ParameterError:
        return False
    return True


def _task(args):
    case_id, plant_set, keep = args
    return bag_row(next(c for c in BAG_CASES if c.id == case_id), plant_set, keep_run=keep)


def bag_rows(ids=None, workers: int = 1, plant_set=(), keep_runs: bool = False) -> list[EvaluationRow]:
    """Every bag row (or those whose ids are in ``ids``), in ``workers`` processes, the
    longest first."""
    cases = [c for c in BAG_CASES if (ids is None or c.id in ids) and (not plant_set or _accepts(c, plant_set))]
    tasks = [(c.id, tuple(plant_set), keep_runs) for c in cases]
    if workers <= 1 or len(tasks) <= 1:
        return [_task(t) for t in tasks]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    order = sorted(range(len(tasks)), key=lambda i: -cases[i].recipe.duration)
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        done = list(pool.map(_task, [tasks[i] for i in order]))
    rows = [None] * len(tasks)
    for i, row in zip(order, done):
        rows[i] = row
    return rows


def bag_table(rows) -> str:
    """The bag rows as a Markdown table."""
    lines = ["**Detection on rig-like bags** (offline, through the front-end; judged on the plant's noise-free "
             "record)", "", "| id | what | bag | expected | measured |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r.id}` | {r.what} | {r.configuration} | {r.expected} | "
                     f"{'' if r.passed else '**FAIL** '}{r.measured} |")
    lines += ["", f"{sum(r.passed for r in rows)} of {len(rows)} bag rows pass."]
    return "\n".join(lines)
