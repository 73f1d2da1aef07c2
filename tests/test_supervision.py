"""Capture detection and supervision without ROS: zones, the free twin, the detector's
states, the supervisor's plans, refusals, limits, retries and stale detector."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from sommer_twin.analyses.zones import predict_zones
from sommer_twin.physics import ParameterError
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.transient import simulate
from sommer_twin.supervision.detector import CaptureDetector, CaptureStatus, SampleBlock
from sommer_twin.supervision.harness import run_open_loop, run_supervised
from sommer_twin.supervision.planning import EscapeWindow, choose_boost, escape_windows
from sommer_twin.supervision.reference import FreeRunningModel
from sommer_twin.supervision.stream import BlockAssembler
from sommer_twin.supervision.supervisor import Supervisor, SupervisorSettings
from sommer_twin.supervision.verdicts import plant_state


def test_zones_come_from_the_scenarios_own_parameters():
    lat = predict_zones(load_scenario("first_kind_lateral"))
    assert [z.name for z in lat.zones] == ["1BW", "1FW"] and {z.kind for z in lat.zones} == {"first"}
    bw, fw = lat.zones
    assert (bw.low, bw.high) == pytest.approx((48.86, 51.08), abs=0.05)   # unreachable band
    assert (bw.escape_command, bw.drop_command) == pytest.approx((28.81, 26.43), abs=0.01)
    assert (fw.escape_command, fw.drop_command) == pytest.approx((44.83, 37.77), abs=0.01)
    s5 = predict_zones(load_scenario("second_kind")).zones
    assert [(z.kind, round(z.low, 2), round(z.high, 2)) for z in s5] == [("second", 89.65, 126.2)]
    s6 = predict_zones(load_scenario("third_kind")).zones
    assert s6[-1].kind == "third" and s6[-1].low == pytest.approx(133.2, abs=0.05) and math.isinf(s6[-1].high)
    # another damping, other zones: nothing is a chapter number written into the code
    c100 = predict_zones(load_scenario("third_kind", ["structure.external_damping=100"])).zones
    assert c100[-1].low == pytest.approx(151.9, abs=0.05)
    cardan = predict_zones(load_scenario("first_kind_torsional"))
    assert [z.name for z in cardan.zones] == ["A", "B"]
    assert cardan.zones[1].resonance == pytest.approx(176.21, abs=0.01)
    assert any("176.2 rad/s" in label for label, _ in cardan.references)


def test_free_twin_matches_a_vibration_free_run():
    """Below the zone the Jeffcott shaft has no whirl: the exact free twin equals the RK4 run."""
    sc = load_scenario("second_kind", ["initial.x_dot=0"])
    run = simulate(sc, 40.0, duration=5.0)
    ref = FreeRunningModel(sc, 1e-3)
    ref.reset(0.0, 0.0, 40.0)
    speeds = ref.advance(np.full(5000, 40.0))
    assert speeds[-1] == pytest.approx(run.reported_speed[-1], rel=1e-6)
    assert ref.steady_speed(40.0) == pytest.approx(80.0, rel=1e-9)


def _detect(name, command, duration, overrides=(), rate=1000.0):
    return run_supervised(load_scenario(name, list(overrides)), None, duration, initial_command=command,
                          exchange_rate_hz=rate).detections


def test_detector_flags_a_capture_with_kind_and_zone_and_not_an_escape():
    det = _detect("second_kind", 60.0, 6.0)
    assert det[-1].state == "captured" and (det[-1].kind, det[-1].zone) == ("second", "parametric")
    assert "speed ratio" in det[-1].reason
    assert det[-1].time < 3.0
    assert "captured" not in {d.state for d in _detect("second_kind", 85.0, 6.0)}


def test_detector_sees_the_third_kind_by_its_threshold_not_the_ratio():
    """At 80 V (c = 100) the speed is 95 % of free: the ratio alone says 'escaped'."""
    det = _detect("third_kind_c100", 80.0, 12.0)
    assert det[-1].state == "captured" and det[-1].kind == "third" and "held at 151.9" in det[-1].reason


def test_capture_status_fields_follow_its_keys():
    """from_fields builds a status from its fields in the keys' order, positionally."""
    import dataclasses

    from sommer_twin.interface.status import CAPTURE_KEYS

    assert [f.name for f in dataclasses.fields(CaptureStatus)] == ["time", *CAPTURE_KEYS]


def test_capture_status_round_trips_through_its_key_values():
    s = CaptureStatus(1.5, "captured", "third", "permanent", 151.9, math.inf, speed=152.0, free_speed=160.0,
                      speed_ratio=0.95, command=80.0, reason="held")
    back = CaptureStatus.from_values(1.5, s.values())
    assert back.values() == s.values() and math.isinf(back.zone_high) and back.state == "captured"
    assert s.message == "captured: third kind, permanent 151.9-inf rad/s" and s.level == 2


