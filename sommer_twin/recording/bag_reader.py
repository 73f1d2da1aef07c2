"""A bag's topics as arrays: what ``sommer-twin detect`` decodes and ``sommer-twin play`` publishes.

One read of the package's own MCAP scanner (:class:`~.mcap_scan.McapScan`, the reader of
``sommer-twin fit`` and the replay): every topic's message type, log times (ns), raw CDR
payloads and offered QoS (from the MCAP channel's ``offered_qos_profiles``, else from
``metadata.yaml``).  ROS-free; a bag that cannot be read is a
:class:`~sommer_twin.physics.parameter_set.ParameterError` with one line.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..interface.cdr import JointColumns, decode_joint_states
from ..interface.topics import QosSpec, qualified
from ..physics.parameter_set import ParameterError
from .bag_writer import TWIN_METADATA
from .mcap_scan import McapScan
from .recovery import find_mcap

__all__ = ["BagTopic", "RecordedBag", "JOINT_STATE"]

JOINT_STATE = "sensor_msgs/msg/JointState"


@dataclass
class BagTopic:
    """One topic of a bag: its messages in log-time order."""

    name: str                #: fully qualified
    msgtype: str             #: ``pkg/msg/Type`` ("" if the bag has no schema for it)
    log_times: np.ndarray    #: ns, int64, sorted
    payloads: object         #: (N, size) uint8 array when every message has one size, else a list of bytes
    qos: list = field(default_factory=list)  #: rosbags Qos profiles offered when it was recorded

    def __len__(self):
        return int(self.log_times.size)

    def qos_spec(self, default_depth: int = 10) -> QosSpec:
        """The QoS to publish it with again: the first offered profile's reliability and
        durability, KEEP_LAST its depth (``default_depth`` where the bag says 0 or
        unknown, as discovery reports a writer); reliable, volatile, ``default_depth``
        when the bag offers none."""
        from rosbags.interfaces import QosDurability, QosReliability

        if not self.qos:
            return QosSpec(int(default_depth), True, False)
        q = self.qos[0]
        depth = int(q.depth) if int(q.depth or 0) > 0 else int(default_depth)
        return QosSpec(depth, q.reliability != QosReliability.BEST_EFFORT,
                       q.durability == QosDurability.TRANSIENT_LOCAL)

    def payload(self, i: int) -> bytes:
        p = self.payloads[i]
        return p.tobytes() if isinstance(p, np.ndarray) else bytes(p)


@dataclass
class RecordedBag:
    """Every topic of a bag (see the module docstring)."""

    path: str
    topics: dict             #: name -> BagTopic
    custom_data: dict = field(default_factory=dict)

    @classmethod
    def read(cls, bag) -> "RecordedBag":
        """Read ``bag`` (a rosbag2 directory with one ``.mcap``, or the file); a recorder's
        unfinalised file is read up to its last complete chunk."""
        if not Path(bag).exists():
            raise ParameterError(f"{bag}: no such bag (a rosbag2 directory or an .mcap file)")
        try:
            mcap = find_mcap(bag)
        except FileNotFoundError as exc:
            raise ParameterError(str(exc)) from None
        try:
            scan = McapScan.read(mcap)
            grouped = scan.collect_arrays()
        except (ValueError, OSError) as exc:
            raise ParameterError(f"{mcap}: cannot read the bag ({exc})") from None
        yaml_qos, yaml_custom = _metadata(Path(mcap).parent / "metadata.yaml")
        topics = {}
        for cid, (times, payloads) in grouped.items():
            ch = scan.channels[cid]
            schema = scan.schema_of(cid)
            qos = _parse_qos(ch.metadata.get("offered_qos_profiles", "")) or yaml_qos.get(ch.topic, [])
            topics[ch.topic] = BagTopic(ch.topic, schema.name if schema else "", times, payloads, qos)
        custom = dict(scan.metadata.get(TWIN_METADATA, {})) or yaml_custom
        return cls(str(bag), topics, custom)

    def topic(self, name: str) -> BagTopic:
        """The topic ``name`` (with or without the leading ``/``); a ParameterError naming
        the bag's topics if it has none of that name."""
        t = self.topics.get(qualified(name))
        if t is None:
            raise ParameterError(f"{self.path}: no topic {qualified(name)} (its topics: "
                                 f"{', '.join(sorted(self.topics)) or 'none'})")
        return t

    def joint_states(self, name: str) -> JointColumns:
        """The JointStates of topic ``name``, decoded into columns, in log-time order.
        Where a publisher left every stamp at zero, the stamps are the log times."""
        t = self.topic(name)
        if t.msgtype and t.msgtype != JOINT_STATE:
            raise ParameterError(f"topic {t.name} is {t.msgtype}, not {JOINT_STATE} (map the right topic with "
                                 "--remap)")
        try:
            cols = decode_joint_states(t.payloads)
        except (ValueError, IndexError) as exc:
            raise ParameterError(f"topic {t.name}: not a readable JointState ({exc})") from None
        if len(cols) and not np.any(cols.stamp_ns != 0):
            cols.stamp_ns = np.asarray(t.log_times, dtype=np.int64).copy()
        return cols

    def first_log_time(self, names=None) -> int | None:
        """ns, the earliest log time of ``names`` (default every topic)."""
        sel = [self.topics[n] for n in (names or self.topics) if n in self.topics and len(self.topics[n])]
        return min(int(t.log_times[0]) for t in sel) if sel else None

    def schedule(self, names=None, start_ns: int | None = None, end_ns: int | None = None):
        """The messages of ``names`` (default every topic) in log-time order, optionally
        ``start_ns <= log time <= end_ns``: (log times ns, topic names, topic index per
        message, message index within its topic)."""
        names = list(names or self.topics)
        times, which, index = [], [], []
        for j, n in enumerate(names):
            t = self.topics[n].log_times
            keep = np.ones(t.size, dtype=bool)
            if start_ns is not None:
                keep &= t >= start_ns
            if end_ns is not None:
                keep &= t <= end_ns
            sel = np.flatnonzero(keep)
            times.append(t[sel])
            which.append(np.full(sel.size, j, dtype=np.int32))
            index.append(sel)
        if not times:
            return np.zeros(0, np.int64), names, np.zeros(0, np.int32), np.zeros(0, np.int64)
        t, w, i = np.concatenate(times), np.concatenate(which), np.concatenate(index)
        order = np.lexsort((w, t))  # log time, then the topic order
        return t[order], names, w[order], i[order]


def _parse_qos(text):
    if not text:
        return []
    from rosbags.rosbag2.metadata import parse_qos

    try:
        return parse_qos(text)
    except Exception:  # noqa: BLE001 - an unreadable profile is as good as none
        return []


def _metadata(path: Path) -> tuple[dict, dict]:
    """(topic -> offered QoS profiles, custom_data) of a rosbag2 ``metadata.yaml`` (empty
    if there is none or it cannot be read)."""
    if not path.is_file():
        return {}, {}
    import yaml

    try:
        info = (yaml.safe_load(path.read_text()) or {}).get("rosbag2_bagfile_information", {})
        out = {}
        for entry in info.get("topics_with_message_count") or []:
            meta = entry.get("topic_metadata", {})
            profiles = meta.get("offered_qos_profiles")
            if isinstance(profiles, str):
                out[meta.get("name")] = _parse_qos(profiles)
            elif profiles:
                from rosbags.rosbag2.metadata import parse_qos

                out[meta.get("name")] = parse_qos(profiles)
        return out, dict(info.get("custom_data") or {})
    except Exception:  # noqa: BLE001 - metadata that cannot be read gives no QoS
        return {}, {}
