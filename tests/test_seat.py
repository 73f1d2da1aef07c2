"""The supervisor's seat in a running twin (no ROS): from the present, rejoin, one per
twin, and staleness a pause does not fake."""
from sommer_twin.supervision.seat import (JOIN_HEAR_WAIT, JOIN_SETTLE, LAG_PERIODS, MAX_CHECK_GAP, OTHER_LIVE, WAKE_GRACE, Resume,
                                          SupervisorSeat, Tick)

N = 20  # exchanges per control period (1 kHz, 0.02 s)


class Wall:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def seat(identity="supervisor_node/b", started=50.0, timeout=2.0):
    wall = Wall()
    return SupervisorSeat(identity, started, N, detector_timeout=timeout, wall_clock=wall), wall


def run(s, wall, seconds, step=0.1):
    out = []
    end = wall.t + seconds
    while wall.t < end - 1e-9:
        wall.t += step
        out += s.check()
    return out


def test_a_seat_starting_with_the_twin_ticks_each_status_once_in_order():
    s, wall = seat()
    assert s.on_capture(0, "st0") == [], "nothing before the rotor's first block"
    assert s.on_samples(0) == [Tick(0, "st0")]
    ticks = []
    for k in range(N, 10 * N, N):
        s.on_samples(k)
        ticks += s.on_capture(k, f"st{k}")
    assert ticks == [Tick(k, f"st{k}") for k in range(N, 10 * N, N)]
    assert s.on_capture(5 * N, "again") == [], "an instant decided already"
    assert run(s, wall, 1.0) == [] and not s.stale


def test_a_seat_joining_a_running_twin_decides_on_the_present_not_the_history():
    s, wall = seat()
    assert s.on_samples(5000) == [], "a first block past 0: a running twin"
    history = [s.on_capture(k, f"st{k}") for k in range(0, 5001, N)]  # the detector's kept history
    assert all(h == [] for h in history)
    assert run(s, wall, JOIN_SETTLE - 0.2) == []
    # no other supervisor heard, no mirror of the motor: JOIN_HEAR_WAIT s before its first
    # tick (discovery may not show the one already there yet)
    assert run(s, wall, JOIN_HEAR_WAIT - JOIN_SETTLE) == []
    assert run(s, wall, 0.3) == [Tick(5000, "st5000")], "only the newest status"
    assert s.on_capture(5000 - (LAG_PERIODS + 1) * N, "late") == []
    s.on_samples(5040)
    assert s.on_capture(5020, "st5020") == [Tick(5020, "st5020")]


def test_a_restarted_supervisor_resumes_from_the_motors_mirror_and_never_repeats_an_instant():
    s, wall = seat()
    s.on_samples(4000)
    for k in range(3000, 4001, N):
        s.on_capture(k, f"st{k}")
    values = {"target_speed": "130", "outcome": "pending", "commands_sent": "4"}
    assert s.on_mirror("supervisor_node/a", 3980, values) == [Resume(3980, values, "supervisor_node/a")]
    assert s.on_mirror("supervisor_node/a", 3990, values) == [], "resumed once"
    assert s.resumed_from == "supervisor_node/a"
    assert run(s, wall, JOIN_HEAR_WAIT - 0.2) == [], "no other supervisor heard yet: a held motor proves nothing"
    assert run(s, wall, 0.4) == [Tick(4000, "st4000")], "the pending status after the mirrored instant"
    assert s.on_capture(3980, "st3980") == []
    fresh, _ = seat()
    fresh.on_samples(0)
    fresh.on_capture(0, "st0")
    assert fresh.on_mirror("supervisor_node/a", 20, values) == [], "a seat that has ticked keeps its own past"


