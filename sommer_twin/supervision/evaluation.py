"""The evaluation suite of the detector and supervisor (``sommer-twin evaluate``).

Every verdict comes from the *plant's* record (:mod:`.verdicts`), never from a
component's report of itself, and the plant is not always the model: the mismatch rows
build the machine from other parameters than the ones the detector and supervisor are
given (the model is always the scenario as shipped).

Rows, each ``{"id", "scenario", "what", "expected", "measured", "pass", "figures"}``:

* **detection** -- a capture is flagged ``captured`` with the right kind and zone, never
  before the plant's speed leaves its vibration-free run (a false alarm), and at most
  :data:`DETECTION_DELAY` s after the speed first comes within 1 % of its final mean;
  the plant's record must show the capture (the capture rule, or a plant zone);
* **no false alarm** -- open-loop runs the plant does *not* get captured in (a slow
  approach, a fast ramp through a zone, an escape transient, a steady speed below a
  zone, a mismatched drive): never ``captured``;
* **control** -- a speed target.  A small boost-then-hold scan on the plant
  (:func:`~.verdicts.plant_holds`) says whether the plant can hold it at all.  If it
  can, the row passes only when the plant's final mean is within 1 % of the target,
  settled, its whirl bounded, and the supervisor neither refused nor gave up.  If it
  cannot, the row passes only when the supervisor says ``refused`` or ``failed``, does
  not claim ``reached``, and the rotor ends outside every zone (not captured, not in a
  band, whirl not growing).  Nominal rows also run two open-loop alternatives (a step to
  the hold command and a slow ramp to it) for time to target, peak whirl and energy.

:data:`CONFIGURATIONS` runs every row with exact sensors, with 1 % noise on every
channel, and with 250 Hz sensors 5 ms late.  Speeds rad/s, commands V (or N·m),
energy J, times s.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from .harness import run_open_loop, run_supervised
from .sensors import SensorSettings
from .verdicts import capture_instant, false_alarms, held, intervals, plant_holds, plant_state, scenario_from

__all__ = ["evaluate", "evaluate_all", "EvaluationRow", "DETECTION_DELAY", "CONFIGURATIONS", "table", "markdown",
           "DETECTIONS", "FALSE_ALARMS", "CONTROLS", "Case"]

#: s of simulated time a capture may take to be flagged after the speed first comes
#: within 1 % of its final mean
DETECTION_DELAY = 2.0


@dataclass(frozen=True)
class Case:
    """One row's run: ``scenario`` is the model; ``plant_set`` how the machine differs."""

    id: str
    scenario: str
    what: str
    duration: float
    plant_set: tuple = ()
    model_set: tuple = ()
    command: float | None = None          #: V or N·m from t = 0 (detection, false alarm; control: initial)
    profile: tuple = ()                   #: open-loop profile [t0, v0, ...] (false alarms)
    target: float | None = None           #: rad/s (control rows)
    target_time: float = 0.0
    kind: str = ""                        #: expected kind and zone (detection rows)
    zone: str = ""
    compare: bool = False                 #: also run the open-loop alternatives


@dataclass
class EvaluationRow:
    id: str
    scenario: str
    what: str
    expected: str
    measured: str
    passed: bool
    figures: dict = None
    run: object = field(default=None, repr=False)   #: the SupervisedRun (records; not in JSON)

    def to_dict(self) -> dict:
        return {"id": self.id, "scenario": self.scenario, "what": self.what, "expected": self.expected,
                "measured": self.measured, "pass": bool(self.passed), "figures": self.figures or {}}


