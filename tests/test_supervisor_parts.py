"""The supervisor's parts, each on its own (no plant): its settings, what it measures of the
plant (PlantKnowledge), the route planner, the speed tracker and the mode machine."""
import ast
import dataclasses
import inspect
import math

import pytest

from sommer_twin.physics import ParameterError
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.supervision import supervisor_settings as settings_module
from sommer_twin.supervision.detector import CaptureStatus
from sommer_twin.supervision.knowledge import PlantKnowledge
from sommer_twin.supervision.modes import CONTROL, FAIL, GIVE_UP, REPLAN, TRACK, ModeMachine
from sommer_twin.supervision.route import Route
from sommer_twin.supervision.supervisor import Supervisor
from sommer_twin.supervision.supervisor_settings import SupervisorSettings
from sommer_twin.supervision.tracker import SpeedTracker

S5 = load_scenario("second_kind")
S6 = load_scenario("third_kind_c100")


def _status(t, state="none", speed=0.0, kind="", zone="", whirl=0.0, acc=0.0, command=0.0, since=0.0, growth=0.0,
            closing=math.nan):
    return CaptureStatus(t, state, kind, zone, speed=speed, mean_speed=speed, free_speed=speed, acceleration=acc,
                         whirl=whirl, whirl_growth=growth, closing=closing, command=command, since=since)


# -- the settings -------------------------------------------------------------------------------------
def test_every_setting_says_its_unit_and_its_reason():
    """Each field of SupervisorSettings has a doc comment of its own, and those that are
    thresholds are validated: a threshold written inline in the supervisor's parts would
    have none."""
    source = inspect.getsource(settings_module.SupervisorSettings)
    lines = source.splitlines()
    fields = [f.name for f in dataclasses.fields(SupervisorSettings)]
    for name in fields:
        at = next(i for i, line in enumerate(lines) if line.strip().startswith(f"{name}:"))
        comment = []
        for line in reversed(lines[:at]):
            if not line.strip().startswith("#:"):
                break
            comment.append(line)
        text = " ".join(comment)
        assert len(text) > 40, (name, text)  # a unit and a reason, not a word
    checked = set(settings_module._FRACTIONS) | set(settings_module._POSITIVE) | {"command_range", "gain_limits",
                                                                                   "max_attempts"}
    assert set(fields) == checked, set(fields) ^ checked


def test_no_part_of_the_supervisor_writes_a_number_it_decides_by_inline():
    """The parts' decisions read their thresholds from the settings: no float literal in
    the mode machine, and none but numerics (finite differences, guards) in the others."""
    from sommer_twin.supervision import knowledge, modes, route

    for module in (modes, knowledge, route):
        tree = ast.parse(inspect.getsource(module))
        floats = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, float)
                  and n.value not in (0.0, 0.5, 1.0)]
        assert not floats, (module.__name__, floats)


def test_timers_in_drive_time_constants_have_a_floor_in_seconds():
    """Section 3's drive closes a gap in 9.6 s, Section 5's in 0.4 s: the time without progress
    before a mode gives up is ten of them, at least 20 s; an attempt's three, at least 1 s."""
    s = SupervisorSettings()
    assert s.give_up_span(9.56) == pytest.approx(95.6) and s.give_up_span(0.398) == 20.0
    assert s.drive_time(s.attempt_time, 9.56) == pytest.approx(28.68) and s.drive_time(s.attempt_time, 0.2) == 1.0


@pytest.mark.parametrize("bad", [{"give_up_after": 0.0}, {"give_up_after": math.inf}, {"give_up_time": -1.0},
                                 {"progress_step": 1.5},
                                 {"gain_limits": (1.1, 1.3)}, {"command_range": (0.5, 0.9)},
                                 {"learn_margin": 0.0}, {"max_attempts": 0}])
def test_settings_are_validated(bad):
    with pytest.raises(ParameterError, match=next(iter(bad))):
        SupervisorSettings(**bad)


