"""The capture rule: one rule for every kind of Sommerfeld effect, for finished runs and streams.

A run is **captured** when the mean of its reported speed over the final ``window`` s is
below ``capture_ratio`` times the *vibration-free speed* of the applied command: the
speed the drive would reach if no power went into vibration
(:meth:`~sommer_twin.simulation.scenario.Scenario.vibration_free_speed`; V/k_m for the
Jeffcott shaft, k_m V/(k_m^2 + R b) with spin damping b, T/b for a torque drive).

:class:`CaptureRule` classifies a finished transient (what ``simulate`` and the threshold
searches report); :class:`CaptureMonitor` applies the same rule to a stream of samples,
one at a time, as the capture detector receives them.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["CaptureRule", "CaptureVerdict", "CaptureMonitor", "window_mean"]


def speed_ratio(mean_speed: float, free_speed: float) -> float:
    """mean / vibration-free speed, NaN where the free speed is 0 or infinite."""
    if free_speed == 0.0 or math.isinf(free_speed):
        return math.nan
    return mean_speed / free_speed


def window_mean(time: np.ndarray, speed: np.ndarray, window: float) -> float:
    """Mean of ``speed`` over the samples with ``time >= time[-1] - window`` (rad/s)."""
    last = time >= time[-1] - window
    return float(np.mean(speed[last]))


@dataclass(frozen=True)
class CaptureVerdict:
    """The rule applied once: mean speed (rad/s), free speed (rad/s), their ratio, captured."""

    mean_speed: float
    vibration_free_speed: float
    speed_ratio: float
    captured: bool


@dataclass(frozen=True)
class CaptureRule:
    """Captured when the window-mean speed < ``capture_ratio`` x the vibration-free speed.

    Parameters
    ----------
    capture_ratio : float
        In (0, 1); the scenario's ``simulation.capture_ratio`` (0.9).
    window : float
        Final averaging window in s; the scenario's ``simulation.summary_window`` (10 s).
    """

    capture_ratio: float
    window: float

    @classmethod
    def from_settings(cls, settings, window: float | None = None) -> "CaptureRule":
        return cls(settings.capture_ratio, settings.summary_window if window is None else float(window))

    def verdict(self, mean_speed: float, free_speed: float) -> CaptureVerdict:
        ratio = speed_ratio(mean_speed, free_speed)
        captured = bool(ratio < self.capture_ratio) if math.isfinite(ratio) else False
        return CaptureVerdict(float(mean_speed), float(free_speed), ratio, captured)

    def classify(self, time: np.ndarray, speed: np.ndarray, free_speed: float) -> CaptureVerdict:
        """The rule on a finished run (the window is clipped to half the run)."""
        window = min(self.window, 0.5 * float(time[-1]))
        return self.verdict(window_mean(time, speed, window), free_speed)


class CaptureMonitor:
    """:class:`CaptureRule` on a stream: push samples, read the verdict at any time.

    Keeps the samples of the last ``rule.window`` s (a running sum, re-summed every
    ``resum_every`` pushes so rounding never drifts).  ``ready`` tells whether a full
    window has been seen since the start or the last :meth:`reset` (e.g. a new command).
    """

    def __init__(self, rule: CaptureRule, resum_every: int = 10_000):
        self.rule = rule
        self._samples: deque = deque()
        self._sum = 0.0
        self._pushes = 0
        self._resum = int(resum_every)
        self._start = None

    def reset(self) -> None:
        self._samples.clear()
        self._sum = 0.0
        self._start = None

    def push(self, t: float, speed: float) -> None:
        """Add the reported speed (rad/s) at simulated time ``t`` (s, non-decreasing)."""
        if self._start is None:
            self._start = t
        self._samples.append((t, speed))
        self._sum += speed
        edge = t - self.rule.window
        while self._samples and self._samples[0][0] < edge:
            self._sum -= self._samples.popleft()[1]
        self._pushes += 1
        if self._pushes % self._resum == 0:
            self._sum = math.fsum(s for _, s in self._samples)

    @property
    def ready(self) -> bool:
        return bool(self._samples) and self._samples[-1][0] - self._start >= self.rule.window

    @property
    def mean_speed(self) -> float:
        return self._sum / len(self._samples) if self._samples else math.nan

    def verdict(self, free_speed: float) -> CaptureVerdict:
        return self.rule.verdict(self.mean_speed, free_speed)
