"""Supervised and open-loop runs without ROS: plant, sensors, detector and supervisor in one loop.

The *plant* is the machine: the monolithic kernel (:class:`~.plant.MonolithicPlant`, the
reference solution the node set matches to <= 0.06 %) built from its own parameters.
The detector and supervisor are given the *model* -- the scenario as the user knows it
-- and see the plant only through its sensors (:class:`~.sensors.Sensors`: rate, delay,
noise).  By default plant and model are the same scenario; pass ``plant`` to make them
differ, as a real machine always does.

The timing is the node graph's (docs/supervision.md, "Supervised lockstep"): every control period P
(``control_period``) the detector takes the samples up to the control instant t_c, the
supervisor decides, and its command takes effect at t_c + P -- the instant at which the
motor node, in supervised mode, waits for the supervisor's status of t_c.
``sommer-twin supervise`` runs the same logic as ROS nodes, and both summarise a run with
:func:`summarize`: every verdict in it about the machine comes from the plant's own
record and the plant's own analysis (:func:`~.verdicts.judge_control`), never from the
supervisor's report of itself, and its tolerance is the evaluation's
(:data:`~.verdicts.SPEED_TOLERANCE`), not the supervisor's.  The supervisor is given what
the node is given: the detector's status, whose ``command`` is the terminal voltage the
rotor's block carries at the control instant (``capture_detector_node`` copies it there),
never the plant's own state.  Speeds rad/s, commands V (or N·m), energy J, times s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..cosim.participant import CommandGate
from ..cosim.voltage import SupplyLimits
from .detector import CaptureDetector, DetectorSettings
from .plant import MonolithicPlant
from .sensors import Sensors, SensorSettings
from .supervisor import Supervisor, SupervisorSettings, supervisor_settings
from .verdicts import judge_control, reach_tolerance, settle_time_within

__all__ = ["SupervisedRun", "run_supervised", "run_open_loop", "run_machine", "summarize", "settle_time_within",
           "scenario_differences", "FINAL_WINDOW"]

#: s: the final window over which a run's speed and whirl are judged
FINAL_WINDOW = 2.0


@dataclass
class SupervisedRun:
    """One run (supervised or open loop): the supervisor's word and the plant's record."""

    scenario: str
    target: float | None
    #: the supervisor's final word: "reached", "refused", "failed", "unfinished" (a plan
    #: still running when the run ended); "" without a target or in open loop
    outcome: str
    reason: str
    final_mean_speed: float      #: rad/s, the plant's, over the final window
    final_whirl: float           #: m or rad, the plant's mean whirl over the final window
    #: the plant's final mean within the evaluation's tolerance of the target
    #: (:func:`~.verdicts.reach_tolerance`), settled
    at_target: bool
    time_to_target: float | None  #: s from the target's arrival to the plant settling within that tolerance
    peak_whirl: float            #: m or rad, after the target's arrival
    energy_j: float              #: J drawn from the supply
    plan: list = field(default_factory=list)        #: (time, mode, plan, reason)
    detections: list = field(default_factory=list)  #: CaptureStatus transitions
    diverged: bool = False
    model: dict = field(default_factory=dict)       #: {"scenario", "set"}: what detector and supervisor were told
    plant: dict = field(default_factory=dict)       #: {"set"}: how the machine differs from the model
    sensors: dict = field(default_factory=dict)
    attempts: int = 0
    time: np.ndarray = field(default=None, repr=False)
    speed: np.ndarray = field(default=None, repr=False)
    whirl: np.ndarray = field(default=None, repr=False)
    command: np.ndarray = field(default=None, repr=False)
    #: (t, state, kind, zone, mode) of every status; in machine timing (:func:`run_machine`) also the
    #: s of the control clock at which it reached the supervisor
    status_log: list = field(default_factory=list, repr=False)
    torque: np.ndarray = field(default=None, repr=False)  #: N·m, the plant's drive torque (ROS-free runs)
    #: the target's verdict on the plant's record and the plant's own analysis
    #: (:meth:`~.verdicts.ControlVerdict.to_dict`; None without a target)
    verdict: dict | None = None

    def to_dict(self) -> dict:
        def clean(x):
            return None if isinstance(x, float) and not math.isfinite(x) else x

        return {
            "scenario": self.scenario, "target_rad_s": self.target, "outcome": self.outcome, "reason": self.reason,
            "final_mean_speed_rad_s": clean(self.final_mean_speed), "final_whirl": clean(self.final_whirl),
            "at_target": bool(self.at_target), "time_to_target_s": self.time_to_target,
            "peak_whirl": clean(self.peak_whirl), "energy_j": clean(self.energy_j), "attempts": self.attempts,
            "model": self.model, "plant": self.plant, "sensors": self.sensors,
            "plan": [{"time_s": t, "mode": m, "plan": p, "reason": r} for t, m, p, r in self.plan],
            "detections": [{"time_s": d.time, "state": d.state, "kind": d.kind, "zone": d.zone,
                            "zone_low_rad_s": clean(d.zone_low), "zone_high_rad_s": clean(d.zone_high),
                            "reason": d.reason} for d in self.detections],
            "diverged": self.diverged, "verdict": self.verdict,
        }


def scenario_differences(model, plant) -> list[str]:
    """``KEY=VALUE`` of every dotted key in which ``plant`` differs from ``model``."""
    out = []
    for key in sorted(set(model.values) | set(plant.values)):
        a, b = model.values.get(key), plant.values.get(key)
        if a != b:
            out.append(f"{key}={b}")
    return out


def summarize(model, plant, target, target_time, supervisor, detector, t, speed, whirl, command, energy,
              diverged=False, sensors=None, model_set=(), status_log=(), torque=None) -> SupervisedRun:
    """The one outcome rule of a supervised run (``target`` None: detection only), from the
    plant's record ``t, speed, whirl, command`` (s, rad/s, m or rad, V or N·m) and
    ``energy`` (J): at the target within the evaluation's tolerance
    (:func:`~.verdicts.reach_tolerance`, not the supervisor's ``speed_tolerance``), and the
    target's verdict (:func:`~.verdicts.judge_control`: reached where the plant's analysis
    says it runs free, else refused or failed with the rotor free at its nearest free
    speed)."""
    last = t >= t[-1] - FINAL_WINDOW
    mean = float(np.mean(speed[last])) if t.size else math.nan
    final_whirl = float(np.mean(whirl[last])) if t.size else math.nan
    after = t >= target_time
    peak = float(np.max(whirl[after])) if np.any(after) else math.nan
    at_target, settle, outcome, reason, attempts, verdict = False, None, "", "", 0, None
    if target is not None and supervisor is not None:
        tol = reach_tolerance(target)
        settle = settle_time_within(t, speed, target, tol, target_time)
        at_target = abs(mean - target) <= tol and settle is not None
        st = supervisor.status
        outcome = st.outcome if st.outcome in ("reached", "refused", "failed") else "unfinished"
        reason = st.reason
        attempts = st.attempt
        if t.size:
            verdict = judge_control(plant, target, t, speed, whirl, command, outcome, target_time).to_dict()
    return SupervisedRun(
        model.name, target, outcome, reason, mean, final_whirl, at_target,
        None if settle is None else settle - target_time, peak, float(energy),
        list(supervisor.history) if supervisor is not None else [], list(detector.transitions), bool(diverged),
        {"scenario": model.name, "set": list(model_set)}, {"set": scenario_differences(model, plant)},
        (sensors or SensorSettings()).to_dict(), attempts, t, speed, whirl, command, list(status_log), torque,
        verdict)


def _start(plant: MonolithicPlant, command: float) -> None:
    plant.supply.schedule([0.0], [command])
    plant._applied = plant.supply.start(0.0)
    plant.first_block.command[:] = plant._applied


def _status(detector: CaptureDetector, sensors: Sensors, block):
    """The detector's status of one control period's ``block`` (the rotor's samples), as
    ``capture_detector_node`` publishes it: detected on what the sensors measure of the
    block, its ``command`` the block's terminal voltage at the control instant -- the
    command the motor applies there, the supervisor's own output, which the node copies
    from ``rotor/samples`` rather than from a sensor reading."""
    status = detector.update(sensors.measure(block))
    if len(block):
        status.command = float(block.command[-1])
    return status


def run_supervised(scenario, target: float | None, duration: float, target_time: float = 0.0,
                   initial_command: float | None = None, exchange_rate_hz: float = 1000.0,
                   control_period: float = 0.02, plant=None, sensors: SensorSettings | None = None,
                   limits: SupplyLimits | None = None, detector: DetectorSettings | None = None,
                   supervisor: SupervisorSettings | None = None, events=(), plan_windows: dict | None = None,
                   model_set=()) -> SupervisedRun:
    """Run plant + sensors + detector + supervisor for ``duration`` s.

    Parameters
    ----------
    scenario : Scenario
        The model: all the detector and the supervisor are told.
    target : float or None
        Speed target (rad/s) published at ``target_time`` (None: detection only).
    initial_command : float, optional
        Command applied from t = 0 (default: the scenario's ``input.command``, or 0 V
        when a target is given).
    plant : Scenario, optional
        The machine (default: the model itself), e.g. ``scenario.replace(["drive.torque_constant=0.55"])``.
    sensors : SensorSettings, optional
        Noise, rate and delay of what the detector measures (default: exact, every exchange).
    events : sequence of (time, command)
        Commands from "someone else" (a tool) at given times, e.g. a voltage dip.
    plan_windows : dict, optional
        Escape windows by zone name to plan with instead of the scanned ones (to test
        the supervisor's retries on a wrong plan).
    model_set : sequence of str
        The ``KEY=VALUE`` overrides the model was built with (recorded in the result).
    """
    plant_sc = scenario if plant is None else plant
    limits = limits or SupplyLimits.for_machine(plant_sc)
    machine = MonolithicPlant(plant_sc, exchange_rate_hz, limits)
    n = int(round(control_period / machine.clock.step))
    if n < 1 or abs(n * machine.clock.step - control_period) > 1e-9:
        raise ValueError(f"control_period {control_period} s must be a whole number of exchanges")
    u0 = initial_command if initial_command is not None else (0.0 if target is not None else scenario.command)
    _start(machine, u0)
    sense = Sensors(sensors, machine.clock.step)
    det = CaptureDetector(scenario, sense.step, detector)
    sup_settings = supervisor or supervisor_settings(scenario, min(limits.max_voltage, scenario.supply_limit),
                                                     limits.max_slew_v_per_s)
    sup = Supervisor(scenario, sup_settings, det.zones)
    if plan_windows:
        sup._windows.update({k: (list(v), False) for k, v in plan_windows.items()})
    status = _status(det, sense, machine.first_block)
    # the motor node's own gate: the command decided at t_c, and any a tool sent meanwhile,
    # take effect at t_c + P, once the supervisor's status of t_c is in
    gate = CommandGate(n)
    target_sent = target is None
    events = sorted(events)
    log = []
    while machine.time < duration - 1e-9 and not machine.diverged:
        now, k = machine.time, machine.k
        if not target_sent and now >= target_time - 1e-9:
            sup.set_target(target)
            target_sent = True
        # the supervisor works from the detector's status alone, the applied command included
        cmd = sup.tick(now, status, status.command) if target_sent and target is not None else None
        if cmd is not None:
            gate.command_arrived(("supervisor", cmd.points))
        gate.status_arrived(k, sup.status.commands_sent)
        log.append((now, status.state, status.kind, status.zone, sup.status.mode))
        block = machine.advance(n)
        while events and events[0][0] <= machine.time + 1e-9:
            gate.command_arrived(("tool", events.pop(0)[1]))
        if not gate.may_step(machine.k):  # the supervisor ticked at k: never, in one loop
            raise RuntimeError(f"supervised gate held at exchange {machine.k}")
        for source, value in gate.due(machine.k):
            if source == "supervisor":
                machine.supply.profile(list(value), "supervisor", machine.time)
            else:
                machine.supply.command(value, "tool", machine.time)
        status = _status(det, sense, block)
    t, w, a, u, _, q = machine.record.arrays()
    return summarize(scenario, plant_sc, target, target_time, sup if target is not None else None, det,
                     t, w, a, u, machine.energy, machine.diverged, sense.settings, model_set, log, q)


def run_open_loop(scenario, profile_points, duration: float, start: float = 0.0,
                  exchange_rate_hz: float = 1000.0, limits: SupplyLimits | None = None,
                  initial_command: float = 0.0, control_period: float = 0.02, plant=None,
                  sensors: SensorSettings | None = None) -> SupervisedRun:
    """An open-loop run: the profile ``[t0, v0, ...]`` (absolute s) applied from ``start``
    to the plant (default: the model ``scenario``), the detector (given the model)
    watching through ``sensors``."""
    plant_sc = scenario if plant is None else plant
    limits = limits or SupplyLimits.for_machine(plant_sc)
    machine = MonolithicPlant(plant_sc, exchange_rate_hz, limits)
    _start(machine, initial_command)
    sense = Sensors(sensors, machine.clock.step)
    det = CaptureDetector(scenario, sense.step)
    det.update(sense.measure(machine.first_block))
    n = int(round(control_period / machine.clock.step))
    applied = False
    while machine.time < duration - 1e-9 and not machine.diverged:
        if not applied and machine.time >= start - 1e-9:
            pts = list(profile_points)
            machine.supply.schedule(pts[0::2], pts[1::2])
            applied = True
        det.update(sense.measure(machine.advance(n)))
    t, w, a, u, _, q = machine.record.arrays()
    return summarize(scenario, plant_sc, None, start, None, det, t, w, a, u, machine.energy, machine.diverged,
                     sense.settings, torque=q)


def run_machine(scenario, target: float | None, duration: float, target_time: float = 0.0,
                initial_command: float | None = None, plant=None, sensors=None, control_period: float = 0.02,
                command_delay: float = 0.0, control_jitter: float = 0.0, command_timeout: float = 0.2,
                safe_command: float = 0.0, tick: float = 1e-3, detector_timeout: float = 2.0,
                supervisor: SupervisorSettings | None = None, model_set=(), seed: int = 0) -> SupervisedRun:
    """The supervisor in machine timing on a free-running machine, without ROS: what
    ``sommer-twin up --machine`` runs as processes, in one deterministic loop.

    The machine (:class:`~.standin.StandInMachine`: the plant, its drive with watchdog,
    rig-like ``sensors``) runs on its own clock; its samples reach the detector's front-end
    (:class:`~.frontend.MeasuredDetection`) when the sensors deliver them (their delay);
    the supervisor (:class:`~.machine.MachineSupervisor`) decides on each status at its
    measured time and sends its command every ``control_period`` of its own clock (each
    heartbeat moved by up to +- ``control_jitter`` s), which reaches the drive
    ``command_delay`` s later.  Nothing waits for anything.  Every ``tick`` s the loop
    advances the machine and delivers what is due (the node's timer period).  The verdict
    comes from the plant's own record (:func:`summarize`), as for every other run.

    Parameters mirror :func:`run_supervised`; ``sensors`` is a
    :class:`~.standin.RigSensorSettings` (500 Hz, exact, by default); the target is
    given at ``target_time`` s.  The run's ``status_log`` has, for every status, its
    measured instant and the instant (s, control clock) it reached the supervisor: a flag
    is acted on only from its arrival.
    """
    from .frontend import FrontEndSettings, MeasuredDetection
    from .machine import MachineSupervisor
    from .standin import RigSensorSettings, StandInMachine

    plant_sc = scenario if plant is None else plant
    sensors = sensors or RigSensorSettings()
    rng = np.random.default_rng(seed)
    u0 = initial_command if initial_command is not None else scenario.command
    machine = StandInMachine(plant_sc, sensors, command_timeout=command_timeout, safe_command=safe_command,
                             initial_command=u0)
    detection = MeasuredDetection(scenario, settings=FrontEndSettings(control_period=control_period))
    sup_settings = supervisor or supervisor_settings(scenario)
    sup = MachineSupervisor(Supervisor(scenario, sup_settings, detection.zones), control_period,
                            detector_timeout, idle_command=u0)
    in_flight: list = []  # (arrival s, value) of commands on their way to the drive
    next_beat = control_period
    target_sent = target is None
    log = []
    n_ticks = int(round(duration / tick))
    for i in range(1, n_ticks + 1):
        now = i * tick
        while in_flight and in_flight[0][0] <= now + 1e-12:
            machine.command(in_flight.pop(0)[1], "the supervisor's heartbeat")
        for smp in machine.advance_to(now):
            detection.add(smp.stream, int(round(smp.time * 1e9)), smp.names, smp.position, smp.velocity,
                          smp.effort)
        for block, status in detection.update():
            if not target_sent and status.time >= target_time - 1e-9:
                sup.supervisor.set_target(target)
                target_sent = True
            sup.on_status(status, now, stamp=block.stamp_ns * 1e-9)
            log.append((status.time, status.state, status.kind, status.zone, sup.status.mode, now))
        if now >= next_beat - 1e-12:
            value = sup.heartbeat(now)
            if value is not None:
                in_flight.append((now + command_delay, value))
            jitter = rng.uniform(-control_jitter, control_jitter) if control_jitter > 0 else 0.0
            next_beat += control_period
            next_beat = max(next_beat + jitter, now + tick)
        machine.events.clear()
        if machine.plant.diverged:
            break
    from types import SimpleNamespace

    det = SimpleNamespace(transitions=detection.all_transitions())
    t, w, a, u, _, q = machine.plant.record.arrays()
    run = summarize(scenario, plant_sc, target, target_time, sup.supervisor if target is not None else None, det,
                    t, w, a, u, machine.plant.energy, machine.plant.diverged, None, model_set, log, q)
    run.sensors = dict(sensors.to_dict(), command_delay_s=command_delay, control_jitter_s=control_jitter,
                       timing="machine")
    return run
