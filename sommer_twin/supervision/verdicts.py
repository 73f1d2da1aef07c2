"""Verdicts from the plant's own record: what the machine did, whatever a component says.

A supervisor that reports ``reached`` has not reached anything; a rotor whose mean speed
sits within 1 % of the target, its whirl quiet, has.  These functions judge a run by the
plant's record (times s, speeds rad/s, whirl m or rad, commands V or N·m) and by the
plant's own parameters -- which only the evaluation knows; the detector and the
supervisor are given the model.

* :func:`plant_state` -- how a run ends: captured by the capture rule, inside one of the
  plant's zones, whirl growing;
* :func:`free_speeds` -- where the plant's own analysis says it runs free, and the free
  speed nearest a target: outside every band of the plant's zones (the rotating-frame
  stability's parametric interval and permanent threshold, the lateral rotor's
  energy-balance bands), below the rated speed and held within the supply limit (the hold
  command, and for the lateral rotor the coast-up jump past every band below);
* :func:`judge_control` -- a speed target's verdict: a target the plant can run free at is
  reached on the plant's record (within :data:`SPEED_TOLERANCE`, settled, free); one it
  cannot is refused or failed with the rotor free no farther from it than its nearest free
  speed, within :data:`FREE_SPEED_TOLERANCE`; the supervisor's word never passes a row;
* :func:`plant_holds` -- can the plant hold a speed at all?  A small boost-then-hold scan
  of open-loop profiles on the plant (boost until the rotor is up to the target, or past
  the zone below it, then a constant hold command), the best of which is reported -- for
  the Cardan line, whose bands are transient observations rather than an analysis;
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
           "WHIRL_GROWTH", "intervals", "FreeSpeeds", "free_speeds", "ControlVerdict", "judge_control",
           "SPEED_TOLERANCE", "SPEED_FLOOR", "FREE_SPEED_TOLERANCE", "reach_tolerance", "ANALYSED",
           "EDGE_TOLERANCE", "EDGE_DEFICIT"]

#: 1/s: a final-window whirl growing faster than this is not bounded
WHIRL_GROWTH = 0.05

#: a final speed within this fraction under a band's low edge -- where a captured rotor sits --
#: lies in the band when its drive would carry a free rotor more than :data:`EDGE_DEFICIT`
#: faster: the rotor is held *on* the edge.  Section 5's plant with k_m 19 % low, dipped to
#: 38.7 V, sits 2e-5 rad/s under its 89.654 rad/s bound, a steady 5.3 mm whirl neither growing
#: nor decaying, at 0.93 of its vibration-free speed: the capture rule's 0.9 calls it free.  A
#: rotor running free just under a threshold (0.9999 of its free speed, its whirl decaying) is
#: not in the band; a safe speed is kept 3 % outside
EDGE_TOLERANCE = 0.002
#: the speed deficit (a fraction of the vibration-free speed) of a rotor held on a band's low edge
EDGE_DEFICIT = 0.02

#: the evaluation's tolerance for a target reached (whatever the supervisor's own
#: ``speed_tolerance``): the plant's final mean within this fraction of the target, at least
#: :data:`SPEED_FLOOR` rad/s, and the speed staying there to the end of the record
SPEED_TOLERANCE = 0.01
#: rad/s: the least tolerance of a target reached (a target near rest)
SPEED_FLOOR = 0.5
#: the evaluation's tolerance for a target held off: the plant may end this fraction of the
#: target farther from it than its nearest free speed -- room for a safe speed kept 3 % outside
#: a band edge and the 1 % to which a speed is judged settled
FREE_SPEED_TOLERANCE = 0.04


@dataclass(frozen=True)
class PlantState:
    """How a run ends, from the plant's record over the final window."""

    mean_speed: float          #: rad/s
    free_speed: float          #: rad/s, the plant's vibration-free speed for the final mean command
    captured: bool             #: by the capture rule (mean < capture_ratio x free speed)
    #: the plant zone whose band holds the final speed (or on whose low edge the rotor is held:
    #: :data:`EDGE_TOLERANCE`), or ""
    zone: str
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

    def holds(z):  # in the band, or held on its low edge (where a capture sits) with a speed deficit
        on_edge = z.low * (1.0 - EDGE_TOLERANCE) <= mean < z.low and math.isfinite(ratio) and \
            ratio < 1.0 - EDGE_DEFICIT
        return z.low <= mean <= z.high or on_edge

    inside = next((z.name for z in zones.zones if holds(z)), "")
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


