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

Plans (docs/supervision.md has the reasoning)

* **refuse** a target inside a zone's band -- the model's, or one the run has *observed*
  (a capture the model did not predict extends the band to where it was seen) -- or one
  no boost up to ``max_voltage`` carries the rotor to.  The rotor is then steered to the
  nearest *reachable* safe speed: a band edge ``safety_margin`` outside it (the middle of
  a gap narrower than two margins), reachable meaning a boost can carry it there, so a
  target above the third kind's threshold holds just under the threshold, not below the
  parametric zone.
* **boost** when a zone lies between the speed and the goal: a step to a command well
  inside an escaping window of the model (the lateral rotor's coast-up jump voltage from
  the energy balance; otherwise step transients from rest that *end* past the zone,
  :func:`~sommer_twin.supervision.planning.escape_windows`, or, where none does -- the
  third kind -- steps whose speed *passes* the zone at all,
  :func:`~sommer_twin.supervision.planning.passage_windows`), held only until the rotor
  is past the zone (and never into the next one: the boost is cut before the speed,
  extrapolated over two control periods, reaches the next zone's edge), then a
  ``dwell`` there so the whirl dies out (none for a passage-only plan).
* **dip first** when the rotor is captured in a zone of the second kind: a developed
  parametric whirl is not freed by any step (measured up to 300 V), so the supervisor
  drops below the zone's capture command until the speed is below the zone and the
  whirl has decayed, then boosts.  A first-kind capture is freed by the boost itself.
* **track**: from the end of the boost (or at once when no zone is in the way) a PI
  speed controller on the measured speed follows a reference ramp from the present
  speed to the goal over one drive time constant (at least 1 s), then holds the goal:
  feedforward = the model's hold command of goal / gain, where the gain (measured speed
  over the model's speed for the applied command) is learned whenever the rotor runs
  free and settled; proportional and integral action on the measured speed take out
  what the model gets wrong (``control_gain`` x the model's slope, reset time = the
  drive's time constant).  Commands go out as steps, one per control period at most.
* **attempts**, counted per target across recaptures: a boost is judged on the drive's
  own time scale -- a capture that lasts ``attempt_time`` drive time constants (at least
  1 s) with the speed not rising fails it; a capture after passage (in the dwell,
  descent or hold) fails it at once.  The next boost is ``boost_step`` above the failed
  one (or the next model window above that).  After ``max_attempts`` boosts the outcome
  is ``failed`` with the measured reason, and the rotor is held at the nearest safe
  speed below every zone it was seen captured in -- never left captured.
* **stale detector**: no status for ``detector_timeout`` (the node measures it) stops any
  ramp and holds the present voltage with an ERROR.

Commands never exceed ``max_voltage``; steps are taken by the motor's own slew limit.
Speeds rad/s, commands V (or N·m for a torque drive), times s.
"""
from __future__ import annotations

import dataclasses
import math
import operator
from dataclasses import dataclass

from ..analyses.zones import ZonePrediction, predict_zones
from ..interface.status import SUPERVISOR_FORMATS, SUPERVISOR_KEYS
from ..physics.parameter_set import ParameterError
from .detector import CaptureStatus
from .planning import EscapeWindow, cached_escape_windows, cached_passage_windows, choose_boost
from .reference import FreeRunningModel

__all__ = ["SupervisorSettings", "SupervisorStatus", "Supervisor", "Command", "MODES", "OUTCOMES",
           "supervisor_settings"]

MODES = ("idle", "dip", "boost", "dwell", "approach", "descend", "hold", "stale")
OUTCOMES = ("pending", "reached", "refused", "failed")
#: detector states in which the rotor runs free (its speed says what the drive gives)
_FREE = ("none", "escaped")


@dataclass(frozen=True)
class SupervisorSettings:
    """Supervisor tuning (SI; fractions dimensionless)."""

    speed_tolerance: float = 0.01   #: reached: within this fraction of the target (and 0.5 rad/s)
    settle_time: float = 2.0        #: s within tolerance before the target counts as reached
    safety_margin: float = 0.03     #: fraction kept outside a band edge for a safe speed
    boost_margin: float = 0.05      #: fraction above an escaping window's low edge
    dwell: float = 1.0              #: s at the boost once past the zone
    dip_margin: float = 0.1         #: dip to this fraction below a zone's capture command
    dip_whirl: float = 0.01         #: dip until the whirl is below this fraction of its captured value
    max_attempts: int = 4           #: boosts per target
    boost_step: float = 0.15        #: the next boost this fraction above a failed one
    attempt_time: float = 3.0       #: drive time constants a capture in a boost may last, not rising
    control_gain: float = 0.7       #: PI proportional gain, in units of the model's hold slope
    max_voltage: float = 5000.0     #: V (or N·m): the motor's max_voltage
    max_slew_v_per_s: float = 1.0e5  #: V/s: the motor's slew limit
    detector_timeout: float = 2.0   #: s without a detector status before the supervisor holds

    def __post_init__(self):
        for name in ("speed_tolerance", "safety_margin", "boost_margin", "dip_margin", "dip_whirl", "boost_step"):
            v = getattr(self, name)
            if not (0.0 < v < 1.0):
                raise ParameterError(f"supervisor {name} must be in (0, 1), got {v!r}")
        for name in ("settle_time", "dwell", "attempt_time", "control_gain", "max_voltage", "max_slew_v_per_s",
                     "detector_timeout"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(f"supervisor {name} must be > 0, got {v!r}")
        if int(self.max_attempts) < 1:
            raise ParameterError(f"supervisor max_attempts must be >= 1, got {self.max_attempts!r}")


def supervisor_settings(scenario, max_voltage: float | None = None, max_slew_v_per_s: float = 1.0e5,
                        **settings) -> SupervisorSettings:
    """The settings a supervisor of ``scenario``'s machine runs with: ``max_voltage``
    defaults to the machine's supply limit (and may not exceed it), as the motor's does;
    ``settings`` are any other :class:`SupervisorSettings` fields.  The supervisor node,
    ``sommer-twin warm`` and the ROS-free loop all build them here, so the plan tables a
    warm-up caches are the ones a node looks up."""
    supply = scenario.supply_limit
    value = supply if max_voltage is None else float(max_voltage)
    if value > supply * (1 + 1e-12):
        raise ParameterError(f"max_voltage {value:g} {scenario.command_unit} is above the machine's supply limit "
                             f"{supply:g} {scenario.command_unit} ({scenario.supply_limit_key})")
    return SupervisorSettings(max_voltage=value, max_slew_v_per_s=float(max_slew_v_per_s), **settings)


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


@dataclass
class _Route:
    """How to get to ``goal``: directly (``zone`` None) or with a boost past ``zone``."""

    goal: float
    zone: object | None = None    # the highest (effective) zone to cross
    boost: float | None = None
    passage: float = math.nan     # rad/s: past the zone from here on
    ceiling: float = math.inf     # rad/s: never boost into the next zone (its edge)
    prompt: bool = False          # passage-only plan: no dwell, cut the boost at once
    refused: str = ""             # why the goal is not the target (or why it cannot be reached)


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
        self.settings = settings or SupervisorSettings()
        self.zones = zones if zones is not None else predict_zones(scenario)
        self.status = SupervisorStatus(time=0.0)
        self.target = None
        self.route: _Route | None = None
        self.reached_at = None
        self.history: list = []
        #: s: the drive + rotor's slowest time constant (the model's): how fast it closes a gap
        self.tau = FreeRunningModel(scenario, 1e-3).time_constant
        self._windows = {}            # zone name -> (escape windows, passage only?)
        # what the run measured about the machine (kept across targets)
        self.bands = {z.name: [z.low, z.high] for z in self.zones.zones}  #: effective zone bands, rad/s
        self._effective = None  # (the bands, the effective zones built from them)
        self.observations: list[str] = []
        self.gain = 1.0               #: measured speed / the model's speed for the applied command
        self._measured_gain = None
        self._failed_boost = {}       # zone name -> the highest boost that failed
        self._boost_floor = {}        # zone name -> the least next boost, from a boost that levelled off short
        self._mode_since = 0.0
        self._last_tick = None
        self._period = 0.02
        self._captured_since = None
        self._captured_whirl = None
        self._below_since = None
        self._dip_zone = None
        self._free_speed = math.nan   # the last speed at which the rotor ran free, whirl not growing
        self._in_band_since = None
        self._ctl = None              # the tracking controller's state
        self._resumed = None          # (outcome, goal) of a previous supervisor's status (resume)
        #: rad/s: the machine's rated speed (``machine.rated_speed``; inf if not stated)
        self.rated_speed = float(self.scenario.rated_speed)
        #: rad/s: the fastest a target may be -- what the drive reaches at max_voltage, and never
        #: past the rated speed
        self.max_speed = min(float(self.scenario.vibration_free_speed(self.settings.max_voltage)), self.rated_speed)

    def prepare(self) -> "Supervisor":
        """Compute every escape plan table now (step scans of the monolithic kernel, a few
        seconds on a cold cache) instead of at the first target."""
        for z in self.zones.zones:
            if math.isfinite(z.high):
                self._windows_past(z)
        return self

    # -- the model ------------------------------------------------------------------------------
    def hold_command(self, speed: float) -> float:
        """The model's steady command (V or N·m) for ``speed`` rad/s, capped at max_voltage."""
        return min(self.zones.hold_command(max(speed, 1e-6)), self.settings.max_voltage)

    def _feedforward(self, speed: float) -> float:
        """The model's hold command for ``speed`` corrected by the measured gain."""
        return self.hold_command(speed / self.gain)

    def _slope(self, speed: float) -> float:
        """d command / d speed of the corrected hold curve at ``speed`` (V·s/rad, > 0)."""
        d = max(0.01 * speed, 0.05)
        lo, hi = self._feedforward(max(speed - d, 1e-3)), self._feedforward(speed + d)
        slope = (hi - lo) / (2 * d) if speed > d else hi / (speed + d)
        return slope if slope > 0 and math.isfinite(slope) else self.hold_command(speed + 1.0) / (speed + 1.0)

    def _model_speed(self, command: float, near: float) -> float:
        """The speed the model holds with ``command`` (the hold curve inverted near ``near``)."""
        w = max(near, 1e-3)
        for _ in range(8):
            f = self.hold_command(w) - command
            d = max(0.005 * w, 0.05)
            df = (self.hold_command(w + d) - self.hold_command(max(w - d, 1e-3))) / (2 * d)
            if not (df > 0 and math.isfinite(df)):
                return math.nan
            step = f / df
            w = max(w - step, 1e-3)
            if abs(step) < 1e-6 * w:
                break
        return w

    def effective_zones(self) -> list:
        """The model's zones with the bands this run has observed (sorted by low edge)."""
        key = (id(self.zones), *(v for z in self.zones.zones for v in self.bands[z.name]))
        if self._effective is None or self._effective[0] != key:  # rebuilt only when a band has moved
            out = [dataclasses.replace(z, low=min(z.low, self.bands[z.name][0]),
                                       high=max(z.high, self.bands[z.name][1])) for z in self.zones.zones]
            self._effective = (key, sorted(out, key=lambda z: z.low))
        return list(self._effective[1])

    def _zone_of(self, speed: float, zones=None):
        """The (effective) zone whose band contains ``speed``, or None."""
        for z in zones if zones is not None else self.effective_zones():
            if z.low <= speed <= z.high:
                return z
        return None

    def _windows_past(self, zone):
        """(escaping windows of step commands past the model's ``zone``, passage only?) (cached)."""
        if zone.name not in self._windows:
            s = self.settings
            model_zone = next(z for z in self.zones.zones if z.name == zone.name)
            nxt = [q for q in self.zones.zones if q.low > model_zone.high]
            below = nxt[0].low * (1 - s.safety_margin) if nxt else math.inf
            above = model_zone.high * 1.01
            prompt = False
            if model_zone.kind == "first" and model_zone.escape_command is not None:
                # the energy balance gives the coast-up jump: a boost above it escapes
                windows = [EscapeWindow(float(model_zone.escape_command), float(s.max_voltage), open=True)]
            else:
                lo = self.hold_command(model_zone.low)
                top = model_zone.high if math.isfinite(model_zone.high) else model_zone.low
                hi = min(s.max_voltage, 3.0 * self.hold_command(top))
                windows = cached_escape_windows(self.scenario, above, below, lo, hi) if hi > lo else []
                if not windows and hi > lo and math.isfinite(below):
                    # no step ends between this zone and the next: one that passes it, cut at once
                    windows, prompt = cached_passage_windows(self.scenario, above, lo, hi), True
            self._windows[zone.name] = (list(windows), prompt)
        return self._windows[zone.name]

    # -- plans ----------------------------------------------------------------------------------
    def _gap_speeds(self, zone, zones):
        """(passage speed past ``zone``, ceiling below the next zone) in rad/s.  The rated
        speed is a ceiling too: a boost is cut before the rotor, extrapolated, reaches
        ``(1 - safety_margin) x rated_speed``."""
        m = self.settings.safety_margin
        rated = self.rated_speed * (1 - m)
        nxt = [q for q in zones if q.low > zone.high]
        if not nxt:
            return zone.high * (1 + m), rated
        top = nxt[0].low
        if top * (1 - m) <= zone.high * (1 + m):  # a narrow gap: meet in the middle
            mid = 0.5 * (zone.high + top)
            return mid, min(mid, rated)
        return zone.high * (1 + m), min(top * (1 - m), rated)

    def _next_boost(self, zone, windows) -> float | None:
        s = self.settings
        failed = self._failed_boost.get(zone.name)
        if failed is None:
            return choose_boost(windows, s.boost_margin, 0)
        least = max(failed * (1 + s.boost_step), self._boost_floor.get(zone.name, 0.0))
        for w in sorted(windows, key=lambda w: w.low):
            if w.high < least and not w.open:
                continue
            inside = w.low + (s.boost_margin * w.low if w.open else min(s.boost_margin * w.low, 0.4 * w.width))
            if inside >= least:
                return inside
            if least <= w.high or w.open:
                return least
        return least

    def _route(self, goal: float, speed: float) -> _Route:
        """How to get from ``speed`` to ``goal`` (rad/s) past the effective zones."""
        s = self.settings
        zones = self.effective_zones()
        crossing = [z for z in zones if speed < z.high and z.low < goal and math.isfinite(z.high) and z.high < goal]
        if not crossing:
            return _Route(goal)
        zone = max(crossing, key=lambda z: z.high)
        passage, ceiling = self._gap_speeds(zone, zones)
        if passage >= self.rated_speed * (1 - s.safety_margin):
            return _Route(goal, zone, None, passage, ceiling, False,
                          refused=f"passing {zone.label} takes the rotor to {passage:.1f} rad/s, past the machine's "
                                  f"rated speed {self.rated_speed:g} rad/s less its margin (machine.rated_speed)")
        windows, prompt = self._windows_past(zone)
        boost = self._next_boost(zone, windows) if windows or zone.name in self._failed_boost else None
        if boost is None:
            return _Route(goal, zone, None, passage, ceiling, prompt,
                          refused=f"no step from rest carries the rotor past {zone.label}")
        if goal <= ceiling:  # the boost must also carry the rotor up to the goal (what it measured)
            gain = self._measured_gain if self._measured_gain is not None else self.gain
            boost = max(boost, self.hold_command(goal / gain) * (1 + s.boost_margin))
        if zone.name in self._failed_boost:
            boost = max(boost, self._boost_floor.get(zone.name, 0.0))
        if boost > s.max_voltage:
            return _Route(goal, zone, None, passage, ceiling, prompt,
                          refused=f"the boost past {zone.label} needs {boost:.1f}, above max_voltage "
                                  f"{s.max_voltage:g}")
        return _Route(goal, zone, boost, passage, ceiling, prompt)

    def _safe_speeds(self, zones):
        """Candidate safe speeds: every band edge a margin outside it (mid-gap if narrow)."""
        m = self.settings.safety_margin
        out = []
        for i, z in enumerate(zones):
            below = zones[i - 1].high if i > 0 else 0.0
            out.append(max(z.low * (1 - m), 0.5 * (below + z.low)) if i > 0 else z.low * (1 - m))
            if math.isfinite(z.high):
                out.append(self._gap_speeds(z, zones)[0])
        return [c for c in out if self._zone_of(c, zones) is None and 0 < c < self.max_speed]

    def _choose_goal(self, target: float, speed: float):
        """(route, refusal reason) to the target, or else to the nearest reachable safe speed."""
        zones = self.effective_zones()
        zone = self._zone_of(target, zones)
        if zone is None:
            route = self._route(target, speed)
            if not route.refused:
                return route, ""
            why = f"target {target:.1f} rad/s: {route.refused}"
        else:
            seen = [o for o in self.observations if o.startswith(zone.name + ":")]
            model = next(z for z in self.zones.zones if z.name == zone.name)
            if math.isinf(zone.high):
                why = (f"target {target:.1f} rad/s is above the permanent-instability threshold "
                       f"{zone.low:.1f} rad/s ({zone.kind} kind)")
            else:
                why = f"target {target:.1f} rad/s lies in {zone.label}: it cannot be held"
            if seen and not model.low <= target <= model.high:
                why += f" (observed: {seen[-1].split(': ', 1)[1]})"
        for c in sorted(self._safe_speeds(zones), key=lambda c: abs(c - target)):
            route = self._route(c, speed)
            if not route.refused:
                route.refused = why
                return route, why + f"; holding the nearest safe speed {c:.1f} rad/s"
        low = zones[0].low * (1 - self.settings.safety_margin)
        route = _Route(low, refused=why)
        return route, why + f"; no safe speed above reachable, holding {low:.1f} rad/s"

    def _safe_below(self, zone) -> float:
        """The highest safe speed below ``zone`` (an effective zone; None: the lowest)."""
        zones = self.effective_zones()
        low = zone.low if zone is not None else zones[0].low
        below = [c for c in self._safe_speeds(zones) if c < low]
        return max(below) if below else zones[0].low * (1 - self.settings.safety_margin)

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
        self.status.attempt = 0
        self.status.outcome = "pending"
        self.reached_at = None
        self._in_band_since = None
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
            st.outcome = outcome if outcome in ("pending", "reached", "refused", "failed") else "pending"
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
        blocking = route.zone or next((z for z in zones if z.low <= route.goal <= z.high), None)
        if blocking is None:  # on the way to a goal no zone separates from here
            return float(self._feedforward(route.goal))
        return float(self._feedforward(self._safe_below(blocking)))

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
        """Keep what the measurement says of the machine: where it runs free, and how fast the
        drive turns it for a command (learned only while free, settled and not whirling)."""
        growing = math.isfinite(det.whirl_growth) and det.whirl_growth > 0.5
        if det.state in _FREE and not growing and math.isfinite(det.speed):
            self._free_speed = det.speed
        if (self._ctl is not None and det.state in _FREE and not growing and self.status.mode == "hold"
                and math.isfinite(det.acceleration) and math.isfinite(det.mean_speed) and det.mean_speed > 0
                and abs(det.acceleration) * self.tau < 0.002 * det.mean_speed
                and self._mode_time() >= 2.0 * self.tau):
            self._learn_gain(det.mean_speed, self._ctl["u"])

    def _learn_gain(self, speed: float, command: float) -> None:
        """The rotor runs free and steady at ``speed`` with ``command``: keep the ratio to the
        model's speed for that command (used from the next plan on)."""
        model = self._model_speed(command, speed)
        if math.isfinite(model) and model > 0:
            self._measured_gain = min(1.5, max(0.6, speed / model))

    def _mode_time(self) -> float:
        return self.status.time - self._mode_since

    def _plan(self, now, det: CaptureStatus, applied) -> Command | None:
        st = self.status
        st.target = self.target
        resumed, self._resumed = self._resumed, None
        if resumed is not None and resumed[0] == "failed" and math.isfinite(resumed[1]):
            # the previous supervisor gave up and held a safe speed: a restart does not retry
            self.route = _Route(resumed[1], refused="failed before the restart")
            st.goal, st.outcome, st.level = resumed[1], "failed", 2
            return self._track(now, det, applied, reason=f"failed before the restart; holding {resumed[1]:.1f} "
                                                         "rad/s below the zone")
        route, refused = self._choose_goal(self.target, det.speed)
        self.route = route
        st.goal = route.goal
        if st.outcome != "failed":
            st.outcome = "refused" if refused else "pending"
        st.level = 2 if st.outcome == "failed" else 1 if refused else 0
        if route.boost is not None and det.state == "captured" and self._needs_dip(route.zone, det):
            return self._dip(now, det)
        if route.boost is None:
            cmd = self._track(now, det, applied, reason=refused or "no zone in the way")
            tol = max(self.settings.speed_tolerance * route.goal, 0.5)
            if (resumed is not None and resumed[0] == "reached" and abs(resumed[1] - route.goal) <= tol
                    and st.mode == "hold" and abs(det.speed - route.goal) <= tol):
                st.outcome, self.reached_at = "reached", now  # still holding the goal it had reached
            return cmd
        return self._boost(now, route, refused)

    def _needs_dip(self, zone, det) -> bool:
        """Captured: fall back below the zone before boosting?  Yes, unless the zone's escape
        is the coast-up jump of the energy balance (a first-kind lateral critical speed, freed
        by the boost itself): a developed parametric whirl is freed by no step, and the
        other plan tables are steps from below the zone."""
        model = next((z for z in self.zones.zones if z.name == zone.name), zone)
        return not (model.kind == "first" and model.escape_command is not None) or det.kind in ("second", "third")

    def _dip(self, now, det) -> Command:
        """Fall back below the zone the rotor is captured in (not the one the route crosses)."""
        zones = self.effective_zones()
        zone = (self._zone_of(det.speed, zones) or next((z for z in zones if z.name == det.zone), None)
                or self.route.zone)
        dip = self._feedforward(zone.low) * (1 - self.settings.dip_margin)
        self._dip_zone = zone
        self._captured_whirl = det.whirl if math.isfinite(det.whirl) and det.whirl > 0 else None
        self._below_since = None
        why = ("a parametric whirl is not freed by a step" if zone.kind in ("second", "third")
               else "the plan tables are steps from below the zone")
        self._enter("dip", now, plan=f"dip to {dip:.2f} below {zone.name} (captured at {det.speed:.1f} rad/s)",
                    reason=f"captured in {zone.label}: {why}; fall back first")
        self._ctl = None
        return self._send(Command.step(dip))

    def _boost(self, now, route, refused="") -> Command:
        st = self.status
        st.attempt += 1
        self._captured_since = None
        self._ctl = None
        dwell = "cut once past" if route.prompt else f"dwell {self.settings.dwell:g} s"
        self._enter("boost", now, plan=f"boost to {route.boost:.2f} past {route.zone.name}, {dwell}, then track "
                                       f"{route.goal:.1f} rad/s (attempt {st.attempt} of {self.settings.max_attempts})",
                    reason=f"carry the rotor past {route.zone.label}" + (f"; {refused}" if refused else ""))
        return self._send(Command.step(route.boost))

    def _advance(self, now, det: CaptureStatus, applied) -> Command | None:
        s, st, route = self.settings, self.status, self.route
        mode = st.mode
        lead = det.speed + max(det.acceleration if math.isfinite(det.acceleration) else 0.0, 0.0) * 2 * self._period
        if mode == "dip":
            zone = self._dip_zone
            below = zone is None or det.speed < zone.low * (1 - 0.5 * s.dip_margin)
            if not below:
                self._below_since = None
            elif self._below_since is None:
                self._below_since = now
            quiet = math.isfinite(det.whirl_growth) and det.whirl_growth <= 0 and \
                self._below_since is not None and now - self._below_since >= 2.0 * self.tau
            faded = self._captured_whirl is None or det.whirl < s.dip_whirl * self._captured_whirl or quiet
            # held in a zone below the one it fell out of (the Cardan line's A under B): the plan
            # tables start from rest, below every zone, so a boost from there is in them too
            if below and faded and (det.state != "captured" or det.kind == "first"):
                return self._plan(now, det, applied)
            return None
        if mode == "boost":
            if det.state == "captured":
                rising = det.acceleration > 0 and det.closing > 0.15 if math.isfinite(det.closing) else False
                if self._captured_since is None or rising:
                    self._captured_since = now
                elif now - self._captured_since >= max(s.attempt_time * self.tau, 1.0):
                    return self._failed_attempt(now, det, f"captured at {det.speed:.1f} rad/s during the boost to "
                                                          f"{route.boost:.2f}")
                return None
            self._captured_since = None
            past = det.speed >= route.passage
            if past and (lead >= route.ceiling or route.prompt):
                return self._track(now, det, applied, reason=f"past {route.zone.name} at {det.speed:.1f} rad/s: "
                                                             "boost cut")
            if past and lead >= min(route.goal, route.ceiling):
                self._enter("dwell", now, plan=st.plan, reason=f"past {route.zone.name} at {det.speed:.1f} rad/s")
                return None
            stalled = math.isfinite(det.acceleration) and det.acceleration * self.tau < 0.01 * route.goal
            if past and stalled and self._mode_time() >= self.tau:
                # short of the goal: the next boost, should this one not carry, scales up from here
                if det.speed < route.goal and det.speed > 0:
                    self._boost_floor[route.zone.name] = max(self._boost_floor.get(route.zone.name, 0.0),
                                                             applied * route.goal / det.speed * (1 + s.boost_margin))
                return self._track(now, det, applied, reason=f"past {route.zone.name}, the boost levels off at "
                                                             f"{det.speed:.1f} rad/s")
            if self._mode_time() > max(12.0 * self.tau, 20.0):
                return self._failed_attempt(now, det, f"not past {route.zone.name} {self._mode_time():.0f} s into "
                                                      f"the boost to {route.boost:.2f} (at {det.speed:.1f} rad/s)")
            return None
        if mode == "dwell":
            if det.state == "captured" and det.speed < route.passage:
                return self._failed_attempt(now, det, f"recaptured at {det.speed:.1f} rad/s after passing "
                                                      f"{route.zone.name}")
            if det.state == "captured" or lead >= route.ceiling or self._mode_time() >= s.dwell:
                return self._track(now, det, applied, reason="whirl decayed at the boost")
            return None
        if mode in ("approach", "descend", "hold"):
            # a capture counts only where the rotor has lost its goal: a speed deficit at the goal
            # is the drive's (a model off in damping or gain), not a capture
            tol = max(s.speed_tolerance * route.goal, 0.5)
            if det.state == "captured" and st.outcome != "failed" and det.speed < route.goal - tol:
                return self._failed_attempt(now, det, f"recaptured at {det.speed:.1f} rad/s while "
                                                      f"{'holding' if mode == 'hold' else 'tracking'} "
                                                      f"{route.goal:.1f} rad/s")
            cmd = self._control(now, det, applied)
            if mode != "hold" and now - self._ctl["t0"] >= self._ctl["ramp"]:
                self._enter("hold", now, plan=f"hold {route.goal:.1f} rad/s (PI on the measured speed)",
                            reason=st.reason)
            if st.mode == "hold":
                self._check_reached(now, det)
            return cmd
        return None

    # -- the tracking controller ----------------------------------------------------------------
    def _track(self, now, det, applied, reason) -> Command | None:
        """Start the PI controller: a reference ramp from the present speed to the goal."""
        goal = self.route.goal
        start = det.speed if math.isfinite(det.speed) else goal
        if self._measured_gain is not None:
            self.gain = self._measured_gain
        dwelled = self.status.mode == "dwell" and self._mode_time() >= self.settings.dwell - 1e-9
        if (det.state in _FREE and math.isfinite(det.speed_ratio) and math.isfinite(det.free_speed)
                and det.free_speed > 0 and math.isfinite(det.command)):
            # the rotor has run free past the zone for the dwell (or the free reference has
            # settled on this command): speed over the model's free run is the drive's gain
            steady = self.scenario.vibration_free_speed(det.command)
            growing = math.isfinite(det.whirl_growth) and det.whirl_growth > 0.0
            settled = math.isfinite(steady) and abs(det.free_speed - steady) < 0.02 * steady
            if not growing and (settled or dwelled):
                self.gain = min(1.3, max(0.7, det.speed_ratio if dwelled and not settled else
                                         det.speed / self._model_speed(det.command, det.speed)))
        ramp = max(self.tau, 1.0)
        mode = "hold" if abs(start - goal) <= max(self.settings.speed_tolerance * goal, 0.5) else \
            "descend" if start > goal else "approach"
        # on the way up, take over bumplessly from a boost that levelled off below the goal:
        # the command it needed there says more about the machine than the model's hold
        integral = applied - self._feedforward(start) if mode == "approach" and math.isfinite(applied) and \
            applied > self._feedforward(start) else 0.0
        self._ctl = {"t0": now, "start": start, "ramp": ramp, "integral": integral, "u": applied}
        self._enter(mode, now, plan=f"track {start:.1f} -> {goal:.1f} rad/s over {ramp:.1f} s, then hold "
                                    f"(PI on the measured speed, feedforward {self._feedforward(goal):.2f})",
                    reason=reason)
        self._in_band_since = None
        return self._control(now, det, applied)

    def _control(self, now, det, applied) -> Command | None:
        """One PI step: feedforward of the reference (the corrected hold command plus the
        torque that accelerates the rotor along the ramp, slope x tau x d ref/dt), and
        proportional and integral action on the measured speed."""
        s, c, goal = self.settings, self._ctl, self.route.goal
        frac = min(1.0, (now - c["t0"]) / c["ramp"]) if c["ramp"] > 0 else 1.0
        ref = c["start"] + (goal - c["start"]) * frac
        rate = (goal - c["start"]) / c["ramp"] if frac < 1.0 else 0.0
        speed = det.speed if math.isfinite(det.speed) else ref
        slope = self._slope(ref)
        kp = s.control_gain * slope
        ki = kp / max(self.tau, 1e-3)
        error = ref - speed
        ff = self._feedforward(ref)
        integral = c["integral"] + ki * error * self._period
        u = ff + slope * self.tau * rate + kp * error + integral
        lo, hi = 0.5 * ff, min(2.0 * ff + 1e-9, s.max_voltage)
        if u > hi or u < lo:  # anti-windup: keep the integral where the command saturates
            u = min(max(u, lo), hi)
            integral = c["integral"]
        c["integral"] = integral
        c["u"] = u
        if abs(u - applied) <= 1e-4 * max(1.0, abs(applied)):
            return None
        self.status.command = u
        return self._send(Command.step(u))

    def _check_reached(self, now, det):
        s, st, route = self.settings, self.status, self.route
        tol = max(s.speed_tolerance * route.goal, 0.5)
        if abs(det.speed - route.goal) <= tol and det.state != "captured":
            if self._in_band_since is None:
                self._in_band_since = now
            if now - self._in_band_since >= s.settle_time and self.reached_at is None:
                self.reached_at = self._in_band_since
                if st.outcome == "pending":
                    st.outcome = "reached"
                    st.reason = f"holding {det.speed:.2f} rad/s"
                    self.history.append((now, st.mode, st.plan, st.reason))
        else:
            self._in_band_since = None

    # -- failures and what they teach -----------------------------------------------------------
    def _learn(self, det, mode) -> str:
        """Widen the band the rotor was captured in to what was measured; returns the note."""
        zones = self.effective_zones()
        zone = self._zone_of(det.speed, zones) or min(zones, key=lambda z: min(abs(z.low - det.speed),
                                                                              abs(z.high - det.speed)))
        band = self.bands[zone.name]
        notes = []
        steady = math.isfinite(det.acceleration) and abs(det.acceleration) * self.tau < 0.02 * det.speed
        if steady and det.speed < band[0] * (1 - 0.02):  # held below the band the model predicts
            band[0] = det.speed * (1 - 0.02)
            notes.append(f"captured at {det.speed:.1f} rad/s, below {zone.name}'s predicted {zone.low:.1f} rad/s")
        if mode in ("dwell", "approach", "descend", "hold") and math.isfinite(self._free_speed) \
                and self._free_speed > band[1] and math.isfinite(band[1]):
            band[1] = self._free_speed  # recaptured from above: unstable up to where it last ran free
            notes.append(f"recaptured from {self._free_speed:.1f} rad/s, above {zone.name}'s predicted "
                         f"{zone.high:.1f} rad/s")
        for n in notes:
            self.observations.append(f"{zone.name}: {n}")
        return "; ".join(notes)

    def _failed_attempt(self, now, det, why) -> Command | None:
        st, s, route = self.status, self.settings, self.route
        learned = self._learn(det, st.mode)
        if st.mode == "boost" and route.zone is not None:
            self._failed_boost[route.zone.name] = max(route.boost, self._failed_boost.get(route.zone.name, 0.0))
        elif route.zone is not None and route.boost is not None:  # passed, then lost: the boost did its part
            self._failed_boost.setdefault(route.zone.name, 0.0)
        self.reached_at = None
        self._in_band_since = None
        self._ctl = None
        if st.attempt >= s.max_attempts:
            st.outcome, st.level = "failed", 2
            zone = route.zone or self._zone_of(det.speed)
            goal = self._safe_below(zone)
            reason = f"{why} after {st.attempt} boost{'s' if st.attempt != 1 else ''}" + \
                     (f" ({learned})" if learned else "") + f"; holding {goal:.1f} rad/s below the zone"
            self.route = _Route(goal, refused=reason)
            st.goal = goal
            self.history.append((now, st.mode, st.plan, reason))
            st.reason = reason
            return self._track(now, det, st.command if math.isfinite(st.command) else 0.0, reason)
        st.reason = f"{why}: attempt {st.attempt} failed" + (f" ({learned})" if learned else "")
        self.history.append((now, st.mode, st.plan, st.reason))
        if st.outcome == "reached":
            st.outcome = "pending"
        self.route = None
        return self._plan(now, det, st.command if math.isfinite(st.command) else 0.0)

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
