"""The lockstep participant and the supervised command gate without ROS.

A motor and a rotor participant (the real steppers) exchange samples through an
in-memory bus that behaves as the node graph does: deliveries queue and are taken one
at a time (an executor), every published sample stays in its topic's history (the
transient-local state topics) and a mirror is latched (depth 1).  The wall clock is a
number the tests move, so the join/rejoin rules (JOIN_QUIET, HISTORY_WAIT, the latched
mirror of an earlier stall) are driven exactly; the same rules on real processes are
tests/test_faults.py.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from sommer_twin.cosim.participant import (HISTORY_WAIT, JOIN_QUIET, CommandGate, LockstepParticipant,
                                           ParticipantNames)
from sommer_twin.cosim.run import cosimulate
from sommer_twin.cosim.steppers import ExchangeClock, MotorStepper, StructureStepper
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.simulation.scenario import load_scenario

VOLTS = 60.0
SCENARIO = load_scenario("second_kind")
#: the rules do not depend on the rate: 1 kHz keeps the instants' arithmetic plain (the default coupling)
CLOCK = ExchangeClock.from_rate(1000.0)
NAMES = {
    "motor": ParticipantNames(own="motor_node", peer_topic="rotor/state", peer_node="rotor_node",
                              own_mirror="motor/last_state"),
    "rotor": ParticipantNames(own="rotor_node", peer_topic="motor/state", peer_node="motor_node",
                              own_mirror="rotor/last_state"),
}
PEER = {"motor": "rotor", "rotor": "motor"}


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted plain co-simulation of the first 1.2 s."""
    return cosimulate(SCENARIO, VOLTS, duration=1.2, exchange_rate_hz=CLOCK.rate_hz)


def mirrored(sample):
    """What a rotor resumes from of its ``sample`` as the motor's mirror carries it (the
    rotor node's reading of ``rotor/last_state``): the structure state from the topics'
    arrays, then the armature current (the armature coupling's ``armature`` joint)."""
    pos, vel, _ = sample.joint_state()
    return list(SCENARIO.model.state_from_topics(pos, vel, *sample.whirl_state())) + [sample.armature_current]


class WallClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Port:
    """One node's side (:class:`ParticipantIO`) in memory: records what the participant asks for."""

    def __init__(self, bus: "Bus", role: str, identity: str):
        self.bus, self.role, self.identity = bus, role, identity
        self.published, self.mirrors, self.lines, self.errors, self.stops = [], [], [], [], []
        self.warnings, self.fallbacks, self.announcements = [], [], []
        self.abandoned = []
        self.gate_mirrors = 0
        self.mirror_complete = True

    def publish(self, sample):
        self.published.append(sample)
        self.bus.send(self, sample)

    def publish_mirror(self, k: int) -> bool:
        self.mirrors.append(k)
        return self.mirror_complete and self.bus.mirror(PEER[self.role], k)

    def announce(self, joining: bool):
        self.announcements.append(joining)
        self.bus.announce(self, joining)

    def log(self, level, text):
        self.lines.append((level, text))

    def error(self, text, stamp_ns):
        self.errors.append(text)

    def warn(self, text, stamp_ns):
        self.warnings.append(text)

    def stopped(self, k, text):
        self.stops.append((k, text))

    def fallback(self, command, at):  # as the motor node does: the supply takes the safe command
        self.fallbacks.append((command, at))
        self.bus.nodes[self.role].stepper.supply.command(command, "the supervisor's safe command", at)

    def publish_gate_mirror(self) -> bool:
        self.gate_mirrors += 1
        return True

    def abandon(self, text, stamp_ns):
        self.abandoned.append(text)