def test_block_assembler_waits_for_every_topic_of_the_period():
    a = BlockAssembler(period_exchanges=2, step=1e-3, n_joints=1, n_whirl=2)
    a.add_motor(0, 60.0, 1.0)
    a.add_rotor(0, (0.0,))
    assert list(a.blocks()) == []              # the whirl of instant 0 is missing
    a.add_whirl(0, (0.0, 0.0))
    (first,) = list(a.blocks())
    assert first.time.tolist() == [0.0]
    for k in (1, 2):
        a.add_whirl(k, (1e-3 * k, 0.0))
        a.add_rotor(k, (float(k),))
    assert list(a.blocks()) == []              # motor samples of 1, 2 not yet in
    a.add_motor(2, 60.0, 1.0)
    assert list(a.blocks()) == []              # 2 without 1: not complete
    a.add_motor(1, 60.0, 1.0)
    (block,) = list(a.blocks())
    assert block.time == pytest.approx([1e-3, 2e-3]) and block.joint_speed[:, 0].tolist() == [1.0, 2.0]
    a.add_rotor(3, (1.0, 2.0))                  # wrong joint count: ignored
    assert 3 not in a.rotor


def test_several_escape_windows_are_all_found():
    """Section 5, c = 80: 73.8-75.5 V escape, 75.6-81.3 V are captured, 81.4 V on escape."""
    sc = load_scenario("second_kind", ["structure.external_damping=80"])
    windows = escape_windows(sc, 126.0 * 1.01, math.inf, 70.0, 90.0, points=41, tol=0.02, duration=40.0)
    assert len(windows) == 2
    first, last = windows
    assert (first.low, first.high) == pytest.approx((73.8, 75.5), abs=0.1)
    assert last.low == pytest.approx(81.4, abs=0.1) and last.open
    assert choose_boost(windows, 0.05) > 81.4  # the robust (open) window, not the narrow one


def _status(t, state="none", speed=0.0, kind="", zone="", whirl=0.0, acc=0.0, command=0.0):
    return CaptureStatus(t, state, kind, zone, speed=speed, mean_speed=speed, free_speed=speed,
                         acceleration=acc, whirl=whirl, command=command)


def test_bad_targets_are_rejected_and_the_last_valid_one_kept():
    sup = Supervisor(load_scenario("second_kind"), SupervisorSettings(max_voltage=100.0))
    assert sup.set_target(130.0) is None
    for bad in (float("nan"), -5.0, float("inf"), "fast", 250.0):  # 250 rad/s needs 125 V > max_voltage
        warning = sup.set_target(bad, "supervisor/speed_target")
        assert "supervisor/speed_target" in warning and "keeping 130 rad/s" in warning
    assert sup.target == 130.0


def test_targets_the_machine_cannot_hold_are_refused_for_the_nearest_reachable_safe_speed():
    sup = Supervisor(load_scenario("first_kind_lateral"))
    sup.set_target(70.0)                         # inside the 1FW band
    cmd = sup.tick(0.0, _status(0.0), 0.0)
    st = sup.status
    assert st.outcome == "refused" and "1FW" in st.reason and st.goal == pytest.approx(68.95 * 0.97, abs=0.1)
    assert st.mode == "boost" and cmd is not None and cmd.final >= sup.zones.zones[0].escape_command  # past 1BW
    sup = Supervisor(load_scenario("third_kind"))
    sup.set_target(150.0)                        # above the permanent threshold 133.2, by more than probe_span
    cmd = sup.tick(0.0, _status(0.0), 0.0)
    assert sup.status.outcome == "refused" and "third kind" in sup.status.reason
    # not below the parametric zone: a boost through it, cut at once, holds the middle of the
    # 126.2-133.2 gap (no step from rest *ends* there: every one runs on into the threshold)
    assert sup.status.goal == pytest.approx(0.5 * (126.2 + 133.18), abs=0.1)
    assert sup.status.mode == "boost" and sup.route.prompt and cmd.final > 65.0


def test_a_stale_detector_stops_the_plan_and_holds_the_present_voltage():
    sup = Supervisor(load_scenario("second_kind"))
    sup.set_target(130.0)
    assert sup.tick(0.0, _status(0.0), 0.0).final > 83.0       # a boost past the escape voltage
    cmd = sup.tick(0.2, None, 52.5)                              # no detector status
    assert cmd.points == (0.0, 52.5) and sup.status.mode == "stale" and sup.status.level == 2
    assert sup.tick(0.22, None, 52.5) is None                   # stays holding, once
    sup.tick(0.24, _status(0.24, speed=100.0), 52.5)
    assert sup.status.mode != "stale" and sup.status.level == 0


