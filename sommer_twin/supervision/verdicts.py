"""Verdicts from the plant's own record: what the machine did, whatever a component says.

A supervisor that reports ``reached`` has not reached anything; a rotor whose mean speed
sits within 1 % of the target, its whirl quiet, has.  These functions judge a run by the
plant's record (times s, speeds rad/s, whirl m or rad, commands V or N·m) and by the
plant's own parameters -- which only the evaluation knows; the detector and the
supervisor are given the model.

* :func:`plant_state` -- how a run ends: captured by the capture rule, inside one of the
  plant's zones, whirl growing;
* :func:`plant_holds` -- can the plant hold a speed at all?  A small boost-then-hold scan
  of open-loop profiles on the plant (boost until the rotor is up to the target, or past
  the zone below it, then a constant hold command), the best of which is reported;
* :func:`held` -- at each instant, is the plant's speed *held*: its drive would
  accelerate a rigid rotor (``(T - b w) / J`` from the plant's own torque, inertia and
  spin damping) but the speed does not follow -- the vibration takes the power.  A
  ``captured`` at an instant the plant was not held over the preceding second is a
  false alarm;
* :func:`capture_instant` -- when the capture that lasts to the end of the run is in
  place: the first instant, after the last hold began, at which the speed is within 1 %
  of its final mean (detection latency is counted from there; a rotor that passes its
  final speed while still running free, as in Zone B or the third kind's overshoot, is
  not captured yet).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
import numpy as np

from ..analyses.zones import predict_zones
from ..simulation.profiles import InputProfile
from ..simulation.scenario import load_scenario
from ..simulation.transient import simulate
from .reference import FreeRunningModel

__all__ = ["PlantState", "plant_state", "HoldScan", "plant_holds", "held", "capture_instant", "false_alarms",
           "WHIRL_GROWTH", "intervals"]

#: 1/s: a final-window whirl growing faster than this is not bounded
WHIRL_GROWTH = 0.05


@dataclass(frozen=True)
class PlantState:
    """How a run ends, from the plant's record over the final window."""

    mean_speed: float          #: rad/s
    free_speed: float          #: rad/s, the plant's vibration-free speed for the final mean command
    captured: bool             #: by the capture rule (mean < capture_ratio x free speed)
    zone: str                  #: the plant zone whose band holds the final speed, or ""
    whirl: float               #: m or rad, mean over the final window
    whirl_growth: float        #: 1/s, log-slope of the whirl over the final window

    @property
    def free(self) -> bool:
        """Outside every zone: not captured, not in a band, whirl bounded."""
        return not self.captured and not self.zone and not self.whirl_growth > WHIRL_GROWTH

    def to_dict(self) -> dict:
        return {"mean_speed_rad_s": self.mean_speed, "free_speed_rad_s": self.free_speed, "captured": self.captured,
                "zone": self.zone, "whirl": self.whirl, "whirl_growth_1_s": self.whirl_growth, "free": self.free}


def _growth(t, a, segments: int = 4) -> float:
    """Log-slope (1/s) of the whirl envelope: the maxima of ``segments`` equal parts."""
    parts = np.array_split(np.arange(t.size), segments)
    parts = [p for p in parts if p.size]
    if len(parts) < 2:
        return 0.0
    tc = np.array([t[p].mean() for p in parts])
    env = np.log(np.maximum([np.max(a[p]) for p in parts], 1e-300))
    tt = tc - tc.mean()
    den = float(tt @ tt)
    return float(tt @ (env - env.mean())) / den if den > 0 else 0.0


def plant_state(plant, t, speed, whirl, command, window: float = 2.0) -> PlantState:
    """The end of a run of ``plant`` (a Scenario) from its record."""
    last = t >= t[-1] - window
    mean = float(np.mean(speed[last]))
    free = float(plant.vibration_free_speed(float(np.mean(command[last]))))
    ratio = mean / free if free > 0 and math.isfinite(free) else math.nan
    captured = bool(math.isfinite(ratio) and ratio < plant.settings.capture_ratio)
    zones = _zones(plant)
    inside = next((z.name for z in zones.zones if z.low <= mean <= z.high), "")
    return PlantState(mean, free, captured, inside, float(np.mean(whirl[last])), _growth(t[last], whirl[last]))


def _key(plant) -> tuple:
    return (plant.source,) + tuple(sorted((k, str(v)) for k, v in plant.values.items()))