def test_a_mirror_that_arrives_after_the_first_ticks_still_resumes_a_supervisor_that_has_done_nothing():
    """On a loaded machine the motor's latched mirror can be discovered seconds after the
    restarted supervisor's join has settled (CI: the first tick at t = 5.66 s, idle, the
    mirror of t = 0.48 s later).  A supervisor with no target and no command yet still
    resumes from it; the instants it ticked stay ticked."""
    values = {"target_speed": "130", "outcome": "pending", "commands_sent": "4"}
    s, wall = seat()
    s.on_samples(2830)
    s.on_capture(2820, "st2820")
    assert run(s, wall, JOIN_HEAR_WAIT + 0.2) == [Tick(2820, "st2820")]
    s.on_samples(2840)
    assert s.on_capture(2840, "st2840") == [Tick(2840, "st2840")]
    assert s.on_mirror("supervisor_node/a", 240, values, idle=False) == [], "it has acted: its own past stands"
    assert s.on_mirror("supervisor_node/a", 240, values, idle=True) == [Resume(240, values, "supervisor_node/a")]
    assert s.ticked_k == 2840 and s.on_capture(2840, "again") == []
    assert s.on_mirror("supervisor_node/a", 260, values, idle=True) == [], "resumed once"
    s.on_samples(2860)
    assert s.on_capture(2860, "st2860") == [Tick(2860, "st2860")]


def test_a_later_supervisor_stands_by_with_an_error_and_takes_over_when_the_first_falls_silent():
    s, wall = seat(started=50.0)
    s.on_samples(0)
    assert s.on_capture(0, "st0") == [Tick(0, "st0")]
    s.on_other("supervisor_node/a", 10.0, 20, {"target_speed": "130"})  # started earlier
    notes = s.take_notes()
    assert len(notes) == 1 and notes[0][0] == "error" and "supervisor_node/a" in notes[0][1]
    assert "stands by" in notes[0][1] and not s.commanding
    ticks = []
    for k in range(N, 20 * N, N):
        s.on_samples(k)
        ticks += s.on_capture(k, f"st{k}")
        s.on_other("supervisor_node/a", 10.0, k, {"target_speed": "130", "k": str(k)})
        ticks += run(s, wall, 0.1)
    assert ticks == [], "a standing-by supervisor decides nothing"
    assert run(s, wall, OTHER_LIVE - 0.3) == []
    out = run(s, wall, 0.5)
    assert out == [Resume(19 * N, {"target_speed": "130", "k": str(19 * N)}, "supervisor_node/a")]
    assert s.commanding and any("takes over" in text for _, text in s.take_notes())
    s.on_samples(20 * N)
    assert s.on_capture(20 * N, "st400") == [Tick(20 * N, "st400")]


def test_an_earlier_supervisor_keeps_commanding_and_says_a_second_one_is_there():
    s, wall = seat(started=10.0)
    s.on_samples(0)
    s.on_other("supervisor_node/z", 50.0, 0, {})
    notes = s.take_notes()
    assert s.commanding and notes and notes[0][0] == "error" and "keeps commanding" in notes[0][1]
    s.on_other("supervisor_node/z", 50.0, 20, {})
    assert s.take_notes() == [], "said once per 5 s, not per status"
    assert s.on_capture(0, "st0") == [Tick(0, "st0")]


def test_a_silent_detector_is_stale_after_its_timeout_of_awake_time_and_ticks_on_blocks():
    s, wall = seat(timeout=2.0)
    s.on_samples(0)
    s.on_capture(0, "st0")
    s.on_samples(N)
    s.on_capture(N, "st20")
    for k in range(2 * N, 6 * N, N):  # the rotor goes on, the detector is dead
        s.on_samples(k)
    assert run(s, wall, 1.9) == [] and not s.stale
    out = run(s, wall, 0.3)
    assert s.stale and out == [Tick(5 * N, None)]
    assert s.on_samples(6 * N) == [Tick(6 * N, None)], "stale: a tick on each new block"
    assert s.on_capture(6 * N, "st120") == [], "decided already (without it)"
    assert not s.stale or s.silence == 0.0
    s.on_samples(7 * N)
    assert s.on_samples(7 * N) == []
    assert s.on_capture(7 * N, "st140") == [Tick(7 * N, "st140")] and not s.stale, "back: waits for it again"


