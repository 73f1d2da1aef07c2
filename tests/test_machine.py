"""The detector and supervisor in machine timing, on a machine that waits for nobody.

The stand-in's drive and sensors and the machine-timing supervisor as plain objects; the
ROS-free machine loop; and ``sommer-twin up --machine`` as processes.  Every verdict
about the machine comes from the plant's own record (its speed), never from the
supervisor's report of itself.

ROS domain 145; localhost discovery; temp logs.
"""
import math
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from rosgraph import ROOT, isolate
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.supervision.detector import CaptureStatus
from sommer_twin.supervision.harness import run_machine
from sommer_twin.supervision.machine import CommandSchedule, MachineSupervisor
from sommer_twin.supervision.standin import RigSensorSettings, StandInMachine
from sommer_twin.supervision.supervisor import Command, Supervisor, supervisor_settings

MODEL = load_scenario("second_kind")
#: the plant of bags/rig_second_kind: the machine is not the model
RIG_PLANT = MODEL.replace(["drive.torque_constant=0.55", "drive.resistance=5.2"])


def _run(machine, seconds, step=1e-3):
    out = []
    start = machine.time
    for k in range(1, int(round(seconds / step)) + 1):
        out += machine.advance_to(start + k * step)
    return out


def test_the_stand_ins_sensors_sample_at_their_rate_with_jitter_noise_drops_and_delay():
    settings = RigSensorSettings(rate_hz=500.0, jitter=2e-4, noise=0.01, drop=0.05, delay=0.005, seed=4)
    machine = StandInMachine(RIG_PLANT, settings, command_timeout=0.0)
    samples = _run(machine, 4.0)
    rotor = [s for s in samples if s.stream == "rotor/state"]
    stamps = np.array([s.time for s in rotor])
    intervals = np.diff(stamps)
    assert 0.90 * 2000 < len(rotor) < 0.99 * 2000, len(rotor)  # 4 s at 500 Hz less the 5 % dropped
    assert np.all(np.abs(stamps - np.round(stamps * 500) / 500) <= 2e-4 + 2e-4 + 1e-12), "jitter within +-0.2 ms"
    assert np.std(intervals[intervals < 0.003]) > 5e-5, "the stamps are jittered"
    assert all(abs(s.deliver - s.time - 0.005) < 1e-12 for s in samples), "delivered 5 ms after the instant"
    assert all(s.deliver <= 4.0 + 1e-9 for s in samples)
    motor = np.array([s.effort[0] for s in samples if s.stream == "motor/state"])
    assert abs(np.mean(motor) - 60.0) < 0.05 and 0.4 < np.std(motor) < 0.8, "1 % of the 60 V supply's RMS"
    assert all(math.isfinite(x) for s in samples for x in (*s.position, *s.velocity, *s.effort))


def test_the_stand_ins_cardan_line_reports_its_twist_rate_which_is_no_state():
    """Section 4's coupler twist has no rate among the states: the stand-in's rotor/whirl
    velocity is the structure's derivative of it, which the twist's own samples confirm
    (their finite difference at 10 kHz, within 1e-3 of the rate's range)."""
    machine = StandInMachine(load_scenario("first_kind_torsional"), RigSensorSettings(rate_hz=10000.0),
                             command_timeout=0.0, initial_command=474.0)
    whirl = [s for s in _run(machine, 0.5) if s.stream == "rotor/whirl"]
    t = np.array([s.time for s in whirl])
    twist, rate = np.array([s.position[0] for s in whirl]), np.array([s.velocity[0] for s in whirl])
    assert whirl[0].names == ("twist",) and np.ptp(rate) > 10.0
    assert np.max(np.abs(np.gradient(twist, t)[5:-5] - rate[5:-5])) < 1e-3 * np.ptp(rate)


