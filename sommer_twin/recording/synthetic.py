"""Synthetic interface messages (raw CDR) for tests and benchmarks, without the twin.

:func:`synthetic_bag` writes a bag whose topics, layouts and stamps match the twin's
(motor/state, rotor/state, rotor/whirl at ``rate_hz`` of simulated time, /clock), with
smooth made-up values: a spin-up with a whirl orbit.  Payloads come from the twin's
own codec (:func:`~sommer_twin.interface.cdr.joint_state_payloads`).
"""
from __future__ import annotations

import numpy as np

from ..interface.cdr import clock_payloads, joint_state_payloads
from .bag_writer import BagWriter, custom_data_for
from .topics import TOPIC_TYPES

__all__ = ["synthetic_streams", "synthetic_bag"]


def synthetic_streams(n_steps: int, rate_hz: float = 1000.0, t0: float = 0.0) -> dict:
    """``{topic: (stamp_ns, payloads)}`` of ``n_steps`` exchanges of a made-up run."""
    k = np.arange(n_steps, dtype=np.int64)
    period = int(round(1e9 / rate_hz))
    ns = int(round(t0 * 1e9)) + k * period
    t = ns * 1e-9
    speed = 100.0 * (1 - np.exp(-t / 5.0))
    angle = 100.0 * (t - 5.0 * (1 - np.exp(-t / 5.0)))
    current = 12.0 * np.exp(-t / 5.0) + 0.5
    voltage = np.full_like(t, 60.0)
    amp = 1e-3 * np.exp(-((speed - 90.0) / 5.0) ** 2) + 1e-5
    x, y = amp * np.cos(angle), amp * np.sin(angle)
    vx, vy = -amp * speed * np.sin(angle), amp * speed * np.cos(angle)
    c2 = lambda a, b: np.column_stack([a, b])  # noqa: E731
    return {
        "/motor/state": (ns, joint_state_payloads(ns, ("armature", "shaft"), c2(current * t, angle),
                                                  c2(current, speed), c2(voltage, 0.5 * current))),
        "/rotor/state": (ns, joint_state_payloads(ns, ("spin",), angle[:, None], speed[:, None],
                                                  (0.5 * current)[:, None])),
        "/rotor/whirl": (ns, joint_state_payloads(ns, ("x", "y"), c2(x, y), c2(vx, vy))),
        "/clock": (ns, clock_payloads(ns)),
    }


def synthetic_bag(path, n_steps: int, rate_hz: float = 1000.0, scenario: str | None = "second_kind",
                  block: int = 50_000) -> int:
    """Write a synthetic bag of ``n_steps`` exchanges (4 messages each); returns the count."""
    count = 0
    with BagWriter(path, custom_data_for(scenario)) as w:
        for topic in ("/motor/state", "/rotor/state", "/rotor/whirl", "/clock"):
            w.add_topic(topic, TOPIC_TYPES[topic])
        for start in range(0, n_steps, block):
            n = min(block, n_steps - start)
            streams = synthetic_streams(n, rate_hz, t0=start / rate_hz)
            topics = list(streams)
            for i in range(n):
                for topic in topics:
                    ns, payloads = streams[topic]
                    w.write(topic, int(ns[i]), payloads[i])
            count += 4 * n
    return count
