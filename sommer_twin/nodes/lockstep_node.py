"""Base class of the lockstep pair (motor_node, rotor_node): the shared plumbing.

Declares the timing parameters, buffers the peer's samples in a
:class:`~sommer_twin.cosim.lockstep.Lockstep`, steps whenever the rule allows (on each
peer message, and on a steady-clock timer when paced to the wall clock), warns
periodically while the peer is missing, and stops with an ERROR on ``diagnostics``.
Subclasses implement ``_step(sample) -> bool`` (False: the simulation stopped).
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..cosim.lockstep import Lockstep
from ..cosim.steppers import ExchangeClock
from ..ros import interface as itf
from .common import declare, diagnostic, scenario_from_parameters

__all__ = ["LockstepNode"]


class LockstepNode(Node):
    """A node that advances in lockstep with one peer topic."""

    def __init__(self, name: str, peer_topic: str, peer_node: str, **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        self.peer_topic, self.peer_node = peer_topic, peer_node
        self.scenario = scenario_from_parameters(self)
        self.clock_grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz", 1000.0)))
        self.extrapolation_order = int(declare(self, "extrapolation_order", 2))
        stop = float(declare(self, "stop_time", 0.0))
        self.lockstep = Lockstep(self.clock_grid.step, float(declare(self, "real_time_factor", 0.0)),
                                 stop if stop > 0 else math.inf)
        self.peer_timeout = float(declare(self, "peer_timeout", 2.0))
        self.diag_pub = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._warn_timer = self.create_timer(max(0.1, self.peer_timeout), self._check_peer, clock=steady)
        self._pace_timer = None
        if self.lockstep.rtf > 0:
            self._pace_timer = self.create_timer(min(0.001, self.clock_grid.step), self._advance, clock=steady)

    def _step(self, sample) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def _receive(self, got):
        """Store a decoded ``(k, sample)`` from the peer (None: malformed) and step."""
        if got is None:
            self.get_logger().warning(f"ignoring a malformed or off-grid {self.peer_topic} message")
            return
        self.lockstep.receive(*got)
        self._advance()

    def _advance(self):
        try:
            while True:
                sample = self.lockstep.next_step()
                if sample is None or not self._step(sample):
                    return
        except RCLError as exc:
            if self.context.ok() and "context is invalid" not in str(exc):
                raise  # a real failure; at shutdown a last publish may race the context

    def _fail(self, text: str, values: dict | None = None):
        self.get_logger().error(f"simulation stopped: {text}")
        self.diag_pub.publish(diagnostic(self.get_name(), 2, f"simulation stopped: {text}",
                                         {"scenario": self.scenario.name, **(values or {})}))
        self.lockstep.stop_time = self.clock_grid.time(self.lockstep.k) - self.clock_grid.step
        self.exit_code = 1

    def _check_peer(self):
        if self.lockstep.waiting_for_peer() and self.lockstep.seconds_since_peer() >= self.peer_timeout:
            t = self.clock_grid.time(self.lockstep.k)
            self.get_logger().warning(
                f"waiting for {self.peer_topic} at t = {t:.3f} s: no message for "
                f"{self.lockstep.seconds_since_peer():.1f} s (is {self.peer_node} running?)"
            )
