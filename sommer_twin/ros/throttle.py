"""Log lines a flood cannot multiply: at most a few per second per kind, the rest counted.

A node that logs every bad (or good) command turns 10,000 messages a second into 10,000
log lines.  :class:`ThrottledLog` lets ``per_second`` lines of each kind through in
every wall-clock second and, at the first line of a later second, says how many of that
kind it held back ("... and 9,996 more rejected targets in the last 1.0 s"); a node's
timer calls :meth:`tick`, so a burst that stops still ends with its count.  One mechanism
for every node: the motor's supply warnings, the supervisor's targets.
"""
from __future__ import annotations

import time

__all__ = ["ThrottledLog"]


class ThrottledLog:
    """Rate-limit log lines per kind.

    Parameters
    ----------
    logger : object
        Has ``info``, ``warning`` and ``error`` (an rclpy logger).
    per_second : int
        Lines of one kind let through per wall-clock second.
    clock : callable
        Wall-clock seconds (``time.monotonic``; a test passes its own).
    """

    def __init__(self, logger, per_second: int = 5, clock=time.monotonic):
        self.logger = logger
        self.per_second = int(per_second)
        self.clock = clock
        self._window: dict[str, float] = {}
        self._shown: dict[str, int] = {}
        self._held: dict[str, int] = {}
        #: lines held back so far, by kind
        self.suppressed: dict[str, int] = {}

    def log(self, kind: str, level: str, text: str) -> bool:
        """Log ``text`` at ``level`` ("info", "warning", "error") unless ``kind`` has had its
        lines this second; returns whether it was logged."""
        now = self.clock()
        start = self._window.get(kind)
        if start is None or now - start >= 1.0:
            held = self._held.get(kind, 0)
            if held:
                self.logger.warning(f"... and {held} more {kind} in the last {now - start:.1f} s")
            self._window[kind], self._shown[kind], self._held[kind] = now, 0, 0
        if self._shown[kind] < self.per_second:
            self._shown[kind] += 1
            # one call site per severity: rclpy's logger refuses two severities from one line
            if level == "error":
                self.logger.error(text)
            elif level == "warning":
                self.logger.warning(text)
            else:
                self.logger.info(text)
            return True
        self._held[kind] += 1
        self.suppressed[kind] = self.suppressed.get(kind, 0) + 1
        return False

    def tick(self) -> None:
        """Close every second that has passed with lines held back: a burst that ends ends with
        its count, not only when the next line of its kind comes (call it from a timer)."""
        now = self.clock()
        for kind, held in self._held.items():
            if held and now - self._window[kind] >= 1.0:
                self.logger.warning(f"... and {held} more {kind} in the last {now - self._window[kind]:.1f} s")
                self._window[kind], self._shown[kind], self._held[kind] = now, 0, 0

    def flush(self) -> None:
        """Say what is held back now (at shutdown, or from a timer)."""
        now = self.clock()
        for kind, held in self._held.items():
            if held:
                self.logger.warning(f"... and {held} more {kind} in the last {now - self._window[kind]:.1f} s")
                self._held[kind] = 0
                self._window[kind], self._shown[kind] = now, 0