class Bus:
    """The graph: queued deliveries, topic histories, latched mirrors."""

    def __init__(self, wall: WallClock):
        self.wall = wall
        self.nodes: dict[str, LockstepParticipant] = {}
        self.ports: dict[str, Port] = {}
        self.history = {"motor": [], "rotor": []}     # (k, sample, identity) as published
        self.latched: dict[str, tuple] = {}            # role -> (k, own state) on its mirror
        self.announced: dict[str, tuple] = {}          # role -> (joining, identity) it said on its peer's mirror
        self.queue = deque()
        self.started = 0

    def add(self, role: str, gate: CommandGate | None = None, join_wait: float = 0.0, stepper=None,
            **settings) -> LockstepParticipant:
        self.started += 1
        if stepper is None:
            stepper = (MotorStepper(SCENARIO, CLOCK) if role == "motor" else StructureStepper(SCENARIO, CLOCK))
            if role == "motor":
                stepper.supply.schedule([0.0], [VOLTS])
        port = Port(self, role, f"{role}_node/{self.started}")
        node = LockstepParticipant(stepper, CLOCK, port, NAMES[role], gate=gate, join_wait=join_wait,
                                   wall_clock=self.wall, **settings)
        self.nodes[role], self.ports[role] = node, port
        return node

    def kill(self, role: str):
        """kill -9: the node and its undelivered messages are gone; its history stays
        with the peer only as far as it was delivered (a lost writer's history is gone)."""
        self.nodes.pop(role)
        self.ports.pop(role)
        self.announced.pop(role, None)  # what it said went with its writer
        self.queue = deque(m for m in self.queue if m[0] != role)

    def announce(self, port: Port, joining: bool):
        """Latched on the peer's mirror topic (the newest word replaces a mirror there too)."""
        self.announced[port.role] = (joining, port.identity)
        self.latched.pop(PEER[port.role], None)
        if PEER[port.role] in self.nodes:
            self.nodes[PEER[port.role]].peer_announced(joining, port.identity)

    def send(self, port: Port, sample):
        self.history[port.role].append((sample.k, sample, port.identity))
        self.queue.append((PEER[port.role], sample.k, sample, port.identity))

    def join(self, role: str, last: int = 64, mirror: bool = True):
        """A new node's subscriptions match: the peer's history (its newest ``last``
        samples) and (``mirror``) the latched mirror of this node's state arrive."""
        node = self.nodes[role]
        if mirror and role in self.latched:
            node.own_mirror(*self.latched[role])
        elif mirror and PEER[role] in self.announced:
            node.peer_announced(*self.announced[PEER[role]])
        for k, sample, identity in self.history[PEER[role]][-last:]:
            self.queue.append((role, k, sample, identity))

    def mirror(self, stalled_peer_role: str, k: int) -> bool:
        """The node ``PEER[stalled]`` offers the stalled peer's state of ``k`` (from what it received)."""
        got = [s for j, s, _ in self.history[stalled_peer_role] if j == k]
        if not got:
            return False
        sample = got[-1]
        if stalled_peer_role == "rotor":
            own = mirrored(sample)
        else:
            own = sample
        self.latched[stalled_peer_role] = (k, own)
        self.announced.pop(PEER[stalled_peer_role], None)  # the mirror replaces a word said there
        if stalled_peer_role in self.nodes:
            self.nodes[stalled_peer_role].own_mirror(k, own)
        return True

    def pump(self, until=lambda: False, limit: int = 100_000) -> int:
        """Deliver queued messages one at a time; returns how many."""
        n = 0
        while self.queue and n < limit and not until():
            role, k, sample, identity = self.queue.popleft()
            if role in self.nodes:
                self.nodes[role].peer_sample(k, sample, identity)
            n += 1
        return n

    def tick(self, seconds: float, step: float = 0.1):
        """Let wall time pass, ticking every node every ``step`` s (the nodes' health timers)."""
        end = self.wall.t + seconds
        while self.wall.t < end - 1e-12:
            self.wall.t += step
            for role, node in list(self.nodes.items()):
                own = {f"/{role}/state": 1}
                node.tick(own, 1 if PEER[role] in self.nodes else 0)
            self.pump()

    def states(self, role: str) -> dict:
        """Every exchange instant published, and how many times."""
        out: dict = {}
        for k, sample, _ in self.history[role]:
            out.setdefault(k, []).append(sample)
        return out


def fresh_pair(**settings) -> Bus:
    settings.setdefault("stop_time", 1.2)
    bus = Bus(WallClock())
    for role in ("motor", "rotor"):
        bus.add(role, **settings)
    for role in ("motor", "rotor"):
        bus.nodes[role].start()
    return bus


def run_to(bus: Bus, k: int):
    bus.pump(until=lambda: all(n.k >= k for n in bus.nodes.values()))