def test_a_detector_back_from_stale_keeps_a_reached_goal_and_the_safe_command_holds_it():
    """A stale spell at the target (a restarted detector) is no new attempt: ``reached``
    stays, and what the motor falls back to meanwhile is the hold, not a drop below the zone."""
    sup = Supervisor(load_scenario("second_kind"))
    sup.set_target(130.0)
    t, applied = 0.0, 65.0
    while t < 8.0 and sup.status.outcome != "reached":
        cmd = sup.tick(t, _status(t, speed=130.0, command=applied), applied)
        applied = cmd.final if cmd is not None else applied
        t += 0.02
    assert sup.status.outcome == "reached", sup.status
    sup.tick(t, None, applied)
    assert sup.status.mode == "stale" and sup.status.safe_command == pytest.approx(applied)
    for _ in range(3):
        t += 0.02
        sup.tick(t, _status(t, speed=130.0, command=applied), applied)
        assert sup.status.outcome == "reached" and sup.status.mode == "hold", sup.status


def test_the_start_instant_a_status_declares_orders_two_supervisors_to_the_microsecond():
    from sommer_twin.supervision.supervisor import SupervisorStatus

    earlier, later = SupervisorStatus(0.0, started=1797527099.9), SupervisorStatus(0.0, started=1797527103.87)
    a, b = (float(st.values()["started"]) for st in (earlier, later))
    assert a < b and abs(b - 1797527103.87) < 1e-6 and SupervisorStatus(0.0).values()["started"] == ""


def test_a_stale_detector_without_a_target_commands_nothing():
    """An idle supervisor controls nothing: a slow detector must not overwrite the
    motor's own schedule (a ramp recorded in a sample bag)."""
    sup = Supervisor(load_scenario("second_kind"))
    assert sup.tick(0.0, _status(0.0), 10.0) is None
    assert sup.tick(0.2, None, 692.0) is None
    assert sup.status.mode == "stale" and sup.status.level == 2 and sup.status.commands_sent == 0


def test_commands_respect_max_voltage():
    sup = Supervisor(load_scenario("second_kind"), SupervisorSettings(max_voltage=70.0))
    sup.set_target(130.0)
    cmd = sup.tick(0.0, _status(0.0), 0.0)
    st = sup.status
    # no step under 70 V escapes the zone from rest: the target is refused, nothing above 70 V sent
    assert st.outcome == "refused" and (cmd is None or max(cmd.points[1::2]) <= 70.0)


def _plant_window(plant, speed):
    """(low, high) rad/s of the plant's own free gap around ``speed``, from the plant's analysis
    (only the test knows it: the supervisor is given the model)."""
    edges = [0.0] + [e for z in predict_zones(plant).zones for e in (z.low, z.high)] + [math.inf]
    gaps = list(zip(edges[0::2], edges[1::2]))
    return next((lo, hi) for lo, hi in gaps if lo < speed < hi)


def test_a_third_kind_plant_more_damped_than_the_model_is_held_just_below_its_own_threshold():
    """Section 6, c = 100, the plant's lambda 0.003 (the model's 0.002): its threshold is at
    136.3 rad/s, not the model's 151.9, and 140 rad/s -- holdable by the model -- is not.
    Held at 140, the rotor is captured at the plant's threshold; the supervisor takes that for
    a measured threshold (not for the parametric band reaching up there, and not to dip below
    it for the rest of the run, as it did), refuses 140 and holds the nearest free speed
    below it, between the parametric band and the threshold, within 5 % of the threshold."""
    model = load_scenario("third_kind_c100")
    plant = model.replace(["structure.material_damping=0.003"])
    threshold = predict_zones(plant).zones[-1].low
    assert threshold == pytest.approx(136.3, abs=0.1) and predict_zones(model).zones[-1].low > 150.0
    run = run_supervised(model, 140.0, 40.0, plant=plant)
    assert run.outcome == "refused", (run.outcome, run.reason)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    assert state.free and _plant_window(plant, state.mean_speed) == pytest.approx((125.69, threshold), abs=0.01)
    assert 0.95 * threshold < state.mean_speed < threshold, state.mean_speed
    seen = float(run.reason.split("third-kind threshold measured at ")[1].split(" rad/s")[0])
    assert abs(seen - threshold) < 0.01 * threshold, run.reason
    assert run.reason == (f"target 140.0 rad/s is above the third-kind threshold measured at {seen:.1f} rad/s "
                          f"(model 151.9): holding {seen * 0.97:.1f} rad/s, the nearest free speed")
    concluded = next(t for t, m, p, r in run.plan if r == run.reason)
    assert concluded < 15.0 and run.plan[-1][1] == "hold" and "dip" not in [m for _, m, _, _ in run.plan]


