"""Escape thresholds: the least step input that escapes a capture zone.

Bisection on transients: each trial is a step from the scenario's initial state to a
constant command (V, or N·m for a torque drive), classified captured or escaped by the
rule of :mod:`sommer_twin.simulation.transient`.  With ``workers > 1`` each round runs
``workers`` interior trials in parallel processes, shrinking the bracket by a factor of
``workers + 1`` per round instead of 2.
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..physics.parameter_set import ParameterError
from .profiles import InputProfile
from .scenario import Scenario, load_scenario
from .transient import simulate

__all__ = ["escape_threshold", "ThresholdResult", "Trial", "classify",
           "escape_windows", "EscapeWindows", "EscapeWindow", "Edge", "TransientDiverged"]


@dataclass(frozen=True)
class Trial:
    """One bracketing transient."""

    command: float
    mean_speed: float
    whirl_amplitude: float
    captured: bool
    escape_time: float | None


@dataclass
class ThresholdResult:
    """Escape threshold found by bisection (command in V, or N·m for torque drive)."""

    scenario: str
    command_kind: str
    threshold: float  #: midpoint of the final bracket
    lower: Trial  #: highest captured trial
    upper: Trial  #: lowest escaping trial
    tolerance: float
    trials: list = field(default_factory=list)
    time_step: float = 0.0
    duration: float = 0.0

    @property
    def key(self) -> str:
        return "escape_torque" if self.command_kind == "torque" else "escape_voltage"

    def to_dict(self) -> dict:
        def trial(t: Trial):
            return dict(t.__dict__)

        return {
            "scenario": self.scenario,
            self.key: self.threshold,
            "bracket": [self.lower.command, self.upper.command],
            "captured_run": trial(self.lower),
            "escaped_run": trial(self.upper),
            "trials": [trial(t) for t in sorted(self.trials, key=lambda t: t.command)],
            "tolerance": self.tolerance,
            "time_step_s": self.time_step,
            "duration_s": self.duration,
        }

    def text(self) -> str:
        unit = "N·m" if self.command_kind == "torque" else "V"
        lo, hi = self.lower, self.upper
        return (
            f"{self.scenario}: {self.key.replace('_', ' ')} {self.threshold:.4f} {unit} "
            f"(captured at {lo.command:.4f} {unit}: {lo.mean_speed:.2f} rad/s; "
            f"escapes at {hi.command:.4f} {unit}: {hi.mean_speed:.2f} rad/s; "
            f"{len(self.trials)} transients)"
        )


def classify(scenario: Scenario, command: float, duration: float | None = None,
             time_step: float | None = None) -> Trial:
    """Run one step-input transient and classify it."""
    s = simulate(scenario, InputProfile.constant(command), duration=duration, time_step=time_step).summary()
    return Trial(float(command), s.mean_speed, s.whirl_amplitude, s.captured, s.escape_time)


def _worker(args):
    source, values, command, duration, time_step = args
    scenario = load_scenario(source, values)
    return classify(scenario, command, duration, time_step)


def escape_threshold(scenario: Scenario, lo: float, hi: float, tol: float = 0.01,
                     duration: float | None = None, time_step: float | None = None,
                     workers: int = 1) -> ThresholdResult:
    """Least step command in ``[lo, hi]`` that escapes, to within ``tol``.

    Raises
    ------
    ParameterError
        If ``lo`` does not capture or ``hi`` does not escape (nothing to bisect).
    """
    for name, v in (("lo", lo), ("hi", hi), ("tol", tol)):
        if not math.isfinite(v):
            raise ParameterError(f"--{name} must be finite, got {v!r}")
    if not hi > lo:
        raise ParameterError(f"--hi must exceed --lo, got lo={lo} hi={hi}")
    if not tol > 0:
        raise ParameterError(f"--tol must be > 0, got {tol}")
    workers = max(1, int(workers))
    pool = None
    if workers > 1:
        # compile in the parent first so that forked workers inherit the kernels
        simulate(scenario, lo, duration=10 * scenario.settings.time_step)
        pool = ProcessPoolExecutor(max_workers=workers)

    def run_many(commands):
        if pool is None:
            return [classify(scenario, c, duration, time_step) for c in commands]
        overrides = {k: v for k, v in scenario.values.items()}
        jobs = [(scenario.source, overrides, c, duration, time_step) for c in commands]
        return list(pool.map(_worker, jobs))

    try:
        trials = run_many([lo, hi])
        low, high = trials
        if not low.captured:
            raise ParameterError(
                f"lo = {lo:g} is not captured (mean speed {low.mean_speed:.2f} rad/s): lower --lo"
            )
        if high.captured:
            raise ParameterError(
                f"hi = {hi:g} does not escape (mean speed {high.mean_speed:.2f} rad/s): raise --hi"
            )
        while high.command - low.command > tol:
            points = np.linspace(low.command, high.command, workers + 2)[1:-1]
            results = run_many(list(points))
            trials.extend(results)
            for r in results:  # ascending: last captured, first escaped
                if r.captured:
                    low = r
            for r in reversed(results):
                if not r.captured and r.command > low.command:
                    high = r
            # keep the bracket consistent if classification is not monotone
            if high.command <= low.command:
                high = min((t for t in trials if not t.captured and t.command > low.command),
                           key=lambda t: t.command)
    finally:
        if pool is not None:
            pool.shutdown()
    return ThresholdResult(
        scenario=scenario.name,
        command_kind=scenario.command_kind,
        threshold=0.5 * (low.command + high.command),
        lower=low,
        upper=high,
        tolerance=tol,
        trials=trials,
        time_step=scenario.settings.time_step if time_step is None else time_step,
        duration=scenario.settings.duration if duration is None else duration,
    )


# -- every edge in a range -------------------------------------------------------------
# The escape set of a step from rest is not always an interval: Section 5 with
# c = 80 N·s/m escapes at 73.8-75.5 V, is captured at 75.6-81.3 V and escapes again from
# 81.4 V, so one bisection returns whichever edge its bracket holds.  escape_windows
# scans the range and bisects every captured/escaped edge the scan shows.

class TransientDiverged(ParameterError):
    """A trial transient diverged (non-finite state or whirl beyond the limit).

    A ParameterError, so the command line reports it in one line with exit status 2:
    the scenario, step size or range asked for cannot be integrated.
    """


@dataclass(frozen=True)
class Edge:
    """One captured/escaped boundary of the step-from-rest outcome, bracketed to ``tol``.

    ``lower`` and ``upper`` are the trials on either side (command in V, or N·m for a
    torque drive); exactly one of them is captured.
    """

    lower: Trial
    upper: Trial

    @property
    def command(self) -> float:
        """Midpoint of the final bracket (V or N·m)."""
        return 0.5 * (self.lower.command + self.upper.command)

    @property
    def escapes_above(self) -> bool:
        """True for a captured-below / escapes-above edge (an escape threshold)."""
        return self.lower.captured

    def to_dict(self) -> dict:
        return {"command": self.command, "escapes_above": self.escapes_above,
                "bracket": [self.lower.command, self.upper.command],
                "lower_run": dict(self.lower.__dict__), "upper_run": dict(self.upper.__dict__)}


@dataclass(frozen=True)
class EscapeWindow:
    """A command interval whose steps from rest all escaped (V or N·m).

    ``low``/``high`` are the outermost escaping trials; ``open_low``/``open_high`` say
    that the window reaches the end of the searched range (it may extend beyond it).
    """

    low: float
    high: float
    open_low: bool
    open_high: bool

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class EscapeWindows:
    """Every escape edge and escaping interval of step inputs within ``[lo, hi]``.

    The coarse scan has ``n_scan`` equally spaced commands; an interval narrower than
    its spacing can fall between two scan points unseen (the scan spacing is the
    resolution), and each edge the scan shows is bisected until its bracket is at most
    ``tolerance`` wide.
    """

    scenario: str
    command_kind: str
    lo: float
    hi: float
    n_scan: int
    tolerance: float
    edges: list
    windows: list
    trials: list = field(default_factory=list)
    time_step: float = 0.0
    duration: float = 0.0

    @property
    def unit(self) -> str:
        return "N·m" if self.command_kind == "torque" else "V"

    @property
    def thresholds(self) -> list:
        """Midpoints of the captured-below / escapes-above edges, ascending."""
        return [e.command for e in self.edges if e.escapes_above]

    def to_dict(self) -> dict:
        return {
            "scenario": self.scenario,
            "command_kind": self.command_kind,
            "range": [self.lo, self.hi],
            "scan_points": self.n_scan,
            "tolerance": self.tolerance,
            "edges": [e.to_dict() for e in self.edges],
            "escape_windows": [w.to_dict() for w in self.windows],
            "transients": len(self.trials),
            "time_step_s": self.time_step,
            "duration_s": self.duration,
        }

    def text(self) -> str:
        u = self.unit
        lines = [f"{self.scenario}: {len(self.edges)} edges in [{self.lo:g}, {self.hi:g}] {u} "
                 f"({self.n_scan}-point scan, bisected to {self.tolerance:g} {u}; {len(self.trials)} transients)"]
        for e in self.edges:
            kind = "escapes above" if e.escapes_above else "captured above"
            lines.append(f"  edge {e.command:.4f} {u}  ({kind}; bracket {e.lower.command:.4f}-{e.upper.command:.4f})")
        for w in self.windows:
            lo = f"{'<=' if w.open_low else ''}{w.low:.4f}"
            hi = f"{w.high:.4f}{'+' if w.open_high else ''}"
            lines.append(f"  escapes {lo} - {hi} {u}")
        if not self.windows:
            lines.append("  no step in the range escapes")
        return "\n".join(lines)


def _trial(scenario: Scenario, command: float, duration, time_step) -> Trial:
    s = simulate(scenario, InputProfile.constant(command), duration=duration, time_step=time_step).summary()
    if s.diverged:
        raise TransientDiverged(f"step to {command:g} {scenario.command_unit} diverged: {s.message}")
    return Trial(float(command), s.mean_speed, s.whirl_amplitude, s.captured, s.escape_time)


def _trial_worker(args):
    source, values, command, duration, time_step = args
    return _trial(load_scenario(source, values), command, duration, time_step)


def escape_windows(scenario: Scenario, lo: float, hi: float, n_scan: int = 41, tol: float = 0.01,
                   duration: float | None = None, time_step: float | None = None,
                   workers: int = 1) -> EscapeWindows:
    """Every command interval in ``[lo, hi]`` whose step from rest escapes.

    A coarse scan of ``n_scan`` equally spaced step commands (V, or N·m for a torque
    drive), then a bisection of every adjacent captured/escaped pair to within ``tol``
    (all edges advance together, one trial per edge per round, in parallel with
    ``workers > 1``).

    Raises
    ------
    ParameterError
        For a non-finite, empty or reversed range, ``n_scan < 2`` or ``tol <= 0``.
    TransientDiverged
        If a trial transient diverges (no edge is defined there).
    """
    for name, v in (("lo", lo), ("hi", hi), ("tol", tol)):
        if not math.isfinite(v):
            raise ParameterError(f"{name} must be finite, got {v!r}")
    if not hi > lo:
        raise ParameterError(f"the range must have hi > lo, got lo={lo:g} hi={hi:g}")
    if int(n_scan) != n_scan or n_scan < 2:
        raise ParameterError(f"the scan needs at least 2 points, got {n_scan!r}")
    if not tol > 0:
        raise ParameterError(f"tol must be > 0, got {tol}")
    n_scan = int(n_scan)
    workers = max(1, int(workers))
    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 else None

    def run_many(commands):
        if pool is None:
            return [_trial(scenario, float(c), duration, time_step) for c in commands]
        jobs = [(scenario.source, dict(scenario.values), float(c), duration, time_step) for c in commands]
        return list(pool.map(_trial_worker, jobs))

    try:
        if pool is not None:  # compile in the parent so that the workers load the cache
            simulate(scenario, lo, duration=10 * scenario.settings.time_step)
        scan = run_many(np.linspace(lo, hi, n_scan))
        trials = list(scan)
        brackets = [[a, b] for a, b in zip(scan[:-1], scan[1:]) if a.captured != b.captured]
        while True:
            open_ = [br for br in brackets if br[1].command - br[0].command > tol]
            if not open_:
                break
            mids = run_many([0.5 * (a.command + b.command) for a, b in open_])
            trials.extend(mids)
            for br, mid in zip(open_, mids):
                br[0 if mid.captured == br[0].captured else 1] = mid
    finally:
        if pool is not None:
            pool.shutdown()
    edges = [Edge(a, b) for a, b in brackets]
    windows, start = [], (scan[0].command if not scan[0].captured else None)
    for e in edges:
        if e.escapes_above:
            start = e.upper.command
        else:
            windows.append(EscapeWindow(start, e.lower.command, start == scan[0].command, False))
            start = None
    if start is not None:
        windows.append(EscapeWindow(start, scan[-1].command, start == scan[0].command, True))
    return EscapeWindows(
        scenario=scenario.name, command_kind=scenario.command_kind, lo=float(lo), hi=float(hi),
        n_scan=n_scan, tolerance=float(tol), edges=edges, windows=windows, trials=trials,
        time_step=scenario.settings.time_step if time_step is None else float(time_step),
        duration=scenario.settings.duration if duration is None else float(duration),
    )
