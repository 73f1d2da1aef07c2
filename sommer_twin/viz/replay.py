"""Bag -> Rerun recording on the simulated-time timeline, with the twin's blueprint.

``replay(bag, save=...)`` reads the MCAP file in one linear pass (tolerates a crashed,
unterminated file), decodes each topic's JointStates column-wise and sends them with
``rr.send_columns``: one call per series, never one log call per message.
:class:`TwinLogger` is shared with the live ``rerun_bridge``.

A replay sends each plotted series at a rate the viewer draws at once: a series of more
than ``max_points`` samples (default :data:`MAX_POINTS`) becomes its min/max envelope,
the smallest and the largest sample of each of ``max_points / 2`` equal-count buckets at
their own times (:func:`envelope_indices`), so every peak of whirl, twist, current or
speed is still drawn at its true value; the viewer aggregates lines by min/max too
(never by averaging).  The whirl orbit, drawn only 0.5 s behind the time cursor, keeps
every sample.  The plots open on the bag's whole time range.
"""
from __future__ import annotations

import json
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analyses.zones import reference_speeds
from ..interface.cdr import JointColumns, decode_joint_states
from ..interface.status import CaptureKey, SupervisorKey
from ..interface.topics import (CAPTURE_STATUS, MOTOR_JOINTS, MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL, STATE_TOPICS,
                                SUPERVISOR_STATUS)
from ..physics.structure import whirl_magnitude
from ..recording.bag_writer import TWIN_METADATA
from ..recording.mcap_scan import McapScan
from ..recording.recovery import find_mcap
from .blueprint import ENTITIES, TIMELINE, labelled_axis, make_blueprint, scenario_from_custom_data

__all__ = ["BagData", "load_bag", "TwinLogger", "replay", "ReplayStats", "APPLICATION_ID", "MAX_POINTS",
           "envelope_indices"]

APPLICATION_ID = "sommer_twin"
JOINT_STATE = "sensor_msgs/msg/JointState"
_STATE_TOPICS = frozenset(t.qualified for t in STATE_TOPICS)
_LEVELS = {0: "INFO", 1: "WARN", 2: "ERROR", 3: "DEBUG"}
#: a key only the detector's and supervisor's statuses carry
_STATUS_KEYS = frozenset((CaptureKey.STATE, SupervisorKey.MODE))
_COLORS = [(230, 97, 0), (93, 58, 155), (0, 158, 115), (204, 121, 167), (86, 180, 233), (213, 94, 0)]
#: points per plotted series a replay sends at most (a plot is ~1000-2000 pixels wide)
MAX_POINTS = 4000
#: how the viewer aggregates a line when several points fall on one pixel: min/max, so
#: that a zoomed-out plot never averages a peak away
_AGGREGATION = "MinMax"
#: characters per line of an event in the log panel (its body column at the default layout)
EVENT_WIDTH = 60