# -- what the run measures of the plant -----------------------------------------------------------
def test_a_capture_above_the_parametric_band_is_the_plants_threshold_not_the_bands_top():
    """Section 6 at c = 100: held at 136.1 rad/s, between the parametric band (90.0-125.7)
    and the model's threshold (151.9), the rotor sits at the plant's threshold -- nothing is
    held at a parametric band's top -- and the threshold is measured there, with the model's
    value beside it; the parametric band is left as it was."""
    k = PlantKnowledge(Supervisor(S6).zones, SupervisorSettings())
    assert k.zone_for(136.1).name == "permanent" and k.zone_for(110.0).name == "parametric"
    learned = k.learn(_status(8.3, "captured", 136.1, "second", "parametric", acc=-20.0), "hold", 139.8, 140.0,
                      0.4, 8.3)
    (m,) = learned
    assert (m.zone, m.edge, m.seen) == ("permanent", "low", 136.1)
    assert m.describe() == "third-kind threshold measured at 136.1 rad/s (model 151.9)"
    assert k.bands["permanent"][0] == 136.1 and k.bands["parametric"] == pytest.approx([90.01, 125.69], abs=0.01)
    assert [z.low for z in k.effective_zones()][-1] == 136.1
    # the same capture again moves nothing; a band only widens
    assert k.learn(_status(8.4, "captured", 137.0, acc=-20.0), "hold", 139.0, 140.0, 0.4, 8.4) == []
    assert k.bands["permanent"][0] == 136.1


def test_a_probe_of_the_third_kind_threshold_measures_it_above_the_models_too():
    """Sent to 160 rad/s above the model's threshold (151.9) nothing has measured, the
    rotor is captured at 156.2: the plant's threshold is there -- the one measurement that
    raises an edge -- and once measured a target above it is refused on the measurement, not
    probed again; a target past ``probe_span`` above the model's is refused on the model's word."""
    sup = Supervisor(S6)
    k, planner = sup.knowledge, sup.planner
    zone = k.effective_zones()[-1]
    assert planner.probes(160.0, zone) and not planner.probes(151.9 * 1.11, zone)
    route, why = planner.choose(160.0, 0.0)
    assert why == "" and route.goal == 160.0 and route.probe is not None and route.probe.name == "permanent"
    route_probe = route
    # a capture outside a probe teaches nothing above the model's threshold (bands only widen)
    assert k.learn(_status(12.0, "captured", 156.2, "third", "permanent", acc=-5.0), "hold", 160.0, 160.0,
                   0.4, 12.0) == []
    (m,) = k.learn(_status(12.0, "captured", 156.2, "third", "permanent", acc=-5.0), "hold", 160.0, 160.0,
                   0.4, 12.0, probe=True)
    assert m.describe() == "third-kind threshold measured at 156.2 rad/s (model 151.9)"
    assert k.bands["permanent"][0] == 156.2 and k.effective_zones()[-1].low == 156.2
    zone = k.effective_zones()[-1]
    assert not planner.probes(160.0, zone)
    # a measured threshold is not moved again by a growing whirl at the probe's goal
    assert k.learn_growth(zone, 160.0, 0.01, 15.0, 20.0) == []
    fresh = PlantKnowledge(Supervisor(S6).zones, SupervisorSettings())
    (g,) = fresh.learn_growth(fresh.effective_zones()[-1], 160.0, 0.013, 15.0, 20.0)
    assert g.describe() == "third-kind threshold measured at 160.0 rad/s (model 151.9)"
    assert g.note == "whirl growing at 0.013/s over 15 s while holding 160.0 rad/s"
    # probing, past the parametric zone, the supervisor's fallback is under the threshold
    sup.set_target(160.0)
    sup.route, sup.status.mode = route_probe, "hold"
    assert sup._safe_command() == pytest.approx(sup.tracker.feedforward(156.2 * 0.97))
    route, why = planner.choose(160.0, 156.0)
    assert route.probe is None and route.goal == pytest.approx(156.2 * 0.97, abs=0.05)
    assert why.startswith("target 160.0 rad/s is above the third-kind threshold measured at 156.2 rad/s (model "
                          "151.9): holding 151.5 rad/s"), why


