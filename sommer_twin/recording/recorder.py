"""Raw-CDR recorder: subscriptions on an rclpy node feeding a :class:`BagWriter`.

Messages are never deserialised: each subscription is ``raw=True`` and its bytes go
to the bag as they came off the wire.  Log time is the simulated time of the message
(its header stamp, ``clock.clock`` for ``/clock``); an unstamped message (commands,
diagnostics without a stamp) is logged at the latest simulated time seen.

QoS: reliable, KEEP_LAST with depth 10000 (10 s at 1 kHz) so a busy executor loses
nothing; transient-local on the state topics (as the interface offers them) so a
recorder started a little after the twin still gets its first exchanges.  A wall-clock
timer closes the open chunk every ``flush_period`` so a slow or stalled twin is on
disk too.
"""
from __future__ import annotations

from typing import Iterable

from ..interface.topics import CLOCK, RECORDED_TOPICS, STATE_TOPICS, qualified, topic_spec
from .bag_writer import BagWriter
from .topics import STAMPED_TYPES, default_qos, qos_from_rclpy, stamp_ns

__all__ = ["Recorder", "subscription_qos"]

_DURABLE = frozenset(t.qualified for t in (*STATE_TOPICS, CLOCK))


def subscription_qos(topic: str):
    """The recorder's (and the live bridge's) QoS: reliable, 10 s deep, transient-local on
    the state topics and /clock (a recorder started before the run still matches the writers
    a moment after their first messages: their history brings those; a late recorder gets
    the last 10 s of each, /clock as deep as the state)."""
    from ..ros.topics import subscriber_qos

    return subscriber_qos(qualified(topic) in _DURABLE)


class Recorder:
    """Record ``topics`` seen by ``node`` into ``writer`` until :meth:`close`.

    Topics not in the interface are subscribed once discovery tells their type.
    """

    def __init__(self, node, writer: BagWriter, topics: Iterable[str] = RECORDED_TOPICS,
                 flush_period: float = 0.25):
        from rclpy.clock import Clock, ClockType

        self.node = node
        self.writer = writer
        self.topics = [qualified(t) for t in topics]
        self.latest_ns = 0
        self.first_ns = None  # the first message's log time (``record --duration`` counts from it)
        self.error = None     # one line, once a write has failed
        self.received: dict[str, int] = {t: 0 for t in self.topics}
        self._subs = {}
        self._pending = []
        for topic in self.topics:
            spec = topic_spec(topic)
            if spec is not None:
                self._subscribe(topic, spec.msgtype)
            else:
                self._pending.append(topic)
        self._resolve_pending()
        self._timer = node.create_timer(flush_period, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._unflushed = False

    # -- subscriptions -------------------------------------------------------------------------
    def _subscribe(self, topic: str, msgtype: str):
        from ..ros.topics import message_class

        stamped = msgtype in STAMPED_TYPES

        def callback(data, topic=topic, msgtype=msgtype, stamped=stamped):
            self._on_message(topic, msgtype, stamped, data)

        self._subs[topic] = self.node.create_subscription(
            message_class(msgtype), topic, callback, subscription_qos(topic), raw=True)

    def _resolve_pending(self):
        if not self._pending:
            return
        known = dict((name, types) for name, types in self.node.get_topic_names_and_types())
        for topic in list(self._pending):
            types = known.get(topic)
            if types:
                self._subscribe(topic, types[0])
                self._pending.remove(topic)

    def _offered_qos(self, topic: str):
        try:
            infos = self.node.get_publishers_info_by_topic(topic)
        except Exception:  # pragma: no cover - graph query failure: use the interface's
            infos = []
        profiles = []
        for info in infos:
            q = qos_from_rclpy(info.qos_profile)
            if q not in profiles:
                profiles.append(q)
        return profiles or [default_qos(topic)]

    # -- data path -----------------------------------------------------------------------------
    def _on_message(self, topic, msgtype, stamped, data):
        if self.error is not None:
            return
        t = stamp_ns(data, stamped)
        if t is None:
            t = self.latest_ns
        elif t > self.latest_ns:
            self.latest_ns = t
        if self.first_ns is None:
            self.first_ns = t
        try:
            if topic not in self.writer.connections:
                self.writer.add_topic(topic, msgtype, self._offered_qos(topic))
            self.writer.write(topic, t, data)
        except OSError as exc:
            self._failed(exc)
            return
        self.received[topic] += 1
        self._unflushed = True

    def _on_timer(self):
        if self.error is not None:
            return
        self._resolve_pending()
        if self._unflushed:
            try:
                self.writer.flush()
            except OSError as exc:
                self._failed(exc)
                return
            self._unflushed = False

    def _failed(self, exc: OSError):
        """A write failed (a full disk, a removed directory): stop taking messages; what
        was flushed before stays readable (``record --recover``).  The owner reports
        ``error`` (one line: the executable's ``error:`` line, not a log line too)."""
        self.error = f"writing {self.writer.path} failed: {exc.strerror or exc}; recording stopped " \
                     f"({self.message_count} messages taken; 'sommer-twin record --recover {self.writer.path}' " \
                     f"finalises what is on disk)"

    @property
    def message_count(self) -> int:
        return sum(self.received.values())

    def close(self):
        """Destroy the subscriptions and finalise the bag (idempotent)."""
        for sub in self._subs.values():
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # pragma: no cover - node already destroyed
                pass
        self._subs.clear()
        try:
            self.node.destroy_timer(self._timer)
        except Exception:  # pragma: no cover
            pass
        if self.error is not None:
            self.writer.abort()  # a full disk cannot take the summary: leave it to --recover
            return
        try:
            self.writer.close()
        except OSError as exc:
            self._failed(exc)
            self.writer.abort()
