"""The supervisor's mode machine: in which mode it is, and when a mode is over.

:class:`ModeMachine` keeps the supervisor's mode and the timers each mode runs on, and
decides, from one detector status per control period and the route being followed, when
the mode is over and what comes next -- a :class:`Decision`.  It commands nothing: the
:class:`~.supervisor.Supervisor` carries a decision out (plans, boosts, starts the
tracker, counts the attempt).  The modes (:data:`MODES`):

``idle``      no target.
``dip``       captured where the plan tables do not start: below the zone's capture command
              until the speed is clear below the zone and the whirl has decayed (or stopped
              growing), then plan afresh (:data:`REPLAN`).
``boost``     a step past the zone in the way.  Captured with the speed not rising for
              ``attempt_time`` drive time constants: the attempt failed (:data:`FAIL`).
              Past the zone: cut at once for a passage-only plan or before the next zone's
              edge (:data:`TRACK`), else :data:`DWELL` once up to the goal; levelled off
              short of the goal: :data:`TRACK`, with the least next boost.  Not past the
              zone after ``boost_timeout``: :data:`FAIL`.
``dwell``     at the boost past the zone for ``dwell`` s, then :data:`TRACK`; recaptured below
              the passage speed: :data:`FAIL`.
``approach``, ``descend``, ``hold``   the speed tracker follows its ramp to the goal and
              holds it (:data:`CONTROL` each period); recaptured below the goal: :data:`FAIL`
              -- and so is a capture acted on before that has gone on below the new goal,
              not rising, for ``attempt_time`` drive time constants, or a third-kind one
              that has gone on at the goal held, whatever its speed swings, for
              ``relapse_time`` (a *relapse*: the goal lies in that capture's zone too).
``stale``     no detector status: the present voltage held (the supervisor enters it).

Every mode ends.  A capture is acted on once: a capture the supervisor has failed an attempt
on (the detector still says ``captured`` while the rotor falls back) fails nothing at once
again, only as a relapse.
In the dip and while tracking, the speed must approach the mode's goal -- its distance to
it shrinking below its best so far by ``progress_step`` of the goal (or by half) -- else,
``give_up_time`` drive time constants on (at least ``give_up_after`` s), the mode has made
no progress: :data:`GIVE_UP` (a dip that has the
rotor free below the zone all the same plans afresh from there, :data:`REPLAN`).

Speeds rad/s, times s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MODES", "ModeMachine", "Decision", "REPLAN", "FAIL", "TRACK", "DWELL", "CONTROL", "GIVE_UP"]

MODES = ("idle", "dip", "boost", "dwell", "approach", "descend", "hold", "stale")

#: what a :class:`Decision` asks of the supervisor
REPLAN, FAIL, TRACK, DWELL, CONTROL, GIVE_UP = "replan", "fail", "track", "dwell", "control", "give up"
#: the modes whose goal the speed must approach (the boost and the dwell have timers of their own)
_PROGRESSING = ("dip", "approach", "descend", "hold")


@dataclass(frozen=True)
class Decision:
    """What the mode machine decided at one control period."""

    #: :data:`REPLAN`, :data:`FAIL`, :data:`TRACK`, :data:`DWELL`, :data:`CONTROL` or :data:`GIVE_UP`
    action: str
    reason: str = ""               #: why, in words (measured values in it)
    boost_floor: float | None = None  #: V (N·m): the least next boost (a boost that levelled off short)
    #: a capture already acted on goes on where the rotor was sent since: the goal lies in its zone
    relapse: bool = False


class ModeMachine:
    """The modes and their timers (module docstring).

    Parameters
    ----------
    settings : SupervisorSettings
    tau : float
        s: the drive's time constant (the model's).
    """

    def __init__(self, settings, tau: float):
        self.settings = settings
        self.tau = float(tau)
        self.mode = "idle"
        self.since = 0.0              #: s: when the present mode began
        self.captured_since = None    #: s: since when a capture in the boost has not been rising
        self.third_since = None       #: s: since when a third-kind capture acted on goes on at the goal held
        self.below_since = None       #: s: since when the dip has had the speed below the zone
        self.in_band_since = None     #: s: since when the speed has been at the goal (hold)
        self.dip_zone = None          #: the zone the dip falls back below
        self.captured_whirl = None    #: m or rad: the whirl when the dip began (None: not measured)
        #: s: the ``since`` of the capture last acted on (the detector's instant it began)
        self.acted_on = None
        self.best = None              #: rad/s: the least distance to the mode's goal so far
        self.best_since = None        #: s: when it was reached
        self._handlers = {"dip": self._dip, "boost": self._boost, "dwell": self._dwell,
                          "approach": self._tracking, "descend": self._tracking, "hold": self._tracking}

    def enter(self, mode: str, now: float, keep_progress: bool = False) -> None:
        """Enter ``mode`` at ``now``; every mode's timers start afresh -- but the progress
        toward the goal with ``keep_progress`` (the ramp's end: the same goal, held now)."""
        if mode not in MODES:
            raise ValueError(f"no such mode: {mode!r}")
        self.mode, self.since = mode, float(now)
        self.captured_since = self.below_since = self.in_band_since = self.third_since = None
        if not keep_progress:
            self.best = self.best_since = None

    def enter_dip(self, now: float, zone, whirl: float) -> None:
        """Enter the dip below ``zone`` at ``now``; ``whirl`` the captured whirl (m or rad)."""
        self.enter("dip", now)
        self.dip_zone = zone
        self.captured_whirl = whirl if math.isfinite(whirl) and whirl > 0 else None

    def time_in_mode(self, now: float) -> float:
        """s in the present mode."""
        return now - self.since

    def reset_settle(self) -> None:
        """The goal changed: time at it counts afresh."""
        self.in_band_since = None

    def new_capture(self, det) -> bool:
        """Is ``det`` a capture not acted on yet?"""
        return det.state == "captured" and (self.acted_on is None or det.since > self.acted_on)

    def act_on(self, det) -> None:
        """The supervisor acts on the capture ``det`` (if it is one): it fails nothing again."""
        if det.state == "captured":
            self.acted_on = det.since

    def goal_of_mode(self, route) -> float:
        """rad/s: the speed the present mode steers to -- clear below the zone in the dip, the
        route's goal while tracking (NaN: a mode with timers of its own)."""
        s = self.settings
        if self.mode == "dip":
            return self.dip_zone.low * (1 - s.dip_clear * s.dip_margin) if self.dip_zone is not None else math.nan
        return route.goal if self.mode in _PROGRESSING and route is not None else math.nan

    def stalled(self, now: float, det, route) -> bool:
        """Has the speed made no progress toward the mode's goal for ``give_up_time`` drive
        time constants (at least ``give_up_after`` s)?
        Progress: a distance to the goal below the best so far by ``progress_step`` of the
        goal, or by half of it; while tracking, being at the goal is progress too."""
        s = self.settings
        goal = self.goal_of_mode(route)
        if not (math.isfinite(goal) and math.isfinite(det.speed)):
            return False
        if self.mode == "dip":
            distance = max(det.speed - goal, 0.0)
        else:
            distance = max(abs(det.speed - goal) - s.tolerance(goal), 0.0)
        if self.best is None or distance < self.best - min(s.progress_step * goal, 0.5 * self.best) or \
                (distance == 0.0 and self.mode != "dip"):
            self.best, self.best_since = distance, now
            return False
        return now - self.best_since >= s.give_up_span(self.tau)

    # -- one control period -----------------------------------------------------------------------
    def advance(self, now: float, det, route, applied: float, period: float, outcome: str) -> Decision | None:
        """The decision at ``now`` on the detector status ``det`` while following ``route``
        (``applied``: the motor's applied command; ``period``: s since the last tick;
        ``outcome``: the target's outcome so far); None: the mode goes on."""
        handler = self._handlers.get(self.mode)
        if handler is None:
            return None
        decision = handler(now, det, route, applied, period, outcome)
        concluded = outcome in ("refused", "failed")
        if (decision is None or decision.action == CONTROL) and (self.mode == "dip" or not concluded) \
                and self.stalled(now, det, route):
            return self._no_progress(now, det, route)
        return decision

    def _no_progress(self, now, det, route) -> Decision:
        s = self.settings
        goal = self.goal_of_mode(route)
        zone = self.dip_zone
        if self.mode == "dip" and zone is not None and det.state != "captured" and det.speed < zone.low:
            return Decision(REPLAN, f"the dip levels off at {det.speed:.1f} rad/s, free below {zone.name}")
        where = f"clear below {zone.name}" if self.mode == "dip" and zone is not None else f"to {goal:.1f} rad/s"
        return Decision(GIVE_UP, f"no progress {where} in {s.give_up_span(self.tau):.3g} s of {self.mode} (at "
                                 f"{det.speed:.1f} rad/s)")

    def _dip(self, now, det, route, applied, period, outcome):
        s = self.settings
        zone = self.dip_zone
        below = zone is None or det.speed < zone.low * (1 - s.dip_clear * s.dip_margin)
        if not below:
            self.below_since = None
        elif self.below_since is None:
            self.below_since = now
        quiet = math.isfinite(det.whirl_growth) and det.whirl_growth <= 0 and \
            self.below_since is not None and now - self.below_since >= s.dip_quiet * self.tau
        faded = self.captured_whirl is None or det.whirl < s.dip_whirl * self.captured_whirl or quiet
        # held in a zone below the one it fell out of (the Cardan line's A under B): the plan
        # tables start from rest, below every zone, so a boost from there is in them too
        if below and faded and (det.state != "captured" or det.kind == "first"):
            return Decision(REPLAN)
        return None

    def _boost(self, now, det, route, applied, period, outcome):
        s = self.settings
        if det.state == "captured":
            rising = det.acceleration > 0 and det.closing > s.rising_closing if math.isfinite(det.closing) else False
            if self.captured_since is None or rising:
                self.captured_since = now
            elif now - self.captured_since >= s.drive_time(s.attempt_time, self.tau):
                return Decision(FAIL, f"captured at {det.speed:.1f} rad/s during the boost to {route.boost:.2f}")
            return None
        self.captured_since = None
        lead = self._lead(det, period)
        past = det.speed >= route.passage
        if past and (lead >= route.ceiling or route.prompt):
            return Decision(TRACK, f"past {route.zone.name} at {det.speed:.1f} rad/s: boost cut")
        if past and lead >= min(route.goal, route.ceiling):
            return Decision(DWELL, f"past {route.zone.name} at {det.speed:.1f} rad/s")
        stalled = math.isfinite(det.acceleration) and det.acceleration * self.tau < s.stall_rate * route.goal
        if past and stalled and self.time_in_mode(now) >= s.stall_time * self.tau:
            # short of the goal: the next boost, should this one not carry, scales up from here
            floor = applied * route.goal / det.speed * (1 + s.boost_margin) if 0 < det.speed < route.goal else None
            return Decision(TRACK, f"past {route.zone.name}, the boost levels off at {det.speed:.1f} rad/s", floor)
        if self.time_in_mode(now) > max(s.boost_timeout * self.tau, s.boost_timeout_floor):
            return Decision(FAIL, f"not past {route.zone.name} {self.time_in_mode(now):.0f} s into the boost to "
                                  f"{route.boost:.2f} (at {det.speed:.1f} rad/s)")
        return None

    def _dwell(self, now, det, route, applied, period, outcome):
        if self.new_capture(det) and det.speed < route.passage:
            return Decision(FAIL, f"recaptured at {det.speed:.1f} rad/s after passing {route.zone.name}")
        if det.state == "captured" or self._lead(det, period) >= route.ceiling or \
                self.time_in_mode(now) >= self.settings.dwell:
            return Decision(TRACK, "whirl decayed at the boost")
        return None

    def _tracking(self, now, det, route, applied, period, outcome):
        # a capture counts only where the rotor has lost its goal: a speed deficit at the goal
        # is the drive's (a model off in damping or gain), not a capture
        s = self.settings
        doing = "holding" if self.mode == "hold" else "tracking"
        lost = det.state == "captured" and det.speed < route.goal - s.tolerance(route.goal)
        if lost and self.new_capture(det):
            return Decision(FAIL, f"recaptured at {det.speed:.1f} rad/s while {doing} {route.goal:.1f} rad/s")
        if lost:  # the capture acted on goes on below the new goal: the goal is in its zone too
            rising = det.acceleration > 0 and det.closing > s.rising_closing if math.isfinite(det.closing) else False
            if self.captured_since is None or rising:
                self.captured_since = now
            elif now - self.captured_since >= s.drive_time(s.attempt_time, self.tau):
                return Decision(FAIL, f"still captured at {det.speed:.1f} rad/s while {doing} {route.goal:.1f} "
                                      "rad/s", relapse=True)
        else:
            self.captured_since = None
        # a third-kind capture acted on that goes on at the goal held since, whatever its speed
        # swings, its whirl not decaying: a whirl grown past the threshold decays once under it
        # -- this one does not, so the goal is above the plant's threshold too
        held = det.state == "captured" and det.kind == "third" and self.mode == "hold" \
            and not self.new_capture(det) and math.isfinite(det.whirl_growth) and det.whirl_growth > 0
        if not held:
            self.third_since = None
        elif self.third_since is None:
            self.third_since = now
        elif now - self.third_since >= s.drive_time(s.relapse_time, self.tau):
            return Decision(FAIL, f"still captured at {det.speed:.1f} rad/s ({det.mean_speed:.1f} over the window) "
                                  f"while {doing} {route.goal:.1f} rad/s", relapse=True)
        return Decision(CONTROL)

    def _lead(self, det, period: float) -> float:
        """rad/s: the speed extrapolated ``lead_periods`` control periods ahead (rising only)."""
        acc = det.acceleration if math.isfinite(det.acceleration) else 0.0
        return det.speed + max(acc, 0.0) * self.settings.lead_periods * period

    def settled_at(self, now: float, det, goal: float) -> bool:
        """In hold: has the speed been at ``goal`` (and not captured) for ``settle_time``?
        True from then on; time away from the goal counts afresh."""
        if abs(det.speed - goal) <= self.settings.tolerance(goal) and det.state != "captured":
            if self.in_band_since is None:
                self.in_band_since = now
            return now - self.in_band_since >= self.settings.settle_time
        self.in_band_since = None
        return False
