"""The machine's data sheet at the boundary: rated speed, supply limit, overspeed trip.

Every verdict here about the machine comes from the plant's own record (its speed, its
command), not from what the supervisor says of itself.
"""
import math

import numpy as np
import pytest

from sommer_twin.cosim.voltage import OverspeedTrip, SupplyLimits, VoltageSupply
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario, scenario_names
from sommer_twin.supervision.harness import run_open_loop, run_supervised
from sommer_twin.supervision.supervisor import Supervisor, supervisor_settings


@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scenario_states_its_machine_and_its_supply_holds_the_rated_speed(name):
    sc = load_scenario(name)
    assert math.isfinite(sc.rated_speed) and sc.rated_speed > 0
    assert sc.supply_limit_key in ("machine.supply_voltage", "machine.torque_limit")
    assert sc.overspeed_trip == pytest.approx(sc.rated_speed * (1 + sc.machine.overspeed_margin))
    # the supply drives the rotor to the order of its rating, free of vibration (the Cardan line's
    # torque drive, 1000 N·m, reaches 333 of the line's 450 rad/s; its geared motor 473)
    free = sc.vibration_free_speed(sc.supply_limit)
    assert 0.7 * sc.rated_speed <= free <= 1.3 * sc.rated_speed, (free, sc.rated_speed)


def test_the_machine_section_is_validated_and_overridable():
    sc = load_scenario("second_kind", ["machine.rated_speed=180"])
    assert sc.rated_speed == 180.0 and sc.overspeed_trip == pytest.approx(198.0)
    with pytest.raises(ParameterError, match="machine.rated_speed must be >= 0"):
        load_scenario("second_kind", ["machine.rated_speed=-1"])
    with pytest.raises(ParameterError, match="unknown key 'machine.top_speed'"):
        load_scenario("second_kind", ["machine.top_speed=1"])
    unstated = load_scenario("second_kind", ["machine.rated_speed=0", "machine.supply_voltage=0"])
    assert unstated.rated_speed == math.inf and unstated.supply_limit == unstated.settings.max_command


def test_max_voltage_defaults_to_and_never_exceeds_the_machines_supply():
    sc = load_scenario("second_kind")
    assert SupplyLimits.for_machine(sc).max_voltage == 130.0
    assert SupplyLimits.for_machine(sc, 100.0).max_voltage == 100.0
    with pytest.raises(ParameterError, match=r"max_voltage 5000 V is above the machine's supply limit 130 V "
                                             r"\(machine.supply_voltage\)"):
        SupplyLimits.for_machine(sc, 5000.0)
    torque = load_scenario("first_kind_torsional")
    assert supervisor_settings(torque).max_voltage == 1000.0
    with pytest.raises(ParameterError, match="machine.torque_limit"):
        supervisor_settings(torque, 1200.0)


def test_a_target_above_the_rated_speed_is_rejected_with_the_limit_and_said_on_the_status():
    sup = Supervisor(load_scenario("second_kind"), supervisor_settings(load_scenario("second_kind")))
    assert sup.set_target(130.0) is None and sup.status.rejected == ""
    why = sup.set_target(1000.0, "supervisor/speed_target")
    assert why.startswith("rejected target 1000 rad/s on supervisor/speed_target: above the machine's rated speed "
                          "250 rad/s (machine.rated_speed); keeping 130 rad/s"), why
    assert sup.target == 130.0 and sup.status.rejected == why and sup.status.values()["rejected"] == why
    assert sup.set_target(140.0) is None and sup.status.rejected == "", "a target taken clears the rejection"


def test_no_boost_carries_the_rotor_past_the_rated_speed():
    """Section 5 rated at 150 rad/s: the escape boost (87 V, 174 rad/s free) must be cut
    before the rated speed -- the plant's record stays below it -- and 140 is still reached."""
    sc = load_scenario("second_kind", ["machine.rated_speed=150"])
    run = run_supervised(sc, 140.0, duration=30.0)
    assert run.outcome == "reached" and run.at_target, (run.outcome, run.reason, run.final_mean_speed)
    assert float(np.max(run.speed)) < 150.0, float(np.max(run.speed))


