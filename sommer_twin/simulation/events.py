"""Speed jumps and resonance episodes in a transient, from its speed deficit.

The *speed deficit* is the vibration-free speed for the instantaneous command minus the
smoothed reported speed (rad/s): the speed the drive is losing to vibration.  It grows
while the rotor is captured and changes abruptly at a Sommerfeld jump:

* an **upward jump** (escape) is a fast fall of the deficit,
* a **downward jump** (onset of capture, or a drop through a critical speed on
  coast-down) is a fast rise,
* a **resonance episode** is a local maximum of the deficit (passage or capture).

"Fast" means faster than ``jump_rate`` rad/s^2, well above what a ramped drive does by
itself.  Used by the reproduction report to find the zones of Fig. 13 and usable by a
capture detector on recorded data.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

__all__ = ["SpeedEvent", "speed_deficit", "find_speed_events"]


@dataclass(frozen=True)
class SpeedEvent:
    """A jump (``'up'``/``'down'``) or a resonance ``'peak'`` of the speed deficit."""

    kind: str
    time: float  #: s
    speed: float  #: rad/s, smoothed reported speed at the event
    command: float  #: V or N·m at the event
    magnitude: float  #: rad/s: deficit change across a jump, or the peak deficit


def speed_deficit(result, span: float = 1.0) -> np.ndarray:
    """Vibration-free speed minus smoothed reported speed, rad/s, per sample."""
    sc = result.scenario
    free = np.array([sc.vibration_free_speed(1.0)]) * result.command
    return free - result.smoothed_speed(span)


def _segments(mask):
    """(start, stop) index pairs of the True runs of a boolean array."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]))


def find_speed_events(result, jump_rate: float = 4.0, peak_prominence: float = 5.0,
                      span: float = 1.0) -> list[SpeedEvent]:
    """Jumps and resonance peaks of a transient, in time order.

    Parameters
    ----------
    result : TransientResult
    jump_rate : float
        rad/s^2; deficit slopes beyond this are jumps.
    peak_prominence : float
        rad/s; deficit maxima standing this far above both neighbouring minima are
        resonance peaks.
    span : float
        s, smoothing window of the speed.
    """
    t = result.time
    deficit = speed_deficit(result, span)
    speed = result.smoothed_speed(span)
    dt = t[1] - t[0]
    slope = np.gradient(deficit, dt)
    n = max(1, int(round(span / dt)))
    slope = np.convolve(np.pad(slope, (n // 2, n - 1 - n // 2), mode="edge"), np.ones(n) / n, mode="valid")
    events = []
    for kind, mask in (("down", slope > jump_rate), ("up", slope < -jump_rate)):
        for a, b in _segments(mask):
            k = a + int(np.argmax(np.abs(slope[a:b])))
            change = float(deficit[min(b, len(t) - 1)] - deficit[a])
            events.append(SpeedEvent(kind, float(t[k]), float(speed[k]), float(result.command[k]), change))
    # resonance peaks: maxima of the deficit standing out by ``peak_prominence``
    peaks, props = find_peaks(deficit, prominence=peak_prominence)
    for k in peaks:
        events.append(SpeedEvent("peak", float(t[k]), float(speed[k]), float(result.command[k]),
                                 float(deficit[k])))
    return sorted(events, key=lambda e: e.time)