def envelope_indices(values, max_points: int | None) -> np.ndarray:
    """Indices of the samples that draw ``values`` as a min/max envelope.

    The series is cut into at most ``(max_points - 2) // 2`` buckets of equal sample
    count; of each bucket the first smallest and the first largest sample are kept, and
    the series' first and last sample (so the time range stays whole).

    Parameters
    ----------
    values : array_like, shape (n,)
        The samples, in time order.
    max_points : int or None
        Upper bound of the kept samples (>= 4); None or a series of at most
        ``max_points`` samples keeps everything.

    Returns
    -------
    numpy.ndarray of int
        Sorted unique indices into ``values`` (at most ``max_points``).
    """
    v = np.asarray(values, dtype=np.float64)
    n = v.size
    if max_points is None or n <= max_points:
        return np.arange(n)
    if max_points < 4:
        raise ValueError(f"max_points must be >= 4 (a min and a max per bucket, first and last), got {max_points}")
    k = -(-n // ((max_points - 2) // 2))  # samples per bucket
    buckets = -(-n // k)
    grid = np.pad(v, (0, buckets * k - n), mode="edge").reshape(buckets, k)
    base = np.arange(buckets) * k
    keep = np.concatenate([[0, n - 1], base + np.argmin(grid, axis=1), base + np.argmax(grid, axis=1)])
    return np.unique(np.minimum(keep, n - 1))


@dataclass
class BagData:
    """Messages of a bag grouped by topic: ``topics[name] = (msgtype, log_times, payloads)``."""

    path: Path
    topics: dict = field(default_factory=dict)
    custom_data: dict = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(len(v[1]) for v in self.topics.values())


def load_bag(bag) -> BagData:
    """Read every message of a bag directory or ``.mcap`` file (one linear pass)."""
    mcap = find_mcap(bag)
    scan = McapScan.read(mcap)
    grouped = scan.collect_arrays()
    out = BagData(mcap)
    for cid, (times, payloads) in grouped.items():
        schema = scan.schema_of(cid)
        out.topics[scan.topic_of(cid)] = (schema.name if schema else "", times, payloads)
    out.custom_data = dict(scan.metadata.get(TWIN_METADATA, {}))
    meta = mcap.parent / "metadata.yaml"
    if not out.custom_data and meta.is_file():
        import yaml

        info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information", {})
        out.custom_data = dict(info.get("custom_data") or {})
    return out


def _seconds(ns) -> np.ndarray:
    return np.asarray(ns, dtype=np.int64) * 1e-9


class TwinLogger:
    """Sends the twin's streams to a RecordingStream as columns (replay and live bridge).

    Parameters
    ----------
    rec : rerun.RecordingStream
    scenario : Scenario, optional
        For the reference speed lines (labelled with what and how much, in rad/s).
    max_points : int, optional
        Send every plotted series of more samples as its min/max envelope of at most
        this many points (:func:`envelope_indices`); None sends every sample.

    Attributes
    ----------
    samples : dict
        Points sent per entity path.
    source_samples : dict
        Samples received per entity path (before any envelope).
    time_range : (float, float) or None
        First and last simulated time in s of the plotted series.
    value_ranges : dict
        Smallest and largest sample per entity path (finite samples only).
    orbit_extent : float
        Largest whirl amplitude sqrt(x²+y²) so far, in m.
    """

    def __init__(self, rec, scenario=None, max_points: int | None = None):
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.max_points = max_points
        self.references = reference_speeds(scenario)
        self.whirl_kind = None
        self.has_capture = False
        self._last_capture = self._last_mode = None  # across batches of the live bridge
        self.samples: dict[str, int] = {}
        self.source_samples: dict[str, int] = {}
        self.time_range = None
        self.value_ranges: dict[str, tuple[float, float]] = {}
        self.orbit_extent = 0.0
        self._styled = set()
        self._style(ENTITIES["voltage"], "voltage [V]", _COLORS[0])
        self._style(ENTITIES["current"], "current [A]", _COLORS[1])
        self._style(ENTITIES["torque"], "drive torque [N·m]", _COLORS[2])
        for label, _ in self.references:
            rr.log(self._ref_path(label), rr.SeriesLines(names=label, colors=(128, 128, 128), widths=1.0),
                   static=True, recording=rec)

    @staticmethod
    def _ref_path(label: str) -> str:
        safe = "".join(c if c.isalnum() else "_" for c in label).strip("_")
        return f"{ENTITIES['reference']}/{safe}"

    def _scalars(self, path: str, t: np.ndarray, values: np.ndarray):
        rr = self.rr
        self.source_samples[path] = self.source_samples.get(path, 0) + int(t.size)
        if t.size:
            lo, hi = float(t.min()), float(t.max())
            self.time_range = (lo, hi) if self.time_range is None else (min(lo, self.time_range[0]),
                                                                        max(hi, self.time_range[1]))
        finite = np.asarray(values, dtype=np.float64)
        finite = finite[np.isfinite(finite)]
        if finite.size:
            lo, hi = float(finite.min()), float(finite.max())
            old = self.value_ranges.get(path, (lo, hi))
            self.value_ranges[path] = (min(lo, old[0]), max(hi, old[1]))
        if self.max_points is not None and t.size > self.max_points:
            keep = envelope_indices(values, self.max_points)
            t, values = t[keep], np.asarray(values)[keep]
        rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                        columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64)),
                        recording=self.rec)
        self.samples[path] = self.samples.get(path, 0) + int(t.size)

    def _style(self, path: str, name: str, color):
        if path not in self._styled:
            self._styled.add(path)
            self.rr.log(path, self.rr.SeriesLines(names=name, colors=color, aggregation_policy=_AGGREGATION),
                        static=True, recording=self.rec)

    def joint_states(self, topic: str, cols: JointColumns):
        """Log one decoded JointState batch of ``/motor/state``, ``/rotor/state`` or ``/rotor/whirl``."""
        if not len(cols):
            return
        t = _seconds(cols.stamp_ns)
        if topic == MOTOR_STATE.qualified:
            names = cols.names
            if "armature" in names:
                j = names.index("armature")
                self._scalars(ENTITIES["current"], t, cols.velocity[:, j])
                self._scalars(ENTITIES["voltage"], t, cols.effort[:, j])
            if "shaft" in names:
                self._scalars(ENTITIES["torque"], t, cols.effort[:, names.index("shaft")])
        elif topic == ROTOR_STATE.qualified:
            for j, name in enumerate(cols.names):
                if name == MOTOR_JOINTS[0]:  # the armature coupling's armature joint: a current (A), no spin
                    continue
                path = f"{ENTITIES['speed']}/{name}"
                self._style(path, f"{name} speed [rad/s]", _COLORS[(3 + j) % len(_COLORS)])
                self._scalars(path, t, cols.velocity[:, j])
            self._reference_points(t)
        elif topic == ROTOR_WHIRL.qualified:
            names = cols.names
            if "x" in names and "y" in names:
                x, y = cols.position[:, names.index("x")], cols.position[:, names.index("y")]
                self.whirl_kind = "amplitude"
                self._style(ENTITIES["amplitude"], "whirl amplitude sqrt(x²+y²) [m]", _COLORS[4])
                amplitude = whirl_magnitude(np.column_stack([x, y]))
                self._scalars(ENTITIES["amplitude"], t, amplitude)
                if np.isfinite(amplitude).any():
                    self.orbit_extent = max(self.orbit_extent, float(np.nanmax(amplitude)))
                rr = self.rr
                rr.send_columns(ENTITIES["orbit"], indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                                columns=rr.Points2D.columns(positions=np.column_stack([x, y])),
                                recording=self.rec)
                self.samples[ENTITIES["orbit"]] = self.samples.get(ENTITIES["orbit"], 0) + int(t.size)
            elif "twist" in names:
                self.whirl_kind = "twist"
                self._style(ENTITIES["twist"], "twist [rad]", _COLORS[4])
                self._scalars(ENTITIES["twist"], t, cols.position[:, names.index("twist")])

    def orbit_frame(self):
        """A static grey circle of the largest whirl amplitude so far, labelled with it, in
        the orbit view: the trail behind the time cursor reads against it (at the end of a
        run whose whirl decayed, the trail is a dot in the middle of that circle)."""
        r = self.orbit_extent
        if not r > 0:
            return
        rr = self.rr
        a = np.linspace(0.0, 2.0 * np.pi, 181)
        rr.log(ENTITIES["orbit_largest"],
               rr.LineStrips2D([np.column_stack([r * np.cos(a), r * np.sin(a)])], colors=(150, 150, 150),
                               labels=[f"largest whirl {r:.3g} m"], show_labels=True),
               static=True, recording=self.rec)

    def drive_axes(self) -> dict:
        """Value axis ranges of the voltage and current plots that the viewer labels."""
        out = {}
        for key in ("voltage", "current"):
            rng = self.value_ranges.get(ENTITIES[key])
            out[key] = labelled_axis(*rng) if rng else None
        return out

    def _reference_points(self, t: np.ndarray):
        """Reference speeds as lines: a point at the batch's first and last time."""
        if not self.references or not t.size:
            return
        ends = np.array([t[0], t[-1]]) if t.size > 1 else t[:1]
        for label, speed in self.references:
            self._scalars(self._ref_path(label), ends, np.full(ends.size, speed))

    def capture_statuses(self, records):
        """The detector's statuses: its state as a number on the timeline, and a text line
        at every change of state (with kind, zone and the evidence that decided it)."""
        from ..supervision.detector import STATES

        if not records:
            return
        t = _seconds([r[0] for r in records])
        codes = np.array([STATES.index(r[3].get(CaptureKey.STATE, "none")) if r[3].get(CaptureKey.STATE) in STATES else 0
                          for r in records], dtype=np.float64)
        self._style(ENTITIES["capture_state"],
                    "capture state [" + ", ".join(f"{i} {name}" for i, name in enumerate(STATES)) + "]", _COLORS[5])
        self._scalars(ENTITIES["capture_state"], t, codes)
        self.has_capture = True
        prev = [self._last_capture] + list(codes[:-1])
        changes = [i for i in range(len(records)) if codes[i] != prev[i]]
        self._last_capture = codes[-1]
        texts = []
        for i in changes:
            _, level, message, values = records[i]
            reason = values.get(CaptureKey.REASON, "")
            texts.append(message + (f" ({reason})" if reason else ""))
        self.text(ENTITIES["capture_events"], [records[i][0] for i in changes], texts,
                  [_LEVELS.get(records[i][1], "INFO") for i in changes])

    def supervisor_statuses(self, records):
        """The supervisor's mode changes as text, its goal speed as a line on the speed plot."""
        if not records:
            return
        goals = [(r[0], float(r[3][SupervisorKey.GOAL])) for r in records if r[3].get(SupervisorKey.GOAL)]
        if goals:
            self._style(ENTITIES["goal"], "supervisor goal speed [rad/s]", (0, 0, 0))
            self._scalars(ENTITIES["goal"], _seconds([g[0] for g in goals]), np.array([g[1] for g in goals]))
        # an event is a change of mode, target or outcome, as the supervisor node logs them
        # (a new target while holding changes neither mode nor plan wording at once)
        keys = [tuple(r[3].get(k) for k in (SupervisorKey.MODE, SupervisorKey.TARGET, SupervisorKey.OUTCOME))
                for r in records]
        prev = [self._last_mode] + keys[:-1]
        changes = [i for i in range(len(records)) if keys[i] != prev[i]]
        self._last_mode = keys[-1]
        texts = [_supervisor_text(records[i][3], prev[i]) for i in changes]
        self.text(ENTITIES["supervisor_events"], [records[i][0] for i in changes], texts,
                  [_LEVELS.get(records[i][1], "INFO") for i in changes])

    def text(self, entity: str, t_ns, texts, levels):
        """Text log lines at simulated times ``t_ns``.  An event longer than
        :data:`EVENT_WIDTH` characters goes on as indented rows of the same instant and
        level, broken at word boundaries: the log panel cuts a long row at its edge, and
        shows only the first line of a multi-line one."""
        if not len(texts):
            return
        rows_t, rows, row_levels = [], [], []
        for t, text, level in zip(t_ns, texts, levels):
            lines = textwrap.wrap(text, EVENT_WIDTH, subsequent_indent="    ", break_long_words=False,
                                  break_on_hyphens=False) or [text]
            rows_t += [t] * len(lines)
            rows += lines
            row_levels += [level] * len(lines)
        t_ns, texts, levels = rows_t, rows, row_levels
        rr = self.rr
        rr.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=_seconds(t_ns))],
                        columns=rr.TextLog.columns(text=list(texts), level=list(levels)), recording=self.rec)
        self.samples[entity] = self.samples.get(entity, 0) + len(texts)


