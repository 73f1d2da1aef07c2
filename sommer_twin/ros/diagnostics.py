"""diagnostic_msgs/DiagnosticArray messages of the twin's nodes (stamped with simulated time)."""
from __future__ import annotations

__all__ = ["diagnostic", "read_status", "OK", "WARN", "ERROR"]

OK, WARN, ERROR = 0, 1, 2


def diagnostic(node_name: str, level: int, message: str, values: dict | None = None, stamp_ns: int | None = None):
    """A DiagnosticArray with one status (level: 0 OK, 1 WARN, 2 ERROR), stamped ``stamp_ns``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    if stamp_ns is not None:
        arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    st = DiagnosticStatus()
    st.level = bytes([level])
    st.name = node_name
    st.message = message
    st.hardware_id = "sommer_twin"
    st.values = [KeyValue(key=k, value=str(v)) for k, v in (values or {}).items()]
    arr.status = [st]
    return arr


def read_status(msg):
    """``(stamp_ns, level, name, message, values)`` of the first status of a DiagnosticArray."""
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    if not msg.status:
        return stamp, 0, "", "", {}
    st = msg.status[0]
    level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
    return stamp, int(level), st.name, st.message, {kv.key: kv.value for kv in st.values}
