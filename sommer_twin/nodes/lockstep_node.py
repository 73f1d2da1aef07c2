"""Base class of the lockstep pair (motor_node, rotor_node): the shared plumbing.

Declares the timing parameters, buffers the peer's samples in a
:class:`~sommer_twin.cosim.lockstep.Lockstep`, steps whenever the rule allows (on each
peer message, and on a steady-clock timer when paced to the wall clock), warns
periodically while the peer is missing, and stops with an ERROR on ``/diagnostics``.
Subclasses provide ``self.stepper`` (a :class:`~sommer_twin.cosim.steppers.Stepper`) and
``_publish(sample)``; every step is ``sample = stepper.step(k, peer_sample)`` then
``_publish(sample)``, and a :class:`~sommer_twin.cosim.steppers.SimulationDiverged`
stops the node with an ERROR (the last good state is kept, nothing non-finite is sent).

Faults it survives (README, "Faults"):

* **one publisher per peer**: samples carry their publisher's identity (``frame_id``); a
  node takes one identity's samples and ignores another's (a duplicate node, a second
  twin on the domain) with an ERROR on ``/diagnostics``, until the first has been silent
  for ``peer_timeout`` (then it was restarted); a second publisher on the node's *own*
  state topic is reported as an ERROR too;
* **rejoin**: a starting node waits for its peer (at most ``join_wait`` s, 5 by default;
  0 starts at once, as ``up`` and the in-process runners do for a new graph) and, once
  the peer is discovered, up to :data:`HISTORY_WAIT` s for the peer's transient-local
  history; if that shows a running twin (samples past t = 0), it does not
  start from t = 0 (and publishes nothing of t = 0) but from its own last state, which
  the waiting peer offers on ``<own>/last_state``, and the peer's samples just before it
  (to restore the extrapolation), and steps on from there.
"""
from __future__ import annotations

import math
import secrets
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
from ..ros.params import declare, freeze_other_parameters, scenario_from_parameters, watch_parameters
from ..ros.topics import create_publisher

__all__ = ["LockstepNode", "HISTORY_WAIT"]

