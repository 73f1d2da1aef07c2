"""Supervisory escape control: the logic of the ``supervisor`` node.

Every control period the supervisor takes the detector's
:class:`~sommer_twin.supervision.detector.CaptureStatus`, the motor's applied command and
the speed target, and may answer with a voltage command (a piecewise-linear profile,
times relative to the instant it takes effect, as ``motor/voltage_profile`` carries
it).  Its :class:`SupervisorStatus` says the mode, target, plan and reason.

The model proposes, the measurement decides.  The supervisor is given a *model* (the
scenario it was started with); the machine it drives may differ.  The first plan comes
from the model's analyses and step transients; everything after that is decided by what
the detector measures, and what it measured is kept for the rest of the run.

Parts (each a class of its own, with its own tests)

* :class:`~.knowledge.PlantKnowledge` -- the model's zones and the edges the run's
  captures measured of the plant's (a capture the model did not predict widens a band to
  where it was seen);
* :class:`~.route.RoutePlanner` -- how to get to a goal: straight, or with a **boost**
  past the zone in the way (the plan tables of :mod:`.planning`); a target inside a band,
  or one no boost up to ``max_voltage`` reaches, is **refused** for the nearest reachable
  free speed (a band edge ``safety_margin`` outside it, the middle of a narrow gap);
* :class:`~.tracker.SpeedTracker` -- **track**: a PI controller on the measured speed
  along a ramp to the goal, its feedforward the model's hold command corrected by the
  drive's gain it learns where the rotor runs free and settled;
* :class:`~.modes.ModeMachine` -- the modes (``dip`` first when captured where the plan
  tables do not start, ``boost``, ``dwell``, ``approach``/``descend``/``hold``,
  ``stale``) and when each is over;
* :class:`Supervisor` -- carries the mode machine's decisions out: plans, counts
  **attempts** per target across recaptures (a capture in a boost fails it after
  ``attempt_time`` drive time constants with the speed not rising; one after passage at
  once; ``max_attempts`` boosts, then ``failed`` with the measured reason and the rotor
  held at a free speed -- never left captured), holds the present voltage when the
  detector is **stale**, and says a safe command for the motor to fall back to.

Every threshold is a field of :class:`~.supervisor_settings.SupervisorSettings`, with its
unit and its reason.  Commands never exceed ``max_voltage``; steps are taken by the
motor's own slew limit.  Speeds rad/s, commands V (or N·m for a torque drive), times s.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass

from ..analyses.zones import ZonePrediction, predict_zones
from ..interface.status import SUPERVISOR_FORMATS, SUPERVISOR_KEYS
from .detector import CaptureStatus
from .knowledge import TRACKING_MODES, PlantKnowledge
from .modes import CONTROL, DWELL, FAIL, GIVE_UP, MODES, REPLAN, TRACK, ModeMachine
from .reference import FreeRunningModel
from .route import Route, RoutePlanner
from .supervisor_settings import SupervisorSettings, supervisor_settings
from .tracker import SpeedTracker

__all__ = ["SupervisorSettings", "SupervisorStatus", "Supervisor", "Command", "MODES", "OUTCOMES",
           "supervisor_settings"]

OUTCOMES = ("pending", "reached", "refused", "failed")
#: the outcomes that conclude a target: its reason names the cause from then on
_CONCLUDED = ("refused", "failed")
#: detector states in which the rotor runs free (its speed says what the drive gives)
_FREE = ("none", "escaped")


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


#: the status's fields in the order of their keys (supervisor/status's values)
supervisor_fields = operator.attrgetter(*SUPERVISOR_KEYS)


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
    attempt: int = 0              #: boosts sent for the present target
    commands_sent: int = 0
    #: V (N·m): what the motor may fall back to should the supervisor fall silent -- the
    #: hold command of a safe speed below the zone it works past (the present command once
    #: it holds a goal outside every zone); NaN: nothing declared (idle)
    safe_command: float = math.nan
    identity: str = ""            #: which supervisor (node name/token): one per twin
    started: float = math.nan     #: s (system clock) at which it started: the older of two commands
    #: the last target refused at the boundary, and why (empty once a target is taken): what
    #: ``sommer-twin target`` reports instead of waiting for a confirmation that cannot come
    rejected: str = ""
    #: s (machine timing): how old the measurements were when they arrived (NaN: twin timing)
    sensor_age: float = math.nan
    #: s (machine timing): from a command step's heartbeat to the drive's measured voltage halfway there
    command_latency: float = math.nan

    def values(self) -> dict:
        """Key values for diagnostic_msgs/KeyValue (:data:`~sommer_twin.interface.status.SUPERVISOR_KEYS`)."""
        return dict(zip(SUPERVISOR_KEYS.values(), self.value_strings()))

    def value_strings(self) -> list:
        """The values of :meth:`values`, in the keys' order (each by its key's format,
        :data:`~sommer_twin.interface.status.SUPERVISOR_FORMATS`: what the node encodes)."""
        return [fmt(x) for fmt, x in zip(SUPERVISOR_FORMATS, supervisor_fields(self))]


class Supervisor:
    """Feed :meth:`tick` once per control period; it returns a :class:`Command` or None.

    Parameters
    ----------
    scenario : Scenario
        The model: zones, plan tables and hold commands come from its parameters.
    settings : SupervisorSettings, optional
    zones : ZonePrediction, optional
        Precomputed zone prediction of ``scenario``.
    """

    def __init__(self, scenario, settings: SupervisorSettings | None = None, zones: ZonePrediction | None = None):
        self.scenario = scenario
        self.zones = zones if zones is not None else predict_zones(scenario)
        self.status = SupervisorStatus(time=0.0)
        self.target = None
        self.route: Route | None = None
        self.reached_at = None
        self.history: list = []
        settings = settings or SupervisorSettings()
        #: s: the drive + rotor's slowest time constant (the model's): how fast it closes a gap
        self.tau = FreeRunningModel(scenario, 1e-3).time_constant
        #: rad/s: the machine's rated speed (``machine.rated_speed``; inf if not stated)
        self.rated_speed = float(self.scenario.rated_speed)
        #: rad/s: the fastest a target may be -- what the drive reaches at max_voltage, and never
        #: past the rated speed
        self.max_speed = min(float(self.scenario.vibration_free_speed(settings.max_voltage)), self.rated_speed)
        #: what the run measured of the plant's zones (kept across targets)
        self.knowledge = PlantKnowledge(self.zones, settings)
        #: the PI speed controller and the drive's gain
        self.tracker = SpeedTracker(scenario, self.zones, settings, self.tau)
        #: routes, refusals and free speeds over the zones as measured
        self.planner = RoutePlanner(scenario, self.knowledge, self.tracker, settings, self.rated_speed,
                                    self.max_speed)
        #: the modes and their timers
        self.modes = ModeMachine(settings, self.tau)
        self.settings = settings
        self._last_tick = None
        self._period = 0.02
        self._free_speed = math.nan   # the last speed at which the rotor ran free, whirl not growing
        self._resumed = None          # (outcome, goal) of a previous supervisor's status (resume)
        self._conclusion = ""         # the reason a target was refused or failed with, and what it holds
        self._cause = ""              # ... the cause alone
        self._episode_zone = None     # the zone the capture last acted on was one of
        self._probe_trend: list = []  # (s, ln whirl) while holding a probed target
        self._probe_decayed = math.nan  # rad/s: the highest speed a probe saw free, its whirl decaying
        #: (zone name, goal rad/s): a goal a relapse left for another zone's band, retried with its whirl watched
        self._suspect = None

    @property
    def settings(self) -> SupervisorSettings:
        return self._settings

    @settings.setter
    def settings(self, value: SupervisorSettings) -> None:
        """New settings (a node's run-time parameter) reach every part."""
        self._settings = value
        for part in (self.knowledge, self.tracker, self.planner, self.modes):
            part.settings = value

    def prepare(self) -> "Supervisor":
        """Compute every escape plan table now (step scans of the monolithic kernel, a few
        seconds on a cold cache) instead of at the first target."""
        self.planner.prepare()
        return self

    def use_plan_windows(self, windows_by_zone: dict) -> None:
        """Plan with these escape windows (zone name -> [EscapeWindow, ...]) instead of the
        scanned plan tables (to test the retries on a wrong plan)."""
        self.planner.use_windows(windows_by_zone)

    @property
    def _windows(self) -> dict:
        """The plan tables by zone name (``harness.run_supervised(plan_windows=...)`` updates
        them; :meth:`use_plan_windows` is the way to)."""
        return self.planner.windows

    def _route(self, goal: float, speed: float) -> Route:
        """The planner's route (``tests/test_machine_limits.py`` asks it of any passage)."""
        return self.planner.route(goal, speed)

    # -- the model, as measured -------------------------------------------------------------------
    def hold_command(self, speed: float) -> float:
        """The model's steady command (V or N·m) for ``speed`` rad/s, capped at max_voltage."""
        return self.tracker.hold_command(speed)

    @property
    def gain(self) -> float:
        """The drive's gain in use: measured speed / the model's speed for the command."""
        return self.tracker.gain

    @property
    def bands(self) -> dict:
        """zone name -> [low, high] rad/s: the bands as measured."""
        return self.knowledge.bands

    @property
    def observations(self) -> list[str]:
        return self.knowledge.observations

    def effective_zones(self) -> list:
        """The model's zones with the bands this run has measured (sorted by low edge)."""
        return self.knowledge.effective_zones()

    def _zone_of(self, speed: float, zones=None):
        return self.knowledge.zone_of(speed, zones)

    # -- inputs ---------------------------------------------------------------------------------
    def set_target(self, target, topic: str = "supervisor/speed_target") -> str | None:
        """Validate and take a new speed target (rad/s); returns a warning (and keeps the last
        valid target) if it is rejected -- also said on the status (``rejected``) until a
        target is taken.  The same target again changes nothing."""
        why = self.check_target(target, topic)
        self.status.rejected = why or ""
        if why:
            return why
        v = float(target)
        if self.target == v:
            return None
        self.target = v
        self.route = None
        self._probe_decayed = math.nan  # a bound of the last target's probe
        self._suspect = None
        self.status.attempt = 0
        self.status.outcome = "pending"
        self._conclusion = self._cause = ""
        self.reached_at = None
        self.modes.reset_settle()
        return None

    def check_target(self, target, topic: str) -> str | None:
        """Why ``target`` (rad/s, from ``topic``) would be rejected (one line), or None."""
        try:
            v = float(target)
        except (TypeError, ValueError):
            return f"rejected target {target!r} on {topic}: not a number; keeping {self._target_text()}"
        if not math.isfinite(v) or v < 0:
            return f"rejected target {v!r} on {topic}: must be a finite speed >= 0 rad/s; keeping {self._target_text()}"
        if v > self.rated_speed:
            return (f"rejected target {v:g} rad/s on {topic}: above the machine's rated speed {self.rated_speed:g} "
                    f"rad/s (machine.rated_speed); keeping {self._target_text()}")
        if v > self.max_speed:
            return (f"rejected target {v:g} rad/s on {topic}: beyond the {self.max_speed:.1f} rad/s the drive reaches "
                    f"at max_voltage {self.settings.max_voltage:g}; keeping {self._target_text()}")
        return None

    def resume(self, values: dict, now: float) -> str:
        """Carry on from a previous supervisor's last status (``values``: its key values, as
        :meth:`SupervisorStatus.values` writes them; ``now``: its instant, s) -- a restarted
        supervisor.  Keeps its target, outcome, attempt count and command count; the plan is
        made afresh from the next measurement (a goal it held counts as still reached if
        the rotor is still there).  Returns a one-line account."""
        def number(key, default=math.nan):
            try:
                return float(values.get(key) or default)
            except ValueError:
                return default

        st = self.status
        st.commands_sent = max(st.commands_sent, int(number(SUPERVISOR_KEYS["commands_sent"], 0)))
        st.time = now
        target = number(SUPERVISOR_KEYS["target"])
        if math.isfinite(target) and self.set_target(target, "the previous supervisor's status") is None:
            st.attempt = int(number(SUPERVISOR_KEYS["attempt"], 0))
            outcome = values.get(SUPERVISOR_KEYS["outcome"], "pending")
            st.outcome = outcome if outcome in OUTCOMES else "pending"
            self._resumed = (st.outcome, number(SUPERVISOR_KEYS["goal"]))
        command = number(SUPERVISOR_KEYS["command"])
        if math.isfinite(command):
            st.command = command
        return (f"resumed from {values.get(SUPERVISOR_KEYS['identity']) or 'a previous supervisor'}'s status of "
                f"t = {now:.3f} s: {self._target_text()}, outcome {st.outcome}, {st.commands_sent} commands sent")

    def _target_text(self) -> str:
        return "no target" if self.target is None else f"{self.target:g} rad/s"

    # -- the control step -----------------------------------------------------------------------
    def tick(self, now: float, detector: CaptureStatus | None, applied: float) -> Command | None:
        """One control period at simulated time ``now`` (s); ``applied`` is the motor's
        applied command.  ``detector`` None means no fresh detector status (stale)."""
        cmd = self._tick(now, detector, applied)
        self.status.safe_command = self._safe_command()
        return cmd

    def _safe_command(self) -> float:
        """The command to fall back to if this supervisor falls silent (see SupervisorStatus)."""
        if self.target is None or self.route is None:
            return math.nan
        st, route = self.status, self.route
        if st.mode in ("hold", "stale") and self.reached_at is not None and self._zone_of(route.goal) is None:
            return float(st.command)  # it holds a safe goal it reached (or holds still): keep holding it
        zones = self.effective_zones()
        if route.probe is not None and route.goal > route.probe.low and st.mode in ("approach", "descend", "hold",
                                                                                      "stale"):
            # past the zone in the way, probing a threshold: fall back under it, as measured so far
            probed = next(z for z in zones if z.name == route.probe.name)
            return float(self.tracker.feedforward(self.planner.safe_below(probed)))
        blocking = route.zone or next((z for z in zones if z.low <= route.goal <= z.high), None)
        if blocking is None:  # on the way to a goal no zone separates from here
            return float(self.tracker.feedforward(route.goal))
        return float(self.tracker.feedforward(self.planner.safe_below(blocking)))

    def _tick(self, now: float, detector: CaptureStatus | None, applied: float) -> Command | None:
        st = self.status
        st.time = now
        if self._last_tick is not None and now > self._last_tick:
            self._period = now - self._last_tick
        self._last_tick = now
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
            if self.route is not None:  # a goal reached (or given up) before stays so if the rotor is still there
                self._resumed = (st.outcome, st.goal)
            self.route = None  # replan from the present
        self._observe(detector)
        if self.target is None:
            return None
        if self.route is None:
            if not math.isfinite(detector.speed):
                return None  # nothing measured yet (a delayed sensor's first period): plan from a measurement
            return self._plan(now, detector, applied)
        return self._advance(now, detector, applied)

    def _observe(self, det: CaptureStatus) -> None:
        """Keep what the measurement says of the machine: where it runs free, how fast the
        drive turns it for a command (learned only while free, settled and not whirling), and
        the whirl while it holds a probed target."""
        s = self.settings
        route = self.route
        if (route is not None and route.probe is not None and self.modes.mode == "hold" and det.state != "captured"
                and math.isfinite(det.whirl) and det.whirl > 0):
            self._probe_trend.append((det.time, math.log(det.whirl)))
        else:
            self._probe_trend.clear()
        if route is not None and route.probe is not None:
            self._probe_decay(det)
        growing = math.isfinite(det.whirl_growth) and det.whirl_growth > s.whirl_growing
        if det.state in _FREE and not growing and math.isfinite(det.speed):
            self._free_speed = det.speed
        if (self.tracker.active and det.state in _FREE and not growing and self.modes.mode == "hold"
                and math.isfinite(det.acceleration) and math.isfinite(det.mean_speed) and det.mean_speed > 0
                and abs(det.acceleration) * self.tau < s.gain_steady * det.mean_speed
                and self.modes.time_in_mode(self.status.time) >= s.gain_settle * self.tau):
            self.tracker.learn_gain(det.mean_speed, self.tracker.reference.command)

    def _watchable(self, name: str):
        """The effective zone ``name`` if a goal under it can be watched for its whirl (a
        third-kind threshold, unbounded above), else None."""
        z = next((z for z in self.effective_zones() if z.name == name), None)
        return z if z is not None and z.kind == "third" and math.isinf(z.high) else None

    def _probe_decay(self, det: CaptureStatus) -> None:
        """A probe's lower bound on the threshold it probes: the highest speed (the lower of
        the period's and the window's mean) the rotor ran free at while tracking, above every
        other zone, its whirl decaying faster than ``probe_decay`` -- the instability began
        above it (:meth:`.knowledge.PlantKnowledge.learn`, ``decayed``)."""
        if not (det.state in _FREE and self.modes.mode in TRACKING_MODES and math.isfinite(det.whirl_growth)
                and det.whirl_growth < -self.settings.probe_decay and math.isfinite(det.speed)):
            return
        w = min(det.speed, det.mean_speed) if math.isfinite(det.mean_speed) else det.speed
        zones = self.effective_zones()
        probed = next((z for z in zones if z.name == self.route.probe.name), None)
        if probed is None or any(z.name != probed.name and z.low <= probed.low and
                                 w <= z.high * (1 + self.settings.learn_margin) for z in zones):
            return  # not yet clear of a zone below the threshold (a passage's whirl decays there too)
        if not math.isfinite(self._probe_decayed) or w > self._probe_decayed:
            self._probe_decayed = w

    def _plan(self, now, det: CaptureStatus, applied) -> Command | None:
        st = self.status
        st.target = self.target
        resumed, self._resumed = self._resumed, None
        if resumed is not None and resumed[0] == "failed" and math.isfinite(resumed[1]):
            # the target failed before (this supervisor's stale spell, or a restarted one's
            # predecessor) and a free speed was held: no retry
            why = self._conclusion or f"failed before the restart: holding {resumed[1]:.1f} rad/s"
            self.route = Route(resumed[1], refused=why)
            st.goal, st.outcome, st.level = resumed[1], "failed", 2
            self._conclusion = st.reason = why
            return self._track(now, det, applied, reason=why)
        route, refused = self.planner.choose(self.target, det.speed)
        if st.outcome != "failed":
            st.outcome = "refused" if refused else "pending"
            if refused:
                self._conclusion, self._cause = refused, route.refused
                st.reason = refused
        st.level = 2 if st.outcome == "failed" else 1 if refused else 0
        cmd = self._follow(now, det, applied, route, refused or self._probing(route) or "no zone in the way")
        tol = self.settings.tolerance(route.goal)
        if (route.boost is None and resumed is not None and resumed[0] == "reached"
                and abs(resumed[1] - route.goal) <= tol and st.mode == "hold" and abs(det.speed - route.goal) <= tol):
            st.outcome, self.reached_at = "reached", now  # still holding the goal it had reached
        return cmd

    def _probing(self, route: Route) -> str:
        """What a route that probes a third-kind threshold does, in words ("" for any other)."""
        if route.probe is None or route.goal <= route.probe.low:
            return ""
        return (f"probing the permanent-instability threshold {route.probe.low:.1f} rad/s ({route.probe.kind} kind, "
                f"the model's, not measured on this plant) on the way to {route.goal:.1f} rad/s: a capture measures it")

    def _follow(self, now, det, applied, route: Route, reason: str) -> Command | None:
        """Set out on ``route``: dip first if captured where the plan tables do not start,
        boost past its zone, or track its goal."""
        if self._suspect is not None and route.probe is None and \
                abs(route.goal - self._suspect[1]) <= self.settings.tolerance(self._suspect[1]):
            route.probe = self._watchable(self._suspect[0])  # a goal a relapse left: its whirl watched
        self.route = route
        self.status.goal = route.goal
        if route.boost is not None and det.state == "captured" and self._needs_dip(route.zone, det):
            return self._dip(now, det)
        if route.boost is None:
            return self._track(now, det, applied, reason=reason)
        return self._boost(now, route, route.refused or self._probing(route))

    def _needs_dip(self, zone, det) -> bool:
        """Captured: fall back below the zone before boosting?  Yes, unless the zone's escape
        is the coast-up jump of the energy balance (a first-kind lateral critical speed, freed
        by the boost itself): a developed parametric whirl is freed by no step, and the
        other plan tables are steps from below the zone."""
        model = next((z for z in self.zones.zones if z.name == zone.name), zone)
        return not (model.kind == "first" and model.escape_command is not None) or det.kind in ("second", "third")

    def _dip(self, now, det) -> Command:
        """Fall back below the zone the rotor is captured in (not the one the route crosses)."""
        zone = self.knowledge.zone_for(det.speed) if math.isfinite(det.speed) else self.route.zone
        dip = self.tracker.feedforward(zone.low) * (1 - self.settings.dip_margin)
        why = ("a parametric whirl is not freed by a step" if zone.kind in ("second", "third")
               else "the plan tables are steps from below the zone")
        self._enter("dip", now, plan=f"dip to {dip:.2f} below {zone.name} (captured at {det.speed:.1f} rad/s)",
                    reason=f"captured in {zone.label}: {why}; fall back first", dip=(zone, det.whirl))
        self.tracker.stop()
        return self._send(Command.step(dip))

    def _boost(self, now, route, refused="") -> Command:
        st = self.status
        st.attempt += 1
        self.tracker.stop()
        dwell = "cut once past" if route.prompt else f"dwell {self.settings.dwell:g} s"
        self._enter("boost", now, plan=f"boost to {route.boost:.2f} past {route.zone.name}, {dwell}, then track "
                                       f"{route.goal:.1f} rad/s (attempt {st.attempt} of {self.settings.max_attempts})",
                    reason=f"carry the rotor past {route.zone.label}" + (f"; {refused}" if refused else ""))
        return self._send(Command.step(route.boost))

    def _retrying(self) -> bool:
        """Is the route a goal a relapse left for another zone's band, tried again?"""
        route, suspect = self.route, self._suspect
        return route is not None and route.probe is not None and suspect is not None and \
            route.probe.name == suspect[0] and abs(route.goal - suspect[1]) <= self.settings.tolerance(suspect[1])

    def _watch_span(self) -> float:
        """s of holding the whirl is fitted over: ``retry_watch`` for a goal tried again, else
        ``probe_watch``."""
        return self.settings.retry_watch if self._retrying() else self.settings.probe_watch

    def _probe_growth(self) -> float:
        """1/s: the whirl's growth fitted over ``probe_watch`` s of holding a probed target
        (``retry_watch`` for a goal tried again; NaN until that long)."""
        trend = self._probe_trend
        if not trend or trend[-1][0] - trend[0][0] < self._watch_span():
            return math.nan
        n = len(trend)
        mt = sum(t for t, _ in trend) / n
        my = sum(y for _, y in trend) / n
        var = sum((t - mt) ** 2 for t, _ in trend)
        return sum((t - mt) * (y - my) for t, y in trend) / var if var > 0 else math.nan

    def _probe_grows(self, now, det, applied, growth: float) -> Command | None:
        """The probed target's whirl grows: its threshold is under the target -- learn it, and
        hold the nearest free speed under it."""
        st, route = self.status, self.route
        zone = next(z for z in self.effective_zones() if z.name == route.probe.name)
        span = self._probe_trend[-1][0] - self._probe_trend[0][0]
        retried = self._retrying()
        learned = self.knowledge.learn_growth(zone, route.goal, growth, span, now, retried)
        self._suspect = None
        self._probe_trend.clear()
        self.tracker.stop()
        self.reached_at = None
        self.modes.reset_settle()
        why = f"whirl growing at {growth:.3f}/s over {span:.0f} s while holding {route.goal:.1f} rad/s"
        st.reason = why + ("" if not learned else f" ({learned[0].describe()})")
        self.history.append((now, st.mode, st.plan, st.reason))
        if st.outcome == "reached":
            st.outcome = "pending"
        self.route = None
        return self._plan(now, det, applied)

    def _advance(self, now, det: CaptureStatus, applied) -> Command | None:
        """Carry out what the mode machine decides at this period."""
        st, route = self.status, self.route
        if route.probe is not None and self._probe_trend:
            growth = self._probe_growth()
            if math.isfinite(growth) and growth > self.settings.probe_growth:
                return self._probe_grows(now, det, applied, growth)
            if math.isfinite(growth) and self._retrying():  # a goal tried again, its whirl not growing:
                route.probe = None                             # under the threshold, no longer watched
                self._probe_trend.clear()
            elif math.isfinite(growth):  # watched long enough: slide the window
                while self._probe_trend[-1][0] - self._probe_trend[0][0] > self.settings.probe_watch:
                    self._probe_trend.pop(0)
        decision = self.modes.advance(now, det, route, applied, self._period, st.outcome)
        if decision is None:
            return None
        if decision.action == REPLAN:
            if decision.reason:  # (the dip's own end says nothing: its plan does)
                self.history.append((now, st.mode, st.plan, decision.reason))
            return self._plan(now, det, applied)
        if decision.action == FAIL:
            return self._failed_attempt(now, det, decision.reason, decision.relapse)
        if decision.action == GIVE_UP:
            return self._give_up(now, det, applied, decision.reason)
        if decision.action == DWELL:
            self._enter("dwell", now, plan=st.plan, reason=decision.reason)
            return None
        if decision.action == TRACK:
            if decision.boost_floor is not None:
                self.planner.levelled_off(route.zone.name, decision.boost_floor)
            return self._track(now, det, applied, reason=decision.reason)
        assert decision.action == CONTROL, decision
        cmd = self._control(now, det, applied)
        if self.modes.mode != "hold" and self.tracker.ramp_done(now):
            self._enter("hold", now, plan=f"hold {route.goal:.1f} rad/s (PI on the measured speed)", reason=st.reason,
                        keep_progress=True)
        if self.modes.mode == "hold":
            self._check_reached(now, det)
        return cmd

    # -- the tracking controller ----------------------------------------------------------------
    def _track(self, now, det, applied, reason) -> Command | None:
        """Start the speed tracker: a reference ramp from the present speed to the goal."""
        goal = self.route.goal
        start = det.speed if math.isfinite(det.speed) else goal
        dwelled = self.modes.mode == "dwell" and self.modes.time_in_mode(now) >= self.settings.dwell - 1e-9
        self.tracker.estimate_gain(det, dwelled)
        mode = "hold" if abs(start - goal) <= self.settings.tolerance(goal) else \
            "descend" if start > goal else "approach"
        ref = self.tracker.start(now, start, goal, applied, bumpless=mode == "approach")
        self._enter(mode, now, plan=f"track {start:.1f} -> {goal:.1f} rad/s over {ref.ramp:.1f} s, then hold "
                                    f"(PI on the measured speed, feedforward {self.tracker.feedforward(goal):.2f})",
                    reason=reason)
        return self._control(now, det, applied)

    def _control(self, now, det, applied) -> Command | None:
        """One PI step of the tracker; a command when it changes."""
        u = self.tracker.step(now, det.speed, applied, self._period)
        if u is None:
            return None
        self.status.command = u
        return self._send(Command.step(u))

    def _check_reached(self, now, det):
        st = self.status
        if self.modes.settled_at(now, det, self.route.goal) and self.reached_at is None:
            self.reached_at = self.modes.in_band_since
            if st.outcome == "pending":
                st.outcome = "reached"
                st.reason = f"holding {det.speed:.2f} rad/s"
                self.history.append((now, st.mode, st.plan, st.reason))

    # -- failures, what they teach, conclusions --------------------------------------------------
    def _failed_attempt(self, now, det, why, relapse: bool = False) -> Command | None:
        """An attempt failed on the capture ``det``: learn what it measured of the plant,
        then try again -- or, after ``max_attempts`` boosts, conclude ``failed``.  A
        ``relapse`` (the capture acted on before went on below the goal sent to since)
        shows that goal in the same zone."""
        st, s, route = self.status, self.settings, self.route
        here = self.knowledge.zone_for(det.speed) if math.isfinite(det.speed) else None
        suspect = (self._episode_zone, route.goal)
        if relapse and self._episode_zone is not None and here is not None and here.name != self._episode_zone \
                and self._suspect != suspect and self._watchable(self._episode_zone) is not None:
            # the third-kind capture acted on goes on in another zone's band: its whirl dragged
            # the rotor down into it from the goal -- from above the plant's threshold, or from
            # under it (c = 60: from 128.7 rad/s, threshold 133.2, into the parametric band at
            # 89.6).  Once, the goal is tried again with its whirl watched (``retry_watch``): a
            # whirl growing there puts the threshold under it; dragged off it again, it is in it
            learned = []
            self._suspect = suspect
        elif relapse and self._episode_zone is not None:
            zone = next(z for z in self.effective_zones() if z.name == self._episode_zone)
            learned = self.knowledge.learn_relapse(zone, route.goal, now)
        else:
            held = route.goal if self.modes.mode == "hold" else math.nan
            zone = self.knowledge.zone_for(det.speed)
            learned = self.knowledge.learn(det, st.mode, self._free_speed, held, self.tau, now, zone,
                                           probe=route.probe is not None, decayed=self._probe_decayed)
            self._episode_zone = zone.name
        self.modes.act_on(det)
        note = "; ".join(m.note for m in learned)
        if st.mode == "boost" and route.zone is not None:
            self.planner.boost_failed(route.zone.name, route.boost)
        elif route.zone is not None and route.boost is not None:  # passed, then lost: the boost did its part
            self.planner.passed_then_lost(route.zone.name)
        self.reached_at = None
        self.modes.reset_settle()
        self.tracker.stop()
        applied = st.command if math.isfinite(st.command) else 0.0
        if st.attempt >= s.max_attempts or st.outcome == "failed":  # failed already: its fallback lost too
            cause = f"{why} after {st.attempt} boost{'s' if st.attempt != 1 else ''}" + self._measured(learned, note)
            return self._conclude(now, det, applied, cause, boosts=False)
        st.reason = f"{why}: attempt {st.attempt} failed" + (f" ({note})" if note else "")
        self.history.append((now, st.mode, st.plan, st.reason))
        if st.outcome == "reached":
            st.outcome = "pending"
        self.route = None
        return self._plan(now, det, applied)

    def _give_up(self, now, det, applied, why) -> Command | None:
        """No progress for ``give_up_time`` drive time constants (``give_up_after`` s at least):
        a pending target has failed; a concluded one's fallback is given up for the nearest
        free speed no boost is needed for."""
        st = self.status
        self.modes.act_on(det)
        self.tracker.stop()
        if st.outcome in _CONCLUDED:
            route, reason = self.planner.nearest_free(self.target, det.speed, self._cause or why, boosts=False)
            self._conclusion = self.status.reason = reason
            self.history.append((now, st.mode, st.plan, f"{why}: the fallback is given up"))
            return self._follow(now, det, applied, route, reason)
        cause = f"{why} after {st.attempt} boost{'s' if st.attempt != 1 else ''}"
        growing = math.isfinite(det.whirl_growth) and det.whirl_growth > self.settings.whirl_growing
        here = det.speed if det.state in _FREE and not growing else math.nan  # where it runs free now
        return self._conclude(now, det, applied, cause, boosts=st.attempt < self.settings.max_attempts, here=here)

    def _conclude(self, now, det, applied, cause: str, boosts: bool, here: float = math.nan) -> Command | None:
        """The target has ``failed`` for ``cause``: hold the free speed nearest it (``here``,
        rad/s, where the rotor runs free now, among them)."""
        st = self.status
        st.outcome, st.level = "failed", 2
        route, reason = self.planner.nearest_free(self.target, det.speed, cause, boosts, here)
        self._conclusion, self._cause = reason, cause
        st.reason = reason
        self.history.append((now, st.mode, st.plan, reason))
        return self._follow(now, det, applied, route, reason)

    def _measured(self, learned, note: str) -> str:
        """`` (what the capture measured)``, or the newest measurement of the plant, or ``""``."""
        if learned:
            return " (" + "; ".join(m.describe() for m in learned) + ")"
        if self.knowledge.measurements:
            return f" ({self.knowledge.measurements[-1].describe()})"
        return ""

    # -- bookkeeping ------------------------------------------------------------------------------
    def _enter(self, mode, now, plan=None, reason=None, dip=None, keep_progress=False):
        """Enter ``mode``: the status says it, its plan and why.  Once the target is refused
        or failed, the status's reason stays the cause (a stale detector excepted); the
        mode's own reason goes to the history."""
        st = self.status
        st.mode = mode
        if plan is not None:
            st.plan = plan
        if reason is not None and (st.outcome not in _CONCLUDED or mode == "stale" or not self._conclusion):
            st.reason = reason
        if dip is not None:
            self.modes.enter_dip(now, *dip)
        else:
            self.modes.enter(mode, now, keep_progress)
        self.history.append((now, mode, st.plan, st.reason if reason is None else reason))

    def _send(self, cmd: Command) -> Command:
        s = self.settings
        pts = list(cmd.points)
        for i in range(1, len(pts), 2):
            pts[i] = max(-s.max_voltage, min(s.max_voltage, pts[i]))
        self.status.command = pts[-1]
        self.status.commands_sent += 1
        return Command(tuple(pts))
