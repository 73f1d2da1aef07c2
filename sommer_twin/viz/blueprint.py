"""The twin's Rerun blueprint, entity paths and the scenario's reference speeds.

Entity paths (timeline ``sim_time``, a duration in simulated seconds):

``drive/voltage``, ``drive/current``, ``drive/torque``   from ``motor/state``
``rotor/speed/<joint>``                                  spin speeds from ``rotor/state``
``rotor/speed/ref/<label>``                              reference speeds (two-point lines)
``rotor/whirl/amplitude`` (or ``rotor/whirl/twist``)     from ``rotor/whirl``
``rotor/orbit``                                          whirl orbit x–y (2-D points, trail)
``events/diagnostics``, ``events/detector``              text logs (``diagnostics``,
                                                         ``detector/events``)
"""
from __future__ import annotations

import json
import math

__all__ = ["TIMELINE", "ENTITIES", "reference_speeds", "scenario_from_custom_data", "make_blueprint"]

TIMELINE = "sim_time"
ENTITIES = {
    "voltage": "drive/voltage",
    "current": "drive/current",
    "torque": "drive/torque",
    "speed": "rotor/speed",
    "reference": "rotor/speed/ref",
    "amplitude": "rotor/whirl/amplitude",
    "twist": "rotor/whirl/twist",
    "orbit": "rotor/orbit",
    "diagnostics": "events/diagnostics",
    "detector": "events/detector",
}
#: seconds of simulated time the orbit trail shows behind the time cursor
ORBIT_TRAIL = 0.5


def scenario_from_custom_data(custom: dict | None, fallback: str | None = None, overrides=()):
    """The Scenario a bag came from (its ``sommer_twin.scenario`` custom data), or None."""
    from ..simulation.scenario import load_scenario

    custom = custom or {}
    name = custom.get("sommer_twin.scenario") or fallback
    if not name:
        return None
    ov = list(overrides)
    if custom.get("sommer_twin.scenario") and not ov:
        try:
            ov = json.loads(custom.get("sommer_twin.overrides", "[]"))
        except ValueError:
            ov = []
    return load_scenario(name, ov)


def reference_speeds(scenario) -> list[tuple[str, float]]:
    """(label, rad/s) reference lines for the speed plot of ``scenario``.

    Lateral rotor: critical speeds (Campbell); Jeffcott shaft: stability boundaries
    (Floquet); Cardan driveline: omega_n0 and omega_n0 / 2.
    """
    if scenario is None:
        return []
    model = scenario.model.name if hasattr(scenario.model, "name") else str(scenario.model)
    s = scenario.structure
    try:
        if "lateral" in model:
            from ..analyses.campbell import critical_speeds

            return [(f"critical {c.mode}", float(c.speed)) for c in critical_speeds(s)]
        if "jeffcott" in model:
            from ..analyses.stability import stability

            res = stability(s, n_speeds=301)
            out = [(f"boundary {i + 1}", float(b)) for i, b in enumerate(res.boundaries_rad_s)]
            if res.permanent_threshold_rad_s is not None and not any(
                    abs(b - res.permanent_threshold_rad_s) < 1e-6 for _, b in out):
                out.append(("permanent threshold", float(res.permanent_threshold_rad_s)))
            return out
        if "cardan" in model:
            wn = float(s.natural_frequency)
            return [("omega_n0", wn), ("omega_n0/2", wn / 2)]
    except Exception:  # an analysis that does not apply to these parameters: no lines
        return []
    return []


def make_blueprint(whirl_kind: str = "amplitude", has_orbit: bool = True):
    """Blueprint: drive (voltage, current), speed with references, whirl, orbit, events."""
    import rerun.blueprint as rrb

    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin="/drive", contents=["/drive/voltage"], name="Terminal voltage [V]"),
        rrb.TimeSeriesView(origin="/drive", contents=["/drive/current"], name="Armature current [A]"),
        rrb.TimeSeriesView(origin="/rotor/speed", name="Spin speed [rad/s] and reference speeds"),
        rrb.TimeSeriesView(origin="/rotor/whirl",
                           name="Twist [rad]" if whirl_kind == "twist" else "Whirl amplitude [m]"),
    )
    side = []
    if has_orbit:
        side.append(rrb.Spatial2DView(
            origin="/rotor/orbit", name="Whirl orbit x–y [m]",
            time_ranges=rrb.VisibleTimeRange(
                TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-ORBIT_TRAIL),
                end=rrb.TimeRangeBoundary.cursor_relative()),
        ))
    side.append(rrb.TextLogView(origin="/events", name="Capture state and events"))
    return rrb.Blueprint(rrb.Horizontal(plots, rrb.Vertical(*side), column_shares=[3, 2]),
                         collapse_panels=True)


def finite(x) -> bool:
    return isinstance(x, float) and math.isfinite(x)
