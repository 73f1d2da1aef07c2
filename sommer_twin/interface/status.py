"""The key values of the twin's two status topics, written down once.

``capture/status`` and ``supervisor/status`` are diagnostic_msgs/DiagnosticArray; their
evidence and plan travel as ``KeyValue`` pairs.  The detector and the supervisor write
them (:meth:`~sommer_twin.supervision.detector.CaptureStatus.values`,
:meth:`~sommer_twin.supervision.supervisor.SupervisorStatus.values`), and the motor's
supervised gate, ``sommer-twin target``, ``up``'s status line and the replay read them:
all through these names.  Each maps the status field to its key (SI unit in the key
where it has one).  Values are strings; a value not known is empty, never "nan".

How each field becomes its value's text is written here too, once per key
(:data:`CAPTURE_FORMATS`, :data:`SUPERVISOR_FORMATS`), and how a capture status's texts
become fields again (:data:`CAPTURE_PARSES`): the statuses' ``value_strings`` and the
nodes' encoders (:class:`~sommer_twin.interface.cdr.DiagnosticEncoder`) use the same
tables, so the two cannot drift apart.
"""
from __future__ import annotations

import math

__all__ = ["CAPTURE_KEYS", "SUPERVISOR_KEYS", "CaptureKey", "SupervisorKey", "CAPTURE_FORMATS",
           "CAPTURE_PARSES", "SUPERVISOR_FORMATS", "CAPTURE_TEXT_DEFAULTS", "number_text", "value_text", "number"]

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
    "safe_command": "safe_command", "identity": "identity", "started": "started", "rejected": "rejected",
    "sensor_age": "sensor_age_s", "command_latency": "command_latency_s",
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
    REJECTED = SUPERVISOR_KEYS["rejected"]
    SENSOR_AGE = SUPERVISOR_KEYS["sensor_age"]
    COMMAND_LATENCY = SUPERVISOR_KEYS["command_latency"]


# -- the values' texts ---------------------------------------------------------------------------
_SIX_DIGITS = "{:.6g}".format


def number_text(x) -> str:
    """A number on a status: 6 significant digits; not known (NaN, None): empty, never "nan"."""
    return "" if x is None or x != x else _SIX_DIGITS(x)


def value_text(x) -> str:
    """A supervisor's field: a float as :func:`number_text`, anything else as ``str``."""
    return number_text(x) if isinstance(x, float) else str(x)


def _clock_text(x) -> str:
    """s since the epoch to the microsecond: with 6 digits two supervisors minutes apart
    could swap order."""
    return f"{x:.6f}" if x == x and math.isfinite(x) else value_text(x)


def _text_value(x) -> str:
    return x or ""


def number(text) -> float:
    """A number's text back (NaN for an empty, absent or unreadable one)."""
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        return math.nan


#: the text fields of capture/status, and what an absent one reads as
CAPTURE_TEXT_DEFAULTS = {"state": "none", "kind": "", "zone": "", "reason": ""}


def _text_or(default: str):
    return lambda text: default if text is None else text


#: capture/status: each field's text, in the keys' order
CAPTURE_FORMATS = tuple(_text_value if name in CAPTURE_TEXT_DEFAULTS else number_text for name in CAPTURE_KEYS)
#: capture/status: each key's text (None: absent) back to its field, in the keys' order
CAPTURE_PARSES = tuple(_text_or(CAPTURE_TEXT_DEFAULTS[name]) if name in CAPTURE_TEXT_DEFAULTS else number
                       for name in CAPTURE_KEYS)
#: supervisor/status: each field's text, in the keys' order
SUPERVISOR_FORMATS = tuple(_clock_text if name == "started" else value_text for name in SUPERVISOR_KEYS)