def assert_exact(bus: Bus, reference, upto: int):
    """Each instant published once, equal bit for bit to the uninterrupted plain loop."""
    model = SCENARIO.model
    rotor, motor = bus.states("rotor"), bus.states("motor")
    assert sorted(rotor)[:upto + 1] == list(range(upto + 1)) and sorted(motor)[:upto + 1] == list(range(upto + 1))
    assert all(len(v) == 1 for v in rotor.values()), [k for k, v in rotor.items() if len(v) > 1][:5]
    assert all(len(v) == 1 for v in motor.values()), [k for k, v in motor.items() if len(v) > 1][:5]
    for k in range(upto + 1):
        assert rotor[k][0].state == tuple(reference.states[k, :model.n_states].tolist()), k
        assert rotor[k][0].armature_current == reference.states[k, -1], k  # the twin's current: the rotor's
        assert motor[k][0].voltage == reference.command[k], k


# -- the lockstep pair ------------------------------------------------------------------------
def test_a_fresh_pair_reproduces_the_plain_loop_bit_for_bit(reference):
    bus = fresh_pair()
    run_to(bus, 600)
    assert_exact(bus, reference, 600)
    assert not any(p.errors or p.stops for p in bus.ports.values())


def test_a_stop_time_holds_both_and_a_later_one_lets_them_step_on():
    bus = fresh_pair(stop_time=0.2)
    bus.pump()
    assert bus.nodes["motor"].k == 200 and bus.nodes["rotor"].k == 200 and bus.nodes["rotor"].finished
    with pytest.raises(ParameterError, match="at t = 0.200 s already"):
        bus.nodes["rotor"].set_stop_time(0.1)
    for node in bus.nodes.values():
        node.set_stop_time(0.3)
    bus.pump()
    assert bus.nodes["rotor"].k == 300


def test_pacing_steps_only_as_the_wall_clock_allows():
    bus = fresh_pair(real_time_factor=1.0)
    bus.pump()
    assert bus.nodes["rotor"].k <= 1  # t_1 = 1 ms of wall time not yet passed
    bus.wall.t += 0.0505
    for node in bus.nodes.values():
        node.advance()  # the nodes' pacing timers
    bus.pump()
    for _ in range(3):
        for node in bus.nodes.values():
            node.advance()
        bus.pump()
    assert 45 <= bus.nodes["rotor"].k <= 51


def test_divergence_stops_once_and_keeps_the_last_good_instant():
    bus = Bus(WallClock())
    rotor = StructureStepper(load_scenario("second_kind", ["simulation.whirl_limit=1e-5"]), CLOCK)
    bus.add("motor")
    bus.add("rotor", stepper=rotor)
    for node in bus.nodes.values():
        node.start()
    bus.pump()
    port, node = bus.ports["rotor"], bus.nodes["rotor"]
    assert len(port.stops) == 1 and "whirl_limit" in port.stops[0][1]
    assert node.exit_code == 1 and node.finished and port.stops[0][0] == node.k == rotor.k
    assert bus.nodes["motor"].k == node.k + 1  # the motor had the rotor's last good sample


# -- starting: fresh or rejoining ---------------------------------------------------------------
def test_join_wait_without_any_peer_then_a_fresh_start():
    bus = Bus(WallClock())
    node = bus.add("rotor", join_wait=5.0)
    node.start()
    bus.tick(4.9)
    assert node.joining and not bus.ports["rotor"].published
    bus.tick(0.2)
    assert not node.joining and [s.k for s in bus.ports["rotor"].published] == [0]


def test_a_peer_that_says_it_is_joining_is_starting_too():
    bus = Bus(WallClock())
    bus.add("motor", join_wait=5.0, stop_time=1.2).start()
    bus.add("rotor", join_wait=5.0, stop_time=1.2).start()  # its word reaches the motor at once
    bus.join("rotor")  # the motor's latched word reaches the rotor when its reader matches
    bus.tick(0.1)  # one health tick: no 3 s wait for a history that cannot exist
    assert not bus.nodes["motor"].joining
    assert any("rotor_node is starting as well" in t for _, t in bus.ports["motor"].lines)
    # the motor took its word back as it started: the rotor goes by the motor's t = 0 (0.3 s)
    bus.tick(0.4)
    assert not bus.nodes["rotor"].joining
    assert any("motor_node holds t = 0 only" in t for _, t in bus.ports["rotor"].lines)
    for role in ("motor", "rotor"):
        assert bus.ports[role].announcements == [True, False]  # joining, then taken back
    bus.pump(limit=2000)
    assert bus.nodes["rotor"].k > 100


