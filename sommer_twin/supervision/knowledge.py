"""What a supervised run has measured of its plant: the zone edges its captures showed.

The supervisor starts from the model's zones (:func:`~sommer_twin.analyses.zones.predict_zones`
of the scenario it is given) and never from the plant's -- it cannot know them.  Every
capture the detector reports is a measurement of the plant: a rotor held steady below a
predicted band shows the band's capture edge lower than predicted; a rotor that ran free at
a speed and was then recaptured shows the band reaching up to that speed.
:class:`PlantKnowledge` keeps each as an :class:`EdgeMeasurement` -- the zone, the edge, the
speed it was seen at and the model's value beside it -- and gives the zones with those
edges (:meth:`PlantKnowledge.effective_zones`), which the route planner plans with for the
rest of the run.  Bands only widen -- a measurement never narrows what the model predicts --
but for a third-kind threshold the supervisor probed (:meth:`PlantKnowledge.learn`, ``probe``).

Speeds rad/s, times s.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..analyses.zones import ZonePrediction

__all__ = ["EdgeMeasurement", "PlantKnowledge", "TRACKING_MODES"]

#: the supervisor's modes in which the rotor was past a zone, running free at a goal
TRACKING_MODES = ("dwell", "approach", "descend", "hold")


@dataclass(frozen=True)
class EdgeMeasurement:
    """One capture, read as a measured edge of one of the plant's zones."""

    zone: str        #: the zone's name ("parametric", "permanent", "1FW", ...)
    kind: str        #: its kind of Sommerfeld effect
    edge: str        #: "low" or "high"
    value: float     #: rad/s: the edge as it is now taken to be
    seen: float      #: rad/s: the speed the capture showed it at
    model: float     #: rad/s: the model's value of that edge
    time: float      #: s: when
    note: str        #: what was seen, in words

    @property
    def edge_name(self) -> str:
        """"threshold" for a third-kind band's low edge, else "low edge" or "high edge"."""
        return "threshold" if self.kind == "third" and self.edge == "low" else f"{self.edge} edge"

    @property
    def name(self) -> str:
        """``third-kind threshold``, ``parametric's high edge``."""
        return "third-kind threshold" if self.edge_name == "threshold" else f"{self.zone}'s {self.edge_name}"

    def describe(self) -> str:
        """One line: ``third-kind threshold measured at 136.1 rad/s (model 151.9)``."""
        return f"{self.name} measured at {self.seen:.1f} rad/s (model {self.model:.1f})"


