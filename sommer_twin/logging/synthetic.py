"""Synthetic interface messages (raw CDR) for tests and benchmarks, without the twin.

:func:`synthetic_bag` writes a bag whose topics, layouts and stamps match the twin's
(motor/state, rotor/state, rotor/whirl at ``rate_hz`` of simulated time, /clock), with
smooth made-up values: a spin-up with a whirl orbit.  Payloads are built from one
rosbags-serialised template per topic with the stamp and values patched in numpy.
"""
from __future__ import annotations

import numpy as np

from .bag_writer import BagWriter, custom_data_for
from .topics import typestore

__all__ = ["joint_state_payloads", "clock_payloads", "synthetic_streams", "synthetic_bag"]


def _template(names, n_eff: bool):
    ts = typestore()
    JS = ts.types["sensor_msgs/msg/JointState"]
    H = ts.types["std_msgs/msg/Header"]
    T = ts.types["builtin_interfaces/msg/Time"]
    n = len(names)
    msg = JS(header=H(stamp=T(sec=0, nanosec=0), frame_id=""), name=list(names),
             position=np.zeros(n), velocity=np.zeros(n), effort=np.zeros(n if n_eff else 0))
    data = bytes(ts.serialize_cdr(msg, JS.__msgtype__))
    from ..viz.decode import joint_state_layout

    _, _, arrays, _ = joint_state_layout(data)
    return data, arrays


def joint_state_payloads(stamp_ns, names, position, velocity, effort=None) -> list[bytes]:
    """Raw little-endian CDR JointStates, one per row of the (N, n_joints) arrays."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    tmpl, arrays = _template(names, effort is not None)
    raw = np.tile(np.frombuffer(tmpl, dtype=np.uint8), (stamp_ns.size, 1))
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    raw[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    raw[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)
    for (off, count), values in zip(arrays, (position, velocity, effort)):
        if count:
            v = np.ascontiguousarray(np.asarray(values, dtype="<f8").reshape(stamp_ns.size, count))
            raw[:, off:off + 8 * count] = v.view(np.uint8).reshape(stamp_ns.size, 8 * count)
    return [r.tobytes() for r in raw]


def clock_payloads(stamp_ns) -> list[bytes]:
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    raw = np.zeros((stamp_ns.size, 12), dtype=np.uint8)
    raw[:, 1] = 1  # CDR_LE
    raw[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    raw[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)
    return [r.tobytes() for r in raw]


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
            w.add_topic(topic, "rosgraph_msgs/msg/Clock" if topic == "/clock" else "sensor_msgs/msg/JointState")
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