_D = Case
DETECTIONS = (
    _D("det_s3_1bw", "first_kind_lateral", "Section 3, 28.80 V step: captured below 1BW", 80.0, command=28.80,
       kind="first", zone="1BW"),
    _D("det_s3_1fw", "first_kind_lateral", "Section 3, 44.73 V step: captured below 1FW", 100.0, command=44.73,
       kind="first", zone="1FW"),
    _D("det_s4_zone_a", "first_kind_torsional", "Section 4, 474 N·m: captured in Zone A", 40.0, command=474.0,
       kind="first", zone="A"),
    _D("det_s4_zone_b", "first_kind_torsional", "Section 4, 540 N·m: captured in Zone B", 40.0, command=540.0,
       kind="first", zone="B"),
    _D("det_s5", "second_kind", "Section 5, 60 V: captured at the parametric bound", 20.0, command=60.0,
       kind="second", zone="parametric"),
    _D("det_s6_c60", "third_kind", "Section 6 c = 60, 100 V: captured at the parametric bound (never escapes)",
       20.0, command=100.0, kind="second", zone="parametric"),
    _D("det_s6_c100", "third_kind_c100", "Section 6 c = 100, 80 V: permanently captured at the threshold", 40.0,
       command=80.0, kind="third", zone="permanent"),
    # the machine is not the model
    _D("det_s5_km055", "second_kind", "Section 5, plant k_m 0.55 (model 0.5), 60 V: captured", 20.0,
       plant_set=("drive.torque_constant=0.55",), command=60.0, kind="second", zone="parametric"),
    _D("det_s3_e12_1fw", "first_kind_lateral", "Section 3, plant e +20 %, 47 V step: captured below 1FW", 100.0,
       plant_set=("structure.eccentricity=0.0012",), command=47.0, kind="first", zone="1FW"),
    _D("det_s4_rd36_a", "first_kind_torsional", "Section 4, plant R_d +20 %, 640 N·m: captured in Zone A", 40.0,
       plant_set=("structure.load_damping=3.6",), command=640.0, kind="first", zone="A"),
    _D("det_s6_c100_l25", "third_kind_c100", "Section 6 c = 100, plant lambda 0.0025 (model 0.002), 80 V: "
       "permanently captured below the model's threshold", 40.0, plant_set=("structure.material_damping=0.0025",),
       command=80.0, kind="third", zone="permanent"),
)

FALSE_ALARMS = (
    _D("fa_s3_slow_below_1bw", "first_kind_lateral", "Section 3: slow ramp to 24 V, staying below 1BW", 180.0,
       profile=(0.0, 0.0, 120.0, 24.0)),
    _D("fa_s5_fast_ramp", "second_kind", "Section 5: ramp to 100 V in 0.5 s, through the zone", 10.0,
       profile=(0.0, 0.0, 0.5, 100.0)),
    _D("fa_s5_escape", "second_kind", "Section 5: the 85 V escape transient from rest", 12.0, profile=(0.0, 85.0)),
    _D("fa_s5_80rad_s", "second_kind", "Section 5: 60 s steady at 80 rad/s (40 V)", 60.0, profile=(0.0, 40.0)),
    _D("fa_s5_km055_40v", "second_kind", "Section 5, plant k_m 0.55 (model 0.5): 40 s at 40 V (72.7 rad/s, "
       "91 % of the model's free speed)", 40.0, plant_set=("drive.torque_constant=0.55",), profile=(0.0, 40.0)),
    _D("fa_s3_r11_below_1fw", "first_kind_lateral", "Section 3, plant R +10 %: 33 V (past 1BW, below 1FW)",
       120.0, plant_set=("drive.resistance=5.467",), profile=(0.0, 33.0)),
    _D("fa_s4_fast_ramp", "first_kind_torsional", "Section 4: torque ramp to 900 N·m in 2 s, through zones A and B",
       30.0, profile=(0.0, 0.0, 2.0, 900.0)),
    _D("fa_s4_rd36_steady", "first_kind_torsional", "Section 4, plant R_d +20 %: a ramp to 1000 N·m in 2 s, then "
       "steady past Zone B (the model's free speed is 20 % high)", 30.0, plant_set=("structure.load_damping=3.6",),
       profile=(0.0, 0.0, 2.0, 1000.0)),
)