def test_a_fresh_start_counts_the_peer_silence_from_the_start_not_from_the_node_creation():
    bus = Bus(WallClock())
    rotor = bus.add("rotor", join_wait=5.0, peer_timeout=2.0)
    rotor.start()
    bus.tick(5.1)  # no peer: a new run at t = 0 after join_wait
    assert not rotor.joining
    bus.tick(1.5)
    assert not [t for _, t in bus.ports["rotor"].lines if "waiting for motor/state" in t]
    bus.tick(1.0)  # 2 s after the start: now the silence is worth a word
    assert [t for _, t in bus.ports["rotor"].lines if "waiting for motor/state" in t]


def test_a_discovered_peer_that_has_sent_nothing_is_waited_for_before_a_fresh_start():
    bus = Bus(WallClock())
    rotor = bus.add("rotor", join_wait=5.0)
    rotor.start()
    port = bus.ports["rotor"]
    for _ in range(int(round((HISTORY_WAIT - 0.2) / 0.1))):  # its publisher discovered, nothing arrives
        bus.wall.t += 0.1
        rotor.tick({"/rotor/state": 1}, 1)
    assert rotor.joining and not port.published
    waits = [t for level, t in port.lines if level == "warning" and "nothing from it yet" in t]
    assert len(waits) >= 3, port.lines  # said while it waits, not once per tick
    assert len(waits) < HISTORY_WAIT
    for _ in range(4):
        bus.wall.t += 0.1
        rotor.tick({"/rotor/state": 1}, 1)
    assert not rotor.joining and [s.k for s in port.published] == [0]
    assert ("warning", f"starting a new run at t = 0: nothing from motor_node {HISTORY_WAIT:g} s after it was "
                       f"discovered") in port.lines


def test_a_joining_word_beside_a_second_publisher_of_the_peer_topic_is_not_taken():
    bus = Bus(WallClock())
    rotor = bus.add("rotor", join_wait=5.0)
    rotor.start()
    rotor.peer_announced(True, "motor_node/dup")  # a duplicate's word; the running motor's history is late
    for _ in range(20):
        bus.wall.t += 0.1
        rotor.tick({"/rotor/state": 1}, 2)
    assert rotor.joining and not bus.ports["rotor"].published


def test_a_running_twin_whose_history_arrives_late_is_rejoined_not_restarted(reference):
    """A restarted rotor discovers the stalled motor, and nothing of it arrives for 10 s (a
    loaded machine: CI saw more than the old 3 s): it waits, then rejoins exactly."""
    bus, new, _ = _stalled_after_a_kill(reference, "rotor")
    assert bus.ports["rotor"].announcements == [True]  # said to the motor, which is not joining: ignored
    for _ in range(100):
        bus.wall.t += 0.1
        new.tick({"/rotor/state": 1}, 1)
        bus.nodes["motor"].tick({"/motor/state": 1}, 1)
    assert new.joining and not bus.ports["rotor"].published
    bus.join("rotor")
    bus.pump()
    bus.tick(JOIN_QUIET + 0.1)
    assert not new.joining and any("rejoined the running twin" in t for _, t in bus.ports["rotor"].lines)
    assert bus.ports["rotor"].announcements == [True, False]
    run_to(bus, 1000)
    assert_exact(bus, reference, 1000)


def test_a_peer_history_of_t0_only_means_a_fresh_start_after_0_3_s():
    bus = Bus(WallClock())
    motor = bus.add("motor")
    motor.start()  # a motor that started alone and waits at t = 0
    rotor = bus.add("rotor", join_wait=5.0)
    rotor.start()
    bus.join("rotor")
    bus.pump()
    rotor.tick({"/rotor/state": 1}, 1)  # its publisher discovered now
    bus.wall.t += 0.25
    rotor.tick({"/rotor/state": 1}, 1)
    assert rotor.joining
    bus.wall.t += 0.1
    rotor.tick({"/rotor/state": 1}, 1)
    assert not rotor.joining and bus.ports["rotor"].published[0].k == 0
    bus.pump(until=lambda: rotor.k >= 50)
    assert motor.k >= 50


