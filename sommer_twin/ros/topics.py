"""rclpy objects of the interface's topic specs (:mod:`sommer_twin.interface.topics`)."""
from __future__ import annotations

import importlib
from collections import deque
from functools import lru_cache

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..interface.topics import QosSpec, TopicSpec

__all__ = ["qos_profile", "message_class", "create_publisher", "create_subscription", "OnDemandSubscription",
           "StandbyReader", "count_published", "subscriber_qos", "SUBSCRIPTION_DEPTH"]

#: history a recording or viewing subscriber keeps (10 s at 1 kHz) so a busy executor loses nothing
SUBSCRIPTION_DEPTH = 10000


def qos_profile(qos: QosSpec | TopicSpec) -> QoSProfile:
    """The rclpy QoSProfile of a spec (KEEP_LAST)."""
    q = qos.qos if isinstance(qos, TopicSpec) else qos
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=q.depth,
        reliability=ReliabilityPolicy.RELIABLE if q.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if q.transient_local else DurabilityPolicy.VOLATILE,
    )


def subscriber_qos(durable: bool) -> QoSProfile:
    """QoS of a recorder or viewer: reliable and deep; transient-local if ``durable``
    (it then receives the history a transient-local publisher keeps)."""
    return qos_profile(QosSpec(SUBSCRIPTION_DEPTH, True, durable))


@lru_cache(maxsize=None)
def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Type``."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def create_publisher(node, spec: TopicSpec):
    """A publisher of ``spec`` on ``node`` (its type and QoS from the spec)."""
    return node.create_publisher(message_class(spec.msgtype), spec.name, qos_profile(spec))


def create_subscription(node, spec: TopicSpec, callback, raw: bool = False, qos: QoSProfile | None = None):
    """A subscription to ``spec`` on ``node`` (the spec's QoS unless ``qos`` is given)."""
    return node.create_subscription(message_class(spec.msgtype), spec.name, callback,
                                    qos if qos is not None else qos_profile(spec), raw=raw)


def count_published(counts: dict, spec) -> None:
    """Count one message published on ``spec``'s topic in ``counts`` (by qualified name)."""
    counts[spec.qualified] = counts.get(spec.qualified, 0) + 1


def _untaken_subscription(node, msg_type, topic: str, qos: QoSProfile):
    """An rcl subscription of ``node`` that is not registered with it (so no executor takes
    from it), made as ``Node.create_subscription`` makes one; None where rclpy's
    implementation does not offer it so."""
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type
    except ImportError:
        return None
    check_is_valid_msg_type(msg_type)  # loads the type support, as create_subscription does
    try:
        with node.handle:
            return _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile(), None)
    except (AttributeError, TypeError):  # another rclpy's signature
        return None


class StandbyReader:
    """A raw subscription to ``spec`` that no executor takes from: the middleware keeps its
    newest ``depth`` messages and :meth:`take` hands them over when the node asks.

    For a topic a node needs only now and then but cannot ask for later -- the motor keeps
    the rotor's last ``rotor/whirl`` to mirror it should the rotor die, when the dead
    rotor's history is gone with it.  Taken by a callback, those 1,000 messages a simulated
    second would cost the motor a callback each, on the lockstep's path.  The reader is
    the node's own (graph tools list it under the node), created through rclpy's
    implementation as ``Node.create_subscription`` does, but not registered with the node,
    so executors never see it; where that implementation is not as expected it falls back
    to a subscription whose callback keeps the newest ``depth`` messages."""

    def __init__(self, node, spec: TopicSpec, depth: int):
        qos = qos_profile(spec)
        qos.depth = int(depth)
        self._type = message_class(spec.msgtype)
        self._fallback = None
        kept = self._kept = deque(maxlen=int(depth))  # the fallback's
        self._handle = _untaken_subscription(node, self._type, spec.name, qos)
        if self._handle is None:
            self._fallback = (node, create_subscription(node, spec, lambda raw: kept.append(raw), raw=True, qos=qos))

    def take(self) -> list:
        """The messages (serialized bytes) kept since the last call, oldest first."""
        if self._handle is None:
            taken = list(self._kept)
            self._kept.clear()
            return taken
        taken = []
        with self._handle:
            while (got := self._handle.take_message(self._type, True)) is not None:
                taken.append(got[0])
        return taken

    def destroy(self) -> None:
        if self._handle is not None:
            self._handle.destroy_when_not_in_use()
            self._handle = None
        elif self._fallback is not None:
            self._fallback[0].destroy_subscription(self._fallback[1])
            self._fallback = None


class OnDemandSubscription:
    """A raw subscription to ``spec`` (with the spec's QoS, or ``qos``) held only while it
    is needed: created at once, destroyed once :meth:`update` has been told for ``linger``
    s (monotonic wall time) that it is not needed, created again as soon as it is (a
    transient-local subscription then gets the topic's kept history again).  Call
    :meth:`update` from a timer, never from the subscription's own callback."""

    def __init__(self, node, spec: TopicSpec, callback, linger: float, qos: QoSProfile | None = None):
        self.node, self.spec, self.callback, self.linger = node, spec, callback, float(linger)
        self.qos = qos  # None: the spec's
        self.subscription = create_subscription(node, spec, callback, raw=True, qos=qos)
        self._unneeded_since = None

    @property
    def active(self) -> bool:
        return self.subscription is not None

    def update(self, needed: bool, now: float) -> None:
        if needed:
            self._unneeded_since = None
            if self.subscription is None:
                self.subscription = create_subscription(self.node, self.spec, self.callback, raw=True, qos=self.qos)
            return
        if self._unneeded_since is None:
            self._unneeded_since = now
        elif self.subscription is not None and now - self._unneeded_since >= self.linger:
            self.node.destroy_subscription(self.subscription)
            self.subscription = None
