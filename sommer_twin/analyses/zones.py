"""Where a scenario's rotor gets stuck, from its own parameters: the capture zones.

:func:`predict_zones` runs the analyses that apply to the scenario's structure and
returns a :class:`ZonePrediction`: the zones in which a limited-power drive captures the
rotor, each with its kind, speed bounds and (where an analysis gives them) the commands
at which a quasi-static coast-up gets stuck, jumps out, and a coast-down drops back;
the reference lines the views draw; and the steady command that holds a given speed.
One table, :data:`ZONE_ANALYSES`, maps each structure's parameter class to its analysis
(no case by model name):

* lateral rotor (Section 3, first kind): critical speeds (Campbell, Eq. 2) and the
  energy balance W_m = W_d (Eq. 3-7): jump voltages and unreachable bands per critical
  speed; the hold voltage of a speed is the energy-balance command curve;
* asymmetric Jeffcott shaft (Sections 5-6): the parametric instability interval
  [Omega_1, Omega_2] (second kind) and, with material damping, the permanent-instability
  threshold (third kind), by rotating-frame eigenvalues (= Floquet, Eq. 21, 27); the
  capture and coast-down voltages are V = k_m Omega at the bounds;
* Cardan driveline (Section 4, first kind): omega_n0 (Eq. 18) and the bands about
  omega_n0 / 2 (Zone A, the 2 Omega harmonic) and omega_n0 (Zone B) in which the mean
  output speed was seen captured (Section 4 runs: 93.5 rad/s at 474 N·m, 156-170 rad/s
  at 540-765 N·m); their commands come from transients (``sommer-twin threshold``).

Speeds in rad/s, commands in V (motor) or N·m (torque drive).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from ..physics.cardan_driveline import CardanParameters
from ..physics.jeffcott_shaft import JeffcottParameters
from ..physics.lateral_rotor import LateralRotorParameters

__all__ = ["Zone", "ZonePrediction", "predict_zones", "reference_speeds", "ZONE_ANALYSES", "CARDAN_BANDS"]

#: Cardan zones as fractions of omega_n0: (name, centre factor, low, high)
CARDAN_BANDS = (("A", 0.5, 0.45, 0.62), ("B", 1.0, 0.85, 1.05))


@dataclass(frozen=True)
class Zone:
    """One capture zone.

    Attributes
    ----------
    kind : str
        ``"first"``, ``"second"`` or ``"third"`` (kind of Sommerfeld effect).
    name : str
        ``"1BW"``, ``"1FW"``, ``"A"``, ``"B"``, ``"parametric"`` or ``"permanent"``.
    low, high : float
        Speed band in rad/s in which the rotor is held or cannot run steadily; ``high``
        is ``inf`` for the permanent instability (unstable to the top).
    capture_speed : float
        rad/s at which a captured rotor's mean speed sits (the band's resonance edge).
    resonance : float
        The analysis' resonance speed in rad/s (critical speed, omega_n0 or omega_n0/2,
        stability bound).
    enter_command, escape_command, drop_command : float or None
        Quasi-static commands (V or N·m): coast-up gets stuck at ``enter``, jumps out at
        ``escape``; coast-down from above drops into the zone below ``drop``.  None where
        no steady analysis gives them (transients do: ``sommer-twin threshold``).
    """

    kind: str
    name: str
    low: float
    high: float
    capture_speed: float
    resonance: float
    enter_command: float | None = None
    escape_command: float | None = None
    drop_command: float | None = None

    @property
    def label(self) -> str:
        hi = "inf" if math.isinf(self.high) else f"{self.high:.1f}"
        return f"{self.name} ({self.kind} kind) {self.low:.1f}-{hi} rad/s"

    def contains(self, speed: float, margin: float = 0.0) -> bool:
        """``speed`` (rad/s) within the band widened by ``margin`` (a fraction of ``low``)."""
        return self.low * (1.0 - margin) <= speed <= self.high * (1.0 + margin)

    def to_dict(self) -> dict:
        d = asdict(self)
        if math.isinf(d["high"]):
            d["high"] = None
        return d


@dataclass
class ZonePrediction:
    """The zones of one scenario and how its drive holds a speed (see module doc)."""

    scenario: str
    command_kind: str
    command_unit: str
    zones: list
    references: list  #: (label, rad/s) lines for the views
    _hold: object = field(default=None, repr=False)

    def hold_command(self, speed: float) -> float:
        """Steady command (V or N·m) that holds ``speed`` rad/s off resonance."""
        return float(self._hold(float(speed)))

    def zone_at(self, speed: float, margin: float = 0.0):
        """The zone whose band (widened by ``margin``) contains ``speed``, or None."""
        for z in self.zones:
            if z.contains(speed, margin):
                return z
        return None

    def summary(self) -> str:
        lines = [f"capture zones of {self.scenario}:"]
        unit = self.command_unit
        for z in self.zones:
            extra = ", ".join(f"{k} {v:.2f} {unit}" for k, v in (("enter", z.enter_command),
                                                                   ("escape", z.escape_command),
                                                                   ("drop", z.drop_command)) if v is not None)
            lines.append(f"  {z.label}: captured near {z.capture_speed:.2f} rad/s" + (f"; {extra}" if extra else ""))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "command_kind": self.command_kind, "command_unit": self.command_unit,
                "zones": [z.to_dict() for z in self.zones],
                "references": [{"label": label, "speed": speed} for label, speed in self.references]}


def _free_hold(scenario):
    """Vibration-free hold command: k_m V/(k_m^2 + R b) = Omega solved for V (T = b Omega)."""
    b = scenario.structure.spin_damping_coefficient
    if scenario.drive is None:
        return lambda w: b * w
    km, r = scenario.drive.torque_constant, scenario.drive.resistance
    return lambda w: w * (km * km + r * b) / km


def _lateral(scenario):
    from .campbell import critical_speeds
    from .steady_state import command_curve, steady_state

    st, drive = scenario.structure, scenario.drive
    crit = critical_speeds(st)
    top = 1.5 * max(c.speed for c in crit)
    ss = steady_state(st, drive, n_speeds=2000, speed_max=top)
    ups = [j for j in ss.jumps if j["direction"] == "coast-up"]
    downs = [j for j in ss.jumps if j["direction"] == "coast-down"]
    name = ss.command_name
    zones = []
    for (lo, hi) in ss.unreachable_bands_rad_s:
        up = min(ups, key=lambda j: abs(j["speed_before"] - lo), default=None)
        down = min(downs, key=lambda j: abs(j["speed_before"] - hi), default=None)
        near = min(crit, key=lambda c: abs(c.speed - lo))
        zones.append(Zone("first", near.mode, float(lo), float(hi), float(lo), float(near.speed),
                          enter_command=None if down is None else float(down[name]),
                          escape_command=None if up is None else float(up[name]),
                          drop_command=None if down is None else float(down[name])))
    refs = [(f"{c.mode} {c.speed:.1f} rad/s", float(c.speed)) for c in crit]
    return zones, refs


def _lateral_hold(scenario):
    """The energy-balance command curve (Eq. 7) at one speed."""
    def hold(w):
        from .steady_state import command_curve

        return float(command_curve(scenario.structure, scenario.drive, [max(w, 1e-6)])[0][0])

    return hold


def _jeffcott(scenario):
    from .stability import stability

    st = scenario.structure
    res = stability(st, n_speeds=301)
    hold = _free_hold(scenario)  # the capture commands: V = k_m Omega at the bounds
    zones = []
    for lo, hi in res.unstable_intervals_rad_s:
        if hi is None:  # unstable to the top: the permanent instability (Section 6)
            zones.append(Zone("third", "permanent", float(lo), math.inf, float(lo), float(lo),
                              enter_command=hold(lo)))
        else:
            zones.append(Zone("second", "parametric", float(lo), float(hi), float(lo), float(lo),
                              enter_command=hold(lo), drop_command=hold(hi)))
    refs = []
    for z in zones:
        if z.kind == "second":
            refs += [(f"instability bound {z.low:.1f} rad/s", z.low), (f"instability bound {z.high:.1f} rad/s", z.high)]
        else:
            refs.append((f"permanent threshold {z.low:.1f} rad/s", z.low))
    return zones, refs


def _cardan(scenario):
    wn = float(scenario.structure.natural_frequency)
    zones = [Zone("first", name, lo * wn, hi * wn, centre * wn, centre * wn) for name, centre, lo, hi in CARDAN_BANDS]
    refs = [(f"omega_n0 {wn:.1f} rad/s", wn), (f"omega_n0/2 {wn / 2:.1f} rad/s", wn / 2)]
    return zones, refs


#: parameter class -> (zone analysis ``f(scenario) -> (zones, references)``, the hold
#: command curve ``g(scenario) -> (speed -> command)``)
ZONE_ANALYSES = {
    LateralRotorParameters: (_lateral, _lateral_hold),
    JeffcottParameters: (_jeffcott, _free_hold),
    CardanParameters: (_cardan, _free_hold),
}


def _zone_code() -> list:
    """What a zone prediction depends on: the physics and the analyses."""
    from pathlib import Path

    here = Path(__file__).resolve().parent
    return sorted((here.parent / "physics").glob("*.py")) + sorted(here.glob("*.py"))


def _cache():
    from ..simulation.cache import DiskCache

    global _ZONES
    if _ZONES is None:
        _ZONES = DiskCache("zones", _zone_code)
    return _ZONES


_ZONES = None


def predict_zones(scenario) -> ZonePrediction:
    """The capture zones of ``scenario`` from the analyses for its own parameters.

    Kept on disk (:class:`~sommer_twin.simulation.cache.DiskCache`, ``zones/``) by the
    scenario's parameters: a node or a command that starts later takes them at once,
    without the stability analysis (a second of cold start)."""
    analysis, hold = ZONE_ANALYSES[type(scenario.structure)]
    structure = scenario.structure
    key = [type(structure).__name__, sorted((k, str(v)) for k, v in scenario.values.items()
                                            if k.split(".", 1)[0] in ("structure", "drive"))]
    cache = _cache()
    stored = cache.get(key)
    try:
        zones = [Zone(**{**z, "high": math.inf if z["high"] is None else z["high"]}) for z in stored["zones"]]
        refs = [(r[0], float(r[1])) for r in stored["references"]]
    except (TypeError, KeyError, ValueError, IndexError):
        zones, refs = analysis(scenario)
        cache.put(key, {"zones": [z.to_dict() for z in zones], "references": [list(r) for r in refs]})
    zones = sorted(zones, key=lambda z: z.low)
    return ZonePrediction(scenario.name, scenario.command_kind, scenario.command_unit, zones, refs, hold(scenario))


def reference_speeds(scenario) -> list[tuple[str, float]]:
    """(label with value, rad/s) reference lines of ``scenario`` (empty for None)."""
    if scenario is None:
        return []
    return predict_zones(scenario).references
