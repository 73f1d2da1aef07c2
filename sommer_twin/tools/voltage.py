"""``sommer-twin voltage``: command the twin's motor from the package (like
``ros2 topic pub motor/voltage_cmd std_msgs/msg/Float64 "{data: 30.0}"``).

``set V``            publish one ``motor/voltage_cmd`` (applies at the next exchange)
``ramp --rate R --to V [--from V0]``
                     publish a ``motor/voltage_profile`` ramp from the present terminal
                     voltage (read from ``motor/state``) or ``--from``; the motor node
                     executes it exactly in simulated time, whatever the real-time factor
``profile FILE``     publish a YAML/CSV profile (times relative to the next exchange)

Every command is confirmed from ``motor/state``: its terminal voltage takes the commanded
value, or moves towards the profile's first new value, within a short simulated time; if
not (a reliable, volatile message published right after discovery can be lost: the writer
may see the reader before the reader has matched it), the command is sent again.  The
command exits within ``--timeout`` s whatever the middleware does at teardown.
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


def _moved_towards(v, v0, goal) -> bool:
    """The terminal voltage ``v`` (was ``v0``) has reached or moves towards ``goal``."""
    if abs(v - goal) <= 1e-9 * max(1.0, abs(goal)):
        return True
    return abs(v - v0) > 1e-9 * max(1.0, abs(v0)) and (v - v0) * (goal - v0) > 0


def _first_change(points, v0):
    """(simulated s until the profile first differs from ``v0``, the value it heads to)."""
    t = points[0::2]
    v = points[1::2]
    for i, (ti, vi) in enumerate(zip(t, v)):
        if abs(vi - v0) > 1e-9 * max(1.0, abs(v0)):
            return (t[i - 1] if i else 0.0), vi
    return 0.0, v[-1]


def send_voltage(action: str, value=None, rate: float | None = None, start: float | None = None,
                 profile_file: str | None = None, namespace: str = "", domain_id: int | None = None,
                 timeout: float = 10.0, out=print, wait_for_match: bool = True) -> int:
    """Publish a command to a running twin and confirm it from ``motor/state`` (re-sent
    until confirmed, within ``timeout`` s).  ``wait_for_match`` False (tests) does not wait
    for the motor's subscription to match, and a ``set`` publishes once before any reader
    can have matched: the lost first message of a loaded machine, made certain."""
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
    # one deadline for everything, the middleware's teardown included: exits within --timeout
    exit_by = time.monotonic() + timeout
    deadline = exit_by - min(1.0, 0.2 * timeout)  # the waits leave the teardown its share
    with RosSession(domain_id=domain_id, deadline=exit_by) as ros:
        node = ros.add(Node("sommer_twin_voltage", context=ros.context, namespace=namespace or None))
        latest = {}

        def on_motor(raw):
            stamp, _, _, _, eff = decode_joint_state(raw)
            if stamp >= latest.get("stamp", -1):
                latest.update(stamp=stamp, v=eff[0])

        create_subscription(node, itf.MOTOR_STATE, on_motor, raw=True)
        pub = create_publisher(node, itf.VOLTAGE_CMD if action == "set" else itf.VOLTAGE_PROFILE)
        sends = 0
        if not wait_for_match and action == "set":
            pub.publish(Float64(data=float(value)))  # before any reader can have matched: lost
            sends += 1
        if not ros.spin_until(lambda: "v" in latest, max(0.0, deadline - time.monotonic())):
            raise ParameterError(f"no {itf.MOTOR_STATE.name} within {timeout:g} s (is the twin running?)")
        if wait_for_match and not ros.spin_until(lambda: pub.get_subscription_count() > 0,
                                                 max(0.0, deadline - time.monotonic())):
            raise ParameterError(f"no motor node subscribed to {pub.topic_name} within {timeout:g} s")
        v0 = latest["v"]
        if action == "set":
            msg, goal, wait_sim = Float64(data=float(value)), float(value), 0.05
        else:
            if action == "ramp":
                points = ramp_profile(v0 if start is None else float(start), float(value), float(rate))
            first, goal = _first_change(points, v0)
            msg, wait_sim = Float64MultiArray(data=points), first + 0.05
        while True:
            t_sent = latest["stamp"]
            pub.publish(msg)
            sends += 1
            confirmed = ros.spin_until(lambda: _moved_towards(latest["v"], v0, goal)
                                       or latest["stamp"] > t_sent + int(wait_sim * 1e9),
                                       max(0.0, deadline - time.monotonic()))
            if _moved_towards(latest["v"], v0, goal):
                break
            if time.monotonic() >= deadline or not confirmed:
                raise ParameterError(f"the motor did not take the command on {pub.topic_name} within {timeout:g} s "
                                     f"(terminal voltage still {latest['v']:g} V after {sends} sends)")
        what = f"{value:g} V" if action == "set" else f"profile {points}"
        out(f"sent {what} on {pub.topic_name}; confirmed from {itf.MOTOR_STATE.name} "
            f"(terminal voltage {latest['v']:g} V, {sends} send{'s' if sends > 1 else ''})")
        return 0
