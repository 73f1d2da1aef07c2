"""The control verdict's two halves, apart from any supervisor: where the *plant's* own
analysis says it runs free (free_speeds), and how a target is judged on a plant record
(judge_control) -- a reached target, a target held off at its nearest free speed, and each
way of failing.  Records here are steady plant records written down directly (no run), so
every verdict is the rule applied to a known end."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from sommer_twin.analyses.zones import predict_zones
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.supervision.harness import summarize
from sommer_twin.supervision.verdicts import (FREE_SPEED_TOLERANCE, SPEED_TOLERANCE, free_speeds, judge_control,
                                              reach_tolerance)


def _zone(plant, name):
    return next(z for z in predict_zones(plant).zones if z.name == name)


def test_free_speeds_lie_outside_the_plants_own_bands():
    s5 = load_scenario("second_kind")
    band = _zone(s5, "parametric")
    assert free_speeds(s5, 130.0).reachable and free_speeds(s5, 130.0).nearest == 130.0
    inside = free_speeds(s5, 100.0)  # nearer the band's low edge than its high one
    assert not inside.reachable and "inside parametric" in inside.why
    assert (inside.below, inside.above, inside.nearest) == (band.low, band.high, band.low)
    # the plant's k_zeta 190 kN/m widens its band past the model's: 135 is free for the model only
    stiff = s5.replace(["structure.stiffness_zeta=190000"])
    top = _zone(stiff, "parametric").high
    assert band.high < 135.0 < top
    assert free_speeds(s5, 135.0).reachable and not free_speeds(stiff, 135.0).reachable
    assert free_speeds(stiff, 135.0).nearest == top  # above the band: 2.6 rad/s off, not 45 below it
    for a, b in free_speeds(stiff, 135.0).intervals:
        assert not any(z.low < 0.5 * (a + b) < z.high for z in predict_zones(stiff).zones)


def test_above_a_permanent_threshold_the_nearest_free_speed_is_the_threshold():
    s6 = load_scenario("third_kind")
    threshold = _zone(s6, "permanent").low
    fs = free_speeds(s6, 140.0)
    assert not fs.reachable and fs.nearest == threshold and math.isnan(fs.above)
    assert fs.intervals[-1][1] == threshold and fs.ceiling == threshold  # nothing free above it
    assert fs.intervals[-1][0] == _zone(s6, "parametric").high          # the gap between the zones


def test_the_rated_speed_and_the_supply_limit_bound_the_free_speeds():
    s3 = load_scenario("first_kind_lateral")
    zones = predict_zones(s3)
    fs = free_speeds(s3, 1.2 * s3.rated_speed)
    assert not fs.reachable and fs.nearest <= s3.rated_speed and abs(zones.hold_command(fs.nearest)) <= 60.0 + 1e-9
    # a 40 V supply: 1FW's coast-up jump (44.83 V by the energy balance) cannot be given, so nothing
    # past 1FW is reachable, and below it the highest free speed is the one 40 V holds
    weak = s3.replace(["machine.supply_voltage=40"])
    one_fw = _zone(weak, "1FW")
    assert one_fw.escape_command > 40.0
    fs = free_speeds(weak, 80.0)
    assert not fs.reachable and "coast-up jump" in fs.why and fs.nearest < one_fw.low
    assert predict_zones(weak).hold_command(fs.nearest) == pytest.approx(40.0, abs=1e-3)
    assert free_speeds(s3, 80.0).reachable
    assert free_speeds(load_scenario("first_kind_torsional"), 230.0).analysed is False  # the Cardan bands


def _steady(plant, speed, command=None, duration=10.0, whirl=1e-5):
    """A plant record ending steady at ``speed`` rad/s under ``command`` (default: its free hold)."""
    t = np.linspace(0.0, duration, 2001)
    u = (predict_zones(plant).hold_command(speed) if speed > 0 else 0.0) if command is None else command
    return t, np.full(t.size, float(speed)), np.full(t.size, whirl), np.full(t.size, float(u))


@pytest.mark.parametrize("speed, outcome, passed, category", [
    (130.0, "reached", True, "reached"),
    (130.0, "unfinished", True, "reached"),             # the plant is there: the word is not the verdict
    (130.0, "refused", False, "refused a reachable target"),
    (127.0, "reached", False, "false reached"),          # 130 claimed, the plant free 3 rad/s off
    (80.0, "failed", False, "failed a reachable target"),
])
def test_a_reachable_target_passes_only_when_the_plant_is_there(speed, outcome, passed, category):
    s5 = load_scenario("second_kind")
    v = judge_control(s5, 130.0, *_steady(s5, speed), outcome)
    assert v.reachable and (v.passed, v.category) == (passed, category), v.measured


@pytest.mark.parametrize("speed, outcome, passed, category", [
    (0.0, "refused", False, "held away from its nearest free speed"),    # refused and did nothing
    (87.0, "refused", False, "held away from its nearest free speed"),   # parked below the zone
    (129.7, "refused", True, "held at its nearest free speed"),           # the gap under the threshold
    (129.7, "failed", True, "held at its nearest free speed"),
    (129.7, "reached", False, "false reached"),
    (129.7, "unfinished", False, "not refused"),
])
def test_an_unreachable_target_passes_only_held_free_at_its_nearest_free_speed(speed, outcome, passed, category):
    s6 = load_scenario("third_kind")
    v = judge_control(s6, 140.0, *_steady(s6, speed), outcome)
    assert not v.reachable and (v.passed, v.category) == (passed, category), v.measured
    if outcome in ("refused", "failed"):  # within the nearest free speed's distance plus the tolerance
        limit = abs(v.free.nearest - 140.0) + FREE_SPEED_TOLERANCE * 140.0
        assert (abs(speed - 140.0) <= limit) == passed


def test_a_rotor_left_captured_fails_whatever_the_supervisor_says():
    s5 = load_scenario("second_kind")
    low = _zone(s5, "parametric").low
    # 60 V would drive a free rotor to ~118 rad/s; it sits at the band's edge: captured
    t, w, a, u = _steady(s5, low - 0.05, command=60.0, whirl=0.017)
    for outcome in ("refused", "failed", "reached"):
        v = judge_control(s5, 100.0, t, w, a, u, outcome)
        assert v.state.captured and (v.passed, v.category) == (False, "left captured")


def test_a_rotor_held_on_a_stability_bound_is_captured_though_the_capture_rule_misses_it():
    """A plant's rotor sitting on its parametric bound with a steady 5 mm whirl, its drive
    giving 0.93 of its vibration-free speed (the ratio the capture rule misses): in the band,
    not free -- neither at its nearest free speed nor a target reached."""
    s5 = load_scenario("second_kind")
    low = _zone(s5, "parametric").low
    command = (low - 2e-5) / 0.934 * predict_zones(s5).hold_command(100.0) / 100.0
    t, w, a, u = _steady(s5, low - 2e-5, command=command, whirl=5.3e-3)
    v = judge_control(s5, 100.0, t, w, a, u, "failed")
    assert not v.state.captured and v.state.zone == "parametric"
    assert (v.passed, v.category) == (False, "left captured")
    off = judge_control(s5, 100.0, *_steady(s5, 0.97 * low), "failed")  # 3 % under the bound: free, held there
    assert off.state.free and off.passed
    # just under a threshold, running free (its drive gives it its vibration-free speed): not in the band
    s6 = load_scenario("third_kind_c100")
    threshold = _zone(s6, "permanent").low
    near = judge_control(s6, threshold - 0.3, *_steady(s6, threshold - 0.3), "reached")
    assert near.state.free and (near.passed, near.category) == (True, "reached")
    over = judge_control(s6, threshold + 0.3, *_steady(s6, threshold + 0.3), "reached")  # over it: in the band
    assert over.state.zone == "permanent" and over.category == "left captured"


def test_the_judges_tolerance_is_the_evaluations_not_the_supervisors():
    """A supervisor that counts 10 % off as reached: the summary of the run is the plant's
    (1 % of the target), the verdict a false ``reached``."""
    s5 = load_scenario("second_kind")
    t, w, a, u = _steady(s5, 0.92 * 150.0)  # free, above the zone, 8 % short
    lax = SimpleNamespace(settings=SimpleNamespace(speed_tolerance=0.2),
                          status=SimpleNamespace(outcome="reached", reason="within my 20 %", attempt=1), history=[])
    run = summarize(s5, s5, 150.0, 0.0, lax, SimpleNamespace(transitions=[]), t, w, a, u, 0.0)
    assert reach_tolerance(150.0) == SPEED_TOLERANCE * 150.0 < 0.2 * 150.0
    assert not run.at_target and run.time_to_target is None
    assert run.verdict["category"] == "false reached" and not run.verdict["passed"]
    near = summarize(s5, s5, 150.0, 0.0, lax, SimpleNamespace(transitions=[]), *_steady(s5, 150.5), 0.0)
    assert near.at_target and near.verdict["passed"]


def test_supervise_exits_by_the_plants_record(monkeypatch, capsys):
    """``sommer-twin supervise`` exits by the plant's verdict, not by the supervisor's word:
    Section 6's 140 rad/s (above the threshold) refused and held just under the threshold
    exits 0; refused with the rotor left at rest, 1.  (The five-node graph's run is replaced
    here by the ROS-free loop's, which the graph's summary is.)"""
    from sommer_twin.cli import main
    from sommer_twin.supervision import harness
    from sommer_twin.supervision.supervisor import Supervisor
    from sommer_twin.tools import supervise as tool

    def ros_free(scenario, overrides=None, target=None, duration=40.0, target_time=0.0, voltage=None, sensors=None,
                 plant_overrides=None, **_):
        model = load_scenario(scenario, overrides)
        plant = model.replace(list(plant_overrides)) if plant_overrides else model
        run = harness.run_supervised(model, target, duration, target_time=target_time, initial_command=voltage,
                                     plant=plant, sensors=sensors)
        return dict(run.to_dict(), simulated_s=duration)

    class _Refuses(Supervisor):
        def tick(self, now, detector, applied):
            self.status.outcome, self.status.reason = "refused", "refused without looking"
            return None

    monkeypatch.setattr(tool, "supervise", ros_free)
    argv = ["supervise", "--scenario", "third_kind", "--target", "140", "--duration", "30"]
    assert main(argv) == 0
    assert "HELD AT ITS NEAREST FREE SPEED" in capsys.readouterr().out
    monkeypatch.setattr(harness, "Supervisor", _Refuses)
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert "REFUSED" in out and "HELD AWAY FROM ITS NEAREST FREE SPEED" in out