def test_a_second_kind_plant_stiffer_than_the_model_is_held_just_above_its_own_zone():
    """Section 5, the plant's k_zeta 190 kN/m (the model's 160): its parametric band reaches
    137.6 rad/s, past the 135 rad/s target.  Held at 135, the rotor is recaptured: the band
    reaches at least the goal it held.  The supervisor refuses 135 for the nearest free speed,
    3 % above that -- 139.05 rad/s, free on the plant, 3 % from the target -- where it
    failed after four boosts and held 79 rad/s below the zone before."""
    model = load_scenario("second_kind")
    plant = model.replace(["structure.stiffness_zeta=190000"])
    (zone,) = predict_zones(plant).zones
    assert zone.low < 135.0 < zone.high == pytest.approx(137.61, abs=0.01)
    run = run_supervised(model, 135.0, 40.0, plant=plant)
    assert run.outcome in ("refused", "failed"), (run.outcome, run.reason)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    assert state.free and zone.high < state.mean_speed <= 135.0 * 1.035, state.mean_speed
    assert "its high edge measured at 135.0 rad/s (model 126.2): holding 139.1 rad/s, the nearest free speed" in \
        run.reason, run.reason
    assert run.attempts <= 4


def test_a_refusal_names_its_cause_to_the_end_not_the_last_plan():
    """Section 6 at c = 80: 150 rad/s is 5 % above the model's threshold (142.5 rad/s),
    within ``probe_span``: the supervisor probes it -- a boost through the parametric zone,
    cut once past, then the tracker up to 150 -- the rotor is captured, and the refusal names
    the threshold it measured, to the end (the status's reason used to say "boost cut")."""
    model = load_scenario("third_kind", ["structure.external_damping=80"])
    run = run_supervised(model, 150.0, 20.0)
    assert run.outcome == "refused"
    assert run.reason.startswith("target 150.0 rad/s is above the third-kind threshold measured at "), run.reason
    assert "(model 142.5): holding " in run.reason, run.reason
    assert run.reason.endswith("rad/s, the nearest free speed") and "boost cut" not in run.reason
    assert any("boost cut" in r for _, _, _, r in run.plan), "the plan's own step is in the history"
    assert any("probing the permanent-instability threshold 142.5" in r for _, _, _, r in run.plan), run.plan
    state = plant_state(model, run.time, run.speed, run.whirl, run.command)
    assert state.free and state.mean_speed < 142.5, state.mean_speed


def _lambda_plant(model, factor):
    lam = float(model.values["structure.material_damping"])
    return model.replace([f"structure.material_damping={lam * factor!r}"])


def test_a_third_kind_threshold_above_the_models_is_probed_and_the_target_reached():
    """Section 6 at c = 100, the model's threshold 151.9 rad/s; a plant with 20 % less
    material damping has its own at ~163: 160 rad/s is reachable there, and the supervisor,
    probing instead of refusing on the model's word, reaches it."""
    model = load_scenario("third_kind_c100")
    plant = _lambda_plant(model, 0.8)
    threshold = predict_zones(plant).zones[-1].low
    assert threshold > 161.0
    run = run_supervised(model, 160.0, 30.0, plant=plant)
    assert run.outcome == "reached", (run.outcome, run.reason)
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    assert state.free and abs(state.mean_speed - 160.0) <= 1.6, state.mean_speed


def test_a_third_kind_threshold_just_under_the_target_shows_in_the_whirls_slow_growth():
    """The plant's threshold at 159.5 rad/s (material damping -14 %), 0.3 % under the target:
    the whirl grows at a few hundredths per second at 160, which no capture shows within the
    run and the detector's 1 s window does not see; the fit over ``probe_watch`` does, and
    the rotor is held a margin under the target, free."""
    model = load_scenario("third_kind_c100")
    plant = _lambda_plant(model, 0.86)
    threshold = predict_zones(plant).zones[-1].low
    assert 159.0 < threshold < 160.0
    run = run_supervised(model, 160.0, 40.0, plant=plant)
    assert run.outcome == "refused", (run.outcome, run.reason)
    assert any("whirl growing at" in r and "while holding 160.0 rad/s" in r for _, _, _, r in run.plan), run.plan
    assert run.reason.startswith("target 160.0 rad/s is above the third-kind threshold measured at 160.0 rad/s "
                                 "(model 151.9): holding 155.2 rad/s"), run.reason
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    assert state.free and abs(state.mean_speed - 155.2) < 1.6, state.mean_speed