def test_a_probes_capture_is_never_read_under_a_speed_its_whirl_was_seen_decaying_at():
    """Section 6 at c = 60 the capture's whirl drags the speed down before the capture is
    confirmed (threshold 133.2, read at 131.3): the threshold lies between the highest speed
    the probe saw the rotor free at, its whirl decaying, and where it grew -- a reading under
    that speed is taken there.  The supervisor keeps that speed only free, tracking, clearly
    decaying (``probe_decay``) and clear of every zone below the threshold."""
    def capture(speed, mean):
        return dataclasses.replace(_status(12.0, "captured", speed, "third", "permanent", acc=-5.0), mean_speed=mean)

    k = PlantKnowledge(Supervisor(S6).zones, SupervisorSettings())  # model threshold 151.9
    (m,) = k.learn(capture(150.5, 151.0), "hold", 160.0, 160.0, 0.4, 12.0, probe=True, decayed=153.0)
    assert k.bands["permanent"][0] == m.seen == 153.0
    assert m.note.startswith("captured at 150.5 rad/s while holding 160.0 rad/s, its whirl seen decaying free at "
                             "153.0 rad/s (probing the threshold)"), m.note
    k = PlantKnowledge(Supervisor(S6).zones, SupervisorSettings())
    (m,) = k.learn(capture(150.5, 151.0), "hold", 160.0, 160.0, 0.4, 12.0, probe=True, decayed=149.0)
    assert m.seen == 150.5 and "decaying" not in m.note, "a bound under the reading changes nothing"
    k = PlantKnowledge(Supervisor(S6).zones, SupervisorSettings())  # a capture far under the model's
    (m,) = k.learn(capture(147.0, 147.0), "hold", 160.0, 160.0, 0.4, 12.0, probe=True, decayed=148.0)
    assert m.seen == 148.0
    k = PlantKnowledge(Supervisor(S6).zones, SupervisorSettings())  # no probe: no bound
    (m,) = k.learn(capture(147.0, 147.0), "hold", 160.0, 160.0, 0.4, 12.0, decayed=148.0)
    assert m.seen == 147.0
    # what the supervisor keeps: the highest clearly decaying free speed past the parametric band
    sup = Supervisor(S6)
    sup.set_target(160.0)
    sup.route, _ = sup.planner.choose(160.0, 0.0)
    sup.modes.mode = "approach"
    for speed, growth, state in ((120.0, -3.0, "none"),      # inside the parametric band
                                 (153.0, -0.6, "none"),      # clear of it, decaying: kept
                                 (155.0, -0.2, "none"),      # not clearly decaying
                                 (156.0, -1.0, "captured"),  # not free
                                 (150.0, -1.0, "none")):     # lower than the one kept
        sup._probe_decay(_status(1.0, state, speed, growth=growth))
    assert sup._probe_decayed == 153.0
    sup.set_target(150.0)
    assert math.isnan(sup._probe_decayed), "a new target's probe starts afresh"


