"""The bags' view of the interface: message definitions, offered QoS, log-time stamps.

ROS-free (rosbags only), so readers, recovery and the replay run without rclpy.  Topic
names here are fully qualified (leading ``/``) as ``ros2 bag`` stores them; every type,
QoS and topic set comes from :mod:`sommer_twin.interface.topics`.
"""
from __future__ import annotations

import struct
from functools import lru_cache

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from ..interface.topics import RECORDED_TOPICS, STAMPED_TYPES, TOPICS, QosSpec, qualified, topic_spec

__all__ = [
    "DEFAULT_TOPICS", "TOPIC_TYPES", "typestore", "msgdef", "bag_qos", "default_qos", "qualified",
    "stamp_ns", "STAMPED_TYPES", "INFINITE_DURATION", "qos_from_rclpy",
]

#: every topic of the interface with its message type
TOPIC_TYPES = {t.qualified: t.msgtype for t in TOPICS}
#: recorded by default
DEFAULT_TOPICS = RECORDED_TOPICS

#: rosbag2's spelling of an infinite QoS duration
INFINITE_DURATION = QosTime(2147483647, 4294967295)
_ZERO = QosTime(0, 0)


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


def bag_qos(qos: QosSpec) -> Qos:
    """The ``offered_qos_profiles`` entry of an interface QoS, as discovery reports it.

    A writer's history and depth are local to it and not announced, so DDS discovery
    (and ``ros2 bag record``) gives history UNKNOWN and depth 0 with the announced
    reliability, durability and (infinite) deadline, lifespan and lease.  A bag
    therefore stores the same profile whether the recorder discovered the publisher
    before its first message or fell back on the interface.
    """
    return Qos(
        QosHistory.UNKNOWN, 0,
        QosReliability.RELIABLE if qos.reliable else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if qos.transient_local else QosDurability.VOLATILE,
        INFINITE_DURATION, INFINITE_DURATION, QosLiveliness.AUTOMATIC, INFINITE_DURATION, False,
    )


#: offered QoS assumed for a topic outside the interface with no discovered publisher
_UNKNOWN_QOS = QosSpec(depth=100, reliable=True, transient_local=False)


def default_qos(topic: str) -> Qos:
    """The interface's offered QoS of ``topic`` (used when no publisher is discovered)."""
    spec = topic_spec(topic)
    return bag_qos(spec.qos if spec is not None else _UNKNOWN_QOS)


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