def _stalled_after_a_kill(reference, killed: str, at: int = 500, gate=None):
    """A pair run to ``at``; ``killed`` is killed, its peer stalls and mirrors it; a new
    ``killed`` is started and joins."""
    bus = fresh_pair()
    run_to(bus, at)
    bus.kill(killed)
    bus.pump()
    survivor = bus.nodes[PEER[killed]]
    stalled_at = survivor.k
    bus.tick(0.2)
    assert not bus.ports[PEER[killed]].mirrors, "mirrored before the stall lasted 0.3 s"
    bus.tick(0.3)
    assert bus.ports[PEER[killed]].mirrors == [stalled_at - 1]
    bus.tick(1.0)
    assert bus.ports[PEER[killed]].mirrors == [stalled_at - 1], "one mirror per stall"
    new = bus.add(killed, join_wait=5.0, gate=gate, stop_time=1.2)
    new.start()
    return bus, new, stalled_at


@pytest.mark.parametrize("killed", ["rotor", "motor"])
def test_a_killed_node_restarted_rejoins_from_its_mirror_and_the_run_stays_exact(reference, killed):
    bus, new, _ = _stalled_after_a_kill(reference, killed)
    bus.join(killed)
    bus.pump()
    assert new.joining, "resumed before the peer's history was quiet"
    bus.tick(JOIN_QUIET - 0.15)
    assert new.joining
    bus.tick(0.3)
    assert not new.joining and any("rejoined the running twin" in t for _, t in bus.ports[killed].lines)
    assert not bus.ports[killed].published[:1] or bus.ports[killed].published[0].k > 0, "published t = 0"
    run_to(bus, 1100)
    assert_exact(bus, reference, 1100)


def test_a_mirror_arriving_before_the_history_is_kept_and_used(reference):
    bus, new, _ = _stalled_after_a_kill(reference, "rotor")
    new.own_mirror(*bus.latched["rotor"])  # the latched mirror first
    bus.tick(HISTORY_WAIT + 1.0)  # however long the history takes: no fresh start
    assert new.joining and not bus.ports["rotor"].published
    bus.join("rotor")
    bus.pump()
    bus.tick(JOIN_QUIET + 0.1)
    assert not new.joining
    run_to(bus, 1000)
    assert_exact(bus, reference, 1000)


def test_a_latched_mirror_of_an_earlier_stall_is_not_resumed_from(reference):
    bus, new, stalled_at = _stalled_after_a_kill(reference, "rotor")
    # a mirror left from an earlier, shorter stall (300 instants before) is what arrives
    k_old = stalled_at - 301
    sample = bus.states("rotor")[k_old][0]
    new.own_mirror(k_old, mirrored(sample))
    bus.join("rotor", last=400, mirror=False)
    bus.pump()
    bus.tick(JOIN_QUIET + 0.5)
    assert new.joining, "resumed from an old mirror: it would re-send published instants"
    new.own_mirror(*bus.latched["rotor"])  # the present mirror
    assert not new.joining
    run_to(bus, 1000)
    assert_exact(bus, reference, 1000)


def test_an_incomplete_mirror_is_retried_until_it_is_complete(reference):
    bus = fresh_pair()
    run_to(bus, 300)
    bus.kill("rotor")
    bus.pump()
    bus.ports["motor"].mirror_complete = False  # the rotor's whirl of that instant not in yet
    bus.tick(0.5)
    tries = len(bus.ports["motor"].mirrors)
    assert tries >= 2 and "rotor" not in bus.latched
    bus.ports["motor"].mirror_complete = True
    bus.tick(0.2)
    assert len(bus.ports["motor"].mirrors) == tries + 1 and "rotor" in bus.latched


def test_a_node_already_running_on_the_graph_does_not_join():
    bus = fresh_pair()
    run_to(bus, 300)
    dup_port = Port(bus, "rotor", "rotor_node/dup")
    dup = LockstepParticipant(StructureStepper(SCENARIO, CLOCK), CLOCK, dup_port, NAMES["rotor"], join_wait=5.0,
                              wall_clock=bus.wall)
    dup.start()
    history = bus.history["motor"][-64:]
    for k, sample, identity in history:
        dup.peer_sample(k, sample, identity)
    # even with a present mirror of "its" state and the history quiet, it does not join
    k = history[-1][0] - 1
    sample = bus.states("rotor")[k][0]
    for _ in range(30):
        bus.wall.t += 0.1
        dup.tick({"/rotor/state": 2}, 1)
    dup.own_mirror(k, mirrored(sample))
    for _ in range(10):
        bus.wall.t += 0.1
        dup.tick({"/rotor/state": 2}, 1)
    assert dup.joining and not dup_port.published
    assert len(dup_port.errors) == 1 and "a rotor_node is already running on this graph" in dup_port.errors[0]
    # the original, ticked with two publishers on its topic, reports them (once per 5 s)
    rotor = bus.nodes["rotor"]
    for _ in range(20):
        bus.wall.t += 0.1
        rotor.tick({"/rotor/state": 2}, 1)
    assert len(bus.ports["rotor"].errors) == 1 and "another publisher on /rotor/state" in bus.ports["rotor"].errors[0]