def test_a_third_kind_threshold_under_a_target_the_model_holds_free_shows_in_the_whirl_too():
    """The lower side: the model's threshold 151.9 rad/s, the plant's at 139.7 (material
    damping +35 %), the target 140 -- free by the model, 8 % under its threshold (within
    ``probe_span``), so its whirl is watched; it grows, and the rotor goes a margin under the
    target instead of staying on the plant's threshold."""
    model = load_scenario("third_kind_c100")
    plant = _lambda_plant(model, 1.35)
    threshold = predict_zones(plant).zones[-1].low
    assert 139.0 < threshold < 140.0
    run = run_supervised(model, 140.0, 40.0, plant=plant)
    assert run.outcome == "refused", (run.outcome, run.reason)
    assert run.reason.startswith("target 140.0 rad/s is above the third-kind threshold measured at "), run.reason
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    assert state.free and threshold * 0.95 < state.mean_speed < threshold, state.mean_speed


def test_a_third_kind_threshold_between_the_models_and_the_target_is_measured_and_held_under():
    """The plant's threshold at 154.3 rad/s (material damping -5 %), between the model's
    151.9 and the target 160: the probe's capture measures it and the rotor is held a
    safety margin under what was measured -- below the plant's threshold, free, and above
    the model's 147.3 hold (3 % under 151.9)."""
    model = load_scenario("third_kind_c100")
    plant = _lambda_plant(model, 0.95)
    threshold = predict_zones(plant).zones[-1].low
    assert 153.0 < threshold < 156.0
    run = run_supervised(model, 160.0, 30.0, plant=plant)
    assert run.outcome == "refused", (run.outcome, run.reason)
    assert run.reason.startswith("target 160.0 rad/s is above the third-kind threshold measured at "), run.reason
    assert "(model 151.9)" in run.reason
    state = plant_state(plant, run.time, run.speed, run.whirl, run.command)
    assert state.free and 147.5 < state.mean_speed < threshold, state.mean_speed


def test_a_target_the_speed_never_approaches_fails_within_give_up_after():
    """A rotor that does not follow (a drive fault, a saturated supply): 40 rad/s, free,
    whatever is commanded, for a 60 rad/s target with no zone in the way.  Never left
    pending: give_up_after s without progress, the target has failed, and the supervisor
    holds the nearest free speed -- where the rotor runs free now."""
    sup = Supervisor(load_scenario("second_kind"), SupervisorSettings(give_up_after=20.0))
    sup.set_target(60.0)
    t, applied = 0.0, 0.0
    while sup.status.outcome == "pending" and t < 60.0:
        cmd = sup.tick(t, _status(t, speed=40.0, command=applied), applied)
        applied = cmd.final if cmd is not None else applied
        t += 0.02
    st = sup.status
    assert st.outcome == "failed" and 20.0 <= t <= 20.1 and st.goal == 40.0, (t, st)
    assert st.reason == ("no progress to 60.0 rad/s in 20 s of hold (at 40.0 rad/s) after 0 boosts: holding 40.0 "
                         "rad/s, the nearest free speed")
    for _ in range(100):  # and it stays concluded, holding there
        sup.tick(t, _status(t, speed=40.0, command=applied), applied)
        t += 0.02
    assert st.outcome == "failed" and st.reason.startswith("no progress") and st.mode == "hold"


def test_a_dip_that_leaves_the_rotor_free_below_the_zone_but_not_clear_of_it_ends():
    """The dip that lasted 280 s: the rotor captured in the zone, the dip's command holds it
    free at 89.0 rad/s, under the zone's 89.6 but not clear of it, its whirl not decaying.
    give_up_after s on, the supervisor boosts from there."""
    sup = Supervisor(load_scenario("second_kind"))
    sup.set_target(130.0)
    sup.tick(0.0, _status(0.0, "captured", 100.0, "second", "parametric", whirl=0.01, command=60.0), 60.0)
    assert sup.status.mode == "dip"
    t, applied = 0.02, sup.status.command
    while sup.status.mode == "dip" and t < 60.0:
        status = dataclasses.replace(_status(t, speed=89.0, whirl=0.01, command=applied), whirl_growth=0.01)
        sup.tick(t, status, applied)
        t += 0.02
    assert sup.status.mode == "boost" and 20.0 <= t <= 20.2, (t, sup.status)
    assert any("the dip levels off at 89.0 rad/s, free below parametric" in r for _, _, _, r in sup.history)