def test_a_relapse_into_another_zones_band_has_its_goal_tried_again_with_its_whirl_watched():
    """c = 60: the threshold's whirl, acted on, dragged the rotor from the goal held under it
    (128.7 rad/s, threshold 133.2) into the parametric band (89.6) -- a plant's 147.2 rad/s
    threshold, probed at 153.4, dragged it from 148.8 alike.  That shows nothing the goal's
    whirl did: once, the goal is tried again with its whirl watched for ``retry_watch`` s; a
    whirl growing there puts the threshold at the goal, one decaying ends the watch.  Dragged
    off the same goal again, or a relapse at the zone itself, puts the goal in the zone."""
    sup = Supervisor(S6)  # model threshold 151.9
    sup.set_target(160.0)
    k = sup.knowledge
    k.learn(_status(8.0, "captured", 153.4, "third", "permanent", acc=-5.0), "hold", 160.0, 160.0, 0.4, 8.0,
            probe=True)
    sup.route, _ = sup.planner.choose(148.8, 0.0)
    assert sup.route.goal == 148.8 and sup.route.probe is None
    sup.status.attempt, sup.status.mode, sup._episode_zone = 1, "hold", "permanent"
    before = list(k.measurements)
    sup._failed_attempt(10.5, _status(10.5, "captured", 89.5, "third", "permanent"), "still captured", relapse=True)
    assert k.measurements == before and sup._suspect == ("permanent", 148.8)
    # the goal tried again: watched, over retry_watch
    sup.route, _ = sup.planner.choose(148.8, 0.0)
    sup._follow(13.0, _status(13.0, "none", 148.8), 74.4, sup.route, "")
    assert sup.route.probe is not None and sup.route.probe.name == "permanent" and sup._retrying()
    assert sup._watch_span() == SupervisorSettings().retry_watch < SupervisorSettings().probe_watch
    (g,) = k.learn_growth(sup.route.probe, 148.8, 0.148, 5.0, 18.3, retried=True)
    assert k.bands["permanent"][0] == g.seen == 148.8
    assert k.learn_growth(k.effective_zones()[-1], 150.0, 0.148, 5.0, 18.4, retried=True) == [], "above it already"
    # dragged off the same goal again: in the zone
    sup._episode_zone, sup.status.mode = "permanent", "hold"
    sup.route, _ = sup.planner.choose(146.0, 0.0)
    sup._suspect = ("permanent", sup.route.goal)
    sup._failed_attempt(20.0, _status(20.0, "captured", 89.5, "third", "permanent"), "still captured", relapse=True)
    (m,) = k.measurements[len(before) + 1:]
    assert (m.zone, m.edge, m.seen) == ("permanent", "low", 146.0)
    # a relapse at the zone itself: in the zone at once, as before
    sup = Supervisor(S6)
    sup.set_target(160.0)
    sup.route, _ = sup.planner.choose(148.0, 0.0)
    sup.status.attempt, sup.status.mode, sup._episode_zone = 1, "hold", "permanent"
    sup._failed_attempt(14.0, _status(14.0, "captured", 146.0, "third", "permanent"), "still captured", relapse=True)
    (m,) = sup.knowledge.measurements
    assert (m.zone, m.edge, m.seen) == ("permanent", "low", 148.0) and sup._suspect is None


def test_a_recapture_while_holding_a_goal_shows_the_band_reaching_up_to_that_goal():
    """Section 5, a stiffer plant: held at 135 rad/s (last free at 134.1), the whirl grew
    and the rotor fell to 83.3 rad/s.  The parametric band reaches at least up to the goal it
    held; a steady capture below its low edge moves that too; a capture while tracking (not
    yet holding) counts the last free speed only."""
    k = PlantKnowledge(Supervisor(S5).zones, SupervisorSettings())
    learned = k.learn(_status(8.9, "captured", 83.3, acc=0.0), "hold", 134.1, 135.0, 0.4, 8.9)
    assert {(m.edge, m.seen) for m in learned} == {("low", 83.3), ("high", 135.0)}
    assert k.bands["parametric"] == [83.3, 135.0]
    assert "its high edge measured at 135.0 rad/s (model 126.2)" in k.describe(k.effective_zones()[0])
    k2 = PlantKnowledge(Supervisor(S5).zones, SupervisorSettings())
    k2.learn(_status(8.9, "captured", 100.0, acc=-50.0), "approach", 131.0, math.nan, 0.4, 8.9)
    assert k2.bands["parametric"][1] == 131.0 and k2.bands["parametric"][0] == pytest.approx(89.65, abs=0.01)
    # a capture in a boost (never past the zone) says nothing of its top
    k3 = PlantKnowledge(Supervisor(S5).zones, SupervisorSettings())
    assert k3.learn(_status(3.0, "captured", 91.0, acc=-1.0), "boost", 91.0, math.nan, 0.4, 3.0) == []


def test_a_relapse_puts_the_goal_it_was_sent_to_inside_the_zone():
    k = PlantKnowledge(Supervisor(S6).zones, SupervisorSettings())
    permanent = k.effective_zones()[-1]
    (m,) = k.learn_relapse(permanent, 137.0, 7.5)
    assert (m.edge, m.seen, k.bands["permanent"][0]) == ("low", 137.0, 137.0)
    assert k.learn_relapse(k.effective_zones()[-1], 140.0, 7.6) == [], "above the threshold already: nothing new"
    parametric = k.effective_zones()[0]
    (m,) = k.learn_relapse(parametric, 128.0, 7.7)
    assert (m.edge, k.bands["parametric"][1]) == ("high", 128.0)


