"""rclpy objects of the interface's topic specs (:mod:`sommer_twin.interface.topics`)."""
from __future__ import annotations

import importlib
from functools import lru_cache

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..interface.topics import QosSpec, TopicSpec

__all__ = ["qos_profile", "message_class", "create_publisher", "create_subscription", "OnDemandSubscription",
           "count_published", "subscriber_qos", "SUBSCRIPTION_DEPTH"]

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


class OnDemandSubscription:
    """A raw subscription to ``spec`` held only while it is needed: created at once,
    destroyed once :meth:`update` has been told for ``linger`` s (monotonic wall time) that
    it is not needed, created again as soon as it is (a transient-local topic's kept
    history then comes with it).  Call :meth:`update` from a timer, never from the
    subscription's own callback."""

    def __init__(self, node, spec: TopicSpec, callback, linger: float):
        self.node, self.spec, self.callback, self.linger = node, spec, callback, float(linger)
        self.subscription = create_subscription(node, spec, callback, raw=True)
        self._unneeded_since = None

    @property
    def active(self) -> bool:
        return self.subscription is not None

    def update(self, needed: bool, now: float) -> None:
        if needed:
            self._unneeded_since = None
            if self.subscription is None:
                self.subscription = create_subscription(self.node, self.spec, self.callback, raw=True)
            return
        if self._unneeded_since is None:
            self._unneeded_since = now
        elif self.subscription is not None and now - self._unneeded_since >= self.linger:
            self.node.destroy_subscription(self.subscription)
            self.subscription = None
