"""When ``sommer-twin up`` restarts a crashed node (no ROS).

A node process that exits with a non-zero code (or is killed by a signal) is restarted
after a back-off -- :attr:`RespawnPolicy.first_delay` s, doubling with each restart of that
node up to :attr:`RespawnPolicy.max_delay` -- at most :attr:`RespawnPolicy.max_restarts`
times per node; once a node has run :attr:`RespawnPolicy.healthy_after` s since its last
restart its back-off starts again from ``first_delay`` (its count stays).  A node that
exits with 0 has finished (it was asked to stop): that is never a crash.  The restarted
node rejoins the running twin by itself (motor and rotor from their peer's history and
mirror, the detector and supervisor from the present: ``docs/faults.md``).
"""
from __future__ import annotations

import math
import signal
from dataclasses import dataclass, field

__all__ = ["RespawnPolicy", "Respawner", "exit_text"]


@dataclass(frozen=True)
class RespawnPolicy:
    """Bounds of the restarts (s; counts per node)."""

    max_restarts: int = 5
    first_delay: float = 0.5
    max_delay: float = 8.0
    healthy_after: float = 30.0

    def __post_init__(self):
        from ..physics.parameter_set import ParameterError

        if int(self.max_restarts) != self.max_restarts or self.max_restarts < 0:
            raise ParameterError(f"max_restarts must be a whole number >= 0, got {self.max_restarts!r}")
        for name in ("first_delay", "max_delay", "healthy_after"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be a finite number >= 0 (s), got {value!r}")


def exit_text(code: int) -> str:
    """``exit code 2``, ``killed by SIGKILL``."""
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass
class _Node:
    restarts: int = 0
    delay: float = 0.0
    started: float = 0.0
    due: float | None = None


@dataclass
class Respawner:
    """Bookkeeping of the restarts of one ``up``: :meth:`exited` when a child is seen
    gone, :meth:`due` for the names to start again now, :meth:`restarted` once done."""

    policy: RespawnPolicy = field(default_factory=RespawnPolicy)
    nodes: dict = field(default_factory=dict)

    def started(self, name: str, now: float) -> None:
        """``name`` was started (the first time) at ``now`` (monotonic s)."""
        self.nodes.setdefault(name, _Node(started=now))

    def exited(self, name: str, code: int, now: float) -> tuple[bool, str]:
        """Child ``name`` exited with ``code`` at ``now``: (restart it?, one line saying what happens)."""
        node = self.nodes.setdefault(name, _Node(started=now))
        if code == 0:
            return False, f"{name} finished (exit code 0)"
        if node.restarts >= self.policy.max_restarts:
            return False, (f"{name} {exit_text(code)}; not restarted: it has been restarted "
                           f"{node.restarts} time{'s' if node.restarts != 1 else ''} already "
                           f"(at most {self.policy.max_restarts})")
        if node.restarts == 0 or now - node.started >= self.policy.healthy_after:
            node.delay = self.policy.first_delay
        else:
            node.delay = min(max(node.delay * 2.0, self.policy.first_delay), self.policy.max_delay)
        node.due = now + node.delay
        return True, (f"{name} {exit_text(code)}: restarting it in {node.delay:g} s "
                      f"(restart {node.restarts + 1} of at most {self.policy.max_restarts})")

    def due(self, now: float) -> list[str]:
        """Names whose back-off has passed."""
        return [n for n, node in self.nodes.items() if node.due is not None and now >= node.due]

    def restarted(self, name: str, now: float) -> int:
        """``name`` runs again (started at ``now``); returns its restart count."""
        node = self.nodes[name]
        node.due = None
        node.restarts += 1
        node.started = now
        return node.restarts

    @property
    def pending(self) -> bool:
        """Is a restart waiting for its back-off?"""
        return any(node.due is not None for node in self.nodes.values())

    def counts(self) -> dict:
        """Restarts so far by node (only those restarted)."""
        return {n: node.restarts for n, node in self.nodes.items() if node.restarts}