def test_another_publishers_samples_are_ignored_until_the_followed_one_is_silent():
    bus = fresh_pair()
    run_to(bus, 100)
    rotor = bus.nodes["rotor"]
    followed = rotor.peer_identity
    intruder = MotorStepper(SCENARIO, CLOCK)
    intruder.supply.schedule([0.0], [10.0])
    fake = intruder.start()
    k_before = rotor.k
    rotor.peer_sample(rotor.k, fake._replace(k=rotor.k), "motor_node/other")
    assert rotor.peer_identity == followed and rotor.foreign == {"motor_node/other": 1}
    assert "ignoring motor/state from another publisher (motor_node/other" in bus.ports["rotor"].errors[0]
    bus.pump(until=lambda: rotor.k >= k_before + 10)
    assert rotor.k == k_before + 10  # the followed motor's samples still step it
    # the followed motor goes silent for peer_timeout: the other one is followed from then on
    bus.kill("motor")
    bus.pump()
    bus.wall.t += 2.5
    k = rotor.k
    rotor.peer_sample(k, fake._replace(k=k), "motor_node/restarted")
    assert rotor.peer_identity == "motor_node/restarted" and rotor.k == k + 1
    assert any("following motor_node/restarted" in t for _, t in bus.ports["rotor"].lines)


def test_a_silent_peer_is_warned_about_every_peer_timeout():
    bus = fresh_pair(peer_timeout=0.5)
    run_to(bus, 50)
    bus.kill("rotor")
    bus.pump()
    bus.tick(2.05)
    warnings = [t for level, t in bus.ports["motor"].lines if level == "warning"]
    assert 2 <= len(warnings) <= 4 and all("waiting for rotor/state at t = " in w for w in warnings)
    assert "(is rotor_node running?)" in warnings[0]


# -- the supervised command gate ----------------------------------------------------------------
def test_the_gate_holds_each_control_instant_for_its_status_and_commands():
    gate = CommandGate(20)
    assert all(gate.may_step(k) for k in range(0, 20)) and gate.may_step(21)
    assert not gate.may_step(20) and gate.held_at(20) == 0 and gate.held_at(21) is None
    gate.command_arrived("a")
    assert gate.due(5) == [] and gate.due(20) == []  # not a control instant / held
    assert gate.status_arrived(0, 2)
    assert not gate.may_step(20), "the status counts two commands; one arrived"
    gate.command_arrived("b")
    assert gate.may_step(20) and gate.due(20) == ["a", "b"] and gate.due(20) == []
    gate.command_arrived("c")  # arrives while the motor steps on: takes effect at the next instant
    assert not gate.status_arrived(0, 5), "a status no newer than the last is ignored"
    assert not gate.may_step(40)
    assert gate.status_arrived(40, 3)  # a later status also counts
    assert gate.may_step(40) and gate.due(40) == ["c"]
    assert gate.may_step(60) and not gate.may_step(80) and gate.status_k == 40


def test_the_gate_after_a_rejoin_takes_the_next_status_count_as_received():
    gate = CommandGate(10)
    gate.resync()
    gate.status_arrived(490, 7)  # seven commands went to the lost process
    assert gate.commands_received == 7 and gate.may_step(500)
    gate.status_arrived(500, 8)
    assert not gate.may_step(510)
    with pytest.raises(ParameterError):
        CommandGate(0)
    assert CLOCK.exchanges(0.02) == 20
    with pytest.raises(ParameterError, match="control_period must be a whole number"):
        CLOCK.exchanges(0.0105)


