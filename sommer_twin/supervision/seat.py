"""Where a supervisor stands in a running twin: join, rejoin, one per twin, staleness (no ROS).

The :class:`~.supervisor.Supervisor` decides what to command; a :class:`SupervisorSeat`
decides *when it may decide*: which detector statuses it ticks on, when it ticks without
the detector, whom it resumes from, and whether it may command at all.  The supervisor
node turns messages into calls on a seat and the seat's :class:`Tick` and
:class:`Resume` actions into calls on its supervisor; ``tests/test_seat.py`` drives a
seat with a hand-made wall clock.

Rules
-----
* **From the present.**  The rotor's ``rotor/samples`` blocks say where the twin is
  (``present_k``, its newest control instant), and so does each detector status once
  joined.  The seat needs the blocks only while the detector does not answer
  (:attr:`SupervisorSeat.needs_samples`): the node reads the topic then, its kept history
  (1 s) bringing the present at once, and not while the detector's statuses arrive.  A detector status is ticked on once, in
  order, and only if it is at most :data:`LAG_PERIODS` control periods behind the present:
  a supervisor joining a running twin (or one that was paused) does not replay the
  detector's 20 s history, it decides on the present.  Until the first block has
  arrived nothing is ticked (the newest status waits); a first block past instant 0
  means a running twin: the seat waits :data:`JOIN_SETTLE` s for the histories -- and
  until discovery has matched its status with a subscriber and it has heard another
  supervisor (then the older commands) or :data:`JOIN_HEAR_WAIT` s have passed without one
  (and :data:`OTHER_LIVE` s from the graph's showing another publisher on
  ``supervisor/status``, if later) -- then ticks on the newest status.  Discovery between
  two participants can take seconds: a second supervisor here once heard the first only
  6.7 s after it started, and would have commanded beside it.  A motor held at its mirror
  is no proof that no supervisor commands: a live one late by 0.3 s holds it too.
* **Rejoin.**  The motor offers the last status its gate took on ``supervisor/last_status``
  while it waits for the supervisor.  A seat that has not ticked yet, or whose supervisor
  has done nothing yet (no target, no command: the latched mirror can arrive seconds late
  on a loaded machine), takes it as its own past (:meth:`on_mirror`): the supervisor
  resumes its target, outcome and command count from it, and no instant up to it is
  ticked (never two statuses of one instant).
* **One per twin.**  Statuses of another identity on ``supervisor/status`` mean another
  supervisor.  The one started earlier commands; the later one stands by (it ticks on
  nothing, publishes nothing, and says so with an ERROR naming both, again every 5 s)
  and takes over,
  resuming from the other's newest status, once that one has been silent
  :data:`OTHER_LIVE` s.
* **Staleness that a pause does not fake.**  The detector is stale when it has been silent
  for ``detector_timeout`` s of the seat's own awake time (a wall-clock gap between two
  checks longer than :data:`MAX_CHECK_GAP` s -- this process was stopped or starved --
  counts nothing and gives the detector :data:`WAKE_GRACE` s more: a SIGSTOP is not the
  detector's silence, nor is the reliable topic's repair of what was lost meanwhile) *and* the rotor has a block the detector has not answered
  (``present_k >= detector_k + N``).  Then the seat ticks without it, on each new block,
  while the detector stays silent; once a detector status arrives again it waits for the
  detector's status of each instant as before.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from ..cosim.follow import FollowedSender

__all__ = ["SupervisorSeat", "Tick", "Resume", "JOIN_SETTLE", "JOIN_HEAR_WAIT", "OTHER_LIVE", "LAG_PERIODS", "MAX_CHECK_GAP",
           "WAKE_GRACE", "SAMPLES_AFTER", "PRESENT_AFTER_PAUSE", "MATCH_WAIT"]

#: s a supervisor joining a running twin waits for the topics' histories before its first tick
JOIN_SETTLE = 0.5
#: s a supervisor joining a running twin waits at most for discovery to match its status
MATCH_WAIT = 5.0
#: s of silence after which another supervisor's statuses no longer count as live
OTHER_LIVE = 2.0
#: s a supervisor joining a running twin waits to hear another supervisor before it decides
#: (discovery of a participant can take several seconds; measured here up to 6.7 s)
JOIN_HEAR_WAIT = 10.0
#: control periods a detector status may lag the rotor's newest block and still be ticked on
LAG_PERIODS = 5
#: s: a longer gap between two checks is a pause of this process, not the detector's silence
MAX_CHECK_GAP = 0.5
#: s of awake time without a detector status after which the seat wants the rotor's blocks
#: again (well inside ``detector_timeout``: their kept history says at once where the twin is)
SAMPLES_AFTER = 0.3
#: s after a pause of this process during which the seat wants the rotor's blocks
PRESENT_AFTER_PAUSE = 2.0
#: s of awake time a paused process gives the detector on top of its timeout: the statuses
#: published while it was stopped are lost at the socket, and a reliable reader delivers the
#: newer ones only once the gap is repaired, on one of the writer's next heartbeats (Fast DDS:
#: every 3 s).  Two heartbeat periods, so that a first repair round that misses is not taken
#: for a dead detector
WAKE_GRACE = 6.0


@dataclass(frozen=True)
class Tick:
    """Decide at exchange ``k`` on ``status`` (a detector status; None: without the detector)."""

    k: int
    status: object | None


@dataclass(frozen=True)
class Resume:
    """Carry on from a previous supervisor's status ``values`` of exchange ``k``."""

    k: int
    values: dict
    source: str


