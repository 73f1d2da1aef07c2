"""``up``'s restart bookkeeping (no ROS): bounded restarts with back-off, a clean exit is
never a crash."""
import pytest

from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.tools.respawn import RespawnPolicy, Respawner, exit_text


def test_a_crashed_node_is_restarted_with_a_doubling_back_off_at_most_max_restarts_times():
    r = Respawner(RespawnPolicy(max_restarts=3, first_delay=0.5, max_delay=1.5, healthy_after=30.0))
    r.started("rotor_node", 0.0)
    delays = []
    now = 1.0
    for n in range(3):
        again, said = r.exited("rotor_node", -9, now)
        assert again and f"restart {n + 1} of at most 3" in said and "killed by SIGKILL" in said
        assert r.due(now) == [] and r.pending
        delay = r.nodes["rotor_node"].delay
        delays.append(delay)
        assert r.due(now + delay) == ["rotor_node"]
        assert r.restarted("rotor_node", now + delay) == n + 1
        now += delay + 1.0
    assert delays == [0.5, 1.0, 1.5]
    again, said = r.exited("rotor_node", 1, now)
    assert not again and "not restarted" in said and "at most 3" in said
    assert r.counts() == {"rotor_node": 3}


def test_a_node_that_ran_healthy_starts_its_back_off_again_and_a_clean_exit_is_no_crash():
    r = Respawner(RespawnPolicy(max_restarts=5, first_delay=0.5, max_delay=8.0, healthy_after=30.0))
    r.started("motor_node", 0.0)
    r.exited("motor_node", -9, 1.0)
    r.restarted("motor_node", 1.5)
    r.exited("motor_node", -9, 2.0)
    assert r.nodes["motor_node"].delay == 1.0
    r.restarted("motor_node", 3.0)
    r.exited("motor_node", -9, 100.0)  # ran 97 s since its restart
    assert r.nodes["motor_node"].delay == 0.5
    again, said = r.exited("clock_node", 0, 5.0)
    assert not again and "finished" in said


def test_policy_bounds_and_exit_texts():
    with pytest.raises(ParameterError, match="max_restarts"):
        RespawnPolicy(max_restarts=-1)
    with pytest.raises(ParameterError, match="first_delay"):
        RespawnPolicy(first_delay=float("nan"))
    assert exit_text(-15) == "killed by SIGTERM" and exit_text(2) == "exit code 2"
    r = Respawner(RespawnPolicy(max_restarts=0))
    assert not r.exited("supervisor", 1, 0.0)[0]