def _has_analysis(plant) -> bool:
    """Do the plant's zones come from an analysis of its parameters?  The lateral rotor's
    (energy balance) and the Jeffcott shaft's (rotating-frame stability) do; the Cardan
    line's bands are the speeds transients were seen captured at, fractions of omega_n0."""
    from ..physics.jeffcott_shaft import JeffcottParameters
    from ..physics.lateral_rotor import LateralRotorParameters

    return isinstance(plant.structure, (JeffcottParameters, LateralRotorParameters))


#: does a plant's zone prediction come from an analysis (else: transient observations)?
ANALYSED = _has_analysis


def reach_tolerance(target: float) -> float:
    """rad/s: how near the plant's final mean must be to ``target`` (rad/s) for it to count
    as reached -- the evaluation's :data:`SPEED_TOLERANCE`, at least :data:`SPEED_FLOOR`."""
    return max(SPEED_TOLERANCE * abs(float(target)), SPEED_FLOOR)


def settle_time_within(t, w, target, tol, start):
    """First time after ``start`` (s) from which the speed ``w`` stays within ``tol`` of
    ``target`` (rad/s) to the end of the record, or None."""
    sel = t >= start
    t, w = t[sel], w[sel]
    if not t.size:
        return None
    out = np.abs(w - target) > tol
    if out[-1]:
        return None
    bad = np.nonzero(out)[0]
    return float(t[bad[-1] + 1] if bad.size else t[0])


@dataclass(frozen=True)
class FreeSpeeds:
    """Where the plant runs free by its own analysis, and what that says of one target.

    Attributes
    ----------
    target : float
        rad/s.
    intervals : tuple of (float, float)
        The free speeds, rad/s: outside every band of the plant's zones, up to ``ceiling``,
        held within the supply limit.
    ceiling : float
        rad/s: the rated speed, or the fastest the supply holds, whichever is lower (or the
        low edge of a band no command within the supply carries the rotor past).
    reachable : bool
        The target is a free speed.
    nearest, below, above : float
        rad/s: the free speed nearest the target (the target itself when reachable), the
        nearest at or below it and at or above it (NaN: none on that side).
    why : str
        What keeps the target from being free ("" when reachable).
    analysed : bool
        The bands come from an analysis (False: the Cardan line's transient-observed bands).
    """

    target: float
    intervals: tuple
    ceiling: float
    reachable: bool
    nearest: float
    below: float
    above: float
    why: str = ""
    analysed: bool = True

    def to_dict(self) -> dict:
        def clean(x):
            return None if not math.isfinite(x) else float(x)

        return {"target_rad_s": self.target, "free_rad_s": [[clean(a), clean(b)] for a, b in self.intervals],
                "ceiling_rad_s": clean(self.ceiling), "reachable": self.reachable,
                "nearest_rad_s": clean(self.nearest), "below_rad_s": clean(self.below),
                "above_rad_s": clean(self.above), "why": self.why, "analysed": self.analysed}


def _within_supply(hold, a: float, b: float, supply: float, samples: int) -> list:
    """The parts of [a, b] (rad/s) whose hold command ``hold(w)`` the supply gives
    (|hold| <= ``supply``), each edge bisected to 1e-6 of the speed."""
    w = np.linspace(max(a, 1e-6), b, samples)
    ok = np.array([abs(hold(x)) <= supply for x in w])

    def edge(lo, hi):  # ok at lo, not at hi (or the reverse): the change between them
        first = abs(hold(lo)) <= supply
        for _ in range(60):
            if hi - lo <= 1e-6 * max(hi, 1.0):
                break
            mid = 0.5 * (lo + hi)
            if (abs(hold(mid)) <= supply) == first:
                lo = mid
            else:
                hi = mid
        return lo if first else hi

    out, start = [], (a if ok[0] else None)
    for i in range(1, w.size):
        if ok[i] and not ok[i - 1]:
            start = edge(w[i - 1], w[i])
        elif not ok[i] and ok[i - 1]:
            out.append((start, edge(w[i - 1], w[i])))
            start = None
    if start is not None:
        out.append((start, b))
    return [(float(x), float(y)) for x, y in out if y > x]