# -- the route planner ------------------------------------------------------------------------------
def test_routes_boost_only_past_a_zone_in_the_way_and_carry_the_rotor_up_to_the_goal():
    sup = Supervisor(S5)
    planner = sup.planner
    assert planner.route(70.0, 0.0) == Route(70.0)
    r = planner.route(130.0, 0.0)
    (window,), _ = planner.windows_past(r.zone)
    assert r.zone.name == "parametric" and r.boost >= window.low * 1.05 - 1e-9
    assert r.boost >= sup.tracker.hold_command(130.0) * 1.05 and r.passage == pytest.approx(126.2 * 1.03, abs=0.01)
    # a boost that failed: the next one boost_step above it
    planner.boost_failed("parametric", r.boost)
    assert planner.route(130.0, 0.0).boost == pytest.approx(r.boost * 1.15)


def test_the_nearest_free_speed_is_taken_above_or_below_the_target_by_distance():
    """With the band measured up to 135 rad/s, 135 is refused for 139.05 just above the band
    (4 rad/s away), not 87 below it; without a boost from below the band only the speed below
    is reachable."""
    sup = Supervisor(S5)
    sup.knowledge.learn(_status(8.9, "captured", 100.0, acc=-50.0), "hold", 134.1, 135.0, 0.4, 8.9)
    route, reason = sup.planner.choose(135.0, 83.0)
    assert route.goal == pytest.approx(135.0 * 1.03) and route.boost is not None
    assert reason == ("target 135.0 rad/s lies in parametric (second kind), its high edge measured at 135.0 rad/s "
                      "(model 126.2): holding 139.1 rad/s, the nearest free speed")
    below, text = sup.planner.nearest_free(135.0, 83.0, "why", boosts=False)
    assert below.boost is None and below.goal == pytest.approx(89.65 * 0.97, abs=0.01)
    assert text == f"why: holding {below.goal:.1f} rad/s, the nearest free speed"
    # where the rotor runs free now counts too
    here, text = sup.planner.nearest_free(60.0, 40.0, "why", boosts=False, here=40.0)
    assert here.goal == 40.0 and "holding 40.0 rad/s" in text


def test_a_target_above_a_measured_threshold_is_refused_for_the_speed_just_below_it():
    sup = Supervisor(S6)
    sup.knowledge.learn(_status(8.3, "captured", 136.1, acc=-20.0), "hold", 139.8, 140.0, 0.4, 8.3)
    route, reason = sup.planner.choose(140.0, 136.1)
    assert route.goal == pytest.approx(136.1 * 0.97) and route.boost is None
    assert reason.startswith("target 140.0 rad/s is above the third-kind threshold measured at 136.1 rad/s "
                             "(model 151.9): holding 132.0 rad/s")


# -- the speed tracker ------------------------------------------------------------------------------
def test_the_tracker_follows_its_ramp_with_the_models_hold_command_as_feedforward():
    sup = Supervisor(S5)
    tr = SpeedTracker(S5, sup.zones, SupervisorSettings(), sup.tau)
    ref = tr.start(0.0, 100.0, 130.0, 50.0, bumpless=False)
    assert ref.ramp == 1.0 and ref.at(0.0) == (100.0, 30.0) and ref.at(2.0) == (130.0, 0.0)
    # on its reference, with the model's gain, the command is the feedforward plus the ramp's torque
    u = tr.step(0.5, 115.0, 50.0, 0.02)
    assert u == pytest.approx(tr.feedforward(115.0) + tr.slope(115.0) * tr.tau * 30.0, rel=1e-9)
    # at the goal, steady: exactly the hold command, and nothing sent when it is applied already
    tr.start(0.0, 130.0, 130.0, 65.0, bumpless=False)
    assert tr.step(5.0, 130.0, 0.0, 0.02) == pytest.approx(65.0)
    assert tr.step(5.02, 130.0, 65.0, 0.02) is None
    # far above its reference the command saturates at half the feedforward, the integral held
    u = tr.step(5.04, 250.0, 65.0, 0.02)
    assert u == pytest.approx(0.5 * 65.0, rel=1e-9) and tr.reference.integral == 0.0
    # bumpless from a boost that levelled off below the goal: the integral takes its excess
    ref = tr.start(0.0, 120.0, 130.0, 70.0, bumpless=True)
    assert ref.integral == pytest.approx(70.0 - tr.feedforward(120.0))