def test_a_paused_process_does_not_make_the_detector_stale():
    """SIGSTOP for 10 s (or a starved process): a gap between two checks is no silence, and gives WAKE_GRACE."""
    s, wall = seat(timeout=2.0)
    s.on_samples(0)
    s.on_capture(0, "st0")
    wall.t += 10.0
    assert s.check() == [] and s.silence <= MAX_CHECK_GAP + 1e-9
    for k in range(N, 4 * N, N):  # on waking, the backlog arrives
        s.on_samples(k)
        assert s.on_capture(k, f"st{k}") == [Tick(k, f"st{k}")]
    assert not s.stale
    # the rotor's blocks come back first; the detector's statuses wait for the topic's repair
    wall.t += 10.0
    s.check()
    for k in range(4 * N, 10 * N, N):
        s.on_samples(k)
    assert run(s, wall, WAKE_GRACE + 1.8) == [] and not s.stale
    assert run(s, wall, 0.4) == [Tick(9 * N, None)] and s.stale, "then a silent detector is stale after all"


def test_a_detector_silent_while_the_rotor_waits_too_is_not_stale():
    """A twin stopped at stop_time: no block the detector has not answered."""
    s, wall = seat(timeout=2.0)
    s.on_samples(0)
    s.on_capture(0, "st0")
    s.on_samples(N)
    s.on_capture(N, "st20")
    assert run(s, wall, 10.0) == [] and not s.stale


def test_the_seat_needs_the_rotors_blocks_only_while_the_detector_does_not_answer():
    """While the detector answers, its statuses say where the twin is (the node stops reading
    rotor/samples); silent for SAMPLES_AFTER s, stale, or just after a pause, the seat wants
    the blocks again -- and their kept history alone then makes the detector stale."""
    from sommer_twin.supervision.seat import PRESENT_AFTER_PAUSE, SAMPLES_AFTER

    s, wall = seat()
    assert s.needs_samples, "joining: the first block says whether the twin is new"
    s.on_samples(0)
    assert s.on_capture(0, "st0") == [Tick(0, "st0")]
    for k in range(N, 20 * N, N):  # no blocks read: the statuses alone
        assert s.on_capture(k, f"st{k}") == [Tick(k, f"st{k}")]
        run(s, wall, 0.02, step=0.02)
    assert s.present_k == 19 * N and not s.needs_samples
    run(s, wall, SAMPLES_AFTER + 0.05)
    assert s.needs_samples and not s.stale, "silent: the blocks again, not yet stale"
    assert run(s, wall, 2.0) == [] and not s.stale, "past the timeout, but no block past the detector's"
    for k in range(20 * N, 80 * N, N):  # the kept history of a twin that went on
        s.on_samples(k)
    assert run(s, wall, 0.1) == [Tick(79 * N, None)] and s.stale and s.needs_samples
    assert s.on_capture(80 * N, "back") == [Tick(80 * N, "back")] and not s.stale
    assert not s.needs_samples
    wall.t += 3.0  # this process paused
    s.check()
    assert s.needs_samples, "after a pause: the present, to judge the backlog by"
    run(s, wall, PRESENT_AFTER_PAUSE)
    s.on_capture(81 * N, "st")
    assert not s.needs_samples


def test_a_supervisor_joining_a_running_twin_waits_to_know_whom_it_shares_it_with():
    """On a loaded machine discovery can outlast JOIN_SETTLE: a supervisor joining a running
    twin ticks only once its status has a subscriber, and, with another publisher in the
    graph, once that one's statuses have come (it then stands by) or JOIN_HEAR_WAIT s passed
    (and OTHER_LIVE s since the graph showed it)."""
    from sommer_twin.supervision.seat import MATCH_WAIT

    s, wall = seat(started=50.0)
    s.on_samples(4000)
    s.on_capture(4000, "st4000")
    s.on_graph(matched=False, other_publishers=0)
    assert run(s, wall, JOIN_SETTLE + 0.5) == [], "not discovered yet"
    s.on_graph(matched=True, other_publishers=1)
    assert run(s, wall, 1.0) == [], "another publisher on supervisor/status, not heard from yet"
    s.on_other("supervisor_node/a", 10.0, 4000, {})
    assert run(s, wall, 0.1) == [] and not s.commanding, "it has been heard: the older commands"
    # a leftover publisher that never speaks (a killed supervisor's, until its lease ends)
    s2, wall2 = seat(started=50.0)
    s2.on_samples(4000)
    s2.on_capture(4000, "st4000")
    s2.on_graph(matched=True, other_publishers=1)
    assert run(s2, wall2, JOIN_HEAR_WAIT - 0.2) == []
    assert run(s2, wall2, 0.4) == [Tick(4000, "st4000")]
    # a publisher the graph shows only late: OTHER_LIVE s from then
    s4, wall4 = seat(started=50.0)
    s4.on_samples(4000)
    s4.on_capture(4000, "st4000")
    s4.on_graph(matched=True, other_publishers=0)
    assert run(s4, wall4, JOIN_HEAR_WAIT - 0.5) == []
    s4.on_graph(matched=True, other_publishers=1)
    assert run(s4, wall4, OTHER_LIVE - 0.2) == [], "shown on the graph just now"
    assert run(s4, wall4, 0.4) == [Tick(4000, "st4000")]
    # a motor that is not supervised: no subscriber, joined after MATCH_WAIT
    s3, wall3 = seat()
    s3.on_samples(4000)
    s3.on_capture(4000, "st4000")
    s3.on_graph(matched=False, other_publishers=0)
    assert run(s3, wall3, max(MATCH_WAIT, JOIN_HEAR_WAIT) - 0.2) == []
    assert run(s3, wall3, 0.4) == [Tick(4000, "st4000")]