class PlantKnowledge:
    """The model's zones and what the run has measured of the plant's (module docstring).

    Parameters
    ----------
    zones : ZonePrediction
        The model's zones.
    settings : SupervisorSettings
        ``learn_margin`` and ``steady_rate`` decide what a capture shows.
    """

    def __init__(self, zones: ZonePrediction, settings):
        self.zones = zones
        self.settings = settings
        #: zone name -> [low, high] rad/s: the bands as measured so far (the model's to start)
        self.bands = {z.name: [z.low, z.high] for z in zones.zones}
        self.measurements: list[EdgeMeasurement] = []
        self._effective = None  # (the bands, the effective zones built from them)

    # -- reading it -------------------------------------------------------------------------------
    def model_zone(self, name: str):
        """The model's zone of that name."""
        return next(z for z in self.zones.zones if z.name == name)

    def effective_zones(self) -> list:
        """The model's zones with the bands this run has measured (sorted by low edge)."""
        key = (id(self.zones), *(v for z in self.zones.zones for v in self.bands[z.name]))
        if self._effective is None or self._effective[0] != key:  # rebuilt only when a band has moved
            out = [dataclasses.replace(z, low=self.bands[z.name][0],  # (raised only by a probe)
                                       high=max(z.high, self.bands[z.name][1])) for z in self.zones.zones]
            self._effective = (key, sorted(out, key=lambda z: z.low))
        return list(self._effective[1])

    def zone_of(self, speed: float, zones=None):
        """The (effective) zone whose band contains ``speed`` (rad/s), or None."""
        for z in zones if zones is not None else self.effective_zones():
            if z.low <= speed <= z.high:
                return z
        return None

    @property
    def observations(self) -> list[str]:
        """Every measurement as ``"<zone>: <what was seen>"``, oldest first."""
        return [f"{m.zone}: {m.note}" for m in self.measurements]

    def of_zone(self, name: str) -> list[EdgeMeasurement]:
        """The measurements of one zone, oldest first."""
        return [m for m in self.measurements if m.zone == name]

    def describe(self, zone) -> str:
        """``zone`` (an effective zone) in words, with what was measured of it beside the
        model's values: ``parametric (second kind) 89.6-135.0 rad/s, its high edge measured
        at 135.0 rad/s (model 126.2)``."""
        latest = {m.edge: m for m in self.of_zone(zone.name)}  # the newest of each edge
        if not latest:
            return zone.label
        return zone.label + ", " + " and ".join(f"its {m.edge_name} measured at {m.seen:.1f} rad/s (model "
                                                f"{m.model:.1f})" for m in latest.values())

    # -- what a capture teaches -------------------------------------------------------------------
    def zone_for(self, speed: float, zones=None):
        """The (effective) zone a capture at ``speed`` (rad/s) is one of: the band it lies in,
        else the zone whose capture edge -- its low edge or its capture speed, where a
        captured rotor sits (nothing is held at a band's high edge, Section 5.4) -- is
        nearest.  A rotor held above the parametric band but short of the predicted threshold
        is held at the plant's threshold, not at the parametric band's top."""
        zones = self.effective_zones() if zones is None else zones
        inside = self.zone_of(speed, zones)
        if inside is not None:
            return inside
        return min(zones, key=lambda z: min(abs(z.low - speed), abs(z.capture_speed - speed)))

    def learn(self, det, mode: str, free_speed: float, held: float, tau: float, now: float,
              zone=None, probe: bool = False, decayed: float = math.nan) -> list[EdgeMeasurement]:
        """What the capture ``det`` (the detector's status) shows of the plant's zones: the
        measured edges, which from now on widen the bands (returned; none if it shows
        nothing new).

        ``mode`` is the supervisor's mode the capture came in, ``free_speed`` (rad/s) the
        last speed the rotor ran free at, ``held`` (rad/s) the goal the speed tracker was
        holding (NaN: none), ``tau`` (s) the drive's time constant, ``now`` (s) the time;
        ``zone`` the zone it is one of (default :meth:`zone_for` its speed).

        * a capture held steady (its speed changing less than ``steady_rate`` of itself per
          drive time constant) more than ``learn_margin`` below a band's low edge shows that
          edge at the speed seen (a captured rotor sits at its zone's capture edge);
        * a third-kind threshold holds the rotor at the threshold: a capture at a speed below
          the threshold as measured so far shows the threshold there, steady or not, once the
          rotor was tracking a goal past the parametric band (it ran free above, then lost it);
        * a capture after the rotor ran free above a band (in the dwell or while tracking a
          goal) shows the band reaching up to where it ran free -- the goal it was holding,
          if it held one: the instability grew there;
        * ``probe``: the rotor was sent above a third-kind threshold nothing had measured (the
          route's :attr:`~.route.Route.probe`): a capture while tracking shows the plant's
          threshold where it sits (the lower of the speed and its mean over the detector's
          window), above the model's too -- the one measurement that moves a band's edge
          inward, for the plant's threshold is what was probed.  ``decayed`` (rad/s) is the
          highest speed the probe saw the rotor free at, above the other zones, its whirl
          decaying (``probe_decay``): the threshold lies above it, and a capture whose whirl
          dragged the speed under it (c = 60: from 133 to 131 rad/s) is read there instead --
          between where the whirl decayed and where it grew.
        """
        s = self.settings
        zone = self.zone_for(det.speed) if zone is None else zone
        band = self.bands[zone.name]
        model = self.model_zone(zone.name)
        w = det.speed
        learned = []
        steady = math.isfinite(det.acceleration) and abs(det.acceleration) * tau < s.steady_rate * w
        tracking = mode in TRACKING_MODES
        doing = f" while holding {held:.1f} rad/s" if math.isfinite(held) else ""
        probing = probe and zone.kind == "third" and math.isinf(band[1]) and tracking and math.isfinite(w) \
            and not any(m.edge == "low" for m in self.of_zone(zone.name))
        bound = probing and math.isfinite(decayed) and decayed > w  # the whirl decayed above the capture
        decay = f", its whirl seen decaying free at {decayed:.1f} rad/s" if bound else ""
        if (steady or (zone.kind == "third" and tracking)) and w < band[0] * (1 - s.learn_margin) and \
                not (bound and decayed >= band[0] * (1 - s.learn_margin)):
            w = max(w, decayed) if bound else w
            band[0] = w
            learned.append(EdgeMeasurement(zone.name, zone.kind, "low", w, w, model.low, now,
                                           f"captured at {det.speed:.1f} rad/s{doing}{decay}, below {zone.name}'s "
                                           f"predicted {model.low:.1f} rad/s"))
        elif probing:
            # a third-kind capture is confirmed while the speed still swings about the threshold:
            # the lower of the period's speed and the window's mean is where it sits -- never
            # under a speed the probe saw its whirl decaying at
            read = w = min(w, det.mean_speed) if math.isfinite(det.mean_speed) else w
            if math.isfinite(decayed) and decayed > w:
                w = decayed
                decay = f", its whirl seen decaying free at {decayed:.1f} rad/s"
            band[0] = w
            side = "above" if w > model.low else "at or below"
            learned.append(EdgeMeasurement(zone.name, zone.kind, "low", w, w, model.low, now,
                                           f"captured at {read:.1f} rad/s{doing}{decay} (probing the "
                                           f"threshold), {side} {zone.name}'s predicted {model.low:.1f} rad/s"))
        seen = max(free_speed, held) if math.isfinite(held) else free_speed
        if tracking and math.isfinite(seen) and math.isfinite(band[1]) and seen > band[1]:
            band[1] = seen  # recaptured from above: unstable up to where it last ran free (or held)
            learned.append(EdgeMeasurement(zone.name, zone.kind, "high", band[1], seen, model.high, now,
                                           f"recaptured from {seen:.1f} rad/s, above {zone.name}'s predicted "
                                           f"{model.high:.1f} rad/s"))
        self.measurements += learned
        return learned

    def learn_growth(self, zone, goal: float, growth: float, span: float, now: float,
                     retried: bool = False) -> list[EdgeMeasurement]:
        """The whirl grew at ``growth`` (1/s) over ``span`` s while the rotor held ``goal``
        (rad/s) above the third-kind ``zone``'s predicted threshold, or a little under it,
        nothing measured of it -- or, ``retried``, a goal under the threshold as measured
        that a relapse had dragged the rotor off into another zone: the plant's threshold is
        under the goal.  Returns what it moved."""
        band = self.bands[zone.name]
        model = self.model_zone(zone.name)
        measured = any(m.edge == "low" for m in self.of_zone(zone.name))
        if not math.isinf(band[1]) or (measured and not (retried and goal < band[0])):
            return []
        band[0] = goal  # the goal watched: above the model's threshold, or a little under it
        m = EdgeMeasurement(zone.name, zone.kind, "low", band[0], goal, model.low, now,
                            f"whirl growing at {growth:.3f}/s over {span:.0f} s while holding {goal:.1f} rad/s")
        self.measurements.append(m)
        return [m]

    def learn_relapse(self, zone, goal: float, now: float) -> list[EdgeMeasurement]:
        """A capture in ``zone`` (an effective zone) that was acted on went on where the rotor
        was sent since, below ``goal`` (rad/s): the goal lies in the zone -- a third-kind
        threshold below it, a band reaching up (or down) to it.  Returns what it moved."""
        band = self.bands[zone.name]
        model = self.model_zone(zone.name)
        note = f"still captured below {goal:.1f} rad/s, the speed it was sent to"
        if math.isinf(band[1]) or goal < band[0]:
            if goal >= band[0]:
                return []
            band[0] = goal
            m = EdgeMeasurement(zone.name, zone.kind, "low", goal, goal, model.low, now, note)
        elif goal > band[1]:
            band[1] = goal
            m = EdgeMeasurement(zone.name, zone.kind, "high", goal, goal, model.high, now, note)
        else:
            return []
        self.measurements.append(m)
        return [m]
