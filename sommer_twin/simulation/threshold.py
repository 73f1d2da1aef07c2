"""Escape thresholds: the least step input that escapes a capture zone.

Bisection on transients: each trial is a step from the scenario's initial state to a
constant command (V, or N·m for a torque drive), classified captured or escaped by the
rule of :mod:`sommer_twin.simulation.transient`.  With ``workers > 1`` each round runs
``workers`` interior trials in parallel processes, shrinking the bracket by a factor of
``workers + 1`` per round instead of 2.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..physics.parameter_set import ParameterError
from .profiles import InputProfile
from .scenario import Scenario, load_scenario
from .transient import simulate

__all__ = ["escape_threshold", "ThresholdResult", "Trial", "classify"]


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