#: s a starting node waits, once its peer's publisher is discovered, for that peer's
#: transient-local history before concluding the peer has published nothing (it is
#: starting too) and starting from t = 0.  Fast DDS took ~1.1 s to deliver the first
#: sample of a 10,000-deep history to a new reader here.
HISTORY_WAIT = 3.0
#: s without a new peer sample after which a rejoining node takes the peer's history as
#: complete (the peer is stalled, waiting for this node) and may resume from its mirror
JOIN_QUIET = 1.0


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
        self.clock_grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz")))
        self.extrapolation_order = int(declare(self, "extrapolation_order"))
        stop = float(declare(self, "stop_time"))
        self.lockstep = Lockstep(self.clock_grid.step, float(declare(self, "real_time_factor")),
                                 stop if stop > 0 else math.inf)
        self.peer_timeout = float(declare(self, "peer_timeout"))
        self.shutdown_ack_timeout = float(declare(self, "shutdown_ack_timeout"))
        self.join_wait = float(declare(self, "join_wait"))
        self.diag_pub = create_publisher(self, itf.DIAGNOSTICS)
        #: this node's identity on its state topics (``frame_id``): name/random token
        self.identity = f"{self.get_name()}/{secrets.token_hex(4)}"
        self.peer_identity = None
        self._peer_last_wall = time.monotonic()
        self._foreign: dict[str, int] = {}       # ignored samples by publisher identity
        self._foreign_buffer: dict = {}          # the newest of them, in case that publisher takes over
        self._reported = {}                      # ERROR text -> wall time last reported
        self.joining = True
        self._join_history: dict = {}            # peer samples seen while deciding how to start
        self._join_last_wall = -math.inf         # when the last of them arrived
        self._join_started = time.monotonic()
        self._peer_seen = None                   # when the peer's publisher was discovered
        self._own_mirror = None                  # (k, state) of this node, from the peer
        self._mirrored_at = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._health_timer = self.create_timer(0.1, self._check_health, clock=self._steady)
        self._warn_timer = self.create_timer(max(0.1, self.peer_timeout), self._check_peer, clock=self._steady)
        self._pace_timer = None
        self._set_pace(self.lockstep.rtf)
        self.runtime_parameters = {
            "stop_time": self._set_stop_time, "real_time_factor": self._set_pace,
            "peer_timeout": self._set_peer_timeout,
            "shutdown_ack_timeout": lambda v: setattr(self, "shutdown_ack_timeout", float(v)),
        }

    # -- run-time parameters -----------------------------------------------------------------------
    def _set_stop_time(self, value) -> None:
        value = float(value)
        now = self.clock_grid.time(self.lockstep.k)
        if 0 < value < now:
            raise ParameterError(f"the node is at t = {now:.3f} s already (0 = never stop)")
        self.lockstep.stop_time = value if value > 0 else math.inf
        self._advance()  # a later stop lets a finished node step on

    def _set_pace(self, value) -> None:
        self.lockstep.set_pace(float(value))
        if self.lockstep.rtf > 0 and self._pace_timer is None:
            self._pace_timer = self.create_timer(min(0.001, self.clock_grid.step), self._advance, clock=self._steady)
        elif self.lockstep.rtf == 0 and self._pace_timer is not None:
            self.destroy_timer(self._pace_timer)
            self._pace_timer = None
            self._advance()

    def _set_peer_timeout(self, value) -> None:
        self.peer_timeout = float(value)
        self.destroy_timer(self._warn_timer)
        self._warn_timer = self.create_timer(max(0.1, self.peer_timeout), self._check_peer, clock=self._steady)

    def _parameters_declared(self) -> None:
        """The subclass has declared its own parameters: take run-time changes of the
        run-time ones, freeze the rest."""
        watch_parameters(self, self.runtime_parameters)
        freeze_other_parameters(self)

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

    # -- starting: fresh, or rejoining a running twin ---------------------------------------------
    def _begin(self):
        """Called by the subclass once its parameters, publishers and subscriptions exist."""
        self._parameters_declared()
        if self.join_wait <= 0:
            self._start_fresh()

    def _start_fresh(self):
        self.joining = False
        self._publish(self.stepper.start())
        for k in sorted(self._join_history):
            sample, identity = self._join_history[k]
            self._accept(k, sample, identity)
        self._join_history.clear()
        self._advance()

    def _rejoining(self) -> bool:
        """The peer's history shows a twin that has been running (samples past t = 0)."""
        return bool(self._join_history) and max(self._join_history) > 0

    def _resume_from(self, k: int, own) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _on_own_mirror(self, k: int, own) -> None:
        """The peer's copy of this node's last state (``<own>/last_state``) arrived (it may
        come before the peer's history does: kept, and used once that is in)."""
        if self.joining:
            self._own_mirror = (k, own)
            self._try_resume()

    def _try_resume(self) -> None:
        if not (self.joining and self._rejoining() and self._own_mirror is not None):
            return
        k, own = self._own_mirror
        if k not in self._join_history:
            return
        # The stalled peer's newest sample is one past what it mirrors of ours.  A latched
        # mirror from an earlier stall (the peer waited > 0.3 s once before) is older: resuming
        # from it would re-send instants already published.  Decide only once the peer's
        # history has stopped arriving, and then only from the present mirror.
        if time.monotonic() - self._join_last_wall < JOIN_QUIET or k < max(self._join_history) - 1:
            return
        earlier = [self._join_history[j][0] for j in (k - 2, k - 1) if j in self._join_history]
        self._resume_from(k, own, earlier)
        self.joining = False
        self.peer_identity = self._join_history[k][1]
        self.lockstep.k = k
        for j in sorted(self._join_history):
            if j >= k:
                self.lockstep.receive(j, self._join_history[j][0])
        self._join_history.clear()
        self.get_logger().info(f"rejoined the running twin at t = {self.clock_grid.time(k):.3f} s "
                               f"(own last state from {self.peer_node}'s mirror)")
        self._advance()

    # -- the peer's samples ------------------------------------------------------------------------
    def _receive(self, got):
        """Store a decoded ``(k, sample, identity)`` from the peer (None: malformed) and step."""
        if got is None:
            self.get_logger().warning(f"ignoring a malformed or off-grid {self.peer_topic} message")
            return
        k, sample, identity = got
        if self.joining:
            self._join_history[k] = (sample, identity)
            self._join_last_wall = time.monotonic()
            for old in sorted(self._join_history)[:-64]:
                del self._join_history[old]
            self._try_resume()
            return
        self._accept(k, sample, identity)
        self._advance()

    def _accept(self, k, sample, identity):
        now = time.monotonic()
        if self.peer_identity is None:
            self.peer_identity = identity
        if identity != self.peer_identity:
            if now - self._peer_last_wall < self.peer_timeout:
                self._foreign[identity] = self._foreign.get(identity, 0) + 1
                buf = self._foreign_buffer.setdefault(identity, {})
                buf[k] = sample
                for old in sorted(buf)[:-64]:
                    del buf[old]
                self._error(f"ignoring {self.peer_topic} from another publisher ({identity}; taking "
                            f"{self.peer_identity}): a duplicate node or a second twin on this domain")
                return
            # the peer we followed has been silent for peer_timeout: it was restarted
            self.get_logger().info(f"{self.peer_topic}: following {identity} (was {self.peer_identity})")
            self.peer_identity = identity
            for j, earlier in sorted(self._foreign_buffer.pop(identity, {}).items()):
                self.lockstep.receive(j, earlier)
        self._peer_last_wall = now
        self.lockstep.receive(k, sample)

    # -- health: duplicates of this node, mirrors for a restarting peer ----------------------------
    def _error(self, text: str, every: float = 5.0):
        """An ERROR on /diagnostics and the log, at most once per ``every`` s for one text."""
        now = time.monotonic()
        if now - self._reported.get(text, -math.inf) < every:
            return
        self._reported[text] = now
        self.get_logger().error(text)
        self.diag_pub.publish(diagnostic(self.get_name(), ERROR, text, {"scenario": self.scenario.name},
                                         stamp_ns=self.clock_grid.ns(self.lockstep.k)))
        self._count(self.diag_pub)

    def _check_health(self):
        if self.joining:
            now = time.monotonic()
            if self._rejoining():
                if any(self.count_publishers(p.topic_name) > 1 for p in self.state_publishers()):
                    self._error(f"a {self.get_name()} is already running on this graph: not joining (stop "
                                f"it first, or use another ROS_DOMAIN_ID or namespace)")
                    return
                self._try_resume()  # the peer's history may have gone quiet since the last sample
                if not self.joining:
                    return
                waited = now - self._join_started
                if waited >= self.peer_timeout and int(waited / self.peer_timeout) != int((waited - 0.1) / self.peer_timeout):
                    self.get_logger().warning(
                        f"joining a running twin at t = {self.clock_grid.time(max(self._join_history)):.3f} s: "
                        f"waiting for {self.own_mirror.name} from {self.peer_node}")
                return
            if self._peer_seen is None and self.count_publishers(self.peer_topic) > 0:
                self._peer_seen = now  # discovered: its history (transient-local) is on its way
            if self._own_mirror is not None and self._own_mirror[0] > 0:
                # the peer offers this node's last state: a twin is running and waiting for it,
                # however long its history takes to arrive (seconds on a loaded machine)
                fresh = False
            elif self._peer_seen is None:
                fresh = now - self._join_started >= self.join_wait  # no peer yet: it will find our t = 0
            else:  # a history holding t = 0 only, or none at all: the peer is starting as well
                fresh = now - self._peer_seen >= (0.3 if self._join_history else HISTORY_WAIT)
            if fresh:
                self._start_fresh()  # the peer's history starts at t = 0, or there is no peer yet
            return
        for pub in self.state_publishers():
            if self.count_publishers(pub.topic_name) > 1:
                self._error(f"another publisher on {pub.topic_name}: a duplicate {self.get_name()} or a second "
                            f"twin on this domain (use another ROS_DOMAIN_ID or namespace)")
        if (self.lockstep.waiting_for_peer() and self.lockstep.seconds_since_peer() > 0.3
                and self._mirrored_at != self.lockstep.k and self._publish_mirror()):
            self._mirrored_at = self.lockstep.k  # what a restarted peer needs to resume, once per stall

    def _publish_mirror(self) -> bool:  # pragma: no cover - abstract
        """Publish the peer's last state on its mirror topic (False: not all of it here yet)."""
        raise NotImplementedError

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
        if self.joining:
            return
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