def test_the_stand_ins_watchdog_falls_back_once_commanded_and_takes_commands_again():
    machine = StandInMachine(MODEL, RigSensorSettings(), command_timeout=0.2, safe_command=5.0,
                             initial_command=60.0)
    _run(machine, 1.0)
    assert machine.events == [] and machine.plant.supply.target(machine.time) == 60.0, "the start-up command holds"
    machine.command(40.0)
    _run(machine, 0.19)
    assert machine.events == [] and machine.plant.supply.target(machine.time) == 40.0
    _run(machine, 0.02)
    (level, text), = machine.events
    assert level == "error" and "no command for 0.2 s at t = 1.200 s: the drive falls back to its safe command 5" in text
    assert machine.plant.supply.target(machine.time) == 5.0
    machine.events.clear()
    machine.command(50.0)
    assert machine.events[0][0] == "info" and "commands again" in machine.events[0][1]
    _run(machine, 0.1)
    assert machine.plant.supply.target(machine.time) == 50.0
    with pytest.raises(ParameterError, match="command_timeout must be >= 0"):
        StandInMachine(MODEL, command_timeout=-1.0)


def test_commands_queued_while_the_stand_in_lags_are_no_silence():
    """A stand-in process not scheduled for longer than the watchdog's timeout catches up in
    one call: the plant stops at the deadline, and the deadline is judged at the next call,
    once the commands that arrived meanwhile are in; silence then still trips it."""
    machine = StandInMachine(MODEL, RigSensorSettings(), command_timeout=0.2, safe_command=5.0,
                             initial_command=60.0)
    machine.command(40.0)
    machine.advance_to(0.5)
    assert machine.events == [] and machine.time == pytest.approx(0.2, abs=1e-9)
    machine.command(41.0)  # queued during the lag, taken once the process runs again
    machine.advance_to(0.35)
    assert machine.events == [] and machine.time == pytest.approx(0.35, abs=1e-9)
    assert machine.plant.supply.target(machine.time) == 41.0
    machine.advance_to(1.0)
    assert machine.events == [] and machine.time == pytest.approx(0.4, abs=1e-9)
    machine.advance_to(1.0)
    (level, text), = machine.events
    assert level == "error" and "no command for 0.2 s at t = 0.400 s" in text
    assert machine.time == pytest.approx(1.0, abs=1e-9) and machine.plant.supply.target(machine.time) == 5.0


def test_a_command_profile_is_played_out_as_its_present_value():
    schedule = CommandSchedule()
    schedule.set(Command.ramp(40.0, 80.0, 2.0), start=10.0)
    assert [schedule.value(t) for t in (9.0, 10.0, 11.0, 12.0, 20.0)] == [40.0, 40.0, 60.0, 80.0, 80.0]


def _status(t, speed, command):
    return CaptureStatus(time=t, state="none", speed=speed, command=command)


def test_the_machine_supervisor_beats_every_period_holds_when_stale_and_measures_age_and_latency():
    sup = MachineSupervisor(Supervisor(MODEL, supervisor_settings(MODEL)), 0.02, detector_timeout=2.0)
    assert sup.heartbeat(0.0) is None, "nothing measured, no idle command: nothing to send"
    sup.on_status(_status(0.0, 0.0, 60.0), now=0.007, stamp=0.0)
    assert sup.sensor_age == pytest.approx(0.007)
    assert sup.heartbeat(0.02) == 60.0, "before any target it holds what the drive does"
    # a step the supervisor decides: the heartbeat sends it, the latency is measured on the drive's voltage
    sup.schedule.set(Command.step(80.0), 0.03)
    assert sup.heartbeat(0.04) == 80.0
    sup.on_status(_status(0.06, 10.0, 62.0), now=0.067, stamp=0.06)
    assert math.isnan(sup.command_latency), "not halfway yet"
    sup.on_status(_status(0.08, 10.0, 75.0), now=0.087, stamp=0.08)
    assert sup.command_latency == pytest.approx(0.04)
    assert sup.status.command_latency == pytest.approx(0.04) and sup.status.sensor_age == pytest.approx(0.007)
    # silent for the detector timeout: the supervisor holds (its stale), once per timeout
    sup.supervisor.set_target(130.0)
    for now in np.arange(0.1, 2.05, 0.02):
        sup.heartbeat(float(now))
    assert sup.status.mode != "stale"
    sup.heartbeat(2.1)
    assert sup.status.mode == "stale"


