"""What a supervised run has measured of its plant: the zone edges its captures showed.

The supervisor starts from the model's zones (:func:`~sommer_twin.analyses.zones.predict_zones`
of the scenario it is given) and never from the plant's -- it cannot know them.  Every
capture the detector reports is a measurement of the plant: a rotor held steady below a
predicted band shows the band's capture edge lower than predicted; a rotor that ran free at
a speed and was then recaptured shows the band reaching up to that speed.
:class:`PlantKnowledge` keeps each as an :class:`EdgeMeasurement` -- the zone, the edge, the
speed it was seen at and the model's value beside it -- and gives the zones with those
edges (:meth:`PlantKnowledge.effective_zones`), which the route planner plans with for the
rest of the run.  Bands only widen: a measurement never narrows what the model predicts.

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
    def name(self) -> str:
        """The edge's name: a third-kind band's low edge is its threshold."""
        if self.kind == "third" and self.edge == "low":
            return "third-kind threshold"
        return f"{self.zone}'s {self.edge} edge"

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
            out = [dataclasses.replace(z, low=min(z.low, self.bands[z.name][0]),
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

    # -- what a capture teaches -------------------------------------------------------------------
    def learn(self, det, mode: str, free_speed: float, tau: float, now: float) -> str:
        """Widen the band the rotor was captured in to what was measured; returns the note.

        ``det`` is the detector's status of the capture, ``mode`` the supervisor's mode it
        came in, ``free_speed`` (rad/s) the last speed the rotor ran free at, ``tau`` (s)
        the drive's time constant.  A capture held steady below the band's predicted low
        edge moves that edge (``learn_margin`` below the speed seen); a capture after the
        rotor ran free above the band (in the dwell or while tracking a goal) moves its
        high edge up to that free speed."""
        s = self.settings
        zones = self.effective_zones()
        zone = self.zone_of(det.speed, zones) or min(zones, key=lambda z: min(abs(z.low - det.speed),
                                                                              abs(z.high - det.speed)))
        band = self.bands[zone.name]
        model = self.model_zone(zone.name)
        learned = []
        steady = math.isfinite(det.acceleration) and abs(det.acceleration) * tau < s.steady_rate * det.speed
        if steady and det.speed < band[0] * (1 - s.learn_margin):  # held below the band the model predicts
            band[0] = det.speed * (1 - s.learn_margin)
            learned.append(EdgeMeasurement(zone.name, zone.kind, "low", band[0], det.speed, model.low, now,
                                           f"captured at {det.speed:.1f} rad/s, below {zone.name}'s predicted "
                                           f"{zone.low:.1f} rad/s"))
        if mode in TRACKING_MODES and math.isfinite(free_speed) and free_speed > band[1] and math.isfinite(band[1]):
            band[1] = free_speed  # recaptured from above: unstable up to where it last ran free
            learned.append(EdgeMeasurement(zone.name, zone.kind, "high", band[1], free_speed, model.high, now,
                                           f"recaptured from {free_speed:.1f} rad/s, above {zone.name}'s predicted "
                                           f"{zone.high:.1f} rad/s"))
        self.measurements += learned
        return "; ".join(m.note for m in learned)
