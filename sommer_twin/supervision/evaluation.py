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
* **control** -- a speed target (:func:`control_verdict`, :func:`~.verdicts.judge_control`).
  The plant's own analysis (:func:`~.verdicts.free_speeds`: its zones' bands, the rated
  speed, the supply limit) says whether the plant runs free at the target; for the Cardan
  line, whose bands are transient observations, a small boost-then-hold scan on the plant
  (:func:`~.verdicts.plant_holds`) says it.  If it does, the row passes only when the
  plant's final mean is within :data:`~.verdicts.SPEED_TOLERANCE` (1 %) of the target,
  settled, the rotor free, and the supervisor neither refused nor gave up.  If it does
  not, the row passes only when the supervisor says ``refused`` or ``failed`` and the rotor
  ends free (not captured, in no band, whirl not growing) no farther from the target than
  the plant's nearest free speed plus :data:`~.verdicts.FREE_SPEED_TOLERANCE` (4 %) of
  the target.  A ``reached`` the plant's record does not show fails either way.  The
  tolerances are the evaluation's, not the supervisor's settings.  Nominal rows also run
  two open-loop alternatives (a step to the hold command and a slow ramp to it) for time
  to target, peak whirl and energy.

Two timings.  :data:`CONFIGURATIONS` runs every row in the twin's lockstep
(:func:`~.harness.run_supervised`) with exact sensors, with 1 % additive noise on every
channel (of its running RMS, the rig's model), with 250 Hz sensors 5 ms late, and with
all three together.  :data:`MACHINE_CONFIGURATIONS` runs the rows of
:data:`MACHINE_ROWS` in machine timing (:func:`~.harness.run_machine`: a free-running
stand-in at real-time factor 1, its rig-like sensors through the detector's front-end, the
supervisor's heartbeat on its own jittered clock, each command 2 ms on its way to the
drive): 500 Hz sensors 5 ms late, 200 Hz sensors 20 ms late with 2 ms stamp jitter and
1 % of the samples lost, 1 kHz sensors 10 ms late with 1 % lost, each with 1 % additive
noise.  In machine timing a flag counts from the instant its status reaches the
supervisor, not from the measured instant it describes.  Detection on rig-like bags
(another integrator's included) is :mod:`sommer_twin.calibration.detection`, judged by
:func:`judge_detection` and :func:`judge_false_alarms` as these rows are.  Speeds rad/s,
commands V (or N·m), energy J, times s.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .harness import run_machine, run_open_loop, run_supervised, summarize
from .sensors import SensorSettings
from .standin import RigSensorSettings
from .verdicts import (FREE_SPEED_TOLERANCE, SPEED_TOLERANCE, capture_instant, false_alarms, free_speeds, held,
                       intervals, judge_control, plant_holds, plant_state, reach_tolerance, scenario_from)

__all__ = ["evaluate", "evaluate_all", "EvaluationRow", "DETECTION_DELAY", "CONFIGURATIONS", "table", "markdown",
           "DETECTIONS", "FALSE_ALARMS", "CONTROLS", "Case", "MachineTiming", "MACHINE_CONFIGURATIONS",
           "MACHINE_ROWS", "TIMINGS", "judge_detection", "judge_false_alarms", "run_machine_open_loop",
           "control_verdict", "SPEED_TOLERANCE", "FREE_SPEED_TOLERANCE"]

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
    timing: str = ""          #: "twin", "machine" or "bag" ("" for the calibration's rows)
    configuration: str = ""   #: what the detector saw the plant through, in words

    def to_dict(self) -> dict:
        out = {"id": self.id, "scenario": self.scenario, "what": self.what, "expected": self.expected,
               "measured": self.measured, "pass": bool(self.passed), "figures": self.figures or {}}
        if self.timing:
            out.update(timing=self.timing, configuration=self.configuration)
        return out


@dataclass(frozen=True)
class MachineTiming:
    """A machine-timing configuration of :func:`~.harness.run_machine` (SI units): the
    rig's ``sensors``, ``command_delay`` s from a heartbeat to the drive, and the
    supervisor's heartbeat moved by up to +- ``control_jitter`` s each period.  The
    machine runs at real-time factor 1: its clock is the controller's."""

    sensors: RigSensorSettings
    command_delay: float = 0.002
    control_jitter: float = 0.001

    def describe(self) -> str:
        s = self.sensors
        parts = [f"{s.rate_hz:g} Hz" if s.rate_hz < 1000 else f"{s.rate_hz / 1000:g} kHz",
                 f"{s.delay * 1e3:g} ms late"]
        if s.jitter:
            parts.append(f"+-{s.jitter * 1e3:g} ms jitter")
        if s.drop:
            parts.append(f"{s.drop * 100:g} % lost")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        return dict(self.sensors.to_dict(), command_delay_s=self.command_delay, control_jitter_s=self.control_jitter,
                    timing="machine")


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


def _timing(config) -> str:
    return "machine" if isinstance(config, MachineTiming) else "twin"


def _run(case: Case, model, plant, config, rate: float = 1000.0):
    """The case's supervised run (``case.target`` None: detection only) in ``config``'s
    timing: the twin's lockstep (a :class:`~.sensors.SensorSettings`) or the machine's
    (a :class:`MachineTiming`)."""
    if isinstance(config, MachineTiming):
        u0 = case.command if case.command is not None else (0.0 if case.target is not None else None)
        return run_machine(model, case.target, case.duration, target_time=case.target_time, initial_command=u0,
                           plant=plant, sensors=config.sensors, command_delay=config.command_delay,
                           control_jitter=config.control_jitter, model_set=case.model_set, seed=config.sensors.seed)
    return run_supervised(model, case.target, case.duration, target_time=case.target_time,
                          initial_command=case.command, exchange_rate_hz=rate, plant=plant, sensors=config,
                          model_set=case.model_set)


def run_machine_open_loop(scenario, profile_points, duration: float, plant=None,
                          sensors: RigSensorSettings | None = None, control_period: float = 0.02):
    """An open-loop run in machine timing: the free-running stand-in
    (:class:`~.standin.StandInMachine`) plays the profile ``[t0, v0, ...]`` (absolute s, V
    or N·m) as its drive's own schedule -- nothing commands it, so its watchdog never
    arms -- and the detector, given the model ``scenario``, watches the plant (default:
    the model) through the rig-like ``sensors`` and the front-end.  A
    :class:`~.harness.SupervisedRun` with the plant's record, as :func:`~.harness.run_open_loop`
    gives in the twin's timing."""
    from types import SimpleNamespace

    from .frontend import FrontEndSettings, MeasuredDetection
    from .standin import StandInMachine

    plant_sc = scenario if plant is None else plant
    sensors = sensors or RigSensorSettings()
    pts = [float(x) for x in profile_points]
    times, values = pts[0::2], pts[1::2]
    machine = StandInMachine(plant_sc, sensors, command_timeout=0.0, initial_command=float(np.interp(0.0, times,
                                                                                                     values)))
    machine.plant.supply.schedule(times, values)
    detection = MeasuredDetection(scenario, settings=FrontEndSettings(control_period=control_period))
    log = []
    for i in range(1, int(round(duration / control_period)) + 1):
        # the detector's statuses depend on the samples only, not on when they are taken
        for smp in machine.advance_to(i * control_period):
            detection.add(smp.stream, int(round(smp.time * 1e9)), smp.names, smp.position, smp.velocity,
                          smp.effort)
        log += [(st.time, st.state, st.kind, st.zone, "") for _, st in detection.update()]
        if machine.plant.diverged:
            break
    t, w, a, u, _, q = machine.plant.record.arrays()
    run = summarize(scenario, plant_sc, None, 0.0, None, SimpleNamespace(transitions=detection.all_transitions()),
                    t, w, a, u, machine.plant.energy, machine.plant.diverged, None, (), log, q)
    run.sensors = dict(sensors.to_dict(), timing="machine")
    return run


def _flags(run) -> list:
    """(measured instant s, state, kind, zone, s it reached its reader) of every transition of a
    run's detector: in machine timing the instant its status arrived, in the twin's the
    control instant it is stamped with (the supervisor has it then)."""
    arrived = {e[0]: e[5] for e in run.status_log if len(e) > 5}
    return [(d.time, d.state, d.kind, d.zone, arrived.get(d.time, d.time)) for d in run.detections]


def judge_detection(plant, t, speed, whirl, command, torque, transitions, kind: str, zone: str):
    """(passed, expected, measured, figures) of a detection, from the plant's record ``t,
    speed, whirl, command, torque`` (s, rad/s, m or rad, V or N·m, N·m; ``plant`` a
    Scenario) and the detector's ``transitions`` -- (measured instant s, state, kind,
    zone, s at which it was known) each: the lasting ``captured`` has ``kind`` and
    ``zone``, is known at most :data:`DETECTION_DELAY` s after the capture is in place
    (:func:`~.verdicts.capture_instant`), no ``captured`` comes while the plant runs free
    (:func:`~.verdicts.false_alarms`, at the instant the status describes), and the plant's
    record shows the capture."""
    state = plant_state(plant, t, speed, whirl, command)
    onset, at = capture_instant(plant, t, speed, torque)
    flags = [x for x in transitions if x[1] == "captured"]
    final = transitions[-1] if transitions else None
    lasting = flags[-1] if final is not None and final[1] == "captured" else None  # the capture that lasts
    early = false_alarms(plant, t, speed, torque, [x[0] for x in flags])
    latency = None if lasting is None or at is None else lasting[4] - at
    shown = (state.captured or bool(state.zone)) and onset is not None
    ok = (shown and lasting is not None and final[2] == kind and final[3] == zone and not early
          and latency is not None and latency <= DETECTION_DELAY)
    late = "" if lasting is None or lasting[4] == lasting[0] else f", its status of {lasting[0]:.2f} s known at " \
                                                                   f"{lasting[4]:.3f} s"
    measured = (f"{final[1] if final else 'none'} {final[2] if final else ''} {final[3] if final else ''}, "
                f"flagged {_fmt(latency, ' s')} after the capture was in place (held from {_fmt(onset, ' s', 1)}, "
                f"within 1 % of its final {state.mean_speed:.2f} rad/s at {_fmt(at, ' s', 1)}{late})"
                + (f"; FALSE ALARM at {early[0]:.2f} s" if early else "")
                + ("" if shown else "; the plant is NOT captured"))
    expected = (f"captured {kind} {zone}, never while the plant runs free, within {DETECTION_DELAY:g} s of the "
                "capture")
    figures = {"latency_s": latency, "capture_s": at, "held_from_s": onset,
               "flagged_s": lasting[4] if lasting else None, "flagged_measured_s": lasting[0] if lasting else None,
               "false_alarms_s": early, "plant": state.to_dict()}
    return ok, expected, measured, figures


def judge_false_alarms(plant, t, speed, whirl, command, torque, transitions):
    """(passed, expected, measured, figures) of a run the plant is not captured in at its
    end (the arguments as :func:`judge_detection`'s): every ``captured`` must be backed by a
    hold the plant's record shows (a temporary capture on the way, as in Zone A of a fast
    torque ramp on a more damped plant, is a capture), and none at all if it shows none."""
    state = plant_state(plant, t, speed, whirl, command)
    states = sorted({x[1] for x in transitions})
    flagged = [x[0] for x in transitions if x[1] == "captured"]
    mask = held(plant, t, speed, torque)
    ever_held = [(float(a), float(b)) for a, b in intervals(mask, t)]
    false = false_alarms(plant, t, speed, torque, flagged)
    ends_held = bool(ever_held) and ever_held[-1][1] >= t[-1] - 0.5
    ok = not false and not state.captured and not ends_held and (bool(ever_held) or not flagged)
    measured = ("states seen: " + (", ".join(states) if states else "none")
                + (f"; captured at {', '.join(f'{x:.2f}' for x in flagged)} s" if flagged else "")
                + (f" (FALSE ALARM at {false[0]:.2f} s)" if false else "")
                + (f"; the plant held at {', '.join(f'{a:.1f}-{b:.1f}' for a, b in ever_held)} s" if ever_held else "")
                + f"; the plant ends at {state.mean_speed:.2f} rad/s"
                + (" CAPTURED" if state.captured or ends_held else ""))
    figures = {"flagged_s": flagged, "false_alarms_s": false, "plant_held_s": ever_held, "plant": state.to_dict()}
    return ok, "no false alarm: captured only while the plant is held", measured, figures


def detection_row(case: Case, sensors, rate: float = 1000.0) -> EvaluationRow:
    """A detection row, judged from the plant's record (see the module docstring);
    ``sensors`` a :class:`~.sensors.SensorSettings` (the twin's timing) or a
    :class:`MachineTiming`."""
    model, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
    run = _run(case, model, plant, sensors, rate)
    ok, expected, measured, figures = judge_detection(plant, run.time, run.speed, run.whirl, run.command, run.torque,
                                                      _flags(run), case.kind, case.zone)
    return EvaluationRow(case.id, case.scenario, case.what + _plant_text(case), expected, measured, ok, figures, run,
                         _timing(sensors))


def false_alarm_row(case: Case, sensors, rate: float = 1000.0) -> EvaluationRow:
    """An open-loop run the plant is not captured in at its end (:func:`judge_false_alarms`),
    in the twin's timing or, for a :class:`MachineTiming`, on the free-running stand-in
    (:func:`run_machine_open_loop`)."""
    model, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
    if isinstance(sensors, MachineTiming):
        run = run_machine_open_loop(model, list(case.profile), case.duration, plant=plant, sensors=sensors.sensors)
    else:
        run = run_open_loop(model, list(case.profile), case.duration, exchange_rate_hz=rate, plant=plant,
                            sensors=sensors)
    ok, expected, measured, figures = judge_false_alarms(plant, run.time, run.speed, run.whirl, run.command,
                                                         run.torque, _flags(run))
    return EvaluationRow(case.id, case.scenario, case.what + _plant_text(case), expected, measured, ok, figures, run,
                         _timing(sensors))


def control_verdict(plant, target: float, run, target_time: float = 0.0, scan_duration: float = 30.0):
    """(:class:`~.verdicts.ControlVerdict`, :class:`~.verdicts.HoldScan` or None) of a
    supervised ``run`` of ``target`` rad/s on ``plant``, from the plant's record.  Whether
    the plant can run free at the target is its own analysis' word
    (:func:`~.verdicts.free_speeds`); the Cardan line has none -- its bands are the speeds
    transients were seen captured at -- so there a boost-then-hold scan of ``scan_duration``
    s on the plant (:func:`~.verdicts.plant_holds`) says it."""
    free = free_speeds(plant, target)
    scan = None if free.analysed else plant_holds(plant, target, scan_duration)
    verdict = judge_control(plant, target, run.time, run.speed, run.whirl, run.command, run.outcome, target_time,
                            None if scan is None else scan.holdable, free)
    return verdict, scan


def control_row(case: Case, sensors, rate: float = 1000.0, compare: bool = False) -> EvaluationRow:
    """A control row, judged from the plant's record and the plant's own analysis
    (:func:`control_verdict`), in the twin's timing or, for a :class:`MachineTiming`, the
    machine's."""
    model, plant = scenario_from(case.scenario, case.model_set, case.plant_set)
    run = _run(case, model, plant, sensors, rate)
    verdict, scan = control_verdict(plant, case.target, run, case.target_time,
                                    max(case.duration - case.target_time, 30.0))
    state = verdict.state
    expected = verdict.expected
    if scan is not None:
        expected += (f"; hold scan: best {_fmt(scan.best_mean, ' rad/s')}" +
                     (f" with {scan.best_hold:.1f}" if math.isfinite(scan.best_hold) else ""))
    fig = {"supervised": _figures(run), "plant": state.to_dict(), "verdict": verdict.to_dict(),
           "hold_scan": None if scan is None else scan.to_dict()}
    measured = (f"supervisor: {run.outcome} after {run.attempts} boost{'s' if run.attempts != 1 else ''}; plant "
                f"{state.mean_speed:.2f} rad/s, {'free' if state.free else 'NOT free'} (whirl {state.whirl:.3g}), "
                f"t {_fmt(verdict.settle_time, ' s', 1)}, {run.energy_j / 1e3:.1f} kJ: {verdict.category}")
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
    return EvaluationRow(case.id, case.scenario, case.what + _plant_text(case), expected, measured, verdict.passed,
                         fig, run, _timing(sensors))


def _model_hold(model, target):
    from ..analyses.zones import predict_zones

    return predict_zones(model).hold_command(target)


def _verdict(run, target):
    near = abs(run.final_mean_speed - target) <= reach_tolerance(target)
    return (f"{'reached' if near else 'not reached'} ({_fmt(run.final_mean_speed, ' rad/s')}, whirl "
            f"{run.peak_whirl:.3g}, {run.energy_j / 1e3:.1f} kJ)")


def _figures(run, target=None):
    out = {"outcome": run.outcome, "final_mean_speed_rad_s": run.final_mean_speed, "final_whirl": run.final_whirl,
           "time_to_target_s": run.time_to_target, "peak_whirl": run.peak_whirl, "energy_j": run.energy_j,
           "reason": run.reason, "attempts": run.attempts}
    if target is not None:
        out["outcome"] = "reached" if abs(run.final_mean_speed - target) <= reach_tolerance(target) else "not reached"
    return out


#: the twin's configurations: (suffix, sensors, open-loop comparisons).  The noise is additive,
#: 1-sigma 1 % of each channel's running RMS (the rig bags' model: a whirl that has died out
#: reads as the probe's noise floor, where multiplicative noise would vanish with it)
CONFIGURATIONS = (
    ("", SensorSettings(), True),
    ("_noise", SensorSettings(noise=0.01, seed=1), False),
    ("_sensors", SensorSettings(rate_hz=250.0, delay=0.005), False),
    ("_noise_sensors", SensorSettings(noise=0.01, rate_hz=250.0, delay=0.005, seed=2), False),
)

#: the machine's configurations: (suffix, timing).  Every one has 1 % additive noise (of each
#: field's running RMS), a 2 ms command delay and +-1 ms of heartbeat jitter; between them they
#: cover rates of 200 Hz to 1 kHz (200, 500, 1000), delays of 5-20 ms (5, 20, 10), 2 ms stamp
#: jitter with 1 % of the samples lost (200 Hz: the jitter must stay under half a sample period,
#: 2.5 ms) and 1 % lost at 1 kHz
MACHINE_CONFIGURATIONS = (
    ("_m500_5ms", MachineTiming(RigSensorSettings(rate_hz=500.0, jitter=2e-4, noise=0.01, delay=0.005, seed=11))),
    ("_m200_20ms", MachineTiming(RigSensorSettings(rate_hz=200.0, jitter=2e-3, noise=0.01, drop=0.01, delay=0.020,
                                                   seed=12))),
    ("_m1k_drops", MachineTiming(RigSensorSettings(rate_hz=1000.0, jitter=4e-4, noise=0.01, drop=0.01, delay=0.010,
                                                   seed=13))),
)

#: "twin", "machine", "both": the ``timing`` choices of :func:`evaluate`
TIMINGS = ("twin", "machine", "both")

#: the rows that also run in machine timing: detection and false alarms of Sections 3-6, control
#: past every kind of zone, targets no plant holds, recovery from a capture, and plants apart from
#: the model in every section
MACHINE_ROWS = frozenset({
    "det_s3_e12_1fw", "det_s4_zone_b", "det_s4_rd36_a", "det_s5_km055", "det_s6_c100", "det_s6_c100_l25",
    "fa_s3_r11_below_1fw", "fa_s4_fast_ramp", "fa_s5_fast_ramp", "fa_s5_km055_40v",
    "ctl_s3_70", "mm_s3_e12", "ctl_s4_torque_230", "mm_s4_motor_rd36", "mm_s5_km055", "mm_s5_kz190_135",
    "rec_s5_captured_130", "ctl_s6_c100_140", "ctl_s6_c60_140", "mm_s6_c100_l25",
})

_SETTINGS = {sfx: (sensors, compare) for sfx, sensors, compare in CONFIGURATIONS}
_SETTINGS.update({sfx: (timing, False) for sfx, timing in MACHINE_CONFIGURATIONS})
#: every configuration's suffix -> what the detector sees the plant through, in words
DESCRIPTIONS = {"": "exact sensors", "_noise": "1 % noise", "_sensors": "250 Hz, 5 ms late",
                "_noise_sensors": "1 % noise, 250 Hz, 5 ms late"}
DESCRIPTIONS.update({sfx: timing.describe() for sfx, timing in MACHINE_CONFIGURATIONS})

GROUPS = {"detection": (DETECTIONS, detection_row), "false_alarm": (FALSE_ALARMS, false_alarm_row),
          "control": (CONTROLS, control_row)}


def case_of(row_id: str) -> Case:
    """The case of a row id (its configuration suffix and ``+plant`` left off)."""
    base = split_id(row_id)[0].removesuffix("+plant")
    return next(c for cases, _ in GROUPS.values() for c in cases if c.id == base)


def split_id(row_id: str) -> tuple[str, str]:
    """(case id, configuration suffix) of a row id."""
    sfx = max((x for x in _SETTINGS if x and row_id.endswith(x)), key=len, default="")
    return (row_id[: len(row_id) - len(sfx)] if sfx else row_id), sfx


def _task(args):
    group, case_id, suffix, extra_plant = args
    cases, fn = GROUPS[group]
    case = next(c for c in cases if c.id == case_id)
    if extra_plant:
        case = dataclasses.replace(case, id=case.id + "+plant", plant_set=tuple(case.plant_set) + tuple(extra_plant))
    sensors, compare = _SETTINGS[suffix]
    row = fn(case, sensors, compare=compare and case.compare) if group == "control" else fn(case, sensors)
    row.id += suffix
    row.configuration = DESCRIPTIONS[suffix]
    return row


def _accepts(case: Case, plant_set) -> bool:
    """Does the case's scenario take every key of ``plant_set``?"""
    from ..physics.parameter_set import ParameterError

    try:
        scenario_from(case.scenario, case.model_set, tuple(case.plant_set) + tuple(plant_set))
    except ParameterError:
        return False
    return True


def _cost(task) -> float:
    """A run's relative cost, to start the longest first: simulated s, twice for the Cardan
    line's 0.1 ms step, and the machine's loop at twice the twin's."""
    group, case_id, suffix, _ = task
    case = next(c for c in GROUPS[group][0] if c.id == case_id)
    return case.duration * (2.0 if case.scenario == "first_kind_torsional" else 1.0) * (
        2.0 if isinstance(_SETTINGS[suffix][0], MachineTiming) else 1.0)


def tasks_of(ids=None, configurations=None, plant_set=(), timing: str = "both") -> list[tuple]:
    """The runs :func:`evaluate` makes: (group, case id, suffix, plant_set) each."""
    if timing not in TIMINGS:
        raise ValueError(f"timing must be one of {', '.join(TIMINGS)}, got {timing!r}")
    suffixes = ([c[0] for c in CONFIGURATIONS] if timing != "machine" else []) + (
        [c[0] for c in MACHINE_CONFIGURATIONS] if timing != "twin" else [])
    if configurations is not None:
        unknown = sorted(set(configurations) - set(_SETTINGS))
        if unknown:
            raise ValueError(f"no such configuration: {', '.join(unknown)}")
        suffixes = [x for x in suffixes if x in configurations]
    machine = {c[0] for c in MACHINE_CONFIGURATIONS}
    return [(g, c.id, sfx, tuple(plant_set)) for sfx in suffixes for g, (cases, _) in GROUPS.items() for c in cases
            if (ids is None or c.id in ids) and (sfx not in machine or c.id in MACHINE_ROWS)
            and (not plant_set or _accepts(c, plant_set))]


def evaluate(ids=None, configurations=None, workers: int = 1, keep_runs: bool = False,
             plant_set=(), timing: str = "both") -> list[EvaluationRow]:
    """Run the suite (or the rows whose ids are in ``ids``) in the given configurations
    (suffixes of :data:`CONFIGURATIONS` and :data:`MACHINE_CONFIGURATIONS`, default all
    of ``timing``'s: "twin", "machine" -- the rows of :data:`MACHINE_ROWS` only -- or
    "both"), in ``workers`` processes; rows come back in the order of the configurations,
    then the groups.

    ``plant_set`` (KEY=VALUE) makes every row's plant differ further from its model --
    the rows whose scenario takes those keys; their ids get ``+plant``."""
    tasks = tasks_of(ids, configurations, plant_set, timing)
    if workers <= 1:
        rows = [_task(t) for t in tasks]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        order = sorted(range(len(tasks)), key=lambda i: -_cost(tasks[i]))  # the longest first: no lone straggler
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
            done = list(pool.map(_task, [tasks[i] for i in order]))
        rows = [None] * len(tasks)
        for i, row in zip(order, done):
            rows[i] = row
    if not keep_runs:
        for r in rows:
            r.run = None
    return rows


def evaluate_all(workers: int = 2) -> list[EvaluationRow]:
    """Every row in every configuration of both timings, ``workers`` processes."""
    return evaluate(workers=workers)


def _cell(row) -> str:
    """A short Markdown cell for one row's result."""
    f = row.figures or {}
    mark = "" if row.passed else "**FAIL** "
    if "latency_s" in f:
        return mark + (f"flagged {_fmt(f['latency_s'], ' s')} after the capture" if f["latency_s"] is not None
                       else row.measured.split(",")[0])
    if "verdict" in f:
        sup, plant = f["supervised"], f["plant"]
        n = sup.get("attempts", 0)
        return mark + (f"{sup['outcome']}, {plant['mean_speed_rad_s']:.2f} rad/s"
                       f"{'' if plant['free'] else ' NOT free'}, {n} boost{'s' if n != 1 else ''}"
                       + ("" if row.passed else f" ({f['verdict']['category']})"))
    flagged = f.get("flagged_s") or []
    return mark + ("no capture" if not flagged else f"captured while held ({len(flagged)}x)")


def _grid(rows, suffixes) -> list[str]:
    """One line per case, one column per configuration of ``suffixes`` present."""
    by, order = {}, []
    for r in rows:
        base, sfx = split_id(r.id)
        if base not in by:
            by[base] = {}
            order.append((base, r))
        by[base][sfx] = r
    present = [x for x in suffixes if any(x in v for v in by.values())]
    lines = ["| id | what | expected | " + " | ".join(DESCRIPTIONS[x] for x in present) + " |",
             "|---|---|---|" + "---|" * len(present)]
    for base, r in order:
        cells = [_cell(by[base][x]) if x in by[base] else "-" for x in present]
        lines.append(f"| `{base}` | {r.what} | {r.expected} | " + " | ".join(cells) + " |")
    return lines


def markdown(rows) -> str:
    """The rows as Markdown tables, one per timing: one line per case, one column per
    configuration."""
    twin = [r for r in rows if split_id(r.id)[1] in {c[0] for c in CONFIGURATIONS}]
    machine = [r for r in rows if r not in twin]
    lines = []
    if twin:
        lines += ["**The twin's timing** (lockstep; additive sensor noise of each channel's running RMS)", ""]
        lines += _grid(twin, [c[0] for c in CONFIGURATIONS])
    if machine:
        lines += ([""] if lines else []) + [
            "**Machine timing** (the free-running stand-in at real-time factor 1; 1 % additive noise, commands "
            "2 ms late, heartbeat jitter +-1 ms; a flag counts from its status's arrival)", ""]
        lines += _grid(machine, [c[0] for c in MACHINE_CONFIGURATIONS])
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