def test_the_supervisor_in_machine_timing_frees_the_rig_plant_with_noise_and_a_5_ms_delay():
    """Section 5 at 60 V on bags/rig_second_kind's plant (k_m 0.55, R 5.2; the model has 0.5
    and 5): captured at the parametric bound, then target 130 rad/s -- reached, on the
    plant's record, with 500 Hz sensors, 1 % noise, 0.2 ms jitter and a 5 ms delay."""
    sensors = RigSensorSettings(rate_hz=500.0, jitter=2e-4, noise=0.01, delay=0.005, seed=3)
    run = run_machine(MODEL, 130.0, duration=22.0, target_time=6.0, initial_command=60.0, plant=RIG_PLANT,
                      sensors=sensors)
    before = run.speed[(run.time > 4.0) & (run.time < 6.0)]
    assert abs(np.mean(before) - 89.7) < 1.0, "captured at the parametric bound before the target"
    assert any(d.state == "captured" and d.kind == "second" for d in run.detections)
    assert run.at_target and abs(run.final_mean_speed - 130.0) < 0.01 * 130.0, (run.outcome, run.reason,
                                                                                  run.final_mean_speed)
    assert run.outcome == "reached" and run.final_whirl < 1e-3


def _up_machine(*args, domain=145):
    env = isolate(domain)
    return subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "up", "--machine", "--scenario", "second_kind",
                             "--plant-set", "drive.torque_constant=0.55", "--plant-set", "drive.resistance=5.2",
                             "--voltage", "60", "--domain-id", str(domain), *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=str(ROOT))