def _supervisor_text(values: dict, before=None) -> str:
    """``supervisor <mode>, target <v> rad/s <outcome>: <plan> (<reason>)``, leaving out what
    is empty; a target or outcome that changed from ``before`` (mode, target, outcome) says so."""
    plan, reason = values.get(SupervisorKey.PLAN, ""), values.get(SupervisorKey.REASON, "")
    target, outcome = values.get(SupervisorKey.TARGET, ""), values.get(SupervisorKey.OUTCOME, "")
    head = f"supervisor {values.get(SupervisorKey.MODE, '?')}"
    if target not in ("", "nan"):
        new = before is not None and before[1] not in (None, target)
        head += f", {'new ' if new else ''}target {target} rad/s"
        if outcome:
            head += f" {outcome}"
    return head + (f": {plan}" if plan else "") + (f" ({reason})" if reason else "")


def diagnostics_text(payloads, skip=()):
    """(text, level, index) per DiagnosticStatus of raw DiagnosticArray payloads, but for
    the statuses of the nodes named in ``skip`` that repeat their own status topic (drawn
    from it; their other lines -- a supervisor standing by -- are kept)."""
    from ..recording.topics import typestore

    ts = typestore()
    texts, levels, index = [], [], []
    for i, p in enumerate(payloads):
        msg = ts.deserialize_cdr(p, "diagnostic_msgs/msg/DiagnosticArray")
        for st in msg.status:
            if st.name in skip and any(v.key in _STATUS_KEYS for v in st.values):
                continue
            level = int(st.level[0] if isinstance(st.level, (bytes, bytearray)) else st.level)
            kv = " ".join(f"{v.key}={v.value}" for v in st.values)
            texts.append(f"[{st.name}] {st.message}" + (f" ({kv})" if kv else ""))
            levels.append(_LEVELS.get(level, "INFO"))
            index.append(i)
    return texts, levels, index


