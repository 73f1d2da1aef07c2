"""Escape plans from the analyses and from the twin's own transients.

The zones (:mod:`sommer_twin.analyses.zones`) say where the rotor gets stuck and, for the
lateral rotor, the quasi-static jump voltages.  How high a step must go to carry the
rotor *through* a zone is a transient property, and it is not one threshold: with
``structure.external_damping`` 80 in Section 5, steps of 73.8-75.5 V escape, 75.6-81.3 V
are captured and from 81.4 V on every step escapes.  :func:`escape_windows` therefore
scans step commands from rest on the monolithic kernel, bisects **every**
captured/escaped edge, and returns all escaping windows; :func:`choose_boost` picks a
command well inside the widest one.

Where no step *ends* past a zone, a boost may still carry the rotor *through* it: in the
third kind (Section 6) every step that clears the parametric interval runs on into the
permanent instability above it, yet a boost cut as soon as the rotor is past, and a
prompt descent, holds a speed between the two.  :func:`passage_windows` finds the steps
whose speed passes a zone's top at all; the supervisor boosts only until the rotor is
past.  Speeds rad/s, commands V (or N·m), times s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..simulation.cache import DiskCache
from ..simulation.scenario import build_scenario
from ..simulation.transient import simulate

__all__ = ["EscapeWindow", "escape_windows", "passage_windows", "choose_boost", "crossing_duration",
           "cached_escape_windows", "cached_passage_windows", "cache_dir"]


@dataclass(frozen=True)
class EscapeWindow:
    """Step commands [low, high] (V or N·m) that carry the rotor from rest past a zone;
    ``open`` when the window reaches the top of the scan."""

    low: float
    high: float
    open: bool = False

    @property
    def width(self) -> float:
        return self.high - self.low

    def to_dict(self) -> dict:
        return {"low": self.low, "high": self.high, "open": self.open}


def crossing_duration(scenario) -> float:
    """Simulated time (s) a step transient needs to settle: 12 drive time constants, 40-200 s
    (Section 4's driveline recaptures a rotor in Zone B up to ~30 s after a near-edge step)."""
    from .reference import FreeRunningModel

    tau = FreeRunningModel(scenario, scenario.settings.time_step).time_constant
    return float(min(200.0, max(40.0, 12.0 * tau)))


def _past(scenario, command: float, above: float, below: float, duration: float) -> bool:
    """Does a step from rest to ``command`` end with the mean speed in (above, below)?"""
    s = simulate(scenario, float(command), duration=duration, window=min(5.0, 0.25 * duration)).summary()
    return (not s.diverged) and above < s.mean_speed < below


def _passes(scenario, command: float, above: float, duration: float) -> bool:
    """Does the speed of a step from rest to ``command`` exceed ``above`` at all?"""
    run = simulate(scenario, float(command), duration=duration, window=min(5.0, 0.25 * duration))
    return bool(np.max(run.reported_speed) > above)


def _scan(flag, lo: float, hi: float, points: int, tol: float) -> list[EscapeWindow]:
    """Windows of ``flag(command)`` over [lo, hi]: a coarse grid, every edge bisected."""
    grid = np.linspace(lo, hi, points)
    flags = [flag(c) for c in grid]
    edges = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], flags[:-1], flags[1:]):
        if fa == fb:
            continue
        while b - a > tol:  # bisect this edge (fa != fb)
            m = 0.5 * (a + b)
            if flag(m) == fa:
                a = m
            else:
                b = m
        edges.append((a, b, fb))  # fb: escaping above the edge
    windows, start = [], (float(grid[0]) if flags[0] else None)
    for a, b, rising in edges:
        if rising:
            start = b
        elif start is not None:
            windows.append(EscapeWindow(start, a))
            start = None
    if start is not None:
        windows.append(EscapeWindow(start, float(grid[-1]), open=True))
    return windows


def escape_windows(scenario, above: float, below: float, lo: float, hi: float, points: int = 24,
                   tol: float | None = None, duration: float | None = None) -> list[EscapeWindow]:
    """Every window of step commands in [lo, hi] that ends past a zone.

    Parameters
    ----------
    scenario : Scenario
        Steps start from its initial state (the chapter's "step from rest").
    above, below : float
        rad/s: a step escapes when its final mean speed lies in (above, below): past
        the zone's band, short of the next zone.
    lo, hi : float
        Command range (V or N·m) of the coarse scan, ``points`` values.
    tol : float, optional
        Bisection tolerance of each edge (default 0.2 % of ``hi``).
    """
    duration = crossing_duration(scenario) if duration is None else duration
    tol = 2e-3 * hi if tol is None else tol
    return _scan(lambda c: _past(scenario, c, above, below, duration), lo, hi, points, tol)