def test_a_failed_boost_is_retried_with_a_changed_plan():
    """Give the supervisor a wrong plan (a 'window' of 55-62 V, whose boost cannot carry the
    rotor past the zone): the detector's capture makes it dip and try the next plan."""
    sc = load_scenario("second_kind", ["structure.external_damping=80"])
    run = run_supervised(sc, 130.0, 40.0, supervisor=SupervisorSettings(max_attempts=4),
                         plan_windows={"parametric": [EscapeWindow(55.0, 62.0), EscapeWindow(95.0, 97.0)]})
    modes = [m for _, m, _, _ in run.plan]
    assert modes.count("boost") >= 2 and "dip" in modes
    assert run.outcome == "reached" and run.final_mean_speed == pytest.approx(130.0, abs=1.3)
    again = [d for d in run.detections if d.state == "captured"]
    assert again, "the first (wrong) boost was captured, and the detector said so"


def test_open_loop_ramping_never_reaches_130_in_section_5():
    run = run_open_loop(load_scenario("second_kind"), [0.0, 0.0, 30.0, 65.0], 40.0)
    assert run.outcome == "" and run.final_mean_speed == pytest.approx(89.65, abs=0.1)


def test_detector_settings_are_validated():
    from sommer_twin.supervision.detector import DetectorSettings

    with pytest.raises(ParameterError, match="capture_ratio"):
        DetectorSettings(capture_ratio=1.5)
    with pytest.raises(ParameterError, match="dwell"):
        SupervisorSettings(dwell=float("nan"))