def status_records(payloads):
    """(stamp ns, level, message, values) of raw DiagnosticArray payloads (first status each)."""
    from ..recording.topics import typestore

    ts = typestore()
    out = []
    for p in payloads:
        msg = ts.deserialize_cdr(p, "diagnostic_msgs/msg/DiagnosticArray")
        if not msg.status:
            continue
        st = msg.status[0]
        level = int(st.level[0] if isinstance(st.level, (bytes, bytearray)) else st.level)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        out.append((stamp, level, st.message, {kv.key: kv.value for kv in st.values}))
    return out


#: the node names that publish each status topic (as now, and as in bags recorded before
#: the executables took the ``_node`` convention)
STATUS_NODE_NAMES = {CAPTURE_STATUS.qualified: ("capture_detector_node", "capture_detector"),
                     SUPERVISOR_STATUS.qualified: ("supervisor_node", "supervisor")}


def _own_status_nodes(topics) -> tuple:
    """Nodes whose /diagnostics entries repeat a status topic that is drawn anyway."""
    return tuple(name for topic, names in STATUS_NODE_NAMES.items() if topic in topics for name in names)


def log_bag_data(logger: TwinLogger, data: BagData) -> int:
    """Send every recognised topic of ``data``; returns the number of messages consumed."""
    n = 0
    for topic, (msgtype, times, payloads) in data.topics.items():
        n += len(payloads)
        if msgtype != JOINT_STATE and isinstance(payloads, np.ndarray):
            payloads = [r.tobytes() for r in payloads]
        if msgtype == JOINT_STATE and topic in _STATE_TOPICS:
            logger.joint_states(topic, decode_joint_states(payloads))
        elif topic == CAPTURE_STATUS.qualified:
            logger.capture_statuses(status_records(payloads))
        elif topic == SUPERVISOR_STATUS.qualified:
            logger.supervisor_statuses(status_records(payloads))
        elif msgtype == "diagnostic_msgs/msg/DiagnosticArray":
            texts, levels, index = diagnostics_text(payloads, skip=_own_status_nodes(data.topics))
            logger.text(ENTITIES["diagnostics"], np.asarray(times)[index] if index else [], texts, levels)
    return n