def passage_windows(scenario, above: float, lo: float, hi: float, points: int = 24, tol: float | None = None,
                    duration: float | None = None) -> list[EscapeWindow]:
    """Every window of step commands in [lo, hi] whose speed, from rest, passes ``above``
    (rad/s) at some instant -- wherever the step would end."""
    duration = crossing_duration(scenario) if duration is None else duration
    tol = 2e-3 * hi if tol is None else tol
    return _scan(lambda c: _passes(scenario, c, above, duration), lo, hi, points, tol)


def choose_boost(windows: list, margin: float, attempt: int = 0, depth: float = 0.4) -> float | None:
    """A boost command well inside an escaping window (None if there is none).

    Attempt 0 takes the widest window (an open one counts as wide as it is plus its own
    low end) ``margin`` above its low edge, but never past ``depth`` of a closed window's
    width (its far edge is a capture again); each further attempt moves to the next window,
    or higher in the open one.
    """
    if not windows:
        return None
    ranked = sorted(windows, key=lambda w: -(w.width + (w.low if w.open else 0.0)))
    w = ranked[min(attempt, len(ranked) - 1)]
    extra = attempt - (len(ranked) - 1) if attempt >= len(ranked) else 0
    step = margin * w.low
    if not w.open:
        step = min(step, depth * w.width)
    return float(w.low + step * (1 + extra))


def _plan_code() -> list:
    """The code a plan table depends on: the physics, the transients, this file."""
    here = Path(__file__).resolve().parent
    return (sorted((here.parent / "physics").glob("*.py")) + sorted((here.parent / "simulation").glob("*.py"))
            + [Path(__file__).resolve()])


#: plan tables between processes (:class:`~sommer_twin.simulation.cache.DiskCache`, ``plans/``)
PLANS = DiskCache("plans", _plan_code)


def cache_dir() -> Path:
    """Where plan tables are kept between processes (``plans/`` under
    :func:`~sommer_twin.simulation.cache.cache_root`)."""
    return PLANS.directory


def _disk_get(key):
    data = PLANS.get(key)
    try:
        return None if data is None else tuple(EscapeWindow(float(w["low"]), float(w["high"]), bool(w["open"]))
                                                for w in data)
    except (KeyError, TypeError, ValueError):
        return None


def _disk_put(key, windows) -> None:
    """Best effort: a read-only or full cache directory only costs the next process the scan."""
    PLANS.put(key, [w.to_dict() for w in windows])


@lru_cache(maxsize=64)
def _cached_windows(source, values, above, below, lo, hi, points):
    key = [str(source), [list(kv) for kv in values], above, below, lo, hi, points]
    hit = _disk_get(key)
    if hit is not None:
        return hit
    sc = build_scenario(dict(values), source)  # the scenario's own values: a parameter file's, too
    if below is None:
        windows = tuple(passage_windows(sc, above, lo, hi, points))
    else:
        windows = tuple(escape_windows(sc, above, below, lo, hi, points))
    _disk_put(key, windows)
    return windows


def _key(scenario):
    return tuple(sorted((k, v if not isinstance(v, list) else tuple(v)) for k, v in scenario.values.items()))


def cached_escape_windows(scenario, above: float, below: float, lo: float, hi: float, points: int = 24):
    """:func:`escape_windows`, computed once per scenario, parameter set and band: kept in
    the process and on disk (:func:`cache_dir`), so a restarted supervisor has its plan
    tables at once."""
    if not math.isfinite(below):
        below = 1e300
    return list(_cached_windows(scenario.source, _key(scenario), round(above, 9), round(below, 9), round(lo, 9),
                                round(hi, 9), points))


def cached_passage_windows(scenario, above: float, lo: float, hi: float, points: int = 24):
    """:func:`passage_windows`, cached as :func:`cached_escape_windows` is."""
    return list(_cached_windows(scenario.source, _key(scenario), round(above, 9), None, round(lo, 9),
                                round(hi, 9), points))