def test_the_tracker_learns_the_drives_gain_within_one_pair_of_limits():
    sup = Supervisor(S5)
    tr = SpeedTracker(S5, sup.zones, SupervisorSettings(), sup.tau)
    tr.learn_gain(130.0 * 1.1, 65.0)  # 10 % faster than the model for 65 V: k_m 10 % high
    assert tr.measured_gain == pytest.approx(1.1, rel=1e-6) and tr.planning_gain() == tr.measured_gain
    tr.learn_gain(130.0 * 2.0, 65.0)
    assert tr.measured_gain == 1.3
    tr.estimate_gain(_status(1.0, "none", 130.0, command=65.0), dwelled=False)
    assert tr.gain == 1.3, "the learned gain is taken first"
    fresh = SpeedTracker(S5, sup.zones, SupervisorSettings(), sup.tau)
    det = dataclasses.replace(_status(1.0, "escaped", 100.0, command=87.3), speed_ratio=0.57, free_speed=174.6)
    fresh.estimate_gain(det, dwelled=True)  # a free run after the dwell, far off: the same limits
    assert fresh.gain == 0.7


# -- the mode machine -------------------------------------------------------------------------------
def _machine(**settings):
    return ModeMachine(SupervisorSettings(**settings), 0.4)


def test_a_dip_ends_when_the_rotor_is_clear_below_the_zone_and_its_whirl_has_faded():
    zone = Supervisor(S5).zones.zones[0]
    m = _machine()
    m.enter_dip(0.0, zone, 0.017)
    route = Route(130.0, zone, 87.3, 130.0)
    assert m.advance(0.1, _status(0.1, "captured", 89.6, whirl=0.017), route, 40.0, 0.02, "pending") is None
    assert m.advance(0.5, _status(0.5, "none", 84.0, whirl=0.01), route, 40.0, 0.02, "pending") is None
    assert m.advance(0.7, _status(0.7, "none", 80.0, whirl=1e-4), route, 40.0, 0.02, "pending").action == REPLAN


def test_a_dip_that_makes_no_progress_ends_within_give_up_after():
    """The dip that lasted 280 s: the rotor free at 89.0 rad/s, below the zone (89.6) but
    not clear of it, its whirl neither fading nor stopping to grow.  give_up_after s on,
    the dip plans afresh from there; captured all along, it gives up."""
    zone = Supervisor(S5).zones.zones[0]
    route = Route(130.0, zone, 87.3, 130.0)
    for state, expected in (("none", REPLAN), ("captured", GIVE_UP)):
        m = _machine(give_up_after=20.0)
        m.enter_dip(0.0, zone, 0.017)
        t, decision = 0.0, None
        while decision is None and t < 100.0:
            t += 0.02
            decision = m.advance(t, _status(t, state, 89.0, "second", "parametric", whirl=0.017, growth=0.01,
                                            since=0.0), route, 44.5, 0.02, "pending")
        assert decision.action == expected and 20.0 <= t <= 20.1, (state, t, decision)
        assert "89.0 rad/s" in decision.reason


def test_tracking_without_progress_gives_up_but_a_converging_speed_does_not():
    route = Route(60.0)
    m = _machine(give_up_after=20.0)
    m.enter("approach", 0.0)
    t, decision, speed = 0.0, None, 40.0
    while t < 60.0:
        t += 0.02
        speed = 60.0 - 20.0 * math.exp(-t / 15.0)  # slow, but converging
        decision = m.advance(t, _status(t, "none", speed), route, 30.0, 0.02, "pending")
        assert decision.action == CONTROL, (t, decision)
    m.enter("approach", 0.0)
    t, decision = 0.0, CONTROL
    while t < 60.0 and decision == CONTROL:
        t += 0.02
        decision = m.advance(t, _status(t, "none", 40.0), route, 30.0, 0.02, "pending").action
    decision = m.advance(t, _status(t, "none", 40.0), route, 30.0, 0.02, "pending")
    assert decision.action == GIVE_UP and 20.0 <= t <= 20.1 and "no progress to 60.0 rad/s" in decision.reason
    # a concluded target's hold is left to the tracker: it does not give up again
    m.enter("hold", 0.0)
    assert all(m.advance(t, _status(t, "none", 40.0), route, 30.0, 0.02, "refused").action == CONTROL
               for t in (0.02 * i for i in range(1, 2000)))


