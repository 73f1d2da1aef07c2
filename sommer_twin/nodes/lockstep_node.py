"""Plumbing shared by the lockstep pair (motor_node, rotor_node).

Every decision -- the peer buffer and lockstep rule, the peer's identity and duplicate
detection, joining fresh or rejoining a running twin, mirrors for a restarting peer, the
supervised command gate -- is a :class:`~sommer_twin.cosim.participant.LockstepParticipant`
(no ROS; the rules and their history are in that module's docstring).  This class
declares the timing parameters, holds the ``/diagnostics`` publisher, a 0.1 s steady
timer that ticks the participant with the graph's publisher counts, the pacing timer
when ``real_time_factor`` > 0, and is the participant's port
(:class:`~sommer_twin.cosim.participant.ParticipantIO`): log lines, ERRORs on
``/diagnostics``, a stop.  Subclasses build the stepper, their publishers and
subscriptions, call :meth:`_begin`, translate messages into participant calls, and
publish what the participant asks for (``_send_sample``, ``publish_mirror``; the
announcements on the peer's mirror topic are this class's).
"""
from __future__ import annotations

import math
import secrets
import time

from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from ..cosim.participant import LockstepParticipant, ParticipantNames
from ..cosim.steppers import ExchangeClock
from ..interface import topics as itf
from ..interface.samples import decode_announcement, encode_announcement
from ..ros.diagnostics import ERROR, WARN, diagnostic
from ..ros.params import declare, freeze_other_parameters, scenario_from_parameters, watch_parameters
from ..ros.topics import create_publisher

__all__ = ["LockstepNode"]

#: s between the participant's health ticks
TICK_PERIOD = 0.1