def test_a_speed_rippling_across_a_zone_edge_does_not_toggle_approaching():
    """The Cardan sample bag's input shaft ripples by +-100 rad/s across Zone B's edge
    before the capture: the detector fed the bag's own samples (in control periods, as its
    node is) leaves ``approaching`` only after ``confirm_time`` clear, not every 20-40 ms
    (it did 34 times in 1 s), and flags a capture only where the bag's own record shows the
    speed held (the ramp's zones A, B and the two on the way down), each within 2 s."""
    from sommer_twin.interface import topics as itf
    from sommer_twin.interface.cdr import decode_joint_states
    from sommer_twin.supervision.verdicts import held, intervals
    from sommer_twin.viz.replay import load_bag

    bag = load_bag(Path(__file__).resolve().parents[1] / "bags" / "first_kind_torsional")
    motor, rotor, whirl = (decode_joint_states(bag.topics[t.qualified][2]) for t in itf.STATE_TOPICS)
    n = min(len(motor), len(rotor), len(whirl))
    assert (motor.stamp_ns[:n] == rotor.stamp_ns[:n]).all() and (whirl.stamp_ns[:n] == rotor.stamp_ns[:n]).all()
    t = rotor.stamp_ns[:n] * 1e-9
    step = t[1] - t[0]
    sc = load_scenario("first_kind_torsional", ["drive.kind=motor"])
    det = CaptureDetector(sc, step)
    per = int(round(0.02 / step))
    for a, b in [(0, 1)] + [(1 + per * j, 1 + per * (j + 1)) for j in range((n - 1) // per)]:
        det.update(SampleBlock(t[a:b], motor.effort[a:b, 0], motor.velocity[a:b, 0], rotor.velocity[a:b],
                               whirl.position[a:b]))
    states = [(d.time, d.state) for d in det.transitions]
    captured = [tt for tt, s in states if s == "captured"]
    joint = next(j for j, (_, w) in enumerate(sc.model.spin_joint_index) if w == sc.model.reported_speed_index)
    holds = intervals(held(sc, t, rotor.velocity[:n, joint], motor.effort[:n, 1]), t)
    assert len(holds) >= 3 and len(captured) == len(holds), (holds, states)
    for flag, (start, end) in zip(captured, holds):
        assert start <= flag <= min(end, start + 2.0 + det.settings.confirm_time + det.window), (flag, start, end)
    flips = [(t0, t1) for (t0, s0), (t1, s1) in zip(states, states[1:])
             if s0 == "approaching" and s1 == "none" and t1 - t0 < det.settings.confirm_time]
    assert not flips, flips
    assert len(states) <= 20, states


def test_plan_tables_are_kept_on_disk_per_scenario_and_parameter_set(tmp_path, monkeypatch):
    """A restarted supervisor has its plan tables at once: they are cached on disk, keyed on
    the scenario's values and the code they come from; another parameter set is scanned anew."""
    from sommer_twin.supervision import planning

    monkeypatch.setenv("SOMMER_TWIN_CACHE", str(tmp_path))
    planning._cached_windows.cache_clear()
    sc = load_scenario("second_kind", ["simulation.duration=20"])
    first = planning.cached_escape_windows(sc, 127.5, 1e300, 60.0, 100.0, points=6)
    assert first and list((tmp_path / "plans").glob("*.json"))
    planning._cached_windows.cache_clear()

    def no_scan(*args, **kwargs):
        raise AssertionError("scanned again")

    monkeypatch.setattr(planning, "simulate", no_scan)
    assert planning.cached_escape_windows(sc, 127.5, 1e300, 60.0, 100.0, points=6) == first
    with pytest.raises(AssertionError, match="scanned again"):  # another parameter set is not the same table
        planning.cached_escape_windows(sc.replace(["structure.external_damping=80"]), 127.5, 1e300, 60.0, 100.0,
                                       points=6)
    planning._cached_windows.cache_clear()


def test_a_supervisor_given_only_parameters_plans(tmp_path, monkeypatch):
    """``supervisor --ros-args --params-file config/second_kind.yaml`` builds its scenario from
    the parameters alone (source "parameters"): its plan tables come from those values, not
    from a scenario file of that name (it exited 2, "unknown scenario 'parameters'")."""
    from sommer_twin.simulation.scenario import build_scenario
    from sommer_twin.supervision import planning

    monkeypatch.setenv("SOMMER_TWIN_CACHE", str(tmp_path))
    planning._cached_windows.cache_clear()
    values = dict(load_scenario("second_kind").values)
    sup = Supervisor(build_scenario(values, "parameters")).prepare()
    windows, _ = sup.planner.windows_past(sup.zones.zones[0])
    assert windows and windows[-1].open and 83.0 < windows[-1].low < 83.2
    planning._cached_windows.cache_clear()


def test_a_throttled_log_lets_a_few_lines_a_second_through_and_counts_the_rest():
    from sommer_twin.ros.throttle import ThrottledLog

    class Logger:
        def __init__(self):
            self.lines = []

        def warning(self, text):
            self.lines.append(("warning", text))

        def info(self, text):
            self.lines.append(("info", text))

    now = [0.0]
    log = ThrottledLog(Logger(), per_second=3, clock=lambda: now[0])
    for _ in range(1000):
        log.log("rejected targets", "warning", "rejected")
        log.log("new targets", "info", "new")
    assert log.logger.lines.count(("warning", "rejected")) == 3 and log.logger.lines.count(("info", "new")) == 3
    now[0] = 1.5
    log.log("rejected targets", "warning", "rejected")
    assert ("warning", "... and 997 more rejected targets in the last 1.5 s") in log.logger.lines
    assert log.suppressed == {"rejected targets": 997, "new targets": 997}
    log.flush()
    assert log.logger.lines[-1] == ("warning", "... and 997 more new targets in the last 1.5 s")
    # a burst that stops ends with its count at the next tick once its second is over
    for _ in range(10):
        log.log("rejected targets", "warning", "rejected")
    shown = len(log.logger.lines)
    now[0] = 2.0
    log.tick()
    assert len(log.logger.lines) == shown, "its second is not over"
    now[0] = 2.6
    log.tick()
    assert log.logger.lines[-1] == ("warning", "... and 8 more rejected targets in the last 1.1 s")
    log.tick()
    assert log.logger.lines[-1] == ("warning", "... and 8 more rejected targets in the last 1.1 s")


def test_the_detectors_kernel_sums_as_numpy_does():
    """The detector's per-block evidence is summed in a compiled kernel: numpy's pairwise
    summation replayed bit for bit (short, 8-way, halved above 128; strided too)."""
    from sommer_twin.supervision.detector_kernels import pairwise_sum

    rng = np.random.default_rng(3)
    for n in list(range(1, 140)) + [257, 1000, 4097]:
        x = rng.standard_normal(n) * 10 ** rng.uniform(-3, 3, n)
        assert 0.0 + pairwise_sum(x, 0, n) == x.sum(), n
        y = x[::3]
        assert 0.0 + pairwise_sum(y, 0, y.size) == y.sum(), n


@pytest.mark.parametrize("name", ["second_kind", "first_kind_lateral", "first_kind_torsional"])
def test_the_detectors_evidence_kernel_computes_the_numpy_formulas(name):
    """One compiled call per control period takes a block to the detector's history row and
    window rates: checked against the same quantities written as numpy expressions, for an
    inductive motor (Jeffcott shaft), a static one (lateral rotor) and a torque source
    (torsional driveline, whose whirl is a twist: pi per crossing of its mean)."""
    sc = load_scenario(name)
    det, ref = CaptureDetector(sc, 1e-3), FreeRunningModel(sc, 1e-3)
    n_joints, n_whirl = len(sc.model.spin_joints), len(sc.model.whirl_names)
    drive, j, b = sc.drive, det.inertia, det.damping
    rng = np.random.default_rng(7)
    rows, angle, last_xy, twist_sign = [], 0.0, None, 0
    for period in range(60):
        n = 20 if period else 1  # instant 0 alone first, as the rotor sends it
        k0 = 0 if period == 0 else 1 + 20 * (period - 1)
        t = np.arange(k0, k0 + n) * 1e-3
        command = 60.0 + rng.normal(0.0, 1.0, n)
        current = 5.0 + rng.normal(0.0, 0.5, n)
        speeds = 80.0 + 0.3 * period + rng.normal(0.0, 0.2, (n, n_joints))
        whirl = rng.normal(0.0, 1e-3, (n, n_whirl)) + (1e-3 if n_whirl == 1 else 0.0)
        status = det.update(SampleBlock(t, command, current, speeds, whirl))
        # the numpy expressions of the same row
        w, dr = speeds[:, det.reported_joint], speeds[:, 0]
        if period == 0:
            ref.reset(float(w[0]), float(current[0]), float(command[0]))
            free = np.concatenate(([w[0]], ref.advance(command[1:])))
        else:
            free = ref.advance(command)
        if drive is None:
            torque, p_b = command, dr
        elif drive.inductance == 0.0:
            torque, p_b = drive.torque_constant * (command - drive.torque_constant * dr) / drive.resistance, current
        else:
            torque, p_b = drive.torque_constant * current, current
        if n_whirl >= 2:
            mags, ang = np.hypot(whirl[:, 0], whirl[:, 1]), np.arctan2(whirl[:, 1], whirl[:, 0])
            steps = np.diff(ang if last_xy is None else np.concatenate(([last_xy], ang)))
            angle += float(((steps + np.pi) % (2 * np.pi) - np.pi).sum())
            last_xy = float(ang[-1])
        else:
            mags = np.abs(whirl[:, 0])
            signs = np.sign(whirl[:, 0] - whirl[:, 0].mean())
            signs = signs[signs != 0] if not twist_sign else np.concatenate(([twist_sign], signs[signs != 0]))
            angle += math.pi * np.count_nonzero(np.diff(signs))
            twist_sign = int(signs[-1]) if signs.size else twist_sign
        row = [t[-1], w.mean(), free.mean(), math.log(max(mags.max(), 1e-300)), angle, dr.mean(),
               (command * p_b).mean(), (torque * dr).mean(), torque.mean()]
        rows.append(row)
        assert det.history[-1] == pytest.approx(row, rel=1e-12, abs=1e-12)
        h = np.array([r for r in rows if r[0] >= row[0] - det.window - 1e-9])
        assert det.history.shape == h.shape
        if len(h) >= 3:
            tt = h[:, 0] - h[:, 0].mean()
            acc = float(tt @ (h[:, 1] - h[:, 1].mean())) / float(tt @ tt)
            growth = float(tt @ (h[:, 3] - h[:, 3].mean())) / float(tt @ tt)
            p_em, wm = h[:, 7].mean(), h[:, 1].mean()
            p_vib = p_em - b * (h[:, 1] ** 2).mean() - j * wm * acc
            assert status.acceleration == pytest.approx(acc, rel=1e-9, abs=1e-9)
            assert status.whirl_growth == pytest.approx(growth, rel=1e-9, abs=1e-9)
            assert status.vibration_power == pytest.approx(p_vib, rel=1e-9, abs=1e-9)
            assert status.mean_speed == wm


def test_the_detector_compiles_one_kernel_whatever_layout_its_blocks_come_in():
    """A node's blocks are read-only views of a message (one row first, then strided columns):
    each layout would be a numba specialization of its own, compiled for seconds on a cold cache
    while the supervisor waits.  The detector hands its kernel one array type."""
    from sommer_twin.supervision.detector import CaptureDetector, SampleBlock
    from sommer_twin.supervision.detector_kernels import period_evidence

    sc = load_scenario("second_kind")
    det = CaptureDetector(sc, 1e-3)
    raw = np.zeros((21, 6))
    raw[:, 0] = np.arange(21) * 1e-3
    raw[:, 1] = 60.0
    raw.setflags(write=False)
    for rows in (raw[:1], raw[1:]):  # one row, then 20: strided, read-only columns of one array
        det.update(SampleBlock(rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3:4], rows[:, 4:6]))
    det.update(SampleBlock(np.arange(21.0, 41.0) * 1e-3, np.full(20, 60.0), np.zeros(20), np.zeros((20, 1)),
                           np.zeros((20, 2))))
    assert len(period_evidence.signatures) == 1, period_evidence.signatures
