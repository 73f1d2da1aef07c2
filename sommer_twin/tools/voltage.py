"""``sommer-twin voltage``: command the twin's motor from the package (like
``ros2 topic pub motor/voltage_cmd std_msgs/msg/Float64 "{data: 30.0}"``).

``set V``            publish one ``motor/voltage_cmd`` (applies at the next exchange)
``ramp --rate R --to V [--from V0]``
                     publish a ``motor/voltage_profile`` ramp from the present terminal
                     voltage (read from ``motor/state``) or ``--from``; the motor node
                     executes it exactly in simulated time, whatever the real-time factor
``profile FILE``     publish a YAML/CSV profile (times relative to the next exchange)
"""
from __future__ import annotations

import math
import time

from ..physics.parameter_set import ParameterError
from ..simulation.profiles import InputProfile

__all__ = ["send_voltage", "ramp_profile"]


def ramp_profile(start: float, target: float, rate: float) -> list[float]:
    """``[0, start, T, target]`` with T = |target - start| / rate (rate in V/s)."""
    if not (rate > 0 and math.isfinite(rate)):
        raise ParameterError(f"--rate must be > 0 V/s, got {rate!r}")
    for name, v in (("--to", target), ("--from", start)):
        if not math.isfinite(v):
            raise ParameterError(f"{name} must be finite, got {v!r}")
    return [0.0, float(start), abs(target - start) / rate, float(target)]


def send_voltage(action: str, value=None, rate: float | None = None, start: float | None = None,
                 profile_file: str | None = None, namespace: str = "", domain_id: int | None = None,
                 timeout: float = 10.0, out=print) -> int:
    """Publish a command to a running twin; waits for the motor node to be matched."""
    from rclpy.node import Node
    from std_msgs.msg import Float64, Float64MultiArray

    from ..interface import topics as itf
    from ..interface.cdr import decode_joint_state
    from ..ros.session import RosSession
    from ..ros.topics import create_publisher, create_subscription

    if action == "set" and not math.isfinite(float(value)):
        raise ParameterError(f"voltage must be finite, got {value!r}")
    points = None
    if action == "profile":
        prof = InputProfile.from_file(profile_file)
        points = [x for t, v in zip(prof.times, prof.values) for x in (float(t - prof.times[0]), float(v))]
    with RosSession(domain_id=domain_id) as ros:
        node = ros.add(Node("sommer_twin_voltage", context=ros.context, namespace=namespace or None))
        if action == "set":
            pub = create_publisher(node, itf.VOLTAGE_CMD)
            msg = Float64(data=float(value))
        else:
            pub = create_publisher(node, itf.VOLTAGE_PROFILE)
            msg = Float64MultiArray()
        deadline = time.monotonic() + timeout
        if not ros.spin_until(lambda: pub.get_subscription_count() > 0, timeout):
            raise ParameterError(f"no motor node subscribed to {pub.topic_name} within {timeout:g} s")
        if action == "ramp":
            if start is None:
                got = {}
                create_subscription(node, itf.MOTOR_STATE, lambda raw: got.setdefault("v", decode_joint_state(raw)[4][0]),
                                    raw=True)
                if not ros.spin_until(lambda: "v" in got, max(0.0, deadline - time.monotonic())):
                    raise ParameterError(f"no {itf.MOTOR_STATE.name} within {timeout:g} s to start the ramp from")
                start = got["v"]
            points = ramp_profile(float(start), float(value), float(rate))
        if points is not None:
            msg.data = points
        pub.publish(msg)
        # give the reliable transport a moment to deliver before the process exits
        end = time.monotonic() + 0.3
        ros.spin_until(lambda: time.monotonic() >= end)
        what = f"{value:g} V" if action == "set" else f"profile {points}"
        out(f"sent {what} on {pub.topic_name}")
        return 0