def test_the_gate_follows_one_supervisor_and_a_restarted_one_once_the_first_is_silent():
    gate = CommandGate(10, follow_after=2.0)
    assert gate.status_arrived(0, 0, "sup/a", safe=40.0, now=0.0) and gate.identity == "sup/a"
    assert not gate.status_arrived(10, 1, "sup/b", safe=0.0, now=0.5), "another's status while a is live"
    assert gate.foreign == {"sup/b": 1} and gate.status_k == 0 and gate.safe == 40.0
    assert gate.status_arrived(10, 0, "sup/a", now=1.0) and gate.may_step(20) and not gate.may_step(30)
    assert not gate.follow_newest(2.9), "a silent only 1.9 s"
    assert not gate.status_arrived(20, 3, "sup/b", safe=10.0, now=2.5)
    assert gate.follow_newest(3.1) and gate.identity == "sup/b" and gate.status_k == 20
    assert gate.safe == 10.0 and gate.commands_received >= 3 and gate.may_step(30), "b's commands went elsewhere"
    assert not gate.status_arrived(30, 0, "sup/a", now=3.2), "the old one is foreign now"


def test_the_gate_gives_up_under_the_safe_command_and_waits_again_once_caught_up():
    gate = CommandGate(10)
    assert gate.give_up() is None and gate.bypassing, "nothing declared: the present command stands"
    gate = CommandGate(10)
    gate.status_arrived(0, 0, "sup/a", safe=35.0, now=0.0)
    assert not gate.may_step(20) and gate.give_up() == 35.0
    assert all(gate.may_step(k) for k in range(20, 200)), "stepping on without the supervisor"
    gate.status_arrived(100, 2, "sup/a", now=9.0)
    assert gate.bypassing, "a status 10 periods behind has not caught up"
    gate.status_arrived(190, 2, "sup/a", now=9.1)
    assert not gate.bypassing and gate.commands_received == 2, "caught up: the count lost while away is taken"
    assert gate.may_step(200) and not gate.may_step(210)


def test_a_held_motor_offers_the_last_status_then_steps_on_under_the_safe_command():
    """The supervisor dies: after 0.3 s the motor offers its last status on the mirror
    (a restarted supervisor resumes from it), after gate_wait it falls back to the safe
    command with an ERROR, and steps on without the supervisor."""
    bus = Bus(WallClock())
    gate = CommandGate(20)
    motor = bus.add("motor", gate=gate, gate_wait=5.0)
    bus.add("rotor")
    for node in bus.nodes.values():
        node.start()
    motor.status_arrived(0, 0, "supervisor_node/1", 30.0)
    bus.pump()
    assert motor.k == 40 and motor.held_by() is not None
    port = bus.ports["motor"]
    bus.tick(0.5)
    assert port.gate_mirrors == 1 and port.fallbacks == [] and motor.k == 40
    bus.tick(1.0)
    assert port.gate_mirrors == 1, "once per hold"
    bus.tick(4.0)
    assert port.fallbacks == [(30.0, CLOCK.time(40))] and motor.k > 40
    assert any("no supervisor/status" in e and "safe command 30" in e for e in port.errors), port.errors
    run_to(bus, 300)
    assert bus.states("motor")[300][0].voltage == 30.0


def test_a_supervised_motor_waits_for_a_starting_supervisor_past_the_lease_and_leases_from_its_first_status():
    """A supervisor that takes 20 s to start (cold kernel caches) is not a dead one: the
    motor holds at its first control instant, says so once and every 5 s, never falls back;
    the 5 s lease counts from the supervisor's first status."""
    bus = Bus(WallClock())
    motor = bus.add("motor", gate=CommandGate(20), gate_wait=5.0, gate_join_wait=60.0)
    bus.add("rotor")
    for node in bus.nodes.values():
        node.start()
    bus.pump()
    port = bus.ports["motor"]
    bus.tick(20.0)
    assert motor.k == 20 and port.fallbacks == [] and port.errors == [] and port.abandoned == []
    waits = [(level, text) for level, text in port.lines if "to join" in text]
    assert waits[0][0] == "info" and "waiting for the supervisor to join (supervisor/status) before t = 0.020 s: " \
        "up to 60 s" in waits[0][1], waits
    assert len(waits) == 4 and all(level == "warning" for level, _ in waits[1:]), waits  # 0, 5, 10, 15 s
    motor.status_arrived(0, 0, "supervisor_node/1", 30.0)  # joined at last
    bus.pump()
    assert motor.k == 40 and motor.held_by() is not None
    bus.tick(4.5)
    assert port.fallbacks == [] and motor.k == 40, "the lease runs from the first status, not from the hold"
    bus.tick(1.0)
    assert port.fallbacks == [(30.0, CLOCK.time(40))] and motor.k > 40


