"""The twin's Rerun blueprint, entity paths and the scenario's reference speeds.

Entity paths (timeline ``sim_time``, a duration in simulated seconds):

``drive/voltage``, ``drive/current``, ``drive/torque``   from ``motor/state``
``rotor/speed/<joint>``                                  spin speeds from ``rotor/state``
``rotor/speed/ref/<label>``                              reference speeds (two-point lines)
``rotor/whirl/amplitude`` (or ``rotor/whirl/twist``)     from ``rotor/whirl``
``rotor/orbit``                                          whirl orbit x–y (2-D points, trail)
``rotor/orbit/largest``                                  a circle of the recording's largest whirl
                                                         amplitude (static, replay only)
``capture/state``                                        the detector's state as a number (0 none,
                                                         1 approaching, 2 captured, 3 escaping, 4 escaped)
``rotor/speed/goal``                                     the supervisor's goal speed
``events/diagnostics``, ``events/capture``,              text logs of ``/diagnostics``, the detector's
``events/supervisor``                                    state changes, the supervisor's mode changes

Views: terminal voltage, armature current, spin speeds with the reference speeds (each
labelled with what and how much, e.g. "1BW 48.8 rad/s"), whirl amplitude or twist, and
the capture state when the detector ran; beside them the whirl orbit (0.5 s trail, in a
frame fixed to the largest whirl, which a replay draws as a labelled circle) and the event log ("Capture state and events", or a title saying that the recording has no
detector).  The plots' time axis is the replayed bag's whole range, or a trailing
window of a live run (:func:`plot_time_axis`).  A replay's voltage and current axes end
on multiples of a power of ten at most 4 of them apart (:func:`labelled_axis`): the viewer
labels a value axis in powers of ten only, and a 30-90 V plot one row high had no label.
"""
from __future__ import annotations

import json

__all__ = ["TIMELINE", "ENTITIES", "LIVE_WINDOW", "scenario_from_custom_data", "plot_time_axis", "labelled_axis",
           "make_blueprint"]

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
    "orbit_largest": "rotor/orbit/largest",
    "diagnostics": "events/diagnostics",
    "capture_state": "capture/state",
    "capture_events": "events/capture",
    "supervisor_events": "events/supervisor",
    "goal": "rotor/speed/goal",
}
#: seconds of simulated time the orbit trail shows behind the time cursor
ORBIT_TRAIL = 0.5
#: seconds of simulated time the live bridge's plots show behind the newest data
LIVE_WINDOW = 30.0
CAPTURE_PLOT_TITLE = "Capture state (0 none, 1 approaching, 2 captured, 3 escaping, 4 escaped)"
EVENTS_TITLE = "Capture state and events"
EVENTS_TITLE_NO_DETECTOR = "Events (no capture detector in this recording: no capture/status)"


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


def plot_time_axis(time_range=None, window: float | None = None):
    """The time axis of every plot: the recording's whole range, or a trailing window.

    Parameters
    ----------
    time_range : (float, float), optional
        First and last simulated time in s: the plots open on exactly this range (a
        replay: the whole bag).  Without it and without ``window`` the viewer's own
        default applies (the whole data up to 60 s, else +-30 s about the time cursor).
    window : float, optional
        Trailing window in s: the plots show (and query) ``[cursor - window, cursor]``,
        which follows the newest data of a live run.

    Returns
    -------
    (rrb.TimeAxis or None, rrb.VisibleTimeRange or None)
        ``axis_x`` and ``time_ranges`` for :class:`rerun.blueprint.TimeSeriesView`.
    """
    import rerun.blueprint as rrb

    if window is not None:
        if not window > 0:
            raise ValueError(f"live window must be > 0 s, got {window!r}")
        start = rrb.TimeRangeBoundary.cursor_relative(seconds=-float(window))
        end = rrb.TimeRangeBoundary.cursor_relative()
        return (rrb.TimeAxis(view_range=rrb.TimeRange(start=start, end=end), link="Independent"),
                rrb.VisibleTimeRange(TIMELINE, start=start, end=end))
    if time_range is not None:
        t0, t1 = (float(x) for x in time_range)
        if not t1 >= t0:
            raise ValueError(f"time range must run forwards, got {t0!r}..{t1!r} s")
        rng = rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=t0),
                            end=rrb.TimeRangeBoundary.absolute(seconds=t1))
        return rrb.TimeAxis(view_range=rng, link="Independent"), None
    return None, None