def make_sinks(save=None, spawn: bool = False, serve_web: bool = False, connect: str | None = None):
    """Rerun sinks for the options: ``.rrd`` file, spawned viewer, web viewer, gRPC URL.

    With none of them the data is only buffered (headless dry run)."""
    import rerun as rr

    sinks = []
    if save:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(save)))
    if connect:
        sinks.append(rr.GrpcSink(connect))
    if spawn:
        rr.spawn(connect=False)
        sinks.append(rr.GrpcSink())
    if serve_web:
        sinks.append(rr.GrpcServerSink())
        rr.serve_web_viewer(connect_to="rerun+http://127.0.0.1:9876/proxy")
    if not sinks:
        sinks.append(rr.MemorySink() if hasattr(rr, "MemorySink") else rr.FileSink("/dev/null"))
    return sinks


@dataclass(frozen=True)
class ReplayStats:
    """What a replay sent: messages read, wall seconds, points per entity path, the
    scenario and the plots' time range (s of simulated time)."""

    messages: int
    seconds: float
    samples: dict
    scenario: str | None
    time_range: tuple | None = None

    @property
    def rate(self) -> float:
        return self.messages / self.seconds if self.seconds > 0 else float("inf")


def replay(bag, save=None, spawn: bool = False, serve_web: bool = False, connect: str | None = None,
           scenario: str | None = None, overrides=(), max_points: int | None = MAX_POINTS) -> ReplayStats:
    """Convert ``bag`` into a Rerun recording; write ``save`` (.rrd), spawn a viewer,
    serve it to a web viewer, and/or stream it to a gRPC ``connect`` URL.

    The plots open on the bag's whole time range; each plotted series is sent as its
    min/max envelope of at most ``max_points`` points (None: every sample)."""
    import rerun as rr

    t0 = time.perf_counter()
    data = load_bag(bag)
    sc = scenario_from_custom_data(data.custom_data, scenario, overrides)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"replay:{Path(data.path).resolve()}")
    rec.set_sinks(*make_sinks(save, spawn, serve_web, connect))
    logger = TwinLogger(rec, sc, max_points=max_points)
    rr.log("bag", rr.TextDocument(json.dumps({"bag": str(data.path), **data.custom_data}, indent=2)),
           static=True, recording=rec)
    n = log_bag_data(logger, data)
    logger.orbit_frame()
    rec.send_blueprint(make_blueprint(logger.whirl_kind or "amplitude", "rotor/orbit" in logger.samples,
                                      logger.has_capture, time_range=logger.time_range,
                                      orbit_extent=logger.orbit_extent or None, y_ranges=logger.drive_axes()))
    rec.flush()
    seconds = time.perf_counter() - t0
    if not serve_web:
        rec.disconnect()
    return ReplayStats(n, seconds, dict(logger.samples), sc.name if sc else None, logger.time_range)