def test_a_supervised_motor_whose_supervisor_never_joins_exits_non_zero():
    bus = Bus(WallClock())
    motor = bus.add("motor", gate=CommandGate(20), gate_wait=5.0, gate_join_wait=60.0)
    bus.add("rotor")
    for node in bus.nodes.values():
        node.start()
    bus.pump()
    port = bus.ports["motor"]
    bus.tick(59.0)
    assert port.abandoned == [] and motor.exit_code == 0
    bus.tick(1.5)
    assert len(port.abandoned) == 1 and motor.exit_code == 1 and motor.abandoned
    assert "the supervisor never joined: no supervisor/status in 60 s" in port.abandoned[0], port.abandoned
    assert port.fallbacks == [] and motor.k == 20
    motor.status_arrived(0, 0, "supervisor_node/late", 30.0)  # too late: it stays stopped
    bus.pump()
    bus.tick(1.0)
    assert motor.k == 20 and len(port.abandoned) == 1


def test_a_supervised_motor_applies_each_command_at_its_control_instant(reference):
    bus = Bus(WallClock())
    gate = CommandGate(20)
    motor = bus.add("motor", gate=gate)
    bus.add("rotor")
    for node in bus.nodes.values():
        node.start()
    bus.pump()
    assert motor.k == 20 and bus.nodes["rotor"].k == 21, "the motor passes t = 0.02 s only with a status"
    assert motor.held_by() == "supervisor/status of t = 0.000 s (is the supervisor running?)"
    applied = []
    supply = motor.stepper.supply

    def command(volts):
        return lambda t: (applied.append((t, volts)), supply.command(volts, "test", t))

    motor.command_arrived(command(80.0))  # decided at t = 0: status(0) counts it
    assert motor.k == 20
    motor.status_arrived(0, 1)
    bus.pump(until=lambda: motor.k >= 35)
    motor.command_arrived(command(90.0))  # arrives between instants: takes effect at 0.04
    bus.pump()
    assert motor.k == 40 and applied == [(CLOCK.time(20), 80.0)]
    motor.status_arrived(20, 2)
    bus.pump()
    assert applied == [(CLOCK.time(20), 80.0), (CLOCK.time(40), 90.0)] and motor.k == 60
    motor_samples = bus.states("motor")
    assert motor_samples[20][0].voltage == VOLTS and motor_samples[21][0].voltage == 80.0
    assert motor_samples[41][0].voltage == 90.0
    # the rotor's trajectory before the first command is the plain loop's
    for k in range(21):
        assert bus.states("rotor")[k][0].state == tuple(reference.states[k, :SCENARIO.model.n_states].tolist())


def test_an_unsupervised_motor_applies_a_command_at_once():
    bus = fresh_pair()
    run_to(bus, 100)
    motor = bus.nodes["motor"]
    seen = []
    motor.command_arrived(lambda t: seen.append(t))
    assert seen == [CLOCK.time(motor.stepper.k)]
    assert math.isclose(seen[0], motor.k * 1e-3)
    assert np.isfinite(seen[0])


def test_a_pace_the_machine_cannot_keep_up_with_is_said_once_with_the_achieved_figure():
    """Asked for 10x real time, a machine that delivers 5x: after 5 s of wall time one WARN
    naming 5x; none while it keeps up; again once it falls behind anew."""
    bus = fresh_pair(real_time_factor=10.0, stop_time=1000.0)

    def run(seconds, messages_per_tick):
        for _ in range(int(round(seconds / 0.1))):
            bus.wall.t += 0.1
            for node in bus.nodes.values():
                node.advance()
            bus.pump(limit=messages_per_tick)
            for role, node in bus.nodes.items():
                node.tick({f"/{role}/state": 1}, 1)

    run(12.0, 1000)   # 1,000 messages a tick: 500 exchanges, 0.5 s of simulated time per 0.1 s: 5x
    warned = [w for p in bus.ports.values() for w in p.warnings]
    assert len(warned) == 2 and all("running at 5.00x real time" in w and "real_time_factor 10" in w
                                    for w in warned), warned
    run(10.0, 100_000)  # keeps up (10x, the pacing's own limit): nothing more, and re-armed
    assert sum(len(p.warnings) for p in bus.ports.values()) == 2
    run(12.0, 1000)
    assert sum(len(p.warnings) for p in bus.ports.values()) == 4
