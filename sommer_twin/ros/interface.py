"""The twin's ROS 2 interface: topic names, joint layouts, QoS and message builders.

Stable interface (documented in the README; recorders, the detector and controllers
depend on it).  All messages are stamped with simulated time.

``motor/voltage_cmd``  std_msgs/Float64, V: terminal voltage from tools (applies at the
                       next exchange)
``motor/voltage_profile`` std_msgs/Float64MultiArray ``[t0, v0, t1, v1, ...]`` with times
                       in s relative to the next exchange: a piecewise-linear voltage
                       schedule executed exactly in simulated time
``motor/state``        sensor_msgs/JointState, names ``["armature", "shaft"]``;
                       position = [charge C, shaft angle rad], velocity = [current A,
                       shaft speed rad/s], effort = [terminal voltage V, torque N·m]
``rotor/state``        sensor_msgs/JointState of the spin DOF(s) (``spin``; or
                       ``input_shaft``, ``output_shaft``): position rad, velocity rad/s,
                       effort = load torque N·m (output shaft: its load-damping torque)
``rotor/whirl``        sensor_msgs/JointState of the generalised whirl coordinates
                       (``x, y, phi_x, phi_y``; ``x, y``; or ``twist``): position m or
                       rad, velocity m/s or rad/s
``/clock``             rosgraph_msgs/Clock, simulated time
``diagnostics``        diagnostic_msgs/DiagnosticArray: node status, divergence errors
"""
from __future__ import annotations

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = [
    "VOLTAGE_CMD", "VOLTAGE_PROFILE", "MOTOR_STATE", "ROTOR_STATE", "ROTOR_WHIRL", "CLOCK", "DIAGNOSTICS",
    "MOTOR_JOINTS", "STATE_QOS", "COMMAND_QOS", "CLOCK_QOS", "stamp_from_seconds", "seconds_from_stamp",
    "joint_state",
]

VOLTAGE_CMD = "motor/voltage_cmd"
VOLTAGE_PROFILE = "motor/voltage_profile"
MOTOR_STATE = "motor/state"
ROTOR_STATE = "rotor/state"
ROTOR_WHIRL = "rotor/whirl"
CLOCK = "/clock"
DIAGNOSTICS = "diagnostics"

MOTOR_JOINTS = ("armature", "shaft")

#: state topics: reliable, and transient-local so a late-joining peer still receives
#: the start of a run; depth covers 10 s of simulated time at the default 1 kHz exchange
STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: commands: reliable, volatile (a command is for now, not for late joiners)
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
#: /clock: reliable and transient-local with depth 1, so a late joiner learns the present
#: simulated time at once (compatible with rclpy's best-effort, volatile TimeSource)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def stamp_from_seconds(t: float, msg_stamp=None):
    """builtin_interfaces/Time for ``t`` seconds, rounded to the nanosecond."""
    from builtin_interfaces.msg import Time

    stamp = Time() if msg_stamp is None else msg_stamp
    ns = int(round(t * 1e9))
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)
    return stamp


def seconds_from_stamp(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def nanoseconds_from_stamp(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def joint_state(t: float, names, position, velocity, effort=None, frame_id: str = ""):
    """A sensor_msgs/JointState stamped with simulated time ``t`` (s)."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    stamp_from_seconds(t, msg.header.stamp)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [] if effort is None else [float(v) for v in effort]
    for v in (*msg.position, *msg.velocity, *msg.effort):
        if not math.isfinite(v):
            raise ValueError("refusing to build a JointState with non-finite values")
    return msg
