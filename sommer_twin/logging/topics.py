"""The twin's recorded topics: types, message definitions, QoS and log-time stamps.

ROS-free (rosbags only), so readers, recovery and the replay run without rclpy.
Topic names here are fully qualified (leading ``/``) as ``ros2 bag`` stores them.
"""
from __future__ import annotations

import struct
from functools import lru_cache

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

__all__ = [
    "DEFAULT_TOPICS", "TOPIC_TYPES", "EVENTS_TOPIC", "typestore", "msgdef", "default_qos", "qualified",
    "stamp_ns", "STAMPED_TYPES", "INFINITE_DURATION",
]

#: the detector's capture events (std_msgs/String) — shown as a text log when present
EVENTS_TOPIC = "/detector/events"

#: every topic of the interface (sommer_twin.ros.interface) with its message type
TOPIC_TYPES = {
    "/motor/state": "sensor_msgs/msg/JointState",
    "/rotor/state": "sensor_msgs/msg/JointState",
    "/rotor/whirl": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/motor/voltage_cmd": "std_msgs/msg/Float64",
    "/motor/voltage_profile": "std_msgs/msg/Float64MultiArray",
    EVENTS_TOPIC: "std_msgs/msg/String",
}

#: recorded by default: the state streams, the clock, diagnostics, commands and events
DEFAULT_TOPICS = tuple(TOPIC_TYPES)

#: types whose CDR payload starts with a builtin_interfaces/Time (directly or as
#: std_msgs/Header.stamp): their log time is that stamp
STAMPED_TYPES = frozenset({
    "sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock", "diagnostic_msgs/msg/DiagnosticArray",
    "std_msgs/msg/Header",
})

#: rosbag2's spelling of an infinite QoS duration
INFINITE_DURATION = QosTime(2147483647, 4294967295)
_ZERO = QosTime(0, 0)


def qualified(topic: str) -> str:
    """Fully qualified topic name in the root namespace (``motor/state`` -> ``/motor/state``)."""
    return topic if topic.startswith("/") else "/" + topic


@lru_cache(maxsize=1)
def typestore():
    """rosbags type store of ROS 2 Kilted (the wheels' distro: same RIHS01 hashes)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


@lru_cache(maxsize=None)
def msgdef(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition with its full dependency chain, RIHS01 hash) of ``msgtype``."""
    ts = typestore()
    text, _ = ts.generate_msgdef(msgtype, ros_version=2)
    return text, ts.hash_rihs01(msgtype)


def _qos(depth: int, reliable: bool, transient_local: bool) -> Qos:
    return Qos(
        QosHistory.KEEP_LAST, depth,
        QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        INFINITE_DURATION, INFINITE_DURATION, QosLiveliness.AUTOMATIC, INFINITE_DURATION, False,
    )


def default_qos(topic: str) -> Qos:
    """The interface's offered QoS of ``topic`` (used when no publisher is discovered)."""
    topic = qualified(topic)
    if topic in ("/motor/state", "/rotor/state", "/rotor/whirl"):
        return _qos(1000, True, True)  # interface.STATE_QOS
    if topic == "/clock":
        return _qos(100, True, False)  # interface.CLOCK_QOS
    return _qos(100, True, False)       # interface.COMMAND_QOS and the rest


_TIME = struct.Struct("<iI")
_TIME_BE = struct.Struct(">iI")


def stamp_ns(data, stamped: bool) -> int | None:
    """Log time (ns) of a raw CDR message whose first field is a Time, else None.

    The CDR payload starts with a 4-byte encapsulation header (byte 1: 0 big-endian,
    1 little-endian), then ``int32 sec, uint32 nanosec``.
    """
    if not stamped or len(data) < 12:
        return None
    sec, nsec = (_TIME if data[1] & 1 else _TIME_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def qos_from_rclpy(profile) -> Qos:
    """rosbags Qos of an rclpy QoSProfile (as from ``get_publishers_info_by_topic``)."""
    def duration(d):
        ns = d.nanoseconds if hasattr(d, "nanoseconds") else int(d)
        if ns <= 0:
            return _ZERO
        if ns >= 2**63 - 1 or ns // 1_000_000_000 >= 2147483647:
            return INFINITE_DURATION
        return QosTime(*divmod(ns, 1_000_000_000))

    def enum(cls, value, default):
        try:
            return cls(int(value))
        except (ValueError, TypeError):
            return default

    return Qos(
        enum(QosHistory, profile.history, QosHistory.KEEP_LAST), int(profile.depth),
        enum(QosReliability, profile.reliability, QosReliability.RELIABLE),
        enum(QosDurability, profile.durability, QosDurability.VOLATILE),
        duration(profile.deadline), duration(profile.lifespan),
        enum(QosLiveliness, profile.liveliness, QosLiveliness.AUTOMATIC),
        duration(profile.liveliness_lease_duration), bool(profile.avoid_ros_namespace_conventions),
    )