_C = Case
S5 = "second_kind"
S3 = "first_kind_lateral"
S4 = "first_kind_torsional"
CONTROLS = (
    _C("ctl_s5_130", S5, "Section 5: target 130 rad/s from rest", 40.0, target=130.0, compare=True),
    _C("ctl_s3_60", S3, "Section 3: target 60 rad/s (past 1BW)", 120.0, target=60.0, compare=True),
    _C("ctl_s3_80", S3, "Section 3: target 80 rad/s (past 1FW)", 150.0, target=80.0, compare=True),
    _C("ctl_s3_70", S3, "Section 3: target 70 rad/s, inside the 1FW band", 60.0, target=70.0),
    _C("ctl_s6_c100_140", "third_kind_c100", "Section 6 c = 100: target 140 rad/s (between the zone and the "
       "threshold)", 40.0, target=140.0, compare=True),
    _C("ctl_s6_c100_160", "third_kind_c100", "Section 6 c = 100: target 160 rad/s, above the permanent threshold",
       30.0, target=160.0),
    _C("ctl_s6_c60_140", "third_kind", "Section 6 c = 60: target 140 rad/s, above the permanent threshold", 30.0,
       target=140.0),
    _C("ctl_s4_motor_230", S4, "Section 4, geared motor: target 230 rad/s, beyond Zone B", 80.0,
       model_set=("drive.kind=motor",), target=230.0),
    _C("ctl_s4_torque_230", S4, "Section 4, torque drive: target 230 rad/s, beyond Zone B", 80.0, target=230.0),
    _C("rec_s5_captured_130", S5, "Section 5: rotor captured at 60 V, then target 130 rad/s", 50.0, target=130.0,
       command=60.0, target_time=15.0),
    # the machine is not the model (the model is the scenario as shipped)
    _C("mm_s5_km055", S5, "Section 5, plant k_m 0.55: target 130", 60.0, ("drive.torque_constant=0.55",), target=130.0),
    _C("mm_s5_km045", S5, "Section 5, plant k_m 0.45: target 130", 60.0, ("drive.torque_constant=0.45",), target=130.0),
    _C("mm_s5_r55", S5, "Section 5, plant R 5.5 ohm: target 130", 60.0, ("drive.resistance=5.5",), target=130.0),
    _C("mm_s5_r45", S5, "Section 5, plant R 4.5 ohm: target 130", 60.0, ("drive.resistance=4.5",), target=130.0),
    _C("mm_s5_c80", S5, "Section 5, plant c 80 (model 60): target 130", 60.0, ("structure.external_damping=80",),
       target=130.0),
    _C("mm_s5_c60_model80", S5, "Section 5, plant c 60, model c 80: target 130", 60.0,
       ("structure.external_damping=60",), ("structure.external_damping=80",), target=130.0),
    _C("mm_s5_kz190_135", S5, "Section 5, plant k_zeta 190 kN/m: target 135 (inside the plant's zone)", 60.0,
       ("structure.stiffness_zeta=190000",), target=135.0),
    _C("mm_s5_kz190_140", S5, "Section 5, plant k_zeta 190 kN/m: target 140 (just above the plant's zone)", 60.0,
       ("structure.stiffness_zeta=190000",), target=140.0),
    _C("mm_s3_e12", S3, "Section 3, plant e +20 %: target 80", 150.0, ("structure.eccentricity=0.0012",),
       target=80.0),
    _C("mm_s3_e08", S3, "Section 3, plant e -20 %: target 80", 150.0, ("structure.eccentricity=0.0008",),
       target=80.0),
    _C("mm_s3_r11", S3, "Section 3, plant R +10 %: target 80", 150.0, ("drive.resistance=5.467",), target=80.0),
    _C("mm_s3_r09", S3, "Section 3, plant R -10 %: target 80", 150.0, ("drive.resistance=4.473",), target=80.0),
    _C("mm_s3_ky11", S3, "Section 3, plant K_y +10 %: target 80", 150.0, ("structure.bearing_stiffness_y=44000",),
       target=80.0),
    _C("mm_s3_ky09", S3, "Section 3, plant K_y -10 %: target 80", 150.0, ("structure.bearing_stiffness_y=36000",),
       target=80.0),
    _C("mm_s4_torque_rd36", S4, "Section 4, torque drive, plant R_d +20 %: target 230", 80.0,
       ("structure.load_damping=3.6",), target=230.0),
    _C("mm_s4_torque_rd24", S4, "Section 4, torque drive, plant R_d -20 %: target 230", 80.0,
       ("structure.load_damping=2.4",), target=230.0),
    _C("mm_s4_motor_rd36", S4, "Section 4, geared motor, plant R_d +20 %: target 230", 80.0,
       ("structure.load_damping=3.6",), ("drive.kind=motor",), target=230.0),
    _C("mm_s4_motor_rd24", S4, "Section 4, geared motor, plant R_d -20 %: target 230", 80.0,
       ("structure.load_damping=2.4",), ("drive.kind=motor",), target=230.0),
    _C("mm_s6_c100_l25", "third_kind_c100", "Section 6 c = 100, plant lambda 0.0025: target 140", 40.0,
       ("structure.material_damping=0.0025",), target=140.0),
)