@dataclass
class _Other:
    started: float
    k: int
    values: dict = field(default_factory=dict)


class SupervisorSeat:
    """The rules of the module docstring for one supervisor.

    Parameters
    ----------
    identity : str
        This supervisor's identity (node name/token) as its statuses carry it.
    started : float
        s (system clock) at which it started: the earlier of two supervisors commands.
    period_exchanges : int
        N, exchanges per control period.
    detector_timeout : float
        s of awake time without a detector status before the detector counts as stale
        (``math.inf``: never -- a supervised graph in one process, where no gap can open).
    wall_clock : callable
        Monotonic wall-clock seconds.
    """

    def __init__(self, identity: str, started: float, period_exchanges: int, detector_timeout: float = 2.0,
                 wall_clock: Callable[[], float] = time.monotonic):
        self.identity = identity
        self.started = float(started)
        self.n = int(period_exchanges)
        self.detector_timeout = float(detector_timeout)
        self._wall = wall_clock
        self.present_k = -1      #: the rotor's newest control instant (rotor/samples)
        self.detector_k = -1     #: the detector's newest status instant
        self.ticked_k = -1       #: the last instant ticked (or resumed from)
        self.joined = False      #: the histories have settled: ticking
        self.stale = False       #: ticking without the detector
        self.silence = 0.0       #: s of awake time since the last detector status
        self.others: dict[str, _Other] = {}
        #: the older supervisor this one stands by for, until it falls silent OTHER_LIVE s
        self._standby = FollowedSender(OTHER_LIVE)
        self.resumed_from: str | None = None
        self.mirror_k = -1       #: the instant of the motor's mirror the seat resumed from
        #: (level, text) lines for the node's log (and /diagnostics for "error")
        self.notes: list[tuple[str, str]] = []
        self._join_since = None
        self._pending = None     # (k, status): the newest status not yet ticked on while joining
        self._last_check = wall_clock()
        self._paused_at = -math.inf
        self._matched = True        # until the node says otherwise (on_graph): no graph, no wait
        self._others_seen_at = None  # wall s since which the graph shows another status publisher
        self._told: dict[str, float] = {}

    # -- inputs ---------------------------------------------------------------------------------
    def on_samples(self, k: int) -> list:
        """The rotor's block of control instant ``k`` arrived."""
        if k <= self.present_k:
            return []
        self.present_k = k
        if not self.joined:
            if k == 0:
                self.joined = True  # a twin starting with this supervisor: nothing to settle
            elif self._join_since is None:
                self._join_since = self._wall()
                return []
            else:
                return []
            return self._drain()
        if (self.stale and self.silence >= self.detector_timeout and k % self.n == 0 and k > self.ticked_k
                and self._commanding()):  # a detector status since resets the silence: wait for it
            self.ticked_k = k
            return [Tick(k, None)]
        return []

    def on_capture(self, k: int, status) -> list:
        """The detector's status of exchange ``k`` arrived."""
        if k > self.detector_k:
            self.detector_k = k
            self.silence = 0.0
        if self.joined and k > self.present_k:
            self.present_k = k  # the detector's instant is a block the rotor has sent
        if k <= self.ticked_k:
            return []  # decided already (a repeated history, or the instant a rejoin resumed from)
        if not self.joined:
            if self._pending is None or k > self._pending[0]:
                self._pending = (k, status)
            return []
        if k < self.present_k - LAG_PERIODS * self.n:
            return []  # history behind the present
        if not self._commanding():
            self.ticked_k = k
            return []
        self.stale = False
        self.ticked_k = k
        return [Tick(k, status)]

    def on_other(self, identity: str, started: float, k: int, values: dict) -> None:
        """A status of another supervisor on ``supervisor/status``."""
        if identity == self.identity or not identity:
            return
        other = self.others.get(identity)
        if other is None:
            other = self.others[identity] = _Other(started, k, values)
        if k >= other.k:
            other.k, other.values = k, values
        if self._older(identity, started):
            if self.standby_of != identity:  # the oldest one heard commands
                self._standby.switch(identity)
                self._note(f"standby {identity}", "error", self._standby_text(identity), force=True)
            self._standby.heard(self._wall())
        else:
            self._note(f"younger {identity}", "error",
                       f"another supervisor, {identity}, publishes supervisor/status on this twin: it started "
                       f"later and should stand by; {self.identity} keeps commanding")

    def on_mirror(self, identity: str, k: int, values: dict, idle: bool = False) -> list:
        """The motor's ``supervisor/last_status``: the last status its gate took.  ``idle``:
        the supervisor has done nothing yet (no target, no command), so a mirror that comes
        after its first ticks -- discovery of the motor's latched topic can take seconds on
        a loaded machine -- is still its past; its instants already ticked stay so."""
        if identity == self.identity or self.resumed_from is not None or k < 0:
            return []
        if self.ticked_k >= 0 and not idle:
            return []  # it has decided on its own since: its own past stands
        self.resumed_from = identity
        self.mirror_k, self.ticked_k = k, max(self.ticked_k, k)
        if self._pending is not None and self._pending[0] <= k:
            self._pending = None
        return [Resume(k, values, identity)]

    @property
    def needs_samples(self) -> bool:
        """Does the seat need the rotor's blocks now?  Until it has joined, while the
        detector is stale or has been silent :data:`SAMPLES_AFTER` s, and for
        :data:`PRESENT_AFTER_PAUSE` s after a pause of this process (the present to judge a
        backlog by).  While the detector answers, its statuses say where the twin is."""
        return (not self.joined or self.stale or self.silence >= SAMPLES_AFTER or self.detector_k < 0
                or self._wall() - self._paused_at < PRESENT_AFTER_PAUSE)

    def check(self) -> list:
        """Every 0.1 s or so: settle a join, take over from a silent supervisor, judge the detector."""
        now = self._wall()
        gap, self._last_check = now - self._last_check, now
        if gap > MAX_CHECK_GAP:  # this process was paused: what it missed comes back at the pace of DDS's
            self.silence = min(self.silence, 0.0) - WAKE_GRACE  # repairs, not at once
            self._paused_at = now
        else:
            self.silence += max(gap, 0.0)
        out = []
        if (not self.joined and self._join_since is not None and now - self._join_since >= JOIN_SETTLE
                and self._graph_settled(now)):
            self.joined = True
            out += self._drain()
        if self.standby_of is not None:
            if self._standby.silent(now):
                out += self._take_over(self.others.get(self.standby_of))
            else:  # said again every 5 s: a line published right after discovery may be lost
                self._note(f"standby {self.standby_of}", "error", self._standby_text(self.standby_of))
        if (not self.stale and self.joined and self.detector_k >= 0 and self.silence >= self.detector_timeout
                and self.present_k >= self.detector_k + self.n and self._commanding()):
            self.stale = True
            k = (self.present_k // self.n) * self.n
            if k > self.ticked_k:
                self.ticked_k = k
                out.append(Tick(k, None))
        return out

    def on_graph(self, matched: bool, other_publishers: int) -> None:
        """What the ROS graph says (every check): ``matched`` -- this supervisor's status has
        reached a subscriber (the motor's), so discovery has run; ``other_publishers`` --
        how many other publishers ``supervisor/status`` has."""
        if not self.joined:
            self._matched = bool(matched)
        if other_publishers > 0 and self._others_seen_at is None:
            self._others_seen_at = self._wall()
        elif other_publishers <= 0:
            self._others_seen_at = None

    def _graph_settled(self, now: float) -> bool:
        """May a supervisor joining a running twin tick?  Only once discovery has matched its
        status with a subscriber (at most :data:`MATCH_WAIT` s), and once it has heard another
        supervisor (then the older commands) or waited :data:`JOIN_HEAR_WAIT` s without one
        (and :data:`OTHER_LIVE` s from the graph's showing another publisher on
        ``supervisor/status`` if that came later: a dead one's leftover).  On a loaded
        machine discovery can take longer than :data:`JOIN_SETTLE`: a second supervisor must
        not decide before it can know of the first.  The motor held at the mirror it offers settles nothing: the supervisor it
        waits for may be alive and late (the motor offers its mirror 0.3 s into a hold, and
        a second supervisor's start-up on two cores delays the first that long)."""
        if not self._matched and now - self._join_since < MATCH_WAIT:
            return False  # (a twin whose motor is not supervised has no subscriber: not forever)
        if self.others:
            return True  # heard another supervisor: the older commands
        # not yet: discovery may not even show the other publisher for seconds (a second
        # supervisor here ticked 4 s after its join began and heard the first 6.7 s after)
        deadline = self._join_since + JOIN_HEAR_WAIT
        if self._others_seen_at is not None:
            deadline = max(deadline, self._others_seen_at + OTHER_LIVE)
        return now >= deadline

    @property
    def needs_others(self) -> bool:
        """Does the seat need ``supervisor/status`` read now?  While another publisher is on
        it (by the graph, :meth:`on_graph`) or another supervisor has been heard, and until
        this one has joined and commands: a supervisor joining a twin must see the one
        already there before it ticks.  Otherwise each of its own statuses would come back
        to it, 50 a second, to be dropped."""
        return (self._others_seen_at is not None or not (self.joined and self._commanding())
                or bool(self.others))

    # -- helpers --------------------------------------------------------------------------------
    @property
    def commanding(self) -> bool:
        """May this supervisor command (no earlier supervisor is live on the twin)?"""
        return self._commanding()

    @property
    def standby_of(self) -> str | None:
        """The supervisor this one stands by for (None: it commands)."""
        return self._standby.identity

    def _commanding(self) -> bool:
        return self.standby_of is None or self._standby.silent(self._wall())

    def _older(self, identity: str, started: float) -> bool:
        """Did ``identity`` start before this supervisor (ties broken by identity)?"""
        if not math.isfinite(started):
            return False
        return (started, identity) < (self.started, self.identity)

    def _standby_text(self, identity: str) -> str:
        return (f"another supervisor, {identity}, commands this twin: {self.identity} refuses to command and "
                f"stands by (it takes over should {identity} fall silent {OTHER_LIVE:g} s)")

    def _take_over(self, other) -> list:
        name = self.standby_of
        self._standby.forget()
        self._note(f"takeover {name}", "error", f"{name} has been silent {OTHER_LIVE:g} s: {self.identity} takes "
                                                 f"over the twin", force=True)
        if other is None:
            return []
        self.resumed_from = name
        self.ticked_k = max(self.ticked_k, other.k)
        return [Resume(other.k, other.values, name)]

    def _drain(self) -> list:
        pending, self._pending = self._pending, None
        if pending is None or pending[0] <= self.ticked_k:
            return []
        return self.on_capture(*pending)

    def _note(self, kind: str, level: str, text: str, force: bool = False) -> None:
        now = self._wall()
        if force or now - self._told.get(kind, -math.inf) >= 5.0:
            self._told[kind] = now
            self.notes.append((level, text))

    def take_notes(self) -> list:
        notes, self.notes = self.notes, []
        return notes
