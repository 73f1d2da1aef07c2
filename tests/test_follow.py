"""Follow one sender, switch when it falls silent: the one rule (cosim.follow) and the three
readers that keep it -- a lockstep participant on its peer's samples, the motor's command
gate on the supervisor's statuses, a supervisor's seat standing by for an older one."""
import math

from sommer_twin.cosim.follow import FollowedSender
from sommer_twin.cosim.participant import CommandGate
from sommer_twin.supervision.seat import OTHER_LIVE, SupervisorSeat


def test_the_first_sender_heard_is_followed_until_it_has_been_silent_its_time():
    f = FollowedSender(2.0)
    assert f.identity is None and f.silent(0.0) and math.isinf(f.silent_for(0.0))
    assert f.follows("a") and f.identity == "a" and not f.follows("b"), "the first one heard"
    f.heard(10.0)
    assert not f.silent(11.9) and f.silent_for(11.5) == 1.5 and f.silent(12.0)
    f.switch("b", 12.5)
    assert f.follows("b") and not f.follows("a") and not f.silent(14.4) and f.silent(14.5)
    f.forget()
    assert f.follows("c") and f.identity == "c"
    told = FollowedSender(1.0, identity="x", heard_at=5.0)
    assert not told.follows("y") and told.silent(6.0)


def test_the_gate_and_the_seat_follow_by_the_same_rule():
    """The gate takes another supervisor's statuses only once the one it follows has been
    silent follow_after s; a seat commands again once the older supervisor it stands by for
    has been silent OTHER_LIVE s -- each a FollowedSender's answer, not a rule of its own."""
    gate = CommandGate(20, follow_after=2.0)
    assert gate.status_arrived(0, 0, "sup/a", now=0.0) and gate.identity == "sup/a"
    assert not gate.status_arrived(20, 0, "sup/b", now=1.9) and gate.identity == "sup/a"
    assert gate.silent_for(1.5) == 1.5 and gate.status_arrived(40, 0, "sup/b", now=2.0) and gate.identity == "sup/b"
    wall = [100.0]
    seat = SupervisorSeat("supervisor_node/b", 50.0, 20, wall_clock=lambda: wall[0])
    seat.on_other("supervisor_node/a", 10.0, 20, {})  # started earlier: it commands
    assert seat.standby_of == "supervisor_node/a" and not seat.commanding
    wall[0] += OTHER_LIVE - 0.01
    assert not seat.commanding
    seat.on_other("supervisor_node/a", 10.0, 40, {})
    wall[0] += OTHER_LIVE - 0.01
    assert not seat.commanding, "heard again: silent for less than OTHER_LIVE"
    wall[0] += 0.01
    assert seat.commanding