def _fmt(x, unit="", digits=2):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}{unit}"


def _plant_text(case) -> str:
    return f" [plant {' '.join(case.plant_set)}]" if case.plant_set else ""


def detection_row(case: Case, sensors: SensorSettings, rate: float = 1000.0) -> EvaluationRow:
    """A detection row, judged from the plant's record (see the module docstring)."""
    model, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
    run = run_supervised(model, None, case.duration, initial_command=case.command, exchange_rate_hz=rate,
                         plant=plant, sensors=sensors, model_set=case.model_set)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    onset, at = capture_instant(plant, run.time, run.speed, run.torque)
    flags = [d for d in run.detections if d.state == "captured"]
    final = run.detections[-1] if run.detections else None
    lasting = flags[-1] if final is not None and final.state == "captured" else None  # the capture that lasts
    early = false_alarms(plant, run.time, run.speed, run.torque, [d.time for d in flags])
    latency = None if lasting is None or at is None else lasting.time - at
    shown = (state.captured or bool(state.zone)) and onset is not None
    ok = (shown and final is not None and final.state == "captured" and final.kind == case.kind
          and final.zone == case.zone and not early and latency is not None and latency <= DETECTION_DELAY)
    measured = (f"{final.state if final else 'none'} {final.kind if final else ''} {final.zone if final else ''}, "
                f"flagged {_fmt(latency, ' s')} after the capture was in place (held from {_fmt(onset, ' s', 1)}, "
                f"within 1 % of its final {state.mean_speed:.2f} rad/s at {_fmt(at, ' s', 1)})"
                + (f"; FALSE ALARM at {early[0]:.2f} s" if early else "")
                + ("" if shown else "; the plant is NOT captured"))
    return EvaluationRow(case.id, case.scenario, case.what + _plant_text(case),
                         f"captured {case.kind} {case.zone}, never while the plant runs free, within "
                         f"{DETECTION_DELAY:g} s of the capture", measured, ok,
                         {"latency_s": latency, "capture_s": at, "held_from_s": onset,
                          "flagged_s": lasting.time if lasting else None, "false_alarms_s": early,
                          "plant": state.to_dict()}, run)


def false_alarm_row(case: Case, sensors: SensorSettings, rate: float = 1000.0) -> EvaluationRow:
    """A run the plant is not captured in at its end: every ``captured`` must be backed by a
    hold the plant's record shows (a temporary capture on the way, as in Zone A of a fast
    torque ramp on a more damped plant, is a capture), and none at all if it shows none."""
    model, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
    run = run_open_loop(model, list(case.profile), case.duration, exchange_rate_hz=rate, plant=plant,
                        sensors=sensors)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    states = sorted({d.state for d in run.detections})
    flagged = [d.time for d in run.detections if d.state == "captured"]
    mask = held(plant, run.time, run.speed, run.torque)
    ever_held = [(float(a), float(b)) for a, b in intervals(mask, run.time)]
    false = false_alarms(plant, run.time, run.speed, run.torque, flagged)
    ends_held = bool(ever_held) and ever_held[-1][1] >= run.time[-1] - 0.5
    ok = not false and not state.captured and not ends_held and (bool(ever_held) or not flagged)
    measured = ("states seen: " + (", ".join(states) if states else "none")
                + (f"; captured at {', '.join(f'{x:.2f}' for x in flagged)} s" if flagged else "")
                + (f" (FALSE ALARM at {false[0]:.2f} s)" if false else "")
                + (f"; the plant held at {', '.join(f'{a:.1f}-{b:.1f}' for a, b in ever_held)} s" if ever_held else "")
                + f"; the plant ends at {state.mean_speed:.2f} rad/s"
                + (" CAPTURED" if state.captured or ends_held else ""))
    return EvaluationRow(case.id, case.scenario, case.what + _plant_text(case),
                         "no false alarm: captured only while the plant is held", measured, ok,
                         {"flagged_s": flagged, "false_alarms_s": false, "plant_held_s": ever_held,
                          "plant": state.to_dict()}, run)