def test_a_capture_is_acted_on_once_and_a_relapse_only_on_the_drives_time_scale():
    m = _machine()
    m.enter("descend", 9.6)
    route = Route(137.6)
    lingering = _status(9.7, "captured", 135.7, "third", "permanent", acc=-40.0, since=9.58, closing=-1.0)
    m.act_on(dataclasses.replace(lingering, time=9.58, speed=144.7))
    assert m.advance(9.7, lingering, route, 70.0, 0.02, "refused").action == CONTROL, "acted on already"
    t, decision = 9.7, None
    while decision is None or decision.action == CONTROL:
        t += 0.02
        decision = m.advance(t, dataclasses.replace(lingering, time=t), route, 70.0, 0.02, "refused")
    assert decision.action == FAIL and decision.relapse and t - 9.7 == pytest.approx(1.2, abs=0.03)
    m.enter("hold", 20.0)
    fresh = _status(20.1, "captured", 120.0, "second", "parametric", since=20.06)
    decision = m.advance(20.1, fresh, route, 70.0, 0.02, "refused")
    assert decision.action == FAIL and not decision.relapse, "a new capture fails the hold at once"


def test_a_third_kind_capture_that_goes_on_at_the_goal_held_under_it_is_a_relapse_once_its_whirl_grows():
    """Backed off to 153.2 rad/s under a threshold a probe's capture measured at 158.0, the
    rotor stays captured, its speed swinging about the goal (the plant's threshold is 151.4):
    with its whirl not decaying for ``relapse_time`` drive time constants the goal is in the
    zone too; a whirl decaying under the goal (the detector lingering on the capture) is none."""
    m = _machine()
    m.enter("hold", 10.0)
    route = Route(153.2)
    det = _status(10.0, "captured", 152.5, "third", "permanent", acc=0.0, since=9.0, growth=0.1)
    m.act_on(det)
    for growth, expect in ((-0.2, None), (0.1, 4.0)):
        m.enter("hold", 10.0)
        t, decision = 10.0, CONTROL
        speeds = (149.0, 152.5, 156.0)  # swinging about the goal: below it by more than its tolerance, too
        i = 0
        while decision == CONTROL and t < 30.0:
            t += 0.02
            i += 1
            d = m.advance(t, dataclasses.replace(det, time=t, speed=speeds[i % 3], whirl_growth=growth), route,
                          76.6, 0.02, "refused")
            decision = d.action if d.action != CONTROL or not d.relapse else d
        if expect is None:
            assert decision == CONTROL, "a decaying whirl under the goal is no relapse"
        else:
            assert d.action == FAIL and d.relapse and t - 10.0 == pytest.approx(expect, abs=0.06), (t, d)
            assert "still captured" in d.reason and "holding 153.2 rad/s" in d.reason


def test_a_boost_is_cut_once_past_a_passage_only_zone_and_fails_when_held_not_rising():
    zone = Supervisor(S5).zones.zones[0]
    m = _machine()
    m.enter("boost", 0.0)
    prompt = Route(129.7, zone, 70.0, 129.7, 133.0, prompt=True)
    assert m.advance(0.5, _status(0.5, "none", 110.0, acc=50.0), prompt, 70.0, 0.02, "refused") is None
    d = m.advance(0.6, _status(0.6, "none", 130.0, acc=50.0), prompt, 70.0, 0.02, "refused")
    assert d.action == TRACK and d.reason == f"past {zone.name} at 130.0 rad/s: boost cut"
    m.enter("boost", 0.0)
    route = Route(130.0, zone, 87.3, 130.0)
    held = _status(0.0, "captured", 90.0, "second", "parametric", acc=0.0, closing=0.05)
    decisions = [m.advance(t, dataclasses.replace(held, time=t), route, 87.3, 0.02, "pending")
                 for t in (0.02 * i for i in range(1, 100))]
    first = next(i for i, d in enumerate(decisions) if d is not None)
    assert decisions[first].action == FAIL and 0.02 * (first + 1) == pytest.approx(1.22, abs=0.03)


def test_the_machine_knows_its_modes_only():
    with pytest.raises(ValueError, match="no such mode"):
        _machine().enter("coast", 0.0)
