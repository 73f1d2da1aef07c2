"""The key values of the twin's two status topics, written down once.

``capture/status`` and ``supervisor/status`` are diagnostic_msgs/DiagnosticArray; their
evidence and plan travel as ``KeyValue`` pairs.  The detector and the supervisor write
them (:meth:`~sommer_twin.supervision.detector.CaptureStatus.values`,
:meth:`~sommer_twin.supervision.supervisor.SupervisorStatus.values`), and the motor's
supervised gate, ``sommer-twin target``, ``up``'s status line and the replay read them:
all through these names.  Each maps the status field to its key (SI unit in the key
where it has one).  Values are strings; a value not known is empty, never "nan".
"""
from __future__ import annotations

__all__ = ["CAPTURE_KEYS", "SUPERVISOR_KEYS", "CaptureKey", "SupervisorKey"]

#: capture/status: CaptureStatus field -> key
CAPTURE_KEYS = {
    "state": "state", "kind": "kind", "zone": "zone",
    "zone_low": "zone_low_rad_s", "zone_high": "zone_high_rad_s",
    "speed": "speed_rad_s", "mean_speed": "mean_speed_rad_s", "free_speed": "free_speed_rad_s",
    "speed_ratio": "speed_ratio", "closing": "closing", "acceleration": "acceleration_rad_s2",
    "whirl": "whirl", "whirl_growth": "whirl_growth_1_s", "whirl_frequency_ratio": "whirl_frequency_ratio",
    "command": "command", "input_power": "input_power_w", "vibration_power": "vibration_power_w",
    "since": "since_s", "reason": "reason",
}

#: supervisor/status: SupervisorStatus field -> key
SUPERVISOR_KEYS = {
    "mode": "mode", "target": "target_rad_s", "goal": "goal_rad_s", "outcome": "outcome", "plan": "plan",
    "reason": "reason", "command": "command", "attempt": "attempt", "commands_sent": "commands_sent",
    "safe_command": "safe_command", "identity": "identity", "started": "started",
}


class CaptureKey:
    """Keys of ``capture/status`` read by name."""

    STATE = CAPTURE_KEYS["state"]
    KIND = CAPTURE_KEYS["kind"]
    ZONE = CAPTURE_KEYS["zone"]
    SPEED = CAPTURE_KEYS["speed"]
    COMMAND = CAPTURE_KEYS["command"]
    REASON = CAPTURE_KEYS["reason"]


class SupervisorKey:
    """Keys of ``supervisor/status`` read by name."""

    MODE = SUPERVISOR_KEYS["mode"]
    TARGET = SUPERVISOR_KEYS["target"]
    GOAL = SUPERVISOR_KEYS["goal"]
    OUTCOME = SUPERVISOR_KEYS["outcome"]
    PLAN = SUPERVISOR_KEYS["plan"]
    REASON = SUPERVISOR_KEYS["reason"]
    COMMAND = SUPERVISOR_KEYS["command"]
    ATTEMPT = SUPERVISOR_KEYS["attempt"]
    COMMANDS_SENT = SUPERVISOR_KEYS["commands_sent"]
    SAFE_COMMAND = SUPERVISOR_KEYS["safe_command"]
    IDENTITY = SUPERVISOR_KEYS["identity"]
    STARTED = SUPERVISOR_KEYS["started"]