def free_speeds(plant, target: float, samples: int = 200) -> FreeSpeeds:
    """The plant's free speeds by its own analysis (:func:`~sommer_twin.analyses.zones.predict_zones`
    of the *plant*, never the model) and the nearest one to ``target`` rad/s.

    Free: outside every band of the plant's zones (the parametric interval and the
    permanent threshold from the rotating-frame stability, the lateral rotor's unreachable
    bands from the energy balance; the Cardan line's bands are transient observations), at
    most the rated speed (``machine.rated_speed``), and held within the supply limit
    (``plant.supply_limit`` against the plant's hold command; above a lateral-rotor band
    whose coast-up jump command exceeds the supply nothing is reached).  How high a step
    must go to carry the rotor through a parametric interval is a transient property no
    analysis gives: that passage is taken as possible within the supply.  The nearest free
    speed is the closest point of the free set, on either side of the target (the lower
    one on a tie).
    """
    target = float(target)
    zones = _zones(plant)
    supply = float(plant.supply_limit)
    unit = plant.command_unit
    rated = float(plant.rated_speed)
    top = min(rated, float(plant.vibration_free_speed(supply)))
    bands = sorted((float(z.low), float(z.high), z) for z in zones.zones)
    bar = None  # the first band no command within the supply carries the rotor past
    for lo, hi, z in bands:
        if z.escape_command is not None and abs(z.escape_command) > supply and lo < top:
            bar, top = z, lo
            break
    free, start = [], 0.0
    for lo, hi, _ in bands:
        if lo > start:
            free.append((start, min(lo, top)))
        start = max(start, hi)
        if start >= top:
            break
    if start < top:
        free.append((start, top))
    intervals = []
    for a, b in free:
        if b > a:
            intervals += _within_supply(zones.hold_command, a, b, supply, samples)
    ceiling = max((b for _, b in intervals), default=0.0)
    reachable = any(a <= target <= b for a, b in intervals)
    below = max((min(b, target) for a, b in intervals if a <= target), default=math.nan)
    above = min((max(a, target) for a, b in intervals if b >= target), default=math.nan)
    sides = [x for x in (below, above) if math.isfinite(x)]
    nearest = min(sides, key=lambda x: (abs(x - target), x)) if sides else math.nan
    why = ""
    if not reachable:
        inside = next((z for lo, hi, z in bands if lo <= target <= hi), None)
        if inside is not None and math.isinf(inside.high):
            why = f"above the {inside.name} threshold {inside.low:.2f} rad/s"
        elif inside is not None:
            why = f"inside {inside.name} ({inside.low:.2f}-{inside.high:.2f} rad/s)"
        elif bar is not None and target > bar.low:
            why = (f"past {bar.name}, whose coast-up jump needs {bar.escape_command:.2f} {unit}, above the supply's "
                   f"{supply:g} {unit}")
        elif target > rated:
            why = f"above the rated speed {rated:g} rad/s"
        else:
            why = f"more than the supply's {supply:g} {unit} holds ({ceiling:.2f} rad/s at most)"
    return FreeSpeeds(target, tuple(intervals), ceiling, reachable, target if reachable else nearest, below, above,
                      why, _has_analysis(plant))


