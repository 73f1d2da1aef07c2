"""Supervisory escape control: the logic of the ``supervisor`` node.

Every control period the supervisor takes the detector's
:class:`~sommer_twin.supervision.detector.CaptureStatus`, the motor's applied command and
the speed target, and may answer with a voltage command (a piecewise-linear profile,
times relative to the instant it takes effect, as ``motor/voltage_profile`` carries
it).  Its :class:`SupervisorStatus` says the mode, target, plan and reason.

Plans (per kind; the README has the reasoning)

* **refuse** a target the machine cannot hold: inside a zone's band (a lateral critical
  speed's unreachable band, a Cardan resonance band, the parametric instability
  interval) or at/above the third kind's permanent threshold.  It then holds the
  nearest safe speed: the closest band edge, ``safety_margin`` outside it, that it can
  reach.
* **step** straight to the hold command when no zone lies between the speed and the
  goal, or when the hold command itself carries the rotor through them (it is at
  least ``boost_margin`` above the escape command).
* **boost, dwell, descend** otherwise: step to a boost command well inside an escaping
  window (the lateral rotor's coast-up jump voltage from the energy balance; for the
  other models the windows of step transients from rest,
  :func:`~sommer_twin.supervision.planning.escape_windows`), dwell there for
  ``dwell`` s once past the zone so the whirl dies out, then descend along the upper
  branch to the hold command (which may lie below the escape command: Section 5 holds
  130 rad/s at 65 V after a boost past 83.1 V).
* **dip first** when the rotor is captured in a zone of the second kind: a parametric
  whirl, once developed, is not freed by any voltage step (measured up to 300 V), so
  the supervisor drops below the zone's capture command until the speed is below the
  zone and the whirl has decayed, then boosts.  A first-kind capture is freed by the
  boost itself (the coast-up jump).
* **retry**: when the detector reports a capture during a boost, dwell or descent (the
  step-from-rest outcome is not monotonic in the command for some parameters), the
  attempt failed: it dips, takes the next boost candidate and tries again, up to
  ``max_attempts``; then it reports ``failed`` and holds.
* **watch**: while holding, a new capture (e.g. after a voltage dip by someone else)
  starts the escape again.
* **stale detector**: no status for ``detector_timeout`` (the node measures it in wall
  time) stops any ramp and holds the present voltage with an ERROR.

Commands never exceed ``max_voltage``; steps are taken by the motor's own slew limit.
Speeds rad/s, commands V (or N·m for a torque drive), times s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..analyses.zones import ZonePrediction, predict_zones
from ..physics.parameter_set import ParameterError
from .detector import CaptureStatus
from .planning import cached_escape_windows, choose_boost

__all__ = ["SupervisorSettings", "SupervisorStatus", "Supervisor", "Command", "MODES"]

MODES = ("idle", "hold", "dip", "boost", "dwell", "descend", "failed", "stale")


@dataclass(frozen=True)
class SupervisorSettings:
    """Supervisor tuning (SI; fractions dimensionless)."""

    speed_tolerance: float = 0.01   #: reached: within this fraction of the target (and 0.5 rad/s)
    settle_time: float = 2.0        #: s within tolerance before the target counts as reached
    safety_margin: float = 0.03     #: fraction kept outside a band edge for a refused target
    boost_margin: float = 0.05      #: fraction above an escaping window's low edge
    dwell: float = 1.0              #: s at the boost once past the zone
    dip_margin: float = 0.1         #: dip to this fraction below a zone's capture command
    dip_whirl: float = 0.01         #: dip until the whirl is below this fraction of its captured value
    max_attempts: int = 4
    trim_gain: float = 0.7          #: holding: command x (goal / speed)^gain once settled off the goal
    max_voltage: float = 5000.0     #: V (or N·m): the motor's max_voltage
    max_slew_v_per_s: float = 1.0e5  #: V/s: the motor's slew limit
    detector_timeout: float = 2.0   #: s without a detector status before the supervisor holds

    def __post_init__(self):
        for name in ("speed_tolerance", "safety_margin", "boost_margin", "dip_margin", "dip_whirl"):
            v = getattr(self, name)
            if not (0.0 < v < 1.0):
                raise ParameterError(f"supervisor {name} must be in (0, 1), got {v!r}")
        for name in ("settle_time", "dwell", "max_voltage", "max_slew_v_per_s", "detector_timeout"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(f"supervisor {name} must be > 0, got {v!r}")
        if int(self.max_attempts) < 1:
            raise ParameterError(f"supervisor max_attempts must be >= 1, got {self.max_attempts!r}")


@dataclass(frozen=True)
class Command:
    """A voltage command: ``[t0, v0, t1, v1, ...]``, times relative to when it takes effect."""

    points: tuple

    @classmethod
    def step(cls, value: float) -> "Command":
        return cls((0.0, float(value)))

    @classmethod
    def ramp(cls, start: float, end: float, duration: float) -> "Command":
        return cls((0.0, float(start), max(float(duration), 0.0), float(end)))

    @property
    def final(self) -> float:
        return self.points[-1]


@dataclass
class SupervisorStatus:
    """What the supervisor says at one instant (SI)."""

    time: float
    mode: str = "idle"
    target: float = math.nan      #: rad/s, the requested speed
    goal: float = math.nan        #: rad/s, what it steers to (the target, or the nearest safe speed)
    outcome: str = "pending"      #: "pending", "reached", "refused", "failed"
    plan: str = ""
    reason: str = ""
    level: int = 0                #: 0 OK, 1 WARN, 2 ERROR
    command: float = math.nan     #: V (N·m), the command it last set (final value)
    attempt: int = 0
    commands_sent: int = 0

    def values(self) -> dict:
        def f(x):  # not known: an empty value, never "nan"
            return "" if isinstance(x, float) and math.isnan(x) else f"{x:.6g}" if isinstance(x, float) else str(x)

        return {"mode": self.mode, "target_rad_s": f(self.target), "goal_rad_s": f(self.goal),
                "outcome": self.outcome, "plan": self.plan, "reason": self.reason, "command": f(self.command),
                "attempt": str(self.attempt), "commands_sent": str(self.commands_sent)}


@dataclass
class _Route:
    goal: float
    hold: float
    boost: float | None
    zone: object | None        # the highest zone to cross (None: direct)
    refused: str = ""


class Supervisor:
    """Feed :meth:`tick` once per control period; it returns a :class:`Command` or None.

    Parameters
    ----------
    scenario : Scenario
    settings : SupervisorSettings, optional
    zones : ZonePrediction, optional
        Precomputed zone prediction of ``scenario``.
    """

    def __init__(self, scenario, settings: SupervisorSettings | None = None, zones: ZonePrediction | None = None):
        self.scenario = scenario
        self.settings = settings or SupervisorSettings()
        self.zones = zones if zones is not None else predict_zones(scenario)
        self.status = SupervisorStatus(time=0.0)
        self.target = None
        self.route: _Route | None = None
        self._mode_since = 0.0
        self._in_band_since = None
        self._captured_whirl = None
        self._windows = {}
        self.reached_at = None
        self._tau = None
        self.history: list = []
        s = self.settings
        self.max_speed = self._free_speed(s.max_voltage)

    def prepare(self) -> "Supervisor":
        """Compute every escape plan table now (step scans of the monolithic kernel, a few
        seconds on a cold cache) instead of at the first target."""
        for z in self.zones.zones:
            if math.isfinite(z.high):
                self._windows_past(z)
        self._descent_time()
        return self

    # -- analyses -----------------------------------------------------------------------------
    def _free_speed(self, command: float) -> float:
        return float(self.scenario.vibration_free_speed(command))

    def hold_command(self, speed: float) -> float:
        return min(self.zones.hold_command(speed), self.settings.max_voltage)

    def _unholdable(self, speed: float):
        """The zone whose band makes ``speed`` impossible to hold, or None."""
        for z in self.zones.zones:
            if z.low <= speed <= z.high:
                return z
        return None

    def _windows_past(self, zone):
        """Escaping windows of step commands past ``zone`` (cached)."""
        if zone.name not in self._windows:
            s = self.settings
            nxt = [q for q in self.zones.zones if q.low > zone.high]
            below = nxt[0].low * (1 - s.safety_margin) if nxt else math.inf
            if zone.kind == "first" and zone.escape_command is not None:
                # the energy balance gives the coast-up jump: a boost above it escapes
                windows = [_window(zone.escape_command, s.max_voltage)]
            else:
                lo = self.hold_command(zone.low)
                hi = min(s.max_voltage, 3.0 * self.hold_command(zone.high if math.isfinite(zone.high) else zone.low))
                windows = cached_escape_windows(self.scenario, zone.high * 1.01, below, lo, hi) if hi > lo else []
            self._windows[zone.name] = windows
        return self._windows[zone.name]

    def _route(self, goal: float, speed: float) -> _Route:
        """How to get from ``speed`` to ``goal`` (rad/s)."""
        s = self.settings
        hold = self.hold_command(goal)
        crossing = [z for z in self.zones.zones if speed < z.high and z.low < goal and math.isfinite(z.high)
                    and z.high < goal]
        if not crossing:
            return _Route(goal, hold, None, None)
        zone = max(crossing, key=lambda z: z.high)
        windows = self._windows_past(zone)
        boost = choose_boost(windows, s.boost_margin, self.status.attempt)
        if boost is None:
            return _Route(goal, hold, None, zone, refused=f"no step from rest carries the rotor past {zone.label}")
        boost = min(boost, s.max_voltage)
        if any(w.low * (1 + s.boost_margin) <= hold <= w.high for w in windows) and self.status.attempt == 0:
            return _Route(goal, hold, None, zone)  # the hold command itself escapes
        return _Route(goal, hold, boost, zone)

    def _safe_goal(self, target: float, speed: float):
        """(goal, refusal reason): the target, or the nearest reachable safe speed."""
        s = self.settings
        zone = self._unholdable(target)
        if zone is None:
            return target, ""
        why = (f"target {target:.1f} rad/s is above the permanent-instability threshold {zone.low:.1f} rad/s "
               f"({zone.kind} kind)" if math.isinf(zone.high)
               else f"target {target:.1f} rad/s lies in {zone.label}: it cannot be held")
        candidates = []
        for z in self.zones.zones:  # every band edge, a margin outside it
            candidates.append(z.low * (1 - s.safety_margin))
            if math.isfinite(z.high):
                candidates.append(z.high * (1 + s.safety_margin))
        candidates = [c for c in candidates if self._unholdable(c) is None and 0 < c < self.max_speed]
        for c in sorted(candidates, key=lambda c: abs(c - target)):
            if not self._route(c, speed).refused:
                return c, why + f"; holding the nearest safe speed {c:.1f} rad/s"
        return None, why + "; no safe speed reachable"

    # -- inputs ---------------------------------------------------------------------------------
    def set_target(self, target, topic: str = "supervisor/speed_target") -> str | None:
        """Validate and take a new speed target (rad/s); returns a warning (and keeps the last
        valid target) if it is rejected."""
        try:
            v = float(target)
        except (TypeError, ValueError):
            return f"rejected target {target!r} on {topic}: not a number; keeping {self._target_text()}"
        if not math.isfinite(v) or v < 0:
            return f"rejected target {v!r} on {topic}: must be a finite speed >= 0 rad/s; keeping {self._target_text()}"
        if v > self.max_speed:
            return (f"rejected target {v:g} rad/s on {topic}: beyond the {self.max_speed:.1f} rad/s the drive reaches "
                    f"at max_voltage {self.settings.max_voltage:g}; keeping {self._target_text()}")
        self.target = v
        self.route = None
        self.status.attempt = 0
        self.reached_at = None
        self._in_band_since = None
        return None

    def _target_text(self) -> str:
        return "no target" if self.target is None else f"{self.target:g} rad/s"

    # -- the control step -----------------------------------------------------------------------
    def tick(self, now: float, detector: CaptureStatus | None, applied: float) -> Command | None:
        """One control period at simulated time ``now`` (s); ``applied`` is the motor's
        applied command.  ``detector`` None means no fresh detector status (stale)."""
        st = self.status
        st.time = now
        if detector is None:
            if st.mode != "stale":
                st.level = 2
                if self.target is None:  # not controlling: nothing to stop, the motor's schedule stands
                    self._enter("stale", now, plan="-", reason="no capture/status from the detector")
                    return None
                self._enter("stale", now, plan=f"hold {applied:.2f}",
                            reason="no capture/status from the detector: ramp stopped, holding the present voltage")
                return self._send(Command.step(applied))
            return None
        if st.mode == "stale":
            self._enter("hold" if self.route else "idle", now, reason="detector back")
            st.level = 0
            self.route = None  # replan from the present
        if self.target is None:
            return None
        if self.route is None:
            return self._plan(now, detector, applied)
        return self._advance(now, detector, applied)

    def _plan(self, now, det: CaptureStatus, applied) -> Command | None:
        st = self.status
        goal, refused = self._safe_goal(self.target, det.speed)
        st.target = self.target
        if goal is None:
            st.outcome, st.level = "refused", 1
            self.route = _Route(math.nan, applied, None, None, refused)
            self._enter("hold", now, plan=f"hold {applied:.2f}", reason=refused)
            return None
        route = self._route(goal, det.speed)
        if route.refused:
            st.outcome, st.level = "refused", 1
            safe, why = self._safe_goal(det.speed * 0.999, det.speed) if self._unholdable(det.speed) else (det.speed, "")
            self.route = _Route(det.speed, applied, None, None, route.refused)
            self._enter("hold", now, plan=f"hold {applied:.2f}", reason=f"target {self.target:.1f} rad/s: {route.refused}")
            return None
        route.refused = refused
        self.route = route
        st.goal = goal
        st.outcome = "refused" if refused else "pending"
        st.level = 1 if refused else 0
        if det.state == "captured" and det.kind == "second" and route.zone is not None:
            return self._dip(now, det)
        if route.boost is None:
            self._enter("hold", now, plan=f"step to {route.hold:.2f} (hold {goal:.1f} rad/s)",
                        reason=refused or "no zone in the way, or the hold command itself escapes")
            return self._send(Command.step(route.hold))
        return self._boost(now, route)

    def _dip(self, now, det) -> Command:
        zone = self.route.zone or self.zones.zone_at(det.speed, 0.05)
        dip = self.hold_command(zone.low) * (1 - self.settings.dip_margin)
        self._captured_whirl = det.whirl if math.isfinite(det.whirl) and det.whirl > 0 else None
        self._enter("dip", now, plan=f"dip to {dip:.2f} below {zone.name} (captured at {det.speed:.1f} rad/s)",
                    reason=f"captured in {zone.label}: a parametric whirl is not freed by a step; fall back first")
        return self._send(Command.step(dip))

    def _boost(self, now, route) -> Command:
        self._enter("boost", now, plan=f"boost to {route.boost:.2f}, dwell {self.settings.dwell:g} s, "
                                       f"descend to {route.hold:.2f} (attempt {self.status.attempt + 1})",
                    reason=f"carry the rotor past {route.zone.label}" + (f"; {route.refused}" if route.refused else ""))
        return self._send(Command.step(route.boost))

    def _advance(self, now, det: CaptureStatus, applied) -> Command | None:
        s, st, route = self.settings, self.status, self.route
        mode = st.mode
        zone = route.zone
        in_mode = now - self._mode_since
        if mode == "dip":
            below = zone is None or det.speed < zone.low * (1 - 0.5 * s.dip_margin)
            faded = self._captured_whirl is None or det.whirl < s.dip_whirl * self._captured_whirl
            if below and faded and det.state != "captured":
                route = self._route(route.goal, det.speed)
                route.refused = self.route.refused
                self.route = route
                if route.boost is None:
                    self._enter("hold", now, plan=f"step to {route.hold:.2f}", reason="below the zone, whirl decayed")
                    return self._send(Command.step(route.hold))
                return self._boost(now, route)
            return None
        if mode == "boost":
            if det.state == "captured" and in_mode > 0.5:
                return self._failed_attempt(now, det, "captured again during the boost")
            if zone is None or (det.speed > zone.high * (1 + s.safety_margin) and det.state != "captured"):
                self._enter("dwell", now, plan=st.plan, reason=f"past {zone.name if zone else 'the zone'} at "
                                                                 f"{det.speed:.1f} rad/s")
            return None
        if mode == "dwell":
            if det.state == "captured":
                return self._failed_attempt(now, det, "captured again during the dwell")
            if in_mode >= s.dwell:
                tau = self._descent_time()
                self._enter("descend", now, plan=f"descend {route.boost:.2f} -> {route.hold:.2f} over {tau:.1f} s",
                            reason="whirl decayed at the boost")
                return self._send(Command.ramp(applied, route.hold, tau))
            return None
        if mode == "descend":
            if det.state == "captured":
                return self._failed_attempt(now, det, "captured again during the descent")
            if in_mode >= self._descent_time():
                self._enter("hold", now, plan=f"hold {route.hold:.2f} ({route.goal:.1f} rad/s)", reason="descended")
            return None
        if mode == "hold":
            self._check_reached(now, det)
            trim = self._trim(now, det, applied)
            if trim is not None:
                return trim
            if det.state == "captured" and route.zone is not None and st.outcome != "failed" and det.speed < route.goal:
                st.attempt = 0
                self.route = None
                st.outcome = "refused" if route.refused else "pending"
                st.reason = f"re-captured in {det.zone} at {det.speed:.1f} rad/s: escaping again"
                return self._plan(now, det, applied)
            if det.state == "captured" and route.zone is None and st.outcome == "pending" and det.speed < route.goal:
                # captured on a direct step (not expected from the plan): escape it
                self.route = None
                return self._plan(now, det, applied)
            return None
        return None

    def _trim(self, now, det, applied) -> Command | None:
        """Holding off the goal once settled: scale the command by (goal/speed)^gain.

        The hold command is the analyses' vibration-free (or energy-balance) value; the
        small vibration the rotor keeps off resonance (the Cardan joints' harmonics) costs
        some speed, which this removes.  Bounded to the commands that hold 0.9-1.1 x the
        goal, so a trim never walks the rotor into a neighbouring zone.
        """
        s, route = self.settings, self.route
        if not math.isfinite(route.goal) or det.state in ("captured", "escaping") or not math.isfinite(det.acceleration):
            return None
        tau = self._descent_time()
        tol = max(s.speed_tolerance * route.goal, 0.5)
        settled = abs(det.acceleration) * 3.0 * tau < 0.25 * tol and now - self._mode_since >= 3.0 * tau
        speed = det.mean_speed if math.isfinite(det.mean_speed) else det.speed
        if not settled or abs(speed - route.goal) < 0.3 * tol or speed <= 0:
            return None
        lo, hi = sorted((self.hold_command(0.9 * route.goal), self.hold_command(1.1 * route.goal)))
        new = min(max(applied * (route.goal / speed) ** s.trim_gain, lo), hi, s.max_voltage)
        if abs(new - applied) < 1e-6 * max(1.0, abs(applied)):
            return None
        route.hold = new
        self._enter("hold", now, plan=f"hold {new:.2f} ({route.goal:.1f} rad/s, trimmed)",
                    reason=f"settled at {speed:.2f} rad/s: trim {applied:.2f} -> {new:.2f}")
        return self._send(Command.step(new))

    def _descent_time(self) -> float:
        """s: one time constant of the drive and rotor (at least 0.5 s)."""
        if self._tau is None:
            from .reference import FreeRunningModel

            self._tau = max(0.5, FreeRunningModel(self.scenario, 1e-3).time_constant)
        return self._tau

    def _failed_attempt(self, now, det, why) -> Command | None:
        st = self.status
        st.attempt += 1
        if st.attempt >= self.settings.max_attempts:
            st.outcome, st.level = "failed", 2
            self._enter("failed", now, plan=f"hold {self.route.hold:.2f}",
                        reason=f"{why}; gave up after {st.attempt} attempts")
            self.mode = "failed"
            return self._send(Command.step(min(self.route.hold, self.hold_command(det.speed))))
        st.reason = f"{why}: attempt {st.attempt} failed, changing the plan"
        if det.kind == "second" or (self.route.zone is not None and self.route.zone.kind == "second"):
            return self._dip(now, det)
        route = self._route(self.route.goal, det.speed)
        route.refused = self.route.refused
        self.route = route
        if route.boost is None:
            return None
        return self._boost(now, route)

    def _check_reached(self, now, det):
        s, st, route = self.settings, self.status, self.route
        if not math.isfinite(route.goal):
            return
        tol = max(s.speed_tolerance * route.goal, 0.5)
        if abs(det.speed - route.goal) <= tol and det.state != "captured":
            if self._in_band_since is None:
                self._in_band_since = now
            if now - self._in_band_since >= s.settle_time and self.reached_at is None:
                self.reached_at = self._in_band_since
                if st.outcome == "pending":
                    st.outcome = "reached"
                    st.reason = f"holding {det.speed:.2f} rad/s"
        else:
            self._in_band_since = None

    # -- bookkeeping ------------------------------------------------------------------------------
    def _enter(self, mode, now, plan=None, reason=None):
        st = self.status
        st.mode = mode
        if plan is not None:
            st.plan = plan
        if reason is not None:
            st.reason = reason
        self._mode_since = now
        self.history.append((now, mode, st.plan, st.reason))

    def _send(self, cmd: Command) -> Command:
        s = self.settings
        pts = list(cmd.points)
        for i in range(1, len(pts), 2):
            pts[i] = max(-s.max_voltage, min(s.max_voltage, pts[i]))
        self.status.command = pts[-1]
        self.status.commands_sent += 1
        return Command(tuple(pts))


def _window(low, high):
    from .planning import EscapeWindow

    return EscapeWindow(float(low), float(high), open=True)
