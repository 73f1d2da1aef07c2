"""Base class of the lockstep pair (motor_node, rotor_node): the shared plumbing.

Declares the timing parameters, buffers the peer's samples in a
:class:`~sommer_twin.cosim.lockstep.Lockstep`, steps whenever the rule allows (on each
peer message, and on a steady-clock timer when paced to the wall clock), warns
periodically while the peer is missing, and stops with an ERROR on ``/diagnostics``.
Subclasses provide ``self.stepper`` (a :class:`~sommer_twin.cosim.steppers.Stepper`) and
``_publish(sample)``; every step is ``sample = stepper.step(k, peer_sample)`` then
``_publish(sample)``, and a :class:`~sommer_twin.cosim.steppers.SimulationDiverged`
stops the node with an ERROR (the last good state is kept, nothing non-finite is sent).
"""
from __future__ import annotations

import math
import time

from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from ..cosim.lockstep import Lockstep
from ..cosim.steppers import ExchangeClock, SimulationDiverged
from ..interface import topics as itf
from ..physics.parameter_set import ParameterError
from ..ros.diagnostics import ERROR, diagnostic
from ..ros.params import declare, scenario_from_parameters
from ..ros.topics import create_publisher

__all__ = ["LockstepNode"]


def _seconds(name: str, value) -> float:
    """A duration parameter (s): finite and >= 0, else a one-line ParameterError."""
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ParameterError(f"{name} must be a finite duration >= 0 s, got {value!r}")
    return value


class LockstepNode(Node):
    """A node that advances in lockstep with one peer topic."""

    def __init__(self, name: str, peer: itf.TopicSpec, **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        #: messages published so far, by fully qualified topic
        self.published: dict[str, int] = {}
        self._topic_names: dict = {}
        self.peer_topic, self.peer_node = peer.name, peer.publisher
        #: optional hook called with (k, t) after each publish, t None when the simulation stops
        self.on_step = None
        self.scenario = scenario_from_parameters(self)
        self.clock_grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz", 1000.0)))
        self.extrapolation_order = int(declare(self, "extrapolation_order", 2))
        stop = float(declare(self, "stop_time", 0.0))
        self.lockstep = Lockstep(self.clock_grid.step, float(declare(self, "real_time_factor", 0.0)),
                                 stop if stop > 0 else math.inf)
        self.peer_timeout = _seconds("peer_timeout", declare(self, "peer_timeout", 2.0))
        self.shutdown_ack_timeout = _seconds("shutdown_ack_timeout", declare(self, "shutdown_ack_timeout", 2.0))
        self.diag_pub = create_publisher(self, itf.DIAGNOSTICS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._warn_timer = self.create_timer(max(0.1, self.peer_timeout), self._check_peer, clock=steady)
        self._pace_timer = None
        if self.lockstep.rtf > 0:
            self._pace_timer = self.create_timer(min(0.001, self.clock_grid.step), self._advance, clock=steady)

    def _count(self, pub):
        name = self._topic_names.get(pub)
        if name is None:
            name = self._topic_names[pub] = pub.topic_name
        self.published[name] = self.published.get(name, 0) + 1

    def state_publishers(self):
        """The reliable state publishers whose history subscribers must not lose."""
        return [p for p in (getattr(self, "state_pub", None), getattr(self, "whirl_pub", None)) if p is not None]

    def wait_for_subscribers(self, timeout: float) -> bool:
        """Block (at most ``timeout`` s in all) until every matched reliable subscriber has
        acknowledged every state message published so far; warn naming a topic that is not.

        A recorder in another process may still be receiving (or repairing) the tail of a
        fast run when the twin stops; destroying the publishers then would drop it.
        """
        deadline = time.monotonic() + timeout
        acked = True
        for pub in self.state_publishers():
            remaining = max(0.0, deadline - time.monotonic())
            try:
                done = pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9)))
            except Exception:  # context already invalid: nothing more can be delivered
                return False
            if not done:
                acked = False
                self.get_logger().warning(
                    f"{pub.topic_name}: a subscriber has not acknowledged every message after "
                    f"{timeout:g} s; shutting down anyway")
        return acked

    def destroy_node(self):
        if self.shutdown_ack_timeout > 0:
            self.wait_for_subscribers(self.shutdown_ack_timeout)
        return super().destroy_node()

    def _publish(self, sample) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _step(self, peer_sample) -> bool:
        """One exchange: step from the peer's sample, publish the result (False: stopped)."""
        try:
            sample = self.stepper.step(self.lockstep.k, peer_sample)
        except SimulationDiverged as exc:
            self._fail(str(exc))
            if self.on_step is not None:
                self.on_step(self.stepper.k, None)
            return False
        self.lockstep.advanced()
        self._publish(sample)
        if self.on_step is not None:
            self.on_step(sample.k, sample.time)
        return True

    def _receive(self, got):
        """Store a decoded ``(k, sample)`` from the peer (None: malformed) and step."""
        if got is None:
            self.get_logger().warning(f"ignoring a malformed or off-grid {self.peer_topic} message")
            return
        self.lockstep.receive(*got)
        self._advance()

    def _held_by(self) -> str | None:
        """What, besides the peer, holds the node at its present exchange (None: nothing)."""
        return None

    def _ready(self, k: int) -> bool:
        """May the node step from exchange ``k`` now?  (Beyond the peer rule; the motor's
        supervised mode adds the supervisor's ticks.)"""
        return True

    def _advance(self):
        try:
            while True:
                sample = self.lockstep.next_step()
                if sample is None or not self._ready(self.lockstep.k) or not self._step(sample):
                    return
        except RCLError as exc:
            if self.context.ok() and "context is invalid" not in str(exc):
                raise  # a real failure; at shutdown a last publish may race the context

    def _fail(self, text: str, values: dict | None = None):
        self.get_logger().error(f"simulation stopped: {text}")
        self.diag_pub.publish(diagnostic(self.get_name(), ERROR, f"simulation stopped: {text}",
                                         {"scenario": self.scenario.name, **(values or {})},
                                         stamp_ns=self.clock_grid.ns(self.lockstep.k)))
        self._count(self.diag_pub)
        self.lockstep.stop_time = self.clock_grid.time(self.lockstep.k) - self.clock_grid.step
        self.exit_code = 1

    def _check_peer(self):
        held = self._held_by()
        if held and not self.lockstep.waiting_for_peer():
            self.get_logger().warning(f"waiting for {held} at t = {self.clock_grid.time(self.lockstep.k):.3f} s")
            return
        if self.lockstep.waiting_for_peer() and self.lockstep.seconds_since_peer() >= self.peer_timeout:
            t = self.clock_grid.time(self.lockstep.k)
            self.get_logger().warning(
                f"waiting for {self.peer_topic} at t = {t:.3f} s: no message for "
                f"{self.lockstep.seconds_since_peer():.1f} s (is {self.peer_node} running?)"
            )