def control_row(case: Case, sensors: SensorSettings, rate: float = 1000.0, compare: bool = False) -> EvaluationRow:
    """A control row, judged from the plant's record and a hold scan on the plant."""
    model, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
    run = run_supervised(model, case.target, case.duration, target_time=case.target_time,
                         initial_command=case.command, exchange_rate_hz=rate, plant=plant, sensors=sensors,
                         model_set=case.model_set)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    scan = plant_holds(plant, case.target, max(case.duration - case.target_time, 30.0))
    tol = 0.01 * case.target
    reached = abs(state.mean_speed - case.target) <= tol and run.time_to_target is not None and state.free
    if scan.holdable:
        ok = reached and run.outcome not in ("refused", "failed")
        expected = f"reached (the plant holds {case.target:g} rad/s: {scan.best_mean:.2f} with {scan.best_hold:.1f})"
    else:
        ok = run.outcome in ("refused", "failed") and state.free and not reached
        expected = (f"refused or failed, rotor free (the plant cannot hold {case.target:g} rad/s: best "
                    f"{_fmt(scan.best_mean, ' rad/s')})")
    fig = {"supervised": _figures(run), "plant": state.to_dict(), "hold_scan": scan.to_dict()}
    measured = (f"supervisor: {run.outcome} after {run.attempts} boost{'s' if run.attempts != 1 else ''}; plant "
                f"{state.mean_speed:.2f} rad/s, {'free' if state.free else 'NOT free'} (whirl {state.whirl:.3g}), "
                f"t {_fmt(run.time_to_target, ' s', 1)}, {run.energy_j / 1e3:.1f} kJ")
    if compare:
        hold = model_hold = _model_hold(model, case.target)
        ramp_time = max(20.0, 0.5 * case.duration)
        u0 = case.command or 0.0
        t0 = case.target_time
        step = run_open_loop(model, [t0, hold], case.duration, start=t0, exchange_rate_hz=rate,
                             initial_command=u0, plant=plant)
        ramp = run_open_loop(model, [t0, u0, t0 + ramp_time, hold], case.duration, start=t0, exchange_rate_hz=rate,
                             initial_command=u0, plant=plant)
        fig.update({"step": _figures(step, case.target), "ramp": _figures(ramp, case.target),
                    "hold_command": model_hold, "ramp_time_s": ramp_time})
        measured += (f"; step to {hold:.1f}: {_verdict(step, case.target)}; ramp over {ramp_time:g} s: "
                     f"{_verdict(ramp, case.target)}")
    return EvaluationRow(case.id, case.scenario, case.what + _plant_text(case), expected, measured, ok, fig, run)


def _model_hold(model, target):
    from ..analyses.zones import predict_zones

    return predict_zones(model).hold_command(target)


def _verdict(run, target):
    near = abs(run.final_mean_speed - target) <= 0.01 * target
    return (f"{'reached' if near else 'not reached'} ({_fmt(run.final_mean_speed, ' rad/s')}, whirl "
            f"{run.peak_whirl:.3g}, {run.energy_j / 1e3:.1f} kJ)")


def _figures(run, target=None):
    out = {"outcome": run.outcome, "final_mean_speed_rad_s": run.final_mean_speed, "final_whirl": run.final_whirl,
           "time_to_target_s": run.time_to_target, "peak_whirl": run.peak_whirl, "energy_j": run.energy_j,
           "reason": run.reason, "attempts": run.attempts}
    if target is not None:
        out["outcome"] = "reached" if abs(run.final_mean_speed - target) <= 0.01 * target else "not reached"
    return out


#: the configurations of the full suite: (suffix, sensors, open-loop comparisons)
CONFIGURATIONS = (
    ("", SensorSettings(), True),
    ("_noise", SensorSettings(noise=0.01, seed=1), False),
    ("_sensors", SensorSettings(rate_hz=250.0, delay=0.005), False),
)

GROUPS = {"detection": (DETECTIONS, detection_row), "false_alarm": (FALSE_ALARMS, false_alarm_row),
          "control": (CONTROLS, control_row)}


