"""The supervisor's route planner: how to get from the present speed to a goal, or to the nearest free speed.

A :class:`Route` goes straight to its goal when no zone lies between, or with a **boost**
past the highest zone in the way: a step to a command inside an escaping window of the
model's plan tables (:mod:`.planning`: the lateral rotor's coast-up jump voltage from the
energy balance; otherwise step transients from rest that *end* past the zone, or -- the
third kind, where none does -- steps whose speed *passes* it, cut at once), held until
the rotor is past the zone (``passage``) and never into the next one (``ceiling``, the
rated speed less its margin included).

:class:`RoutePlanner` plans on the zones as measured (:class:`~.knowledge.PlantKnowledge`):
a target inside a band, or one no boost up to ``max_voltage`` reaches, is refused for the
nearest *free* speed -- a band edge ``safety_margin`` outside it (the middle of a gap
narrower than two margins) that a route reaches -- so a target above the third kind's
threshold holds just under the threshold, not below the parametric zone.  It keeps what
the boosts taught: the highest boost that failed past each zone and the least boost that
a boost levelling off short of its goal asks for.

Speeds rad/s, commands V (or N·m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .planning import EscapeWindow, cached_escape_windows, cached_passage_windows, choose_boost

__all__ = ["Route", "RoutePlanner"]


@dataclass
class Route:
    """How to get to ``goal``: directly (``zone`` None) or with a boost past ``zone``."""

    goal: float                   #: rad/s
    zone: object | None = None    #: the highest (effective) zone to cross
    boost: float | None = None    #: V (N·m): the boost command (None: no boost)
    passage: float = math.nan     #: rad/s: past the zone from here on
    ceiling: float = math.inf     #: rad/s: never boost into the next zone (its edge) or past the rating
    prompt: bool = False          #: passage-only plan: no dwell, cut the boost at once
    refused: str = ""             #: why the goal is not the target (or why it cannot be reached)
    #: the (effective) third-kind zone whose threshold, never measured on this plant, the route
    #: probes: its goal lies above the model's threshold (or under it by less than
    #: ``probe_span``: the plant's may be under the goal), a capture on the way or a whirl that
    #: grows at the goal measures the plant's
    probe: object | None = None


class RoutePlanner:
    """Routes over the zones as measured (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The model: its plan tables are scanned on it.
    knowledge : PlantKnowledge
        The model's zones and what the run measured of the plant's.
    tracker : SpeedTracker
        The hold commands, corrected by the drive's gain.
    settings : SupervisorSettings
    rated_speed, max_speed : float
        rad/s: the machine's rated speed; the fastest a target may be (what the drive
        reaches at ``max_voltage``, never past the rated speed).
    """

    def __init__(self, scenario, knowledge, tracker, settings, rated_speed: float, max_speed: float):
        self.scenario = scenario
        self.knowledge = knowledge
        self.tracker = tracker
        self.settings = settings
        self.rated_speed = float(rated_speed)
        self.max_speed = float(max_speed)
        #: zone name -> (escape windows, passage only?): the plan tables, scanned on first use
        self.windows: dict = {}
        #: zone name -> the highest boost (V) that failed past it (0: one passed, then the rotor was lost)
        self.failed_boost: dict = {}
        #: zone name -> the least next boost (V), from a boost that levelled off short of its goal
        self.boost_floor: dict = {}

    @property
    def zones(self):
        """The model's zone prediction."""
        return self.knowledge.zones

    # -- the plan tables --------------------------------------------------------------------------
    def use_windows(self, windows_by_zone: dict) -> None:
        """Plan with these escape windows (zone name -> [EscapeWindow, ...]) instead of the
        scanned ones -- to test the retries on a wrong plan."""
        self.windows.update({k: (list(v), False) for k, v in windows_by_zone.items()})

    def prepare(self) -> None:
        """Compute every plan table now (step scans of the monolithic kernel)."""
        for z in self.zones.zones:
            if math.isfinite(z.high):
                self.windows_past(z)

    def windows_past(self, zone) -> tuple[list[EscapeWindow], bool]:
        """(escaping windows of step commands past the model's ``zone``, passage only?) (cached)."""
        if zone.name not in self.windows:
            s = self.settings
            model_zone = self.knowledge.model_zone(zone.name)
            nxt = [q for q in self.zones.zones if q.low > model_zone.high]
            below = nxt[0].low * (1 - s.safety_margin) if nxt else math.inf
            above = model_zone.high * (1 + s.passage_clearance)
            prompt = False
            if model_zone.kind == "first" and model_zone.escape_command is not None:
                # the energy balance gives the coast-up jump: a boost above it escapes
                windows = [EscapeWindow(float(model_zone.escape_command), float(s.max_voltage), open=True)]
            else:
                lo = self.tracker.hold_command(model_zone.low)
                top = model_zone.high if math.isfinite(model_zone.high) else model_zone.low
                hi = min(s.max_voltage, s.scan_span * self.tracker.hold_command(top))
                windows = cached_escape_windows(self.scenario, above, below, lo, hi) if hi > lo else []
                if not windows and hi > lo and math.isfinite(below):
                    # no step ends between this zone and the next: one that passes it, cut at once
                    windows, prompt = cached_passage_windows(self.scenario, above, lo, hi), True
            self.windows[zone.name] = (list(windows), prompt)
        return self.windows[zone.name]

    # -- what the boosts taught -------------------------------------------------------------------
    def boost_failed(self, zone_name: str, boost: float) -> None:
        """A boost to ``boost`` did not carry the rotor past the zone."""
        self.failed_boost[zone_name] = max(boost, self.failed_boost.get(zone_name, 0.0))

    def passed_then_lost(self, zone_name: str) -> None:
        """A boost carried the rotor past the zone, then it was recaptured: the boost did its part."""
        self.failed_boost.setdefault(zone_name, 0.0)

    def levelled_off(self, zone_name: str, floor: float) -> None:
        """A boost levelled off short of its goal: the next one, should this not carry, at least ``floor``."""
        self.boost_floor[zone_name] = max(self.boost_floor.get(zone_name, 0.0), floor)

    # -- routes -----------------------------------------------------------------------------------
    def gap_speeds(self, zone, zones) -> tuple[float, float]:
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

    def next_boost(self, zone, windows) -> float | None:
        """The boost past ``zone``: inside the widest window, or -- after a failed one --
        ``boost_step`` above it (the next window above that, if it is closed)."""
        s = self.settings
        failed = self.failed_boost.get(zone.name)
        if failed is None:
            return choose_boost(windows, s.boost_margin, 0, s.window_depth)
        least = max(failed * (1 + s.boost_step), self.boost_floor.get(zone.name, 0.0))
        for w in sorted(windows, key=lambda w: w.low):
            if w.high < least and not w.open:
                continue
            inside = w.low + (s.boost_margin * w.low if w.open else min(s.boost_margin * w.low,
                                                                          s.window_depth * w.width))
            if inside >= least:
                return inside
            if least <= w.high or w.open:
                return least
        return least

    def route(self, goal: float, speed: float) -> Route:
        """How to get from ``speed`` to ``goal`` (rad/s) past the zones as measured."""
        s = self.settings
        zones = self.knowledge.effective_zones()
        crossing = [z for z in zones if speed < z.high and z.low < goal and math.isfinite(z.high) and z.high < goal]
        if not crossing:
            return Route(goal)
        zone = max(crossing, key=lambda z: z.high)
        passage, ceiling = self.gap_speeds(zone, zones)
        if passage >= self.rated_speed * (1 - s.safety_margin):
            return Route(goal, zone, None, passage, ceiling, False,
                         refused=f"passing {zone.label} takes the rotor to {passage:.1f} rad/s, past the machine's "
                                 f"rated speed {self.rated_speed:g} rad/s less its margin (machine.rated_speed)")
        windows, prompt = self.windows_past(zone)
        boost = self.next_boost(zone, windows) if windows or zone.name in self.failed_boost else None
        if boost is None:
            return Route(goal, zone, None, passage, ceiling, prompt,
                         refused=f"no step from rest carries the rotor past {zone.label}")
        if goal <= ceiling:  # the boost must also carry the rotor up to the goal (what it measured)
            boost = max(boost, self.tracker.hold_command(goal / self.tracker.planning_gain()) * (1 + s.boost_margin))
        if zone.name in self.failed_boost:
            boost = max(boost, self.boost_floor.get(zone.name, 0.0))
        if boost > s.max_voltage and self.failed_boost.get(zone.name, s.max_voltage) < s.max_voltage:
            # the step the failures ask for is beyond the supply, but the supply itself is
            # untried: the last boost is the supply's limit, once (a failure there refuses)
            boost = s.max_voltage
        if boost > s.max_voltage:
            return Route(goal, zone, None, passage, ceiling, prompt,
                         refused=f"the boost past {zone.label} needs {boost:.1f}, above max_voltage "
                                 f"{s.max_voltage:g}")
        return Route(goal, zone, boost, passage, ceiling, prompt)

    # -- free speeds ------------------------------------------------------------------------------
    def free_speeds(self, zones) -> list[float]:
        """Candidate free speeds (rad/s): every band edge a margin outside it (mid-gap if narrow),
        below the fastest a target may be."""
        m = self.settings.safety_margin
        out = []
        for i, z in enumerate(zones):
            below = zones[i - 1].high if i > 0 else 0.0
            out.append(max(z.low * (1 - m), 0.5 * (below + z.low)) if i > 0 else z.low * (1 - m))
            if math.isfinite(z.high):
                out.append(self.gap_speeds(z, zones)[0])
        return [c for c in out if self.knowledge.zone_of(c, zones) is None and 0 < c < self.max_speed]

    def refusal(self, target: float, zone) -> str:
        """Why ``target`` (rad/s), inside the effective ``zone``, cannot be held: the model's
        band, or the measurement that widened it to the target."""
        model = self.knowledge.model_zone(zone.name)
        edge = "low" if target < model.low else "high" if target > model.high else None
        if math.isinf(zone.high):  # above a threshold: its low edge is what a measurement says
            edge = "low"
        measured = [m for m in self.knowledge.of_zone(zone.name) if m.edge == edge]
        if math.isinf(zone.high):
            if measured:
                return f"target {target:.1f} rad/s is above the {measured[-1].describe()}"
            return (f"target {target:.1f} rad/s is above the permanent-instability threshold {zone.low:.1f} rad/s "
                    f"({zone.kind} kind)")
        if measured:
            m = measured[-1]
            return (f"target {target:.1f} rad/s lies in {zone.name} ({zone.kind} kind), its {m.edge_name} measured at "
                    f"{m.seen:.1f} rad/s (model {m.model:.1f})")
        return f"target {target:.1f} rad/s lies in {zone.label}"

    def probes(self, target: float, zone) -> bool:
        """Is ``target`` (rad/s), inside the effective ``zone``, one to probe rather than
        refuse?  Yes above a third-kind threshold the model predicts and nothing on this plant
        has measured, within ``probe_span`` of it and short of the fastest a target may be."""
        if zone.kind != "third" or math.isfinite(zone.high) or target <= zone.low:
            return False
        if any(m.edge == "low" for m in self.knowledge.of_zone(zone.name)):
            return False  # measured: the plant's own threshold decides
        model = self.knowledge.model_zone(zone.name)
        return target <= model.low * (1 + self.settings.probe_span) and target <= self.max_speed

    def watched(self, goal: float, zones):
        """The (effective) third-kind zone whose threshold, nothing on this plant has measured,
        lies above ``goal`` (rad/s) by less than ``probe_span`` of the model's: the plant's may
        be under the goal -- its whirl is watched there (None: no such zone)."""
        for z in zones:
            if z.kind == "third" and math.isinf(z.high) and z.low > goal and \
                    not any(m.edge == "low" for m in self.knowledge.of_zone(z.name)) and \
                    goal >= self.knowledge.model_zone(z.name).low * (1 - self.settings.probe_span):
                return z
        return None

    def choose(self, target: float, speed: float, boosts: bool = True) -> tuple[Route, str]:
        """(route, refusal reason) from ``speed`` to the target, or else to the nearest free
        speed a route reaches (:meth:`nearest_free`; ``boosts``: may that route boost)."""
        zones = self.knowledge.effective_zones()
        zone = self.knowledge.zone_of(target, zones)
        if zone is not None and self.probes(target, zone):
            route = self.route(target, speed)
            if not route.refused:
                route.probe = zone
                return route, ""
        if zone is None:
            route = self.route(target, speed)
            if not route.refused:
                route.probe = self.watched(target, zones)
                return route, ""
            why = f"target {target:.1f} rad/s: {route.refused}"
        else:
            why = self.refusal(target, zone)
        return self.nearest_free(target, speed, why, boosts)

    def nearest_free(self, target: float, speed: float, why: str, boosts: bool = True,
                     here: float = math.nan) -> tuple[Route, str]:
        """(route, reason): to the free speed nearest ``target`` -- above or below it, as the
        zones are measured, a route from ``speed`` reaches (within the supply and the rated
        speed; without a boost unless ``boosts``) -- and the reason: ``why`` with the speed
        it holds.  ``here`` (rad/s) is a speed the rotor runs free at now, a candidate too
        when it lies in no band."""
        zones = self.knowledge.effective_zones()
        candidates = self.free_speeds(zones)
        if math.isfinite(here) and self.knowledge.zone_of(here, zones) is None and 0 < here < self.max_speed:
            candidates.append(here)
        for c in sorted(candidates, key=lambda c: abs(c - target)):
            route = self.route(c, speed)
            if not route.refused and (boosts or route.boost is None):
                route.refused = why
                route.probe = self.watched(c, zones)
                return route, f"{why}: holding {c:.1f} rad/s, the nearest free speed"
        low = zones[0].low * (1 - self.settings.safety_margin)
        return Route(low, refused=why), f"{why}: no free speed above reachable, holding {low:.1f} rad/s"

    def safe_below(self, zone) -> float:
        """The highest free speed below ``zone`` (an effective zone; None: the lowest)."""
        zones = self.knowledge.effective_zones()
        low = zone.low if zone is not None else zones[0].low
        below = [c for c in self.free_speeds(zones) if c < low]
        return max(below) if below else zones[0].low * (1 - self.settings.safety_margin)