_ZONES: dict = {}
_HOLDS: dict = {}


def _zones(plant):
    key = _key(plant)
    if key not in _ZONES:
        _ZONES[key] = predict_zones(plant)
    return _ZONES[key]


def _smooth(x, n):
    if n <= 1:
        return x
    kernel = np.ones(n) / n
    pad = np.concatenate((np.full(n // 2, x[0]), x, np.full(n - 1 - n // 2, x[-1])))
    return np.convolve(pad, kernel, mode="valid")


def held(plant, t, speed, torque, span: float | None = None) -> np.ndarray:
    """At each instant: the plant's speed is held -- it does not follow its drive (booleans).

    With the drive's free acceleration ``a = (T - b w) / J`` (the plant's own drive torque
    T, spin inertia J and spin damping b) the speed would close a gap ``a tau`` in one
    drive time constant tau: held where that gap is real (over 1 % of the speed), the
    measured acceleration (of the speed averaged over ``span`` s, default the drive time
    constant within 0.5-2 s: the twist ripples the Cardan line's speed) is less than a quarter
    of ``a``, and either the capture rule holds instantaneously (speed below
    ``capture_ratio`` x (speed + gap)) or the speed lies in one of the plant's zones.
    """
    st = plant.structure
    j, b = float(st.spin_inertia), float(st.spin_damping_coefficient)
    tau = FreeRunningModel(plant, float(t[1] - t[0])).time_constant
    span = min(2.0, max(0.5, tau)) if span is None else span
    n = max(1, int(round(span / float(t[1] - t[0]))))
    w = _smooth(speed, n)
    acc = np.gradient(w, t)
    gap = (_smooth(torque, n) - b * w) / j * tau
    in_zone = np.zeros(w.size, dtype=bool)
    for z in _zones(plant).zones:
        in_zone |= (w >= z.low) & (w <= z.high)
    deficit = w < plant.settings.capture_ratio * (w + gap)
    return (gap > 0.01 * np.maximum(np.abs(w), 1e-9)) & (acc * tau < 0.25 * gap) & (deficit | in_zone)


def intervals(mask, t, gap: float = 2.0):
    """[start, end] times of the True runs of ``mask``, runs closer than ``gap`` s merged."""
    idx = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    runs = [[t[a], t[b - 1]] for a, b in zip(idx[0::2], idx[1::2])]
    merged = []
    for r in runs:
        if merged and r[0] - merged[-1][1] <= gap:
            merged[-1][1] = r[1]
        else:
            merged.append(r)
    return merged


def capture_instant(plant, t, speed, torque, fraction: float = 0.01, window: float = 2.0):
    """(hold onset, capture instant) in s: when the hold that lasts to the end began, and
    the first instant after it with the speed within ``fraction`` of its final mean (None
    where the run does not end held)."""
    runs = intervals(held(plant, t, speed, torque), t)
    if not runs or runs[-1][1] < t[-1] - 0.5:
        return None, None
    onset = float(runs[-1][0])
    mean = float(np.mean(speed[t >= t[-1] - window]))
    near = (np.abs(speed - mean) <= fraction * abs(mean)) & (t >= onset)
    return onset, (float(t[np.argmax(near)]) if near.any() else None)


def false_alarms(plant, t, speed, torque, flags, lookback: float = 1.0, ahead: float = 0.5) -> list:
    """The flag times (s) around which the plant was never held: not at any instant of the
    ``lookback`` s before the flag or the ``ahead`` s after it (the detector needs a window
    of evidence; a flag with no hold near it is a false alarm)."""
    mask = held(plant, t, speed, torque)
    out = []
    for tf in flags:
        sel = (t >= tf - lookback) & (t <= tf + ahead)
        if not mask[sel].any():
            out.append(float(tf))
    return out


@dataclass
class HoldScan:
    """A boost-then-hold scan of open-loop profiles on the plant for one target."""

    target: float              #: rad/s
    holdable: bool             #: the best profile ends within ``tolerance`` of the target, free
    best_mean: float           #: rad/s, final mean speed of the best profile
    best_hold: float           #: V or N·m, its hold command
    boost: float | None        #: V or N·m, the boost used (None: no zone below the target)
    tolerance: float           #: fraction
    tried: list = field(default_factory=list)  #: (hold command, final mean, free at the end)

    def to_dict(self) -> dict:
        return {"target_rad_s": self.target, "holdable": self.holdable, "best_mean_rad_s": self.best_mean,
                "best_hold": self.best_hold, "boost": self.boost, "tolerance": self.tolerance,
                "tried": [{"hold": h, "mean_rad_s": m, "free": f} for h, m, f in self.tried]}


def _passage(plant, boost, up_to, duration):
    """Time (s) a step from rest to ``boost`` first brings the speed to ``up_to``, or None."""
    run = simulate(plant, float(boost), duration=duration, window=min(5.0, 0.25 * duration))
    w = run.reported_speed
    hit = np.nonzero(w >= up_to)[0]
    return float(run.time[hit[0]]) if hit.size else None


def plant_holds(plant, target: float, duration: float, tolerance: float = 0.01,
                holds=np.arange(0.94, 1.1401, 0.025), boosts=(1.15, 1.3, 1.5, 1.75, 2.0, 2.5)) -> HoldScan:
    """Can ``plant`` hold ``target`` rad/s?  The best of a small boost-then-hold scan.

    From rest: where one of the plant's zones lies below the target, a step to the
    first boost (``boosts`` x the plant's hold command) that brings the speed up to the
    target (or past the zone and short of the next one) is held until it does; then the
    hold command, ``holds`` x the plant's hold command of the target, to the end of
    ``duration`` s.  Between the two hold commands whose final means bracket the target a
    secant step, then bisection (up to 8 more runs) look for one that holds it.  Holdable: a profile ends with its mean within
    ``tolerance`` of the target and outside every zone (:class:`PlantState`).
    """
    key = (_key(plant), float(target), float(duration), float(tolerance), tuple(holds), tuple(boosts))
    if key not in _HOLDS:
        _HOLDS[key] = _hold_scan(plant, float(target), float(duration), float(tolerance), holds, boosts)
    return _HOLDS[key]


def _hold_scan(plant, target, duration, tolerance, holds, boosts) -> HoldScan:
    zones = _zones(plant)
    below = [z for z in zones.zones if math.isfinite(z.high) and z.high < target]
    above = [z for z in zones.zones if z.low > target]
    h0 = zones.hold_command(target)
    boost, t_pass = None, 0.0
    if below:
        top = max(z.high for z in below)
        ceiling = min((z.low for z in above), default=math.inf)
        up_to = min(target, max(top * 1.01, 0.5 * (top + ceiling)))
        for f in boosts:
            t_pass = _passage(plant, f * h0, up_to, duration)
            if t_pass is not None:
                boost = f * h0
                break
        if boost is None:
            return HoldScan(target, False, math.nan, math.nan, None, tolerance, [])

    def run(hold):
        if boost is None:
            prof = InputProfile.constant(hold)
        else:
            prof = InputProfile(np.array([0.0, t_pass, t_pass]), np.array([boost, boost, hold]))
        r = simulate(plant, prof, duration=duration, window=2.0)
        state = plant_state(plant, r.time, r.reported_speed, r.whirl_amplitude, r.command)
        return state.mean_speed, state.free

    tried = [(f * h0, *run(f * h0)) for f in holds]
    pairs = sorted(tried)
    for (ha, ma, fa), (hb, mb, fb) in zip(pairs, pairs[1:]):
        if ma <= target <= mb and mb > ma:  # refine within the bracketing pair
            # secant first, then bisection: near a jump (the upper branch just past a critical
            # speed ends) the final speed is not continuous in the hold command
            h = ha + (target - ma) * (hb - ha) / (mb - ma)
            for _ in range(8):
                m, f = run(h)
                tried.append((h, m, f))
                if f and abs(m - target) <= tolerance * target:
                    break
                if m < target:
                    ha = h
                else:
                    hb = h
                h = 0.5 * (ha + hb)
            break
    good = [x for x in tried if x[2]]
    best = min(good or tried, key=lambda x: abs(x[1] - target))
    ok = bool(best[2] and abs(best[1] - target) <= tolerance * target)
    return HoldScan(target, ok, float(best[1]), float(best[0]), boost, tolerance, tried)


def scenario_from(name: str, model_set=(), plant_set=()):
    """(model, plant) scenarios: the plant is the model with ``plant_set`` on top."""
    model = load_scenario(name, list(model_set))
    return model, (model.replace(list(plant_set)) if plant_set else model)
