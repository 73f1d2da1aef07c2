"""One side of the lockstep pair as a plain object: everything a motor or rotor node decides.

In the spirit of a ros2_control hardware component, the logic has no ROS I/O: a node
(``motor_node``, ``rotor_node``) turns messages into calls on a
:class:`LockstepParticipant` and the participant's requests back into messages, through
a small port (:class:`ParticipantIO`).  A wall clock (``wall_clock``, seconds, monotonic)
is injected, so the timing rules below are tested by driving time by hand
(``tests/test_participant.py``); the process-level fault tests (``tests/test_faults.py``)
check the same rules on real processes.

The participant owns
  * the **stepper** (:class:`~sommer_twin.cosim.steppers.Stepper`) and the **peer buffer**
    (:class:`~sommer_twin.cosim.lockstep.Lockstep`: it steps t_k -> t_k+1 only holding the
    peer's sample of exchange k, paced to the wall clock if ``real_time_factor`` > 0);
  * the **peer identity**: samples carry their publisher's identity; it follows one and
    ignores another's (a duplicate node, a second twin) with an ERROR, until the one
    followed has been silent for ``peer_timeout`` s (it was restarted: :class:`~.follow.FollowedSender`,
    the rule the command gate and a supervisor's seat keep too); a second
    publisher on its own state topics is an ERROR as well;
  * the **join/rejoin decision**: a starting participant (``join_wait`` > 0) waits for its
    peer, and says so on the peer's mirror topic (:meth:`ParticipantIO.announce`: it is
    joining; once it steps, that it has started).  What it joins is decided on evidence
    only: the peer's history holds t = 0 only (the peer started alone) -> fresh once that
    has stood 0.3 s; the peer announces that it is joining too (and is the only publisher
    of the peer topic) -> fresh at once; no peer at all for ``join_wait`` s -> fresh.  A
    discovered peer that has delivered nothing yet is never taken as a new one before
    :data:`HISTORY_WAIT` s (a running twin's history can take seconds to arrive on a
    loaded machine); samples past t = 0 (a running twin, stalled and
    waiting for it) -> it never starts from t = 0, and resumes from its own last state,
    which the stalled peer offers on its mirror (:meth:`own_mirror`), once the peer's
    history has been quiet for :data:`JOIN_QUIET` s and only from the *present* mirror
    (instant k with the peer's newest sample at most k + 1; a latched mirror of an
    earlier stall is older and would re-send published instants).  A mirror of an
    instant past 0 on offer also rules out a fresh start, however long the history takes
    to arrive.  Joining never happens while another publisher holds its own state topic.
    A participant whose peer stalls for 0.3 s offers that peer's last state on the peer's
    mirror, once per stall (:meth:`ParticipantIO.publish_mirror`);
  * the **supervised command gate** (:class:`CommandGate`, motor only).

Calls in (what the node translates messages and timers into)
    ``start()`` once publishers and subscriptions exist; ``peer_sample(k, sample,
    identity)``; ``own_mirror(k, own)``; ``command_arrived(command)``;
    ``status_arrived(k, commands_sent)``; ``tick(own_publishers, peer_publishers)`` from
    a 0.1 s steady timer; ``advance()`` from the pacing timer while ``pacing``;
    ``set_stop_time``, ``set_real_time_factor``, ``set_peer_timeout`` (run-time parameters).
Calls out (:class:`ParticipantIO`)
    ``publish(sample)``, ``publish_mirror(k) -> bool``, ``log(level, text)``,
    ``error(text, stamp_ns)``, ``stopped(k, text)``.

The supervised command gate (:class:`CommandGate`)
--------------------------------------------------
With control period P = N exchanges: the motor steps past a control instant k (a
multiple of N, k >= N) only once it holds the supervisor's status stamped k - N or
later and has received every command that status counts (``commands_sent``); commands
received meanwhile take effect at the next control instant (profile times relative to
it).  The supervisor's decision of t_c therefore lands at t_c + P in every run.  The API,
for the nodes and for a ROS-free loop alike::

    gate = CommandGate(control_exchanges=N)
    gate.command_arrived(command)              # any object; a node passes callables
    gate.status_arrived(k, commands_sent)      # False (ignored) unless newer than the last
    gate.may_step(k) -> bool                   # may the motor step from exchange k?
    gate.due(k) -> list                        # commands that take effect at k (taken once)
    gate.held_at(k) -> int | None              # the status instant awaited at k, if held
    gate.resync()                              # after a rejoin: the next status's count is met

A ROS-free supervised loop keeps the node's timing with it: at each control instant
t_c = k_c h the supervisor decides; its command goes to ``command_arrived`` and its status
to ``status_arrived(k_c, commands_sent)``; the plant advances N exchanges; at
k = k_c + N, ``may_step(k)`` holds and ``due(k)`` returns that command, applied at t_k.
A :class:`LockstepParticipant` with a gate calls ``command(t_k)`` for each due command
(commands are then callables taking the instant, s, at which they take effect); without
a gate ``command_arrived`` applies a command at once, at the stepper's present instant.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from ..physics.parameter_set import ParameterError
from .follow import FollowedSender
from .lockstep import Lockstep
from .steppers import ExchangeClock, SimulationDiverged, Stepper

__all__ = ["LockstepParticipant", "ParticipantIO", "ParticipantNames", "CommandGate", "HISTORY_WAIT",
           "JOIN_QUIET", "STALL_MIRROR_AFTER", "PEER_BUFFER", "ERROR_EVERY", "JOIN_REPORT_EVERY"]

#: s a starting participant waits, once its peer's publisher is discovered, for anything
#: from that peer (its transient-local history, its mirror, its "joining" announcement)
#: before starting from t = 0 with a warning.  Only a peer that never says anything ends
#: this way: a peer that is starting announces it, a running one has a history.  Generous,
#: because delivering the first sample of a 10,000-deep history to a new reader can take
#: seconds on a loaded machine, and a participant that gave up on it early would start a
#: second run beside a running twin.
HISTORY_WAIT = 30.0
#: s without a new peer sample after which a rejoining participant takes the peer's
#: history as complete (the peer is stalled, waiting for it) and may resume from its
#: mirror.  Long enough that the pauses between the bursts a deep history arrives in on a
#: loaded machine are not taken for its end.
JOIN_QUIET = 1.0
#: s a joining participant that holds only t = 0 of its discovered peer waits before starting fresh
FRESH_AFTER_T0 = 0.3
#: s a stall must last before the peer's last state is offered on its mirror
STALL_MIRROR_AFTER = 0.3
#: s of wall time over which the achieved real-time factor is judged
PACE_WINDOW = 5.0
#: below this fraction of the requested real-time factor the participant says so (once)
PACE_SHORTFALL = 0.9
#: peer samples kept while joining, and per ignored publisher (newest)
PEER_BUFFER = 64
#: s between two reports of the same ERROR text
ERROR_EVERY = 5.0
#: s between two "still waiting for the supervisor to join" lines
JOIN_REPORT_EVERY = 5.0


class CommandGate:
    """Supervised lockstep: when the motor may pass a control instant, and which commands
    take effect there (module docstring).

    A gate follows one supervisor (the ``identity`` its statuses carry): another's statuses
    are ignored (and counted in :attr:`foreign`) until the one followed has been silent for
    ``follow_after`` s of wall time.  Each status may declare a ``safe`` command (V or
    N·m): what the motor falls back to when the gate gives up waiting (:meth:`give_up`)
    -- a dead or silent supervisor never leaves a boost on.

    Parameters
    ----------
    control_exchanges : int
        N, exchanges per control period (>= 1).
    follow_after : float
        s of wall-clock silence of the followed supervisor before another is followed.
    """

    def __init__(self, control_exchanges: int, follow_after: float = 2.0):
        if int(control_exchanges) != control_exchanges or control_exchanges < 1:
            raise ParameterError(f"a control period must be a whole number >= 1 of exchanges, "
                                 f"got {control_exchanges!r}")
        self.n = int(control_exchanges)
        #: the supervisor followed, until it has been silent ``follow_after`` s
        self._sender = FollowedSender(follow_after)
        #: exchange index of the newest supervisor status (-1: none yet)
        self.status_k = -1
        #: commands the newest status counts
        self.commands_sent = 0
        #: commands received so far (from the supervisor or anyone else)
        self.commands_received = 0
        #: ignored statuses by supervisor identity
        self.foreign: dict[str, int] = {}
        #: the safe command the newest status declared (None: nothing declared)
        self.safe = None
        #: stepping on without the supervisor (it gave up waiting) until a status catches up
        self.bypassing = False
        self._foreign_last: dict[str, tuple] = {}
        self._queued: list = []
        self._resync = False
        self._last_k = 0

    @property
    def identity(self) -> str | None:
        """The supervisor followed (its statuses' identity; None until the first)."""
        return self._sender.identity

    @property
    def follow_after(self) -> float:
        """s of wall-clock silence of the followed supervisor before another is followed."""
        return self._sender.silence

    def command_arrived(self, command) -> None:
        """A command arrived; it takes effect at the next control instant the motor passes."""
        self._queued.append(command)
        self.commands_received += 1

    def status_arrived(self, k: int, commands_sent: int, identity: str = "", safe: float | None = None,
                       now: float = 0.0) -> bool:
        """The supervisor's status of exchange ``k``, counting ``commands_sent`` commands
        (``identity``: its sender; ``safe``: the command it declares safe; ``now``: wall s).
        Returns False (and ignores it) unless it is newer than the newest so far, from the
        supervisor followed (another's newest status is kept: see :meth:`follow_newest`)."""
        if not self._sender.follows(identity):
            self.foreign[identity] = self.foreign.get(identity, 0) + 1
            newest = self._foreign_last.get(identity)
            if newest is None or k > newest[0]:
                self._foreign_last[identity] = (int(k), int(commands_sent), safe)
            return self.follow_newest(now)
        return self._take(k, commands_sent, safe, now)

    def silent_for(self, now: float) -> float:
        """s of wall time since the followed supervisor's last status."""
        return self._sender.silent_for(now)

    def follow_newest(self, now: float) -> bool:
        """The supervisor followed has been silent ``follow_after`` s: follow the one whose
        status is newest (a restarted supervisor), taking that status now.  False if there
        is none, or the followed one has not been silent that long."""
        if not self._foreign_last or not self._sender.silent(now):
            return False
        identity, (k, sent, safe) = max(self._foreign_last.items(), key=lambda item: item[1][0])
        self._foreign_last.clear()
        self.foreign.pop(identity, None)
        self._sender.switch(identity)
        self.status_k = min(self.status_k, k - 1)
        self._resync = True
        return self._take(k, sent, safe, now)

    def _take(self, k, commands_sent, safe, now) -> bool:
        if k <= self.status_k:
            return False
        self._sender.heard(now)
        self.status_k = int(k)
        self.commands_sent = int(commands_sent)
        if safe is not None and math.isfinite(safe):
            self.safe = float(safe)
        if self._resync:  # rejoined: the commands before now went to the lost process
            self.commands_received = max(self.commands_received, self.commands_sent)
            self._resync = False
        if self.bypassing and self.status_k >= self._last_k - self.n:
            self.bypassing = False  # the supervisor has caught up: wait for it again
            self.commands_received = max(self.commands_received, self.commands_sent)
        return True

    def may_step(self, k: int) -> bool:
        """May the motor step from exchange ``k``?  Always, except at a control instant
        k >= N without the status of k - N (or later) and every command it counts --
        unless the gate gave up waiting."""
        self._last_k = k
        if k % self.n or k < self.n or self.bypassing:
            return True
        return self.status_k >= k - self.n and self.commands_received >= self.commands_sent

    def due(self, k: int) -> list:
        """The commands that take effect at exchange ``k`` (all received so far, at a
        control instant the motor may pass; else none).  Each is returned once."""
        if k % self.n or not self.may_step(k):
            return []
        due, self._queued = self._queued, []
        return due

    def held_at(self, k: int) -> int | None:
        """The exchange index of the status the gate waits for at ``k``, or None if it does not."""
        return None if self.may_step(k) else k - self.n

    def give_up(self) -> float | None:
        """Stop waiting for the supervisor (it is dead or silent): the motor steps on until a
        status catches up with it; returns the safe command to fall back to (None if none
        was declared: the present command stands)."""
        self.bypassing = True
        return self.safe

    def resync(self) -> None:
        """After a rejoin: the commands counted by the next status went to the lost
        process (they are on no topic), so that status's count is taken as received."""
        self._resync = True

    @property
    def queued(self) -> int:
        """Commands waiting for the next control instant."""
        return len(self._queued)


class ParticipantIO(Protocol):
    """What a participant asks of its node (the node's ROS I/O)."""

    def publish(self, sample) -> None:
        """Publish an own sample (t_0 at a fresh start, then one per step)."""

    def publish_mirror(self, k: int) -> bool:
        """Offer the peer's state of exchange ``k`` on the peer's mirror topic; False if
        not all of it has arrived yet (asked again at the next tick)."""

    def announce(self, joining: bool) -> None:
        """Say on the peer's mirror topic (latched) that this participant is joining and
        holds nothing of the peer (True), or that it has started (False: what it said
        before no longer holds; a later mirror replaces this)."""

    def log(self, level: str, text: str) -> None:
        """A log line; ``level`` is ``"info"`` or ``"warning"``."""

    def warn(self, text: str, stamp_ns: int) -> None:
        """A WARN on ``/diagnostics`` and in the log."""

    def fallback(self, command: float, at: float) -> None:
        """Apply the safe ``command`` (V or N·m) from ``at`` (s): the supervisor is gone."""

    def publish_gate_mirror(self) -> bool:
        """Offer the followed supervisor's last status on ``supervisor/last_status`` (the motor
        is held waiting for it); False if there is none yet."""

    def error(self, text: str, stamp_ns: int) -> None:
        """An ERROR (log and ``/diagnostics``), stamped with the present exchange instant."""

    def stopped(self, k: int, text: str) -> None:
        """The simulation stopped at exchange ``k`` (the stepper diverged): report it."""

    def abandon(self, text: str, stamp_ns: int) -> None:
        """The participant cannot run (the supervisor it waits for never joined): an ERROR,
        and the node exits with a non-zero status."""


@dataclass(frozen=True)
class ParticipantNames:
    """Names the participant's messages use (nodes and topics; no ROS objects)."""

    own: str                      #: this node, e.g. ``motor_node``
    peer_topic: str               #: e.g. ``rotor/state``
    peer_node: str                #: e.g. ``rotor_node``
    own_mirror: str               #: the topic the peer mirrors this node's state on
    gate_topic: str = "supervisor/status"
    gate_node: str = "the supervisor"


class LockstepParticipant:
    """One side of the lockstep pair: stepper, peer buffer, identity, join/rejoin and gate.

    Parameters
    ----------
    stepper : Stepper
        The motor or structure stepper (``start``, ``step``, ``resume``).
    clock : ExchangeClock
        The exchange grid.
    io : ParticipantIO
        The node's side.
    names : ParticipantNames
        For messages.
    real_time_factor : float
        0 = as fast as the peer allows; > 0 paces t_k to the wall clock.
    stop_time : float
        s of simulated time after which it does not step (inf: never).
    peer_timeout : float
        s: a silent peer is warned about, and a followed publisher silent this long may be replaced.
    join_wait : float
        s to wait for a peer before starting fresh (0: start at :meth:`start`).
    gate : CommandGate, optional
        Supervised lockstep (the motor with ``supervised``).
    gate_wait : float
        s of wall time the motor waits at a control instant for a supervisor that has
        joined (the lease) before it steps on under the supervisor's safe command.
    gate_join_wait : float
        s of wall time the motor waits at its first control instant for the supervisor to
        *join* (its first status): a supervisor still starting (importing, compiling its
        kernels, computing its plan tables) is not a dead one.  If none joins in that time
        the participant gives up (:meth:`ParticipantIO.abandon`): an unsupervised run of a
        graph started supervised is not what was asked for.
    wall_clock : callable
        Monotonic wall-clock seconds (``time.monotonic``; tests pass their own).
    """

    def __init__(self, stepper: Stepper, clock: ExchangeClock, io: ParticipantIO, names: ParticipantNames, *,
                 real_time_factor: float = 0.0, stop_time: float = math.inf, peer_timeout: float = 2.0,
                 join_wait: float = 5.0, gate: CommandGate | None = None, gate_wait: float = 5.0,
                 gate_join_wait: float = 120.0, wall_clock: Callable[[], float] = time.monotonic):
        self.stepper = stepper
        self.clock = clock
        self.io = io
        self.names = names
        self.gate = gate
        #: s of wall time the motor waits at a control instant for the supervisor before it
        #: steps on without it, under the safe command the supervisor declared
        self.gate_wait = float(gate_wait)
        #: s of wall time the motor waits for the supervisor to join (its first status)
        self.gate_join_wait = float(gate_join_wait)
        #: the participant gave up (the supervisor never joined): the node exits non-zero
        self.abandoned = False
        self._held_since = None
        self._held_at = None
        self._join_reported = -math.inf
        self._gate_mirrored = False
        self._announced: set = set()
        self._wall = wall_clock
        self.lockstep = Lockstep(clock.step, real_time_factor, stop_time, wall_clock=wall_clock)
        #: the peer followed, until it has been silent ``peer_timeout`` s (it was restarted)
        self._peer = FollowedSender(peer_timeout)
        self.join_wait = float(join_wait)
        self.exit_code = 0
        now = wall_clock()
        self._peer.heard(now)  # a fresh start counts the peer's silence from the run's start
        self.foreign: dict[str, int] = {}      # ignored samples by publisher identity
        self._foreign_buffer: dict = {}        # the newest of them, in case that publisher takes over
        self._reported: dict = {}              # ERROR text -> wall time last reported
        self.joining = True
        self._join_history: dict = {}          # peer samples (sample, identity) seen while deciding how to start
        self._join_last_wall = -math.inf       # when the last of them arrived
        self._join_started = now
        self._join_warned = 0                  # "waiting for the mirror" warnings so far
        self._peer_seen = None                 # when the peer's publisher was discovered
        self._peer_joining = None              # identity of a peer that announced it is joining
        self._announced_joining = False        # this participant said it is joining
        self._own_mirror = None                # (k, own state) from the peer's mirror
        self._mirrored_at = None               # own exchange index at which the peer's state was mirrored
        self._own_duplicated = False           # the last tick saw another publisher on an own state topic
        self._next_peer_check = now + self._peer_check_period
        self._pace_ref, self._pace_warned = None, False

    # -- state ----------------------------------------------------------------------------------
    @property
    def k(self) -> int:
        """The present exchange index (the last one stepped to)."""
        return self.lockstep.k

    @property
    def finished(self) -> bool:
        return self.lockstep.finished

    @property
    def pacing(self) -> bool:
        """Whether steps wait for the wall clock (the node then calls :meth:`advance` from a timer)."""
        return self.lockstep.rtf > 0

    @property
    def _peer_check_period(self) -> float:
        return max(0.1, self.peer_timeout)

    def held_by(self) -> str | None:
        """What, besides the peer, holds the participant at its present exchange (None: nothing)."""
        k = self.lockstep.k
        if self.gate is None or k not in self.lockstep.peer:
            return None
        awaited = self.gate.held_at(k)
        if awaited is None:
            return None
        return f"{self.names.gate_topic} of t = {self.clock.time(awaited):.3f} s (is {self.names.gate_node} running?)"

    # -- run-time settings ----------------------------------------------------------------------
    def set_stop_time(self, value: float) -> None:
        """A new stop time (s; 0 or inf: never); refused if already past.  A later stop
        lets a finished participant step on at once."""
        value = float(value)
        now = self.clock.time(self.lockstep.k)
        if 0 < value < now:
            raise ParameterError(f"the node is at t = {now:.3f} s already (0 = never stop)")
        self.lockstep.stop_time = value if value > 0 else math.inf
        self.advance()

    def set_real_time_factor(self, value: float) -> None:
        """A new real-time factor, counted from the present step; stepping on at once if 0."""
        self.lockstep.set_pace(float(value))
        self._pace_ref, self._pace_warned = None, False
        if not self.pacing:
            self.advance()

    @property
    def peer_identity(self) -> str | None:
        """The peer followed (its samples' publisher identity; None until the first)."""
        return self._peer.identity

    @property
    def peer_timeout(self) -> float:
        """s of wall-clock silence of the peer followed before another publisher is followed."""
        return self._peer.silence

    def set_peer_timeout(self, value: float) -> None:
        self._peer.silence = float(value)
        self._next_peer_check = self._wall() + self._peer_check_period

    # -- starting: fresh, or rejoining a running twin -------------------------------------------
    def start(self) -> None:
        """The node is ready (publishers, subscriptions): start at once if ``join_wait`` is 0."""
        if self.join_wait <= 0 and self.joining:
            self._start_fresh()
        elif self.joining:
            self.io.announce(True)
            self._announced_joining = True

    def _joined(self) -> None:
        """No longer joining: a "joining" said before is taken back (the mirror is latched)."""
        self.joining = False
        if self._announced_joining:
            self._announced_joining = False
            self.io.announce(False)

    def _start_fresh(self) -> None:
        self._joined()
        self.lockstep.last_peer_wall = self._wall()  # the peer's silence counts from the run's start
        self.io.publish(self.stepper.start())
        for k in sorted(self._join_history):
            sample, identity = self._join_history[k]
            self._accept(k, sample, identity, self._wall())
        self._join_history.clear()
        self.advance()

    def _rejoining(self) -> bool:
        """The peer's history shows a twin that has been running (samples past t = 0)."""
        return bool(self._join_history) and max(self._join_history) > 0

    def peer_announced(self, joining: bool, identity: str) -> None:
        """The peer said on this participant's mirror topic that it is joining (True) or
        has started (False)."""
        if joining:
            self._peer_joining = identity
        elif identity == self._peer_joining:
            self._peer_joining = None
        if self.joining and self._peer_seen is None:
            self._peer_seen = self._wall()  # it exists: discovered by what it said

    def own_mirror(self, k: int, own) -> None:
        """The peer's copy of this participant's last state (exchange ``k``) arrived.  It
        may come before the peer's history does: kept, and used once that is in."""
        if self.joining:
            self._own_mirror = (int(k), own)
            self._try_resume()

    def _try_resume(self) -> None:
        if not (self.joining and self._own_mirror is not None and not self._own_duplicated and self._rejoining()):
            return
        k, own = self._own_mirror
        history = self._join_history
        if k not in history:
            return
        # The stalled peer's newest sample is one past what it mirrors of ours.  A latched
        # mirror from an earlier stall is older: resuming from it would re-send instants
        # already published.  Decide only once the peer's history has stopped arriving,
        # and then only from the present mirror.
        if self._wall() - self._join_last_wall < JOIN_QUIET or k < max(history) - 1:
            return
        earlier = [history[j][0] for j in (k - 2, k - 1) if j in history]
        self.stepper.resume(k, own, earlier)
        self._joined()
        if self.gate is not None:
            self.gate.resync()
        self._peer.switch(history[k][1], self._wall())
        self.lockstep.k = k
        for j in sorted(history):
            if j >= k:
                self.lockstep.receive(j, history[j][0])
        history.clear()
        self.io.log("info", f"rejoined the running twin at t = {self.clock.time(k):.3f} s "
                            f"(own last state from {self.names.peer_node}'s mirror)")
        self.advance()

    # -- the peer's samples ---------------------------------------------------------------------
    def peer_sample(self, k: int, sample, identity: str) -> None:
        """A decoded peer sample of exchange ``k`` from publisher ``identity``: buffer it and
        step as far as the rules allow."""
        now = self._wall()
        if self.joining:
            history = self._join_history
            history[k] = (sample, identity)
            self._join_last_wall = now
            if len(history) > PEER_BUFFER:
                for old in sorted(history)[:-PEER_BUFFER]:
                    del history[old]
            self._try_resume()
            return
        if self._peer.follows(identity):  # the hot path: the peer followed
            self._peer.heard(now)
            self.lockstep.receive(k, sample, now)
        else:
            self._accept(k, sample, identity, now)
        self.advance()

    def _accept(self, k: int, sample, identity: str, now: float) -> None:
        """A sample from ``identity``: the peer followed's (the first publisher heard) is
        taken; another's only once the one followed has been silent ``peer_timeout`` s."""
        if not self._peer.follows(identity):
            if not self._peer.silent(now):
                self.foreign[identity] = self.foreign.get(identity, 0) + 1
                buf = self._foreign_buffer.setdefault(identity, {})
                buf[k] = sample
                if len(buf) > PEER_BUFFER:
                    for old in sorted(buf)[:-PEER_BUFFER]:
                        del buf[old]
                self._error(f"ignoring {self.names.peer_topic} from another publisher ({identity}; taking "
                            f"{self.peer_identity}): a duplicate node or a second twin on this domain")
                return
            # the peer followed has been silent for peer_timeout: it was restarted
            self.io.log("info", f"{self.names.peer_topic}: following {identity} (was {self.peer_identity})")
            self._peer.switch(identity)
            for j, earlier in sorted(self._foreign_buffer.pop(identity, {}).items()):
                self.lockstep.receive(j, earlier, now)
        self._peer.heard(now)
        self.lockstep.receive(k, sample, now)

    # -- commands (the motor) -------------------------------------------------------------------
    def command_arrived(self, command: Callable[[float], object]) -> None:
        """A command (a callable taking the instant, s, at which it takes effect).  Without
        a gate it takes effect at once, at the stepper's present instant; with one, at the
        next control instant the gate lets the participant pass."""
        if self.gate is None:
            command(self.clock.time(self.stepper.k))
            return
        self.gate.command_arrived(command)
        self.advance()  # the participant may be waiting for this command

    def status_arrived(self, k: int, commands_sent: int, identity: str = "", safe: float | None = None) -> None:
        """The supervisor's status of exchange ``k`` (supervised lockstep): ``identity`` its
        sender, ``safe`` the command it declares safe (V or N·m)."""
        if self.gate is None:
            return
        gate = self.gate
        was_bypassing = gate.bypassing
        if gate.status_arrived(k, commands_sent, identity, safe, self._wall()):
            if was_bypassing and not gate.bypassing:
                self.io.log("info", f"{self.names.gate_node} is back at t = {self.clock.time(k):.3f} s: "
                                    f"waiting for its statuses again")
            self.advance()
        elif identity != gate.identity:
            silent = gate.silent_for(self._wall())
            if silent < STALL_MIRROR_AFTER:  # the one followed is alive: two supervisors command this twin
                self._error(f"ignoring {self.names.gate_topic} from another supervisor ({identity}; following "
                            f"{gate.identity}): a second supervisor on this twin")
            elif identity not in self._announced:
                self._announced.add(identity)
                self.io.log("info", f"{self.names.gate_topic} from {identity}, {gate.identity} silent for "
                                    f"{silent:.1f} s: following the new one once the old has been silent "
                                    f"{gate.follow_after:g} s")

    # -- stepping -------------------------------------------------------------------------------
    def advance(self) -> None:
        """Step as far as the peer's samples, the pacing, the stop time and the gate allow,
        publishing every new sample."""
        lockstep, gate, stepper, publish = self.lockstep, self.gate, self.stepper, self.io.publish
        while True:
            peer_sample = lockstep.next_step()
            if peer_sample is None:
                return
            k = lockstep.k
            if gate is not None:
                if not gate.may_step(k):
                    return
                due = gate.due(k) if k % gate.n == 0 else None  # commands land at control instants only
                if due:
                    t = self.clock.time(k)
                    for command in due:  # they take effect at this control instant
                        command(t)
            try:
                sample = stepper.step(k, peer_sample)
            except SimulationDiverged as exc:
                self._stop(str(exc))
                return
            lockstep.advanced()
            publish(sample)

    def _stop(self, text: str) -> None:
        k = self.lockstep.k
        self.lockstep.stop_time = self.clock.time(k) - self.clock.step
        self.exit_code = 1
        self.io.stopped(k, text)

    # -- health: duplicates, joining, mirrors, warnings -----------------------------------------
    def _error(self, text: str) -> None:
        """An ERROR, at most once per :data:`ERROR_EVERY` s for one text."""
        now = self._wall()
        if now - self._reported.get(text, -math.inf) < ERROR_EVERY:
            return
        self._reported[text] = now
        self.io.error(text, self.clock.ns(self.lockstep.k))

    def tick(self, own_publishers: dict[str, int], peer_publishers: int) -> None:
        """The periodic check (every 0.1 s): ``own_publishers`` counts the publishers on
        each of this node's state topics (by name), ``peer_publishers`` those on the peer topic."""
        now = self._wall()
        if self.joining:
            self._tick_joining(now, own_publishers, peer_publishers)
            return
        for topic, count in own_publishers.items():
            if count > 1:
                self._error(f"another publisher on {topic}: a duplicate {self.names.own} or a second "
                            f"twin on this domain (use another ROS_DOMAIN_ID or namespace)")
        lockstep = self.lockstep
        if (lockstep.waiting_for_peer() and lockstep.seconds_since_peer() > STALL_MIRROR_AFTER
                and self._mirrored_at != lockstep.k and self.io.publish_mirror(lockstep.k - 1)):
            self._mirrored_at = lockstep.k  # what a restarted peer needs to resume, once per stall
        if now >= self._next_peer_check:
            self._next_peer_check = now + self._peer_check_period
            self._check_peer()
        self._check_pace(now)
        self._check_gate(now)

    def _check_gate(self, now: float) -> None:
        """Held at a control instant.  Before the supervisor has joined (no status yet), wait
        for it up to ``gate_join_wait`` s, saying so at once and every
        :data:`JOIN_REPORT_EVERY` s, then give up (:meth:`ParticipantIO.abandon`).  Once it
        has joined: after STALL_MIRROR_AFTER s, offer its last status on its mirror (once per
        hold: what a restarted supervisor resumes from); after ``follow_after`` s, follow a
        restarted supervisor; after ``gate_wait`` s (the lease) the supervisor is dead or
        silent: step on without it, under the safe command it last declared, with an ERROR."""
        if self.gate is None or self.abandoned or self.held_by() is None:
            self._held_since = None
            self._gate_mirrored = False
            return
        if self._held_since is None or self._held_at != self.lockstep.k:
            self._held_since, self._held_at = now, self.lockstep.k  # a hold is one control instant's
            self._gate_mirrored = False
        if self.gate.identity is None:
            self._wait_for_gate_join(now)
            return
        if not self._gate_mirrored and now - self._held_since >= STALL_MIRROR_AFTER:
            self._gate_mirrored = self.io.publish_gate_mirror()
        if self.gate.follow_newest(now):
            self.io.log("info", f"following {self.gate.identity} on {self.names.gate_topic} from "
                                f"t = {self.clock.time(self.gate.status_k):.3f} s")
            self.advance()
            return
        if now - self._held_since < self.gate_wait:
            return
        self._held_since = None
        safe = self.gate.give_up()
        k = self.lockstep.k
        who = f"{self.names.gate_node} ({self.gate.identity})" if self.gate.identity else self.names.gate_node
        self._error(f"no {self.names.gate_topic} from {who} for {self.gate_wait:g} s at "
                    f"t = {self.clock.time(k):.3f} s: stepping on without it"
                    + (f" under its safe command {safe:g}" if safe is not None else " (no safe command declared: "
                       "the present command stands)"))
        if safe is not None:
            self.io.fallback(safe, self.clock.time(k))
        self.advance()

    def _wait_for_gate_join(self, now: float) -> None:
        """No status from any supervisor yet: it is starting, or it is not there at all."""
        waited = now - self._held_since
        t = self.clock.time(self.lockstep.k)
        if waited >= self.gate_join_wait:
            self.abandoned = True
            self.exit_code = 1
            self.lockstep.stop_time = t - self.clock.step  # never step past it unsupervised
            self.io.abandon(f"{self.names.gate_node} never joined: no {self.names.gate_topic} in "
                            f"{self.gate_join_wait:g} s of waiting at t = {t:.3f} s (start a supervisor_node "
                            f"with this twin's parameters, or run the motor with supervised: false)",
                            self.clock.ns(self.lockstep.k))
            return
        if now - self._join_reported >= JOIN_REPORT_EVERY:
            first = self._join_reported == -math.inf
            self._join_reported = now
            self.io.log("info" if first else "warning",
                        f"waiting for {self.names.gate_node} to join ({self.names.gate_topic}) before "
                        f"t = {t:.3f} s" + (f": up to {self.gate_join_wait:g} s" if first else
                                            f": {waited:.0f} s so far, up to {self.gate_join_wait:g} s"))

    def _check_pace(self, now: float) -> None:
        """Paced to the wall clock and stepping, but slower than asked for PACE_WINDOW s:
        say so once (a WARN with the achieved figure), again only after it has kept up."""
        lockstep = self.lockstep
        if (lockstep.rtf <= 0 or lockstep.finished or lockstep.seconds_since_peer() > 1.0
                or self.held_by() is not None):
            self._pace_ref = None  # not paced, done, or held by a missing peer or the gate (said elsewhere)
            return
        if self._pace_ref is None:
            self._pace_ref = (now, lockstep.k)
            return
        wall0, k0 = self._pace_ref
        if now - wall0 < PACE_WINDOW:
            return
        achieved = (lockstep.k - k0) * self.clock.step / (now - wall0)
        self._pace_ref = (now, lockstep.k)
        if achieved < PACE_SHORTFALL * lockstep.rtf:
            if not self._pace_warned:
                self._pace_warned = True
                self.io.warn(f"running at {achieved:.2f}x real time over the last {now - wall0:.0f} s, below the "
                             f"requested real_time_factor {lockstep.rtf:g}: this machine cannot keep up (ask for "
                             f"less, or 0 for as fast as it goes)", self.clock.ns(lockstep.k))
        else:
            self._pace_warned = False

    def _tick_joining(self, now: float, own_publishers: dict[str, int], peer_publishers: int) -> None:
        self._own_duplicated = any(count > 1 for count in own_publishers.values())
        if self._rejoining():
            if self._own_duplicated:
                self._error(f"a {self.names.own} is already running on this graph: not joining (stop "
                            f"it first, or use another ROS_DOMAIN_ID or namespace)")
                return
            self._try_resume()  # the peer's history may have gone quiet since the last sample
            if not self.joining:
                return
            warnings = int((now - self._join_started) / self._peer_check_period)
            if warnings > self._join_warned:
                self._join_warned = warnings
                self.io.log("warning", f"joining a running twin at t = {self.clock.time(max(self._join_history)):.3f} s: "
                                       f"waiting for {self.names.own_mirror} from {self.names.peer_node}")
            return
        if self._peer_seen is None and peer_publishers > 0:
            self._peer_seen = now  # discovered: its history (transient-local) is on its way
        if self._own_mirror is not None and self._own_mirror[0] > 0:
            # the peer offers this participant's last state: a twin is running and waiting
            # for it, however long its history takes to arrive (seconds on a loaded machine)
            fresh = why = False
        elif self._peer_seen is None:
            fresh = now - self._join_started >= self.join_wait  # no peer yet: it will find our t = 0
            why = f"no {self.names.peer_node} after {self.join_wait:g} s"
        elif self._join_history:  # the peer started alone and waits at t = 0
            fresh = now - self._peer_seen >= FRESH_AFTER_T0
            why = f"{self.names.peer_node} holds t = 0 only"
        elif self._peer_joining is not None and peer_publishers <= 1:
            fresh = True  # it says it is joining as well (a second publisher: whose word is it?)
            why = f"{self.names.peer_node} is starting as well ({self._peer_joining})"
        else:  # discovered, nothing delivered yet: a running twin's history may be on its way
            fresh = now - self._peer_seen >= HISTORY_WAIT
            why = f"nothing from {self.names.peer_node} {HISTORY_WAIT:g} s after it was discovered"
            warnings = int((now - self._peer_seen) / max(self._peer_check_period, 1.0))
            if not fresh and warnings > self._join_warned and now - self._peer_seen >= 1.0:
                self._join_warned = warnings
                self.io.log("warning", f"joining: {self.names.peer_node} discovered "
                                       f"{now - self._peer_seen:.0f} s ago and nothing from it yet; waiting "
                                       f"(a new run from t = 0 after {HISTORY_WAIT:g} s)")
        if fresh:
            self.io.log("warning" if why.startswith("nothing") else "info", f"starting a new run at t = 0: {why}")
            self._start_fresh()

    def _check_peer(self) -> None:
        held = self.held_by()
        lockstep = self.lockstep
        if held and not lockstep.waiting_for_peer():
            if self.gate is not None and self.gate.identity is not None:  # before it joins: _check_gate says it
                self.io.log("warning", f"waiting for {held} at t = {self.clock.time(lockstep.k):.3f} s")
            return
        if lockstep.waiting_for_peer() and lockstep.seconds_since_peer() >= self.peer_timeout:
            self.io.log("warning",
                        f"waiting for {self.names.peer_topic} at t = {self.clock.time(lockstep.k):.3f} s: no message "
                        f"for {lockstep.seconds_since_peer():.1f} s (is {self.names.peer_node} running?)")