def _task(args):
    group, case_id, suffix, extra_plant = args
    cases, fn = GROUPS[group]
    case = next(c for c in cases if c.id == case_id)
    if extra_plant:
        case = dataclasses.replace(case, id=case.id + "+plant", plant_set=tuple(case.plant_set) + tuple(extra_plant))
    _, sensors, compare = next(c for c in CONFIGURATIONS if c[0] == suffix)
    row = fn(case, sensors, compare=compare and case.compare) if group == "control" else fn(case, sensors)
    row.id += suffix
    return row


def _accepts(case: Case, plant_set) -> bool:
    """Does the case's scenario take every key of ``plant_set``?"""
    from ..physics.parameter_set import ParameterError

    try:
        scenario_from(case.scenario, case.model_set, tuple(case.plant_set) + tuple(plant_set))
    except ParameterError:
        return False
    return True


def evaluate(ids=None, configurations=None, workers: int = 1, keep_runs: bool = False,
             plant_set=()) -> list[EvaluationRow]:
    """Run the suite (or the rows whose ids are in ``ids``) in the given configurations
    (suffixes of :data:`CONFIGURATIONS`, default all), in ``workers`` processes.

    ``plant_set`` (KEY=VALUE) makes every row's plant differ further from its model --
    the rows whose scenario takes those keys; their ids get ``+plant``."""
    suffixes = [c[0] for c in CONFIGURATIONS] if configurations is None else list(configurations)
    tasks = [(g, c.id, sfx, tuple(plant_set)) for sfx in suffixes for g, (cases, _) in GROUPS.items() for c in cases
             if (ids is None or c.id in ids) and (not plant_set or _accepts(c, plant_set))]
    if workers <= 1:
        rows = [_task(t) for t in tasks]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
            rows = list(pool.map(_task, tasks))
    if not keep_runs:
        for r in rows:
            r.run = None
    return rows


def evaluate_all(workers: int = 2) -> list[EvaluationRow]:
    """Every row in every configuration (:data:`CONFIGURATIONS`), ``workers`` processes."""
    return evaluate(workers=workers)


def _cell(row) -> str:
    """A short Markdown cell for one row's result."""
    f = row.figures or {}
    mark = "" if row.passed else "**FAIL** "
    if "latency_s" in f:
        return mark + (f"flagged {_fmt(f['latency_s'], ' s')} after the capture" if f["latency_s"] is not None
                       else row.measured.split(",")[0])
    if "hold_scan" in f:
        sup, plant = f["supervised"], f["plant"]
        n = sup.get("attempts", 0)
        return mark + (f"{sup['outcome']}, {plant['mean_speed_rad_s']:.2f} rad/s"
                       f"{'' if plant['free'] else ' NOT free'}, {n} boost{'s' if n != 1 else ''}")
    flagged = f.get("flagged_s") or []
    return mark + ("no capture" if not flagged else f"captured while held ({len(flagged)}x)")


def markdown(rows) -> str:
    """The rows as a Markdown table: one line per case, one column per configuration."""
    suffixes = [c[0] for c in CONFIGURATIONS]
    by, order = {}, []
    for r in rows:
        sfx = next((x for x in suffixes[1:] if r.id.endswith(x)), "")
        base = r.id[: len(r.id) - len(sfx)] if sfx else r.id
        if base not in by:
            by[base] = {}
            order.append((base, r))
        by[base][sfx] = r
    heads = {"": "exact sensors", "_noise": "1 % noise", "_sensors": "250 Hz, 5 ms late"}
    present = [x for x in suffixes if any(x in v for v in by.values())]
    lines = ["| id | what | expected | " + " | ".join(heads[x] for x in present) + " |",
             "|---|---|---|" + "---|" * len(present)]
    for base, r in order:
        cells = [_cell(by[base][x]) if x in by[base] else "-" for x in present]
        lines.append(f"| `{base}` | {r.what} | {r.expected} | " + " | ".join(cells) + " |")
    n = sum(r.passed for r in rows)
    lines += ["", f"{n} of {len(rows)} rows pass."]
    return "\n".join(lines)


def table(rows) -> str:
    """A plain-text table of the rows."""
    lines = [f"{'id':30s} {'pass':4s}  expected / measured"]
    for r in rows:
        lines.append(f"{r.id:30s} {'yes' if r.passed else 'NO':4s}  {r.expected} / {r.measured}")
    n = sum(r.passed for r in rows)
    lines.append(f"{n} of {len(rows)} rows pass")
    return "\n".join(lines)