class LockstepNode(Node):
    """A node that advances in lockstep with one peer topic (the plumbing of a participant)."""

    def __init__(self, name: str, peer: itf.TopicSpec, own_mirror: itf.TopicSpec, **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        #: messages published so far, by fully qualified topic
        self.published: dict[str, int] = {}
        self._topic_names: dict = {}
        #: optional hook called with (k, t) after each publish, t None when the simulation stops
        self.on_step = None
        #: set by whoever spins the node (``node_main``): called with a reason when the node must exit
        self.on_exit_request = None
        self.peer, self.own_mirror = peer, own_mirror
        self.scenario = scenario_from_parameters(self)
        self.clock_grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz")))
        #: record instants per exchange on the state topics (state_rate_hz), and ns between two
        self.records = self.clock_grid.records(float(declare(self, "state_rate_hz")))
        self.record_ns = self.clock_grid.period_ns // self.records
        self.extrapolation_order = int(declare(self, "extrapolation_order"))
        stop = float(declare(self, "stop_time"))
        self._timing = dict(real_time_factor=float(declare(self, "real_time_factor")),
                            stop_time=stop if stop > 0 else math.inf,
                            peer_timeout=float(declare(self, "peer_timeout")),
                            join_wait=float(declare(self, "join_wait")))
        self.shutdown_ack_timeout = float(declare(self, "shutdown_ack_timeout"))
        self.diag_pub = create_publisher(self, itf.DIAGNOSTICS)
        #: this node's identity on its state topics (``frame_id``): name/random token
        self.identity = f"{self.get_name()}/{secrets.token_hex(4)}"
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pace_timer = None
        self.runtime_parameters = {
            "stop_time": lambda v: self.participant.set_stop_time(v), "real_time_factor": self._set_pace,
            "peer_timeout": lambda v: self.participant.set_peer_timeout(v),
            "shutdown_ack_timeout": lambda v: setattr(self, "shutdown_ack_timeout", float(v)),
        }

    def _begin(self, stepper, gate=None) -> None:
        """Called by the subclass once its stepper, publishers and subscriptions exist."""
        names = ParticipantNames(own=self.get_name(), peer_topic=self.peer.name, peer_node=self.peer.publisher,
                                 own_mirror=self.own_mirror.name, gate_topic=itf.SUPERVISOR_STATUS.name)
        self.participant = LockstepParticipant(stepper, self.clock_grid, self, names, gate=gate, **self._timing)
        self.lockstep = self.participant.lockstep
        watch_parameters(self, self.runtime_parameters)
        freeze_other_parameters(self)
        self._tick_timer = self.create_timer(TICK_PERIOD, self._tick, clock=self._steady)
        self._set_pace(self._timing["real_time_factor"])
        self.participant.start()

    # -- timers and run-time parameters ----------------------------------------------------------
    def _tick(self) -> None:
        own = {pub.topic_name: self.count_publishers(pub.topic_name) for pub in self.state_publishers()}
        peer = self.count_publishers(self.peer.name) if self.participant.joining else 0
        self.participant.tick(own, peer)

    def _set_pace(self, value) -> None:
        self.participant.set_real_time_factor(float(value))
        if self.participant.pacing and self._pace_timer is None:
            self._pace_timer = self.create_timer(min(0.001, self.clock_grid.step), self.participant.advance,
                                                 clock=self._steady)
        elif not self.participant.pacing and self._pace_timer is not None:
            self.destroy_timer(self._pace_timer)
            self._pace_timer = None

    # -- the participant's port ------------------------------------------------------------------
    def publish(self, sample) -> None:
        """Publish an own sample (the subclass's ``_send_sample``), then the ``on_step`` hook."""
        self._send_sample(sample)
        if self.on_step is not None:
            self.on_step(sample.k, sample.time)

    def _send_sample(self, sample) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def publish_mirror(self, k: int) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def announce(self, joining: bool) -> None:
        """Joining (or started), said on the peer's mirror topic (the subclass's ``mirror_pub``)."""
        self._send(self.mirror_pub, encode_announcement(joining, self.identity))

    def announced(self, raw) -> bool:
        """Hand an announcement arriving on this node's mirror topic to the participant;
        False if ``raw`` is something else (a mirror)."""
        got = decode_announcement(raw)
        if got is not None:
            self.participant.peer_announced(*got)
        return got is not None

    def fallback(self, command: float, at: float) -> None:
        """Only a gated (supervised motor) participant falls back to a safe command."""

    def publish_gate_mirror(self) -> bool:
        """Only a gated (supervised motor) participant mirrors the supervisor's status."""
        return False

    def log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy refuses another severity from the same line
        if level == "warning":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def warn(self, text: str, stamp_ns: int) -> None:
        self.get_logger().warning(text)
        self._send(self.diag_pub, diagnostic(self.get_name(), WARN, text, {"scenario": self.scenario.name},
                                             stamp_ns=stamp_ns))

    def error(self, text: str, stamp_ns: int) -> None:
        self.get_logger().error(text)
        self._send(self.diag_pub, diagnostic(self.get_name(), ERROR, text, {"scenario": self.scenario.name},
                                             stamp_ns=stamp_ns))

    def stopped(self, k: int, text: str) -> None:
        self.error(f"simulation stopped: {text}", self.clock_grid.ns(k))
        self.exit_code = 1
        if self.on_step is not None:
            self.on_step(k, None)

    def abandon(self, text: str, stamp_ns: int) -> None:
        """The participant gave up (the supervisor never joined): ERROR, then exit 1."""
        self.error(text, stamp_ns)
        self.exit_code = 1
        if self.on_exit_request is not None:
            self.on_exit_request(text)

    def _send(self, pub, message) -> None:
        """Publish and count; a publish racing the context's shutdown is dropped."""
        try:
            pub.publish(message)
        except RCLError as exc:
            if self.context.ok() and "context is invalid" not in str(exc):
                raise  # a real failure; at shutdown a last publish may race the context
            return
        name = self._topic_names.get(pub)
        if name is None:
            name = self._topic_names[pub] = pub.topic_name
        self.published[name] = self.published.get(name, 0) + 1

    # -- shutdown --------------------------------------------------------------------------------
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
