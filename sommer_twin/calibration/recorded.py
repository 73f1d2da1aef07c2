"""What a recorded run measured: the channels of a rosbag2/MCAP bag of JointState topics.

A rig's bag rarely uses the twin's names, so both topic and joint names can be remapped
(``motor/state:=/rig/drive/joints``, ``shaft:=motor_shaft``; the left side is the
twin's name, the right side the bag's).  What each JointState field means is the
twin's interface (:mod:`sommer_twin.interface.topics`), per joint:

===============  =========================  ====================================  =========
topic (twin)     joint                      field                                 channel
===============  =========================  ====================================  =========
``motor/state``  ``armature``               effort: terminal voltage V (N·m for   ``terminal_voltage``
                                            a torque drive); velocity: current A  ``armature_current``
``motor/state``  ``shaft``                  velocity rad/s; position rad          ``shaft_speed``, ``shaft_angle``
``rotor/state``  each spin joint J          velocity rad/s; position rad          ``J_speed``, ``J_angle``
``rotor/whirl``  each coordinate C          position m or rad; velocity           ``whirl_C``, ``whirl_C_rate``
===============  =========================  ====================================  =========

Samples are placed at their ``header.stamp`` (the log time where a publisher left the
stamp at zero), in s from the earliest state sample of the bag; any rate, uneven stamps,
gaps, extra topics, no ``/clock`` and no ``custom_data`` are all fine.  A field that a
publisher leaves empty or NaN is simply not a channel.  Bad input raises
:class:`~sommer_twin.physics.parameter_set.ParameterError` with one line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..interface.cdr import decode_joint_states
from ..interface.topics import MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL, qualified
from ..physics.parameter_set import ParameterError
from ..recording.bag_writer import TWIN_METADATA
from ..recording.mcap_scan import McapScan
from ..recording.recovery import find_mcap

__all__ = ["Channel", "RecordedRun", "read_run", "parse_remaps", "parse_window", "TWIN_STATE_TOPICS",
           "TWIN_JOINTS", "INPUT_CHANNEL"]

JOINT_STATE = "sensor_msgs/msg/JointState"
#: the state topics a fit reads, by their twin name (no leading slash)
TWIN_STATE_TOPICS = (MOTOR_STATE.name, ROTOR_STATE.name, ROTOR_WHIRL.name)
#: every joint name of the twin's state topics (spin joints and whirl coordinates of all models)
TWIN_JOINTS = ("armature", "shaft", "spin", "input_shaft", "output_shaft", "x", "y", "phi_x", "phi_y", "twist")
#: the channel that drives the model
INPUT_CHANNEL = "terminal_voltage"


@dataclass(frozen=True)
class Channel:
    """One measured quantity: samples at their instants (SI units).

    ``time`` is in s from the run's origin, sorted and unique; ``values`` are finite.
    ``topic``, ``joint`` and ``field`` say where in the bag it came from.
    """

    name: str
    topic: str
    joint: str
    field: str
    unit: str
    time: np.ndarray
    values: np.ndarray

    def __len__(self):
        return int(self.time.size)

    @property
    def period(self) -> float:
        """Median sample interval in s (inf for fewer than two samples)."""
        return float(np.median(np.diff(self.time))) if self.time.size > 1 else math.inf

    def between(self, t0: float, t1: float) -> "Channel":
        """The samples with ``t0 <= time <= t1``."""
        keep = (self.time >= t0) & (self.time <= t1)
        return Channel(self.name, self.topic, self.joint, self.field, self.unit, self.time[keep], self.values[keep])


@dataclass
class RecordedRun:
    """The channels of one bag (or window of it), with where they came from.

    Attributes
    ----------
    path : str
        The bag read.
    origin_ns : int
        The stamp (ns) of t = 0: the earliest state sample.
    channels : dict
        name -> :class:`Channel`.
    topics : dict
        Every topic of the bag -> (message type, message count), extra topics included.
    custom_data : dict
        The bag's ``custom_data`` (a twin bag names its scenario there), possibly empty.
    window : (float, float)
        Time span in s the channels cover.
    """

    path: str
    origin_ns: int
    channels: dict
    topics: dict = field(default_factory=dict)
    custom_data: dict = field(default_factory=dict)
    window: tuple = (0.0, 0.0)

    def channel(self, name: str) -> Channel | None:
        return self.channels.get(name)

    @property
    def duration(self) -> float:
        return self.window[1] - self.window[0]

    def between(self, t0: float, t1: float) -> "RecordedRun":
        """The run restricted to ``[t0, t1]`` s (channels left without samples are dropped)."""
        chans = {}
        for name, ch in self.channels.items():
            part = ch.between(t0, t1)
            if len(part):
                chans[name] = part
        return RecordedRun(self.path, self.origin_ns, chans, self.topics, self.custom_data, (t0, t1))

    def describe(self) -> list[str]:
        """One line per channel: name, source, samples, rate."""
        lines = []
        for name, ch in self.channels.items():
            rate = 1.0 / ch.period if math.isfinite(ch.period) and ch.period > 0 else 0.0
            lines.append(f"{name:<22} {ch.topic} [{ch.joint}].{ch.field}, {len(ch)} samples, {rate:.0f} Hz")
        return lines


def parse_remaps(items) -> tuple[dict, dict]:
    """``FROM:=TO`` items -> (topic remaps, joint remaps), twin name -> bag name.

    A topic's twin name is one of :data:`TWIN_STATE_TOPICS` (with or without the leading
    ``/``); a joint's one of :data:`TWIN_JOINTS`.
    """
    topics, joints = {}, {}
    for item in items or ():
        if ":=" not in item:
            raise ParameterError(f"--remap expects TWIN_NAME:=BAG_NAME, got '{item}'")
        src, dst = (s.strip() for s in item.split(":=", 1))
        if not src or not dst:
            raise ParameterError(f"--remap expects TWIN_NAME:=BAG_NAME, got '{item}'")
        bare = src.lstrip("/")
        if bare in TWIN_STATE_TOPICS:
            topics[bare] = qualified(dst)
        elif src in TWIN_JOINTS:
            joints[src] = dst
        else:
            raise ParameterError(f"--remap: '{src}' is neither a state topic ({', '.join(TWIN_STATE_TOPICS)}) "
                                 f"nor a joint ({', '.join(TWIN_JOINTS)}) of the twin")
    return topics, joints


def parse_window(text: str | None) -> tuple[float, float]:
    """``T0:T1`` (either side may be empty) -> (t0, t1) in s; (0, inf) for None."""
    if text is None:
        return 0.0, math.inf
    if ":" not in text:
        raise ParameterError(f"--window expects T0:T1 in s, got '{text}'")
    a, b = text.split(":", 1)
    try:
        t0 = float(a) if a.strip() else 0.0
        t1 = float(b) if b.strip() else math.inf
    except ValueError:
        raise ParameterError(f"--window expects T0:T1 in s, got '{text}'") from None
    if not (math.isfinite(t0) and t0 >= 0.0) or math.isnan(t1) or t1 <= t0:
        raise ParameterError(f"--window {text}: needs 0 <= T0 < T1 (s from the first sample)")
    return t0, t1


#: (twin joint or None for any, field) -> (channel name template, unit) per twin topic
def _channel_name(topic: str, joint: str, fld: str) -> tuple[str, str] | None:
    if topic == MOTOR_STATE.name:
        table = {("armature", "effort"): (INPUT_CHANNEL, "V"), ("armature", "velocity"): ("armature_current", "A"),
                 ("shaft", "velocity"): ("shaft_speed", "rad/s"), ("shaft", "position"): ("shaft_angle", "rad")}
        return table.get((joint, fld))
    if topic == ROTOR_STATE.name:
        return {"velocity": (f"{joint}_speed", "rad/s"), "position": (f"{joint}_angle", "rad")}.get(fld)
    if topic == ROTOR_WHIRL.name:
        unit = "rad" if joint in ("twist", "phi_x", "phi_y") else "m"
        return {"position": (f"whirl_{joint}", unit), "velocity": (f"whirl_{joint}_rate", unit + "/s")}.get(fld)
    return None


def read_run(bag, remap=(), window: tuple[float, float] | None = None) -> RecordedRun:
    """The channels of a bag's JointState state topics.

    Parameters
    ----------
    bag : str or Path
        A rosbag2 directory (one ``.mcap``) or an ``.mcap`` file; a recorder's
        unfinalised file is read up to its last complete chunk.
    remap : sequence of str
        ``TWIN:=BAG`` names (:func:`parse_remaps`).
    window : (float, float), optional
        Keep ``[t0, t1]`` s from the first sample; a window outside the recording is
        a :class:`ParameterError`.

    Returns
    -------
    RecordedRun
    """
    topic_map, joint_map = parse_remaps(remap)
    mcap = find_mcap(bag)
    try:
        scan = McapScan.read(mcap)
        grouped = scan.collect_arrays()
    except (ValueError, OSError) as exc:
        raise ParameterError(f"{mcap}: cannot read the bag ({exc})") from None
    by_topic = {}
    for cid, (times, payloads) in grouped.items():
        schema = scan.schema_of(cid)
        by_topic[scan.topic_of(cid)] = (schema.name if schema else "", times, payloads)
    topics = {name: (msgtype, len(t)) for name, (msgtype, t, _) in by_topic.items()}
    for twin, name in topic_map.items():
        if name not in by_topic:
            raise ParameterError(f"--remap {twin}:={name}: the bag has no topic {name} "
                                 f"(its topics: {', '.join(sorted(by_topic)) or 'none'})")
    bag_joint_to_twin = {v: k for k, v in joint_map.items()}

    decoded = []
    for twin_topic in TWIN_STATE_TOPICS:
        name = topic_map.get(twin_topic, qualified(twin_topic))
        if name not in by_topic:
            continue
        msgtype, log_times, payloads = by_topic[name]
        if msgtype and msgtype != JOINT_STATE:
            raise ParameterError(f"topic {name} is {msgtype}, not {JOINT_STATE} (map the right topic with --remap)")
        try:
            cols = decode_joint_states(payloads)
        except (ValueError, IndexError) as exc:
            raise ParameterError(f"topic {name}: not a readable JointState ({exc})") from None
        stamps = np.asarray(cols.stamp_ns, dtype=np.int64)
        if not np.any(stamps != 0):  # an unstamped publisher: the recorder's log time
            stamps = np.asarray(log_times, dtype=np.int64)
        decoded.append((twin_topic, name, stamps, cols))
    if not decoded:
        raise ParameterError(f"{mcap}: no state topic ({', '.join(qualified(t) for t in TWIN_STATE_TOPICS)}) "
                             f"in the bag; its topics: {', '.join(sorted(by_topic)) or 'none'}; "
                             "map yours with --remap motor/state:=TOPIC")
    origin = min(int(s.min()) for _, _, s, _ in decoded if s.size)

    channels = {}
    for twin_topic, name, stamps, cols in decoded:
        order = np.argsort(stamps, kind="stable")
        s_sorted = stamps[order]
        unique = np.concatenate([[True], np.diff(s_sorted) > 0]) if s_sorted.size else np.zeros(0, bool)
        rows = order[unique]
        t = (stamps[rows] - origin) * 1e-9
        for j, bag_joint in enumerate(cols.names):
            joint = bag_joint_to_twin.get(bag_joint, bag_joint)
            for fld in ("position", "velocity", "effort"):
                spec = _channel_name(twin_topic, joint, fld)
                if spec is None:
                    continue
                values = getattr(cols, fld)[rows, j]
                ok = np.isfinite(values)
                if not ok.any():
                    continue
                cname, unit = spec
                channels[cname] = Channel(cname, name, bag_joint, fld, unit, t[ok], values[ok].astype(np.float64))
    custom = dict(scan.metadata.get(TWIN_METADATA, {}))
    meta = Path(mcap).parent / "metadata.yaml"
    if not custom and meta.is_file():
        import yaml

        try:
            info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information", {})
            custom = dict(info.get("custom_data") or {})
        except (yaml.YAMLError, AttributeError):
            custom = {}
    start = min((float(c.time[0]) for c in channels.values()), default=0.0)
    end = max((float(c.time[-1]) for c in channels.values()), default=0.0)
    run = RecordedRun(str(bag), origin, channels, topics, custom, (start, end))
    if window is not None:
        t0, t1 = window
        slack = max((c.period for c in channels.values() if math.isfinite(c.period)), default=0.0)
        if t0 >= end or (math.isfinite(t1) and (t1 <= start or t1 > end + slack)):
            raise ParameterError(f"--window {t0:g}:{t1:g} lies outside the recording ({start:g}-{end:g} s "
                                 "from its first sample)")
        run = run.between(max(t0, start), min(t1, end))
    return run
