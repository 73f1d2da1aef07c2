"""diagnostic_msgs/DiagnosticArray messages of the twin's nodes."""
from __future__ import annotations

__all__ = ["diagnostic", "OK", "WARN", "ERROR"]

OK, WARN, ERROR = 0, 1, 2


def diagnostic(node_name: str, level: int, message: str, values: dict | None = None):
    """A DiagnosticArray with one status (level: 0 OK, 1 WARN, 2 ERROR)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    st = DiagnosticStatus()
    st.level = bytes([level])
    st.name = node_name
    st.message = message
    st.hardware_id = "sommer_twin"
    st.values = [KeyValue(key=k, value=str(v)) for k, v in (values or {}).items()]
    arr.status = [st]
    return arr
