"""Live Rerun views of a running twin (what ``rerun_bridge`` runs).

Raw-CDR subscriptions buffer the payloads of each topic; a wall-clock timer decodes the
buffers column-wise and sends them with :class:`~sommer_twin.viz.replay.TwinLogger`
(same entity paths and blueprint as the bag replay).  Sinks: an ``.rrd`` file, a gRPC
URL of a running viewer, and/or a spawned viewer (off by default: tests and CI stay
headless).

Being a live view, its plots show a trailing window of simulated time, the last
``window`` s (default :data:`~sommer_twin.viz.blueprint.LIVE_WINDOW`, 30 s) behind the
newest data, and query only that window; every sample is sent (the replay of the
recorded bag shows the whole run).
"""
from __future__ import annotations

import numpy as np

from ..interface.cdr import decode_joint_states
from ..interface.topics import BRIDGED_TOPICS, CAPTURE_STATUS, STATE_TOPICS, SUPERVISOR_STATUS, topic_spec
from ..recording.recorder import subscription_qos
from ..recording.topics import stamp_ns
from ..ros.topics import message_class
from .blueprint import ENTITIES, LIVE_WINDOW, make_blueprint
from .replay import APPLICATION_ID, STATUS_NODE_NAMES, TwinLogger, diagnostics_text, make_sinks, status_records

__all__ = ["RerunBridge", "BRIDGED_TOPICS"]

_STATE_TOPICS = frozenset(t.qualified for t in STATE_TOPICS)
#: the detector's and supervisor's node names (whose /diagnostics statuses repeat their status topics)
_STATUS_NODES = tuple(name for names in STATUS_NODE_NAMES.values() for name in names)


class RerunBridge:
    """Send the twin's topics seen by ``node`` to Rerun every ``period`` s (wall clock);
    the plots show the last ``window`` s of simulated time."""

    def __init__(self, node, save: str | None = None, connect: str | None = None, spawn: bool = False,
                 scenario=None, period: float = 0.1, recording_id: str | None = None,
                 window: float = LIVE_WINDOW):
        import rerun as rr
        from rclpy.clock import Clock, ClockType

        if not window > 0:
            raise ValueError(f"window must be > 0 s of simulated time, got {window!r}")
        self.window = float(window)

        self.node = node
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        self.rec.set_sinks(*make_sinks(save, spawn, False, connect))
        self.logger = TwinLogger(self.rec, scenario)
        self._buffers = {t: [] for t in BRIDGED_TOPICS}
        self._latest = 0
        self._blueprint_sent = None
        self._subs = []
        for topic in BRIDGED_TOPICS:
            spec = topic_spec(topic)
            self._subs.append(node.create_subscription(
                message_class(spec.msgtype), topic, self._callback(topic, spec.stamped),
                subscription_qos(topic), raw=True))
        self._timer = node.create_timer(period, self.flush, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.received = 0

    def _callback(self, topic, stamped):
        buf = self._buffers[topic]

        def on_message(data):
            t = stamp_ns(data, stamped)
            if t is None:
                t = self._latest
            elif t > self._latest:
                self._latest = t
            buf.append((t, bytes(data)))
            self.received += 1
        return on_message

    def flush(self):
        """Decode and send everything buffered since the last flush."""
        for topic, buf in self._buffers.items():
            if not buf:
                continue
            items, buf[:] = list(buf), []
            times = np.array([t for t, _ in items], dtype=np.int64)
            payloads = [p for _, p in items]
            if topic in _STATE_TOPICS:
                self.logger.joint_states(topic, decode_joint_states(payloads))
            elif topic == CAPTURE_STATUS.qualified:
                self.logger.capture_statuses(status_records(payloads))
            elif topic == SUPERVISOR_STATUS.qualified:
                self.logger.supervisor_statuses(status_records(payloads))
            else:  # diagnostics
                texts, levels, index = diagnostics_text(payloads, skip=_STATUS_NODES)
                self.logger.text(ENTITIES["diagnostics"], times[index] if index else [], texts, levels)
        kind = (self.logger.whirl_kind, self.logger.has_capture)
        if kind[0] is not None and kind != self._blueprint_sent:
            self.rec.send_blueprint(make_blueprint(kind[0], "rotor/orbit" in self.logger.samples, kind[1],
                                                   window=self.window))
            self._blueprint_sent = kind

    def close(self):
        """Send what is buffered, destroy the subscriptions and close the sinks."""
        self.flush()
        for sub in self._subs:
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # pragma: no cover
                pass
        try:
            self.node.destroy_timer(self._timer)
        except Exception:  # pragma: no cover
            pass
        self._subs = []
        self.rec.flush()
        self.rec.disconnect()