def test_up_machine_frees_the_rig_plant_on_its_rig_names_at_twice_real_time(tmp_path):
    """The stand-in as processes, on the rig's topic names, at a real-time factor of 2 (a
    fast machine: /clock and use_sim_time); the target from ``sommer-twin target``; the
    verdict from the machine's own speed measurements (/rig/rotor/joint_states)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from sommer_twin.interface.cdr import decode_joint_state
    from sommer_twin.ros.topics import subscriber_qos

    proc = _up_machine("--real-time-factor", "2", "--rig-names", "--delay", "0.005", "--duration", "40")
    env = isolate(145)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=145)
    speeds = []
    try:
        node = Node("test_rig_reader", context=context)
        from sensor_msgs.msg import JointState

        node.create_subscription(JointState, "/rig/rotor/joint_states",
                                 lambda raw: speeds.append(decode_joint_state(raw)[::3]), subscriber_qos(False),
                                 raw=True)
        ex = EventsExecutor(context=context)
        ex.add_node(node)
        end = time.monotonic() + 120
        while time.monotonic() < end and (not speeds or speeds[-1][0] - speeds[0][0] < 8e9):
            ex.spin_once(timeout_sec=0.05)
        assert speeds, "the machine publishes on the rig's names"
        captured = np.mean([s[1][-1] for s in speeds[-500:]])
        assert abs(captured - 89.7) < 1.0, captured
        target = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "target", "130", "--domain-id", "145",
                                 "--timeout", "20"], env=env, capture_output=True, text=True, cwd=str(ROOT),
                                timeout=60)
        assert target.returncode == 0, target.stdout + target.stderr
        t_target = speeds[-1][0]
        end = time.monotonic() + 120
        while time.monotonic() < end and speeds[-1][0] - t_target < 20e9 and proc.poll() is None:
            ex.spin_once(timeout_sec=0.05)
        last = [s[1][-1] for s in speeds if s[0] >= speeds[-1][0] - 2e9]
        assert abs(np.mean(last) - 130.0) < 0.01 * 130.0, (np.mean(last), proc.poll())
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        proc.send_signal(2)
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out[-3000:]
    assert "a free-running machine at real-time factor 2 (/clock, use_sim_time)" in out
    assert "Traceback" not in out, out[-3000:]
    # the heartbeat comes every control period (0.02 s); at real-time factor 2 the drive's
    # 0.2 s watchdog is 0.1 s of wall time, which a loaded 2-core host can hold a process
    # back for: a trip is the drive doing its job, and the heartbeat must win it back
    trips = len(re.findall(r"\[ERROR\].*no command for", out))
    assert len(re.findall(r"commands again", out)) >= trips - 1, out[-3000:]  # the last may be the shutdown's


def test_the_live_detector_on_a_played_rig_bag_gives_detects_timeline(tmp_path):
    """``sommer-twin play bags/rig_second_kind`` (its first 17 s: the capture, the logging gap
    at 14 s and the recapture after it; at 4x its pace) into a capture_detector_node in
    machine timing on the rig's names: the same transitions as the offline ``detect``, each
    within one control period."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from rosgraph import node_process
    from sommer_twin.cli.detect import detect_bag
    from sommer_twin.interface import topics as itf
    from sommer_twin.ros.diagnostics import read_status
    from sommer_twin.ros.topics import create_subscription
    from sommer_twin.tools.launch import twin_params_file

    remap = ["motor/state:=/rig/drive/joint_states", "rotor/state:=/rig/rotor/joint_states",
             "rotor/whirl:=/rig/rotor/proximity"]
    offline = detect_bag(ROOT / "bags" / "rig_second_kind", "second_kind", remap=remap)
    env = isolate(146)
    params = twin_params_file(tmp_path / "p.yaml", "second_kind", None, {"timing": "machine",
                                                                          "sensor_qos": "reliable"})
    detector = node_process("sommer_twin.nodes.capture_detector_node", params, env,
                            *[x for r in remap for x in ("-r", r)])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=146)
    statuses = []
    try:
        node = Node("test_status_reader", context=context)
        create_subscription(node, itf.CAPTURE_STATUS,
                            lambda m: statuses.append((read_status(m)[0], read_status(m)[-1]["state"])))
        ex = EventsExecutor(context=context)
        ex.add_node(node)
        end = time.monotonic() + 120
        while time.monotonic() < end and "capture zones" not in detector.output()[1]:
            ex.spin_once(timeout_sec=0.1)
        play = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "play", str(ROOT / "bags" / "rig_second_kind"),
                                 "--rate", "4", "--window", ":17", "--wait-for-subscribers", "60", "--delay", "1",
                                 "--domain-id", "146"],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=str(ROOT))
        end = time.monotonic() + 180
        while play.poll() is None and time.monotonic() < end:  # take every status as it comes
            ex.spin_once(timeout_sec=0.05)
        assert play.wait(timeout=30) == 0, play.stdout.read()
        end = time.monotonic() + 10
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        detector.send_signal(2)
        out, err = detector.finish(timeout=30)
    assert statuses, err[-3000:]
    live = []
    for stamp, state in statuses:
        if (live[-1][1] if live else "none") != state:  # the timeline's transitions start from "none"
            live.append(((stamp - offline.origin_ns) * 1e-9, state))
    recorded = [(t["t"], t["state"]) for t in offline.transitions if t["t"] < 16.9]  # the 17 s played
    assert [s for _, s in live] == [s for _, s in recorded], (live, recorded)
    assert all(abs(a - b) <= 0.02 + 1e-9 for (a, _), (b, _) in zip(live, recorded)), (live, recorded)


def test_up_machine_ends_by_itself_at_its_duration():
    """--duration is machine time: the stand-in stops at its stop_time and exits, and
    ``up --machine`` then ends the detector and supervisor (its last sensor stamp lies a
    sensor period short of the duration, so the end is the machine's, not the stamps')."""
    proc = _up_machine("--real-time-factor", "2", "--duration", "4", domain=147)
    try:
        out, _ = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, out[-3000:]
    assert "stop_time 4 s reached: the machine stops" in out and "stopped (finished)" in out, out[-3000:]