def test_a_passage_past_the_rated_speed_is_refused_with_that_reason():
    """Rated at 125 rad/s, the parametric zone (89.6-126.2 rad/s) cannot be passed at all:
    130 is above the rating and 125 lies in the zone; a target below it is held, nothing boosted."""
    sc = load_scenario("second_kind", ["machine.rated_speed=125"])
    sup = Supervisor(sc, supervisor_settings(sc))
    assert "rated speed 125 rad/s" in sup.set_target(130.0)
    route = sup._route(124.0 * 1.3, 0.0)  # what the planner says of any passage past the zone
    assert route.boost is None and "past the machine's rated speed 125" in route.refused


def test_the_overspeed_trip_holds_the_safe_command_refuses_commands_and_resets_below_rated():
    supply = VoltageSupply(SupplyLimits(130.0, 1e5))
    supply.command(120.0, "test", 0.0)
    trip = OverspeedTrip(trip_speed=220.0, reset_speed=200.0, safe_command=0.0)
    assert trip.check(219.0, supply, 1.0) is None and supply.target(1.1) == 120.0
    level, text = trip.check(221.0, supply, 2.0)
    assert level == "error" and "overspeed trip at t = 2.000 s: 221.0 rad/s above the trip speed 220" in text
    assert supply.target(2.1) == 0.0 and trip.tripped
    assert not supply.command(100.0, "a tool", 2.5) and "tripped on overspeed" in supply.warnings[-1]
    assert supply.target(2.6) == 0.0, "the last good state (the safe command) kept"
    assert trip.check(205.0, supply, 3.0) is None, "not reset above the rated speed"
    level, text = trip.check(199.0, supply, 4.0)
    assert level == "info" and "reset" in text and not trip.tripped
    assert supply.command(50.0, "a tool", 4.1) and supply.target(4.2) == 50.0


def test_the_plant_trips_on_overspeed_and_its_record_shows_the_safe_command():
    """A 130 V step on Section 5 rated at 200 rad/s (free speed 260): the plant trips above
    220 rad/s to 0 V, its speed turns and falls, and 0 V stands."""
    sc = load_scenario("second_kind", ["machine.rated_speed=200"])
    run = run_open_loop(sc, [0.0, 130.0], duration=8.0)
    over = np.nonzero(run.speed > 220.0)[0]
    assert over.size, "the step does overspeed"
    after = run.time > run.time[over[0]] + 0.1
    assert np.all(run.command[after] == 0.0), "the safe command from the trip on"
    assert float(np.max(run.speed)) < 230.0 and run.speed[-1] < 200.0


def test_a_boost_beyond_the_supply_is_tried_at_the_supply_once_before_a_refusal():
    """Failed boosts ask for a step boost_step above the last; where that lies beyond the
    supply but the supply itself is untried, the next boost is the supply's limit, and a
    failure there refuses, naming the limit (Section 4's torque drive on a plant with 50 %
    more load damping reaches 230 rad/s on its third boost, at the 1000 N·m limit)."""
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.supervision.supervisor import Supervisor

    sup = Supervisor(load_scenario("second_kind"))
    planner, limit = sup.planner, sup.settings.max_voltage
    first = planner.route(130.0, 0.0)
    planner.boost_failed("parametric", limit / 1.1)  # the next step would be 15 % above: past the supply
    capped = planner.route(130.0, 0.0)
    assert first.boost < limit and capped.boost == limit and not capped.refused
    planner.boost_failed("parametric", capped.boost)
    refused = planner.route(130.0, 0.0)
    assert refused.boost is None and f"above max_voltage {limit:g}" in refused.refused