def labelled_axis(lo: float, hi: float, steps: int = 4, pad: float = 0.02):
    """A value axis range for data ``lo..hi`` on which the viewer draws >= 2 labels.

    Rerun's plots (egui_plot) label a value axis at multiples of a power of ten only, and
    only where those are some 20 px apart: an auto-fitted 30-90 V axis one row high
    (~75 px) fell between the 10 V step (too dense) and the 100 V step (no multiple but 0
    in range) and had no label at all.  The range returned runs from a multiple of the
    power of ten ``s`` below ``lo`` to one above ``hi``, where ``s`` is the smallest power
    of ten giving at most ``steps`` steps (30-90 V: 0-100 V; 1.8-10 A: 0-10 A; -2.9-11.9
    A: -10-20 A), widened by ``pad`` of its span so the end labels are inside.

    Returns None (let the viewer fit) for a constant or non-finite series: the viewer
    labels a flat line itself (49, 50, 51 V).
    """
    import math

    lo, hi = float(lo), float(hi)
    span = hi - lo
    if not (span > 0 and math.isfinite(span)):
        return None
    s = 10.0 ** math.ceil(math.log10(span / steps))
    a, b = math.floor(lo / s) * s, math.ceil(hi / s) * s
    while (b - a) / s > steps:  # rounding both ends out can add a step
        s *= 10.0
        a, b = math.floor(lo / s) * s, math.ceil(hi / s) * s
    return (a - pad * (b - a), b + pad * (b - a))


def make_blueprint(whirl_kind: str = "amplitude", has_orbit: bool = True, has_capture: bool = False,
                   time_range=None, window: float | None = None, orbit_extent: float | None = None,
                   y_ranges: dict | None = None):
    """Blueprint: drive (voltage, current), speed with references, whirl, capture state,
    orbit, events.

    Parameters
    ----------
    whirl_kind : {"amplitude", "twist"}
        Lateral whirl amplitude in m, or torsional twist in rad.
    has_orbit : bool
        Whether there is an x–y orbit to show (lateral rotors).
    has_capture : bool
        Whether the capture detector's status is in the data: then the capture state is
        plotted and the event log is titled for it; without, the log's title says that
        there is no detector.
    time_range, window
        The plots' time axis, see :func:`plot_time_axis` (replay: the whole bag; live:
        a trailing window).
    orbit_extent : float, optional
        Largest whirl amplitude sqrt(x²+y²) in m: the orbit view is fixed to +-1.05 times
        it, so the orbit's size reads against the run's largest whirl (and a decayed whirl
        is a dot in the middle, not a view zoomed onto rounding noise).  Without it the
        view fits what it shows.
    y_ranges : dict, optional
        ``{"voltage": (lo, hi), "current": (lo, hi)}``: value axis ranges of the drive
        plots (e.g. from :func:`labelled_axis`); a missing or None entry auto-fits.
    """
    import rerun.blueprint as rrb

    axis_x, time_ranges = plot_time_axis(time_range, window)

    y_ranges = y_ranges or {}

    def plot(legend=False, y_range=None, **kw):
        # a plot of one series says what it is in its title and hides its legend; the
        # speed plot's legend (spin speeds, reference speeds with their values) goes top
        # left, which is free in every run from rest
        legend = rrb.PlotLegend("LeftTop") if legend else rrb.PlotLegend(visible=False)
        axis_y = rrb.ScalarAxis(range=tuple(y_range)) if y_range is not None else None
        return rrb.TimeSeriesView(axis_x=axis_x, axis_y=axis_y, time_ranges=time_ranges, plot_legend=legend, **kw)

    views = [
        plot(origin="/drive", contents=["/drive/voltage"], name="Terminal voltage [V]",
             y_range=y_ranges.get("voltage")),
        plot(origin="/drive", contents=["/drive/current"], name="Armature current [A]",
             y_range=y_ranges.get("current")),
        plot(origin="/rotor/speed", name="Spin speed [rad/s] and reference speeds", legend=True),
        plot(origin="/rotor/whirl", name="Twist [rad]" if whirl_kind == "twist"
             else "Whirl amplitude sqrt(x²+y²) [m]"),
    ]
    if has_capture:
        views.append(plot(origin="/capture", name=CAPTURE_PLOT_TITLE, contents=["/capture/state"]))
    plots = rrb.Vertical(*views, row_shares=[1, 1, 2, 2] + ([1] if has_capture else []))
    side = []
    if has_orbit:
        bounds = None
        if orbit_extent is not None and orbit_extent > 0:
            r = 1.05 * float(orbit_extent)
            bounds = rrb.VisualBounds2D(x_range=[-r, r], y_range=[-r, r])
        side.append(rrb.Spatial2DView(
            origin="/rotor/orbit", name=f"Whirl orbit x–y [m], the last {ORBIT_TRAIL:g} s up to the time cursor",
            time_ranges=rrb.VisibleTimeRange(
                TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-ORBIT_TRAIL),
                end=rrb.TimeRangeBoundary.cursor_relative()),
            visual_bounds=bounds,
        ))
    # level and message only: the entity path column took half the panel's width
    side.append(rrb.TextLogView(origin="/events", name=EVENTS_TITLE if has_capture else EVENTS_TITLE_NO_DETECTOR,
                                columns=rrb.TextLogColumns(text_log_columns=["LogLevel", "Body"])))
    return rrb.Blueprint(rrb.Horizontal(plots, rrb.Vertical(*side), column_shares=[3, 2]),
                         collapse_panels=True)
