"""The twin's Rerun blueprint, entity paths and the scenario's reference speeds.

Entity paths (timeline ``sim_time``, a duration in simulated seconds):

``drive/voltage``, ``drive/current``, ``drive/torque``   from ``motor/state``
``rotor/speed/<joint>``                                  spin speeds from ``rotor/state``
``rotor/speed/ref/<label>``                              reference speeds (two-point lines)
``rotor/whirl/amplitude`` (or ``rotor/whirl/twist``)     from ``rotor/whirl``
``rotor/orbit``                                          whirl orbit x–y (2-D points, trail)
``capture/state``                                        the detector's state as a number (0 none,
                                                         1 approaching, 2 captured, 3 escaping, 4 escaped)
``rotor/speed/goal``                                     the supervisor's goal speed
``events/diagnostics``, ``events/capture``,              text logs of ``/diagnostics``, the detector's
``events/supervisor``                                    state changes, the supervisor's mode changes
"""
from __future__ import annotations

import json

__all__ = ["TIMELINE", "ENTITIES", "scenario_from_custom_data", "make_blueprint"]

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
    "capture_state": "capture/state",
    "capture_events": "events/capture",
    "supervisor_events": "events/supervisor",
    "goal": "rotor/speed/goal",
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


def make_blueprint(whirl_kind: str = "amplitude", has_orbit: bool = True, has_capture: bool = False):
    """Blueprint: drive (voltage, current), speed with references, whirl, capture state,
    orbit, events."""
    import rerun.blueprint as rrb

    views = [
        rrb.TimeSeriesView(origin="/drive", contents=["/drive/voltage"], name="Terminal voltage [V]"),
        rrb.TimeSeriesView(origin="/drive", contents=["/drive/current"], name="Armature current [A]"),
        rrb.TimeSeriesView(origin="/rotor/speed", name="Spin speed [rad/s] and reference speeds"),
        rrb.TimeSeriesView(origin="/rotor/whirl",
                           name="Twist [rad]" if whirl_kind == "twist" else "Whirl amplitude [m]"),
    ]
    if has_capture:
        views.append(rrb.TimeSeriesView(origin="/capture",
                                        name="Capture state (0 none, 1 approaching, 2 captured, 3 escaping, 4 escaped)"))
    plots = rrb.Vertical(*views, row_shares=[1, 1, 2, 2] + ([1] if has_capture else []))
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