def test_a_mirror_left_from_an_earlier_stall_does_not_let_a_second_supervisor_command():
    """The motor's mirror is latched: a second supervisor joining a twin whose first one
    commands again after a stall gets that stall's mirror at once.  It resumes from it but
    waits, as with no mirror, to hear the first (then stands by), not JOIN_SETTLE s only."""
    values = {"outcome": "pending", "commands_sent": "4"}
    s, wall = seat(started=50.0)
    s.on_samples(8000)  # the present, seconds of simulated time past the stall at 3980
    s.on_capture(8000, "st8000")
    s.on_graph(matched=True, other_publishers=1)
    assert s.on_mirror("supervisor_node/a", 3980, values) == [Resume(3980, values, "supervisor_node/a")]
    assert run(s, wall, JOIN_SETTLE + 0.5) == [], "an old mirror: the motor is not held, someone commands"
    s.on_other("supervisor_node/a", 10.0, 8000, {})
    assert run(s, wall, 0.1) == [] and not s.commanding, "heard: it stands by, having decided nothing"
    # a mirror of the present (the motor held at 3980 + 2 periods) settles nothing either: the
    # first supervisor may be alive and 0.3 s late (a run here saw a second one tick and
    # publish before it heard the first); only JOIN_HEAR_WAIT s without hearing it do
    held, wall2 = seat(started=50.0)
    held.on_samples(3980 + 2 * N)
    held.on_capture(3980 + 2 * N, "st4020")
    held.on_graph(matched=True, other_publishers=1)
    held.on_mirror("supervisor_node/a", 3980, values)
    assert run(held, wall2, JOIN_SETTLE + 0.1) == []
    held.on_other("supervisor_node/a", 10.0, 4040, {})
    assert run(held, wall2, OTHER_LIVE - 0.5) == [] and not held.commanding, "it heard the first: it stands by"
    dead, wall3 = seat(started=50.0)
    dead.on_samples(3980 + 2 * N)
    dead.on_capture(3980 + 2 * N, "st4020")
    dead.on_graph(matched=True, other_publishers=1)
    dead.on_mirror("supervisor_node/a", 3980, values)
    assert run(dead, wall3, JOIN_HEAR_WAIT + 0.1) == [Tick(4020, "st4020")], "nobody heard: the first is dead"


def test_the_seat_reads_other_supervisors_statuses_only_while_one_may_be_there():
    """supervisor/status is read until the seat has joined and commands, while the graph
    shows another publisher on it, and while another supervisor has been heard from."""
    s, wall = seat()
    assert s.needs_others, "joining: it must see a supervisor already there"
    s.on_samples(0)
    s.on_graph(matched=True, other_publishers=0)
    run(s, wall, 0.1)
    assert s.joined and s.commanding and not s.needs_others, "alone and commanding"
    s.on_graph(matched=True, other_publishers=1)
    assert s.needs_others, "a second publisher appeared"
    s.on_graph(matched=True, other_publishers=0)
    assert not s.needs_others
    s.on_other("supervisor_node/b", 90.0, 40, {})
    assert not s.needs_others, "its own statuses, back from the topic, are no other"
    s.on_other("supervisor_node/c", 90.0, 40, {})
    assert s.needs_others, "another supervisor has been heard from"
