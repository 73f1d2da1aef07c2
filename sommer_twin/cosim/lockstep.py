"""Lockstep rule shared by the motor and rotor nodes (no ROS here).

A node at exchange k may step to k+1 only when it holds its peer's sample for k: it
never steps past t_k on stale data.  Peer samples arrive in any order and are buffered
by exchange index; samples older than the node's own index are dropped.  Optional
wall-clock pacing (``real_time_factor`` > 0) holds a step until
``wall_elapsed >= t_k+1 / real_time_factor``; 0 runs as fast as the peer allows.
"""
from __future__ import annotations

import math
import time

from ..physics.parameter_set import ParameterError

__all__ = ["Lockstep", "MAX_CATCH_UP"]

#: s of wall time by which the pacing may be behind and catch up (a scheduling hiccup); a longer
#: hold -- the peer or the supervisor waited for -- is not made up beyond it, so that the twin does
#: not run flat out for as long as it was held
MAX_CATCH_UP = 0.5


class Lockstep:
    """Buffers a peer's samples and decides when the next step may run."""

    def __init__(self, period_s: float, real_time_factor: float = 0.0, stop_time: float = math.inf,
                 wall_clock=time.monotonic):
        if not (math.isfinite(real_time_factor) and real_time_factor >= 0):
            raise ParameterError(f"real_time_factor must be >= 0, got {real_time_factor!r}")
        if not (stop_time > 0):
            raise ParameterError(f"stop_time must be > 0 s, got {stop_time!r}")
        self.period = period_s
        self.rtf = float(real_time_factor)
        self.stop_time = stop_time
        self.k = 0
        self.peer = {}
        self._wall = wall_clock
        self._wall_start = None
        self.last_peer_wall = wall_clock()

    def set_pace(self, real_time_factor: float) -> None:
        """A new real-time factor, counted from the present step (no catching up)."""
        if not (math.isfinite(real_time_factor) and real_time_factor >= 0):
            raise ParameterError(f"real_time_factor must be >= 0, got {real_time_factor!r}")
        self.rtf = float(real_time_factor)
        self._wall_start = None

    def receive(self, k: int, sample, now: float | None = None) -> None:
        """Store the peer's sample for exchange ``k`` (older ones are ignored); ``now`` is the
        wall-clock time of its arrival if the caller has read the clock already."""
        self.last_peer_wall = self._wall() if now is None else now
        if k >= self.k:
            self.peer[k] = sample

    def next_step(self):
        """The peer sample to step with now, or None (waiting for peer, pacing or stopped)."""
        if (self.k + 1) * self.period > self.stop_time + 0.5 * self.period:
            return None
        sample = self.peer.get(self.k)
        if sample is None:
            return None
        if self.rtf > 0:
            now = self._wall()
            if self._wall_start is None:
                self._wall_start = now - self.k * self.period / self.rtf
            elif now - self._wall_start - (self.k + 1) * self.period / self.rtf > MAX_CATCH_UP:
                # held (or slower than asked): at most MAX_CATCH_UP s of the delay is made up
                self._wall_start = now - (self.k + 1) * self.period / self.rtf - MAX_CATCH_UP
            if now - self._wall_start < (self.k + 1) * self.period / self.rtf:
                return None
        return sample

    def advanced(self) -> None:
        """Record that the step k -> k+1 was taken."""
        self.peer.pop(self.k, None)
        self.k += 1

    @property
    def finished(self) -> bool:
        return (self.k + 1) * self.period > self.stop_time + 0.5 * self.period

    def waiting_for_peer(self) -> bool:
        return not self.finished and self.k not in self.peer

    def seconds_since_peer(self) -> float:
        return self._wall() - self.last_peer_wall