@dataclass(frozen=True)
class ControlVerdict:
    """The verdict of a speed target on the plant's record (see :func:`judge_control`)."""

    passed: bool
    #: "reached", "held at its nearest free speed" (the two that pass); "left captured",
    #: "false reached", "refused a reachable target", "failed a reachable target", "missed",
    #: "not refused", "held away from its nearest free speed"
    category: str
    reachable: bool
    reached: bool                #: the plant at the target (within the tolerance, settled, free)
    settle_time: float | None    #: s from the target's arrival to the speed settling within the tolerance
    outcome: str                 #: the supervisor's word (judged, not believed)
    state: PlantState
    free: FreeSpeeds
    expected: str
    measured: str

    def to_dict(self) -> dict:
        return {"passed": self.passed, "category": self.category, "reachable": self.reachable,
                "reached": self.reached, "settle_time_s": self.settle_time, "outcome": self.outcome,
                "plant": self.state.to_dict(), "free_speeds": self.free.to_dict(),
                "speed_tolerance": SPEED_TOLERANCE, "free_speed_tolerance": FREE_SPEED_TOLERANCE}


def judge_control(plant, target: float, t, speed, whirl, command, outcome: str, target_time: float = 0.0,
                  reachable: bool | None = None, free: FreeSpeeds | None = None) -> ControlVerdict:
    """The verdict of a speed ``target`` (rad/s) given at ``target_time`` s, from the plant's
    record ``t, speed, whirl, command`` (s, rad/s, m or rad, V or N·m) and the plant's own
    analysis (:func:`free_speeds`; ``reachable`` overrides its word, as a hold scan does for
    the Cardan line).  ``outcome`` is the supervisor's word: judged, never believed.

    * a target the plant runs free at passes when the plant's final mean is within
      :func:`reach_tolerance` of it, stays there to the end, the rotor free, and the
      supervisor neither refused nor failed;
    * a target it cannot passes when the supervisor said ``refused`` or ``failed`` and the
      rotor ends free no farther from the target than the plant's nearest free speed plus
      :data:`FREE_SPEED_TOLERANCE` of the target -- at rest, below a zone it could have
      been held above, or anywhere else away from that speed it fails;
    * a ``reached`` the plant's record does not show, and a rotor left captured, in a band
      or its whirl growing, fail either way.
    """
    target = float(target)
    free = free if free is not None else free_speeds(plant, target)
    reachable = free.reachable if reachable is None else bool(reachable)
    state = plant_state(plant, t, speed, whirl, command)
    tol = reach_tolerance(target)
    settle = settle_time_within(t, speed, target, tol, target_time)
    reached = state.free and abs(state.mean_speed - target) <= tol and settle is not None
    gave_up = outcome in ("refused", "failed")
    off = abs(state.mean_speed - target)
    nearest = free.nearest if not reachable and math.isfinite(free.nearest) else target
    limit = abs(nearest - target) + FREE_SPEED_TOLERANCE * abs(target)
    if not state.free:
        category = "left captured"
    elif outcome == "reached" and not reached:
        category = "false reached"
    elif reachable:
        category = ("reached" if reached and not gave_up else f"{outcome} a reachable target" if gave_up
                    else "missed")
    elif not gave_up:
        category = "not refused"
    else:
        category = "held at its nearest free speed" if off <= limit else "held away from its nearest free speed"
    passed = category in ("reached", "held at its nearest free speed")
    if reachable:
        expected = (f"reached (the plant runs free at {target:g} rad/s, by its "
                    f"{'analysis' if free.analysed else 'hold scan'})")
    else:
        expected = (f"refused or failed, the rotor free within {limit:.2f} rad/s of {target:g} (the plant's nearest "
                    f"free speed {_speed(nearest)}: the target is {free.why or 'not held by its scan'})")
    why = ("" if state.free else " (" + ("captured" if state.captured else f"in {state.zone}" if state.zone
                                         else "whirl growing") + ")")
    measured = (f"supervisor: {outcome or 'none'}; plant {state.mean_speed:.2f} rad/s, "
                f"{'free' if state.free else 'NOT free'}{why}, {off:.2f} rad/s from the target: {category}")
    return ControlVerdict(passed, category, reachable, reached, None if settle is None else settle - target_time,
                          outcome, state, free, expected, measured)


def _speed(x) -> str:
    return f"{x:.2f} rad/s" if math.isfinite(x) else "none"


def scenario_from(name: str, model_set=(), plant_set=()):
    """(model, plant) scenarios: the plant is the model with ``plant_set`` on top."""
    model = load_scenario(name, list(model_set))
    return model, (model.replace(list(plant_set)) if plant_set else model)
