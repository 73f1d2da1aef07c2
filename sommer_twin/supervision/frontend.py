"""One sensor front-end for the twin and the machine: JointState streams -> the detector's blocks.

The capture detector (:class:`~.detector.CaptureDetector`) takes one
:class:`~.detector.SampleBlock` per control period P, its samples on a uniform grid of
step h (the step its vibration-free reference is stepped with).  The twin's lockstep
gives it that grid directly (``rotor/samples``); a rig does not: its three streams --
named as ``sommer-twin fit`` names them, whatever the rig calls them --

==============  =========================  =====================================
stream (twin)   joint                      field the detector takes
==============  =========================  =====================================
``motor/state`` ``armature``               effort: terminal voltage V (N·m for a
                                           torque drive); velocity: current A
``rotor/state`` each spin joint            velocity: spin speed rad/s
``rotor/whirl`` each whirl coordinate      position: m or rad
==============  =========================  =====================================

(the twin's own bags in the armature coupling carry the twin's current on ``rotor/state``,
its ``armature`` joint's velocity, ``motor/state``'s being the motor's prediction: with
:attr:`StreamNames.current` ``rotor/state`` it is read from there, as the live detector
reads it from ``rotor/samples``)

arrive as ``sensor_msgs/JointState`` messages at the rig's own rate (100 Hz to 10 kHz),
with jittered stamps, dropped, repeated and late messages and gaps.
:class:`SensorFrontEnd` takes them message by message (:meth:`SensorFrontEnd.add`,
:meth:`SensorFrontEnd.add_cdr`) or a topic at a time (:meth:`SensorFrontEnd.add_columns`,
the offline path) and hands out blocks the detector takes unchanged
(:class:`FrontEndBlock`, a :class:`~.detector.SampleBlock`).  :class:`MeasuredDetection`
is the front-end with its detector.

The grid

* **Time.**  Samples are placed at their ``header.stamp``.  t = 0 is the earliest first
  stamp of the three streams (``origin_ns``, fixed once every stream has delivered);
  block times are s from it, so a rig's
  wall-clock stamps (1.7e9 s) never reach the detector's float arithmetic and a twin's
  run (stamped from 0) keeps its own times.  Each block also carries the absolute stamp
  of its last instant (``stamp_ns``), the stamp a node publishes its status with.
* **Step.**  h = P / n with n = round(P x rate), rate = ``sample_rate_hz`` or, when that
  is 0, the fastest stream's own rate (1 / its mean stamp interval over its first 200
  samples, dropped messages' intervals left out); :attr:`SensorFrontEnd.sample_step` is
  the h to build the detector with.
  Every stream is interpolated linearly onto the grid t_k = k h; a sample exactly on the
  grid is taken as it is (the twin's 1 kHz streams give the lockstep's own blocks).
* **Blocks.**  As the detector expects: the first block is one control instant alone (the
  first at which every stream has data), then (k_c - n, k_c] for each control instant
  k_c (a multiple of n).

When a block is emitted, and what a gap means

* A block is emitted once every stream has a sample at least ``reorder_window`` s past the
  block's end: a message that arrives behind a newer one of its topic by no more than that
  is put in its place; one further behind (or behind a block already emitted) is dropped
  with a warning naming the topic.  A message with the stamp of one already held is a
  repeat and is dropped (counted in :attr:`SensorFrontEnd.stats`).
* A stream with no sample for longer than ``max_gap`` s (a logging gap, a dead sensor) breaks
  the blocks: they stop at the last control instant before the gap, a warning names the
  topic and the span, and they start again -- one control instant alone, ``restart`` set:
  the detector must start afresh, its reference having lost the run -- at the first
  control instant after the gap.  Nothing is invented across a long gap.
* Shorter gaps (a dropped message) are bridged by the linear interpolation; each block
  counts its bridged instants (``bridged``, ``longest_gap``), and a warning sums them up
  per topic at most once every ``report_interval`` s of stamps.  (A bridged whirl is a
  chord of its orbit: the precession angle stays right while a gap is shorter than half
  a whirl period, 17 ms at 180 rad/s; speed, current and voltage are what the capture
  decision rests on.)
* A stream that falls more than ``latency`` s behind the others (in stamps) is in a gap
  from its last sample: the blocks do not wait for it any longer.  At the end of a
  recording :meth:`SensorFrontEnd.flush` emits what the data allow.

Bad input -- a message without a joint the detector needs, a field of the wrong length
(the wrong layout), a NaN or infinite value in a field it takes, a stamp going back
beyond the reorder window, an unstamped publisher (stamp 0 again) -- is dropped with a
warning naming the topic (:meth:`SensorFrontEnd.take_warnings`; repeats of one kind at
most once every ``report_interval`` s, with their count).  Nothing non-finite reaches the detector.

Times s (stamps ns), rates Hz, voltage V (N·m for a torque drive), current A, speeds
rad/s, whirl m or rad.  ROS-free: nodes decode and feed, :mod:`sommer_twin.cli.detect`
feeds a bag.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..interface.cdr import joint_state_layout, unpack_joint_state
from ..interface.topics import MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL, qualified
from ..physics.parameter_set import ParameterError
from .detector import CaptureDetector, SampleBlock

__all__ = ["STREAMS", "FrontEndSettings", "StreamNames", "FrontEndBlock", "GapBreak", "SensorFrontEnd",
           "MeasuredDetection"]

#: the three streams, by their twin names (as ``sommer-twin fit`` names them)
STREAMS = (MOTOR_STATE.name, ROTOR_STATE.name, ROTOR_WHIRL.name)
#: JointState fields, in the order of the message
_FIELDS = ("position", "velocity", "effort")
#: samples a stream needs before its rate is estimated (``sample_rate_hz`` 0)
PROBE_SAMPLES = 9
#: an interval longer than this many of the stream's own periods is a bridged gap
_BRIDGE = 1.5


@dataclass(frozen=True)
class FrontEndSettings:
    """How measured streams become the detector's blocks (SI units).

    Attributes
    ----------
    control_period : float
        P in s: one block per control period.
    sample_rate_hz : float
        Rate of the block grid in Hz, 1/h (rounded so that P/h is whole); 0: the
        fastest stream's own rate.
    reorder_window : float
        s a message may arrive behind a newer one of its topic and still be taken;
        the blocks wait this long past their end.
    latency : float
        s a stream may lag behind the others (in stamps) before it is taken to be in a
        gap; at least ``max_gap + reorder_window``.
    max_gap : float
        s: a stream silent for longer breaks the blocks (the detector restarts after it);
        shorter gaps are bridged by linear interpolation.
    report_interval : float
        s of stamps between two warnings of one kind about one topic.
    """

    control_period: float = 0.02
    sample_rate_hz: float = 0.0
    reorder_window: float = 0.01
    latency: float = 0.25
    max_gap: float = 0.05
    report_interval: float = 10.0

    def __post_init__(self):
        for name in ("control_period", "max_gap", "latency", "report_interval"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"front-end {name} must be > 0 s, got {v!r}")
        if not (math.isfinite(self.reorder_window) and self.reorder_window >= 0):
            raise ParameterError(f"front-end reorder_window must be >= 0 s, got {self.reorder_window!r}")
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz >= 0):
            raise ParameterError(f"front-end sample_rate_hz must be >= 0 Hz (0: the streams' own rate), "
                                 f"got {self.sample_rate_hz!r}")
        if self.latency < self.max_gap + self.reorder_window - 1e-12:
            raise ParameterError(f"front-end latency ({self.latency:g} s) must be at least max_gap + "
                                 f"reorder_window ({self.max_gap + self.reorder_window:g} s): a gap it may "
                                 "bridge must not stop the blocks")
        if round(self.control_period * 1e9) < 1000:
            raise ParameterError(f"front-end control_period must be >= 1 us, got {self.control_period!r}")


@dataclass(frozen=True)
class StreamNames:
    """Where each twin stream and joint is on the rig (or in the bag).

    Attributes
    ----------
    topics : dict
        Twin stream (``motor/state``, ...) -> the rig's topic; a stream not named keeps
        the twin's topic (``/motor/state``).
    joints : dict
        Twin joint (``armature``, ``spin``, ``x``, ...) -> the rig's joint name.

    current : str
        The stream whose ``armature`` joint's velocity is the armature current (A):
        ``motor/state`` (a rig's drive, the default), or ``rotor/state`` (the twin's own
        recording in the armature coupling, whose rotor integrates the circuit).

    The two dicts are what :func:`sommer_twin.calibration.recorded.parse_remaps` makes of
    ``TWIN:=RIG`` items (``fit --remap``'s syntax).
    """

    topics: dict = field(default_factory=dict)
    joints: dict = field(default_factory=dict)
    current: str = MOTOR_STATE.name

    def __post_init__(self):
        unknown = sorted(set(self.topics) - set(STREAMS))
        if unknown:
            raise ParameterError(f"not a stream of the front-end: {', '.join(unknown)} "
                                 f"(its streams: {', '.join(STREAMS)})")
        if self.current not in (MOTOR_STATE.name, ROTOR_STATE.name):
            raise ParameterError(f"the armature current is read from {MOTOR_STATE.name} or {ROTOR_STATE.name}, "
                                 f"not {self.current!r}")

    def topic(self, stream: str) -> str:
        """The rig's (fully qualified) topic of ``stream``."""
        return qualified(self.topics.get(stream, stream))

    def joint(self, twin_joint: str) -> str:
        return self.joints.get(twin_joint, twin_joint)


@dataclass
class FrontEndBlock(SampleBlock):
    """A control period's samples on the grid (a :class:`~.detector.SampleBlock`: time s
    from the front-end's origin, command V or N·m, current A, joint speeds rad/s, whirl m
    or rad), with where it lies and what was bridged."""

    index: int = 0          #: grid index k of the last instant (t = k h)
    stamp_ns: int = 0       #: absolute stamp of the last instant, ns (a node's status stamp)
    restart: bool = False   #: the first block of a run of blocks (the start, or after a long gap)
    bridged: int = 0        #: instants interpolated across a short gap of some stream
    longest_gap: float = 0.0  #: s, the longest interval bridged in this block


@dataclass(frozen=True)
class GapBreak:
    """A long gap: the blocks stopped at ``last`` and (once known) started again at ``resumed``."""

    last: float             #: s, the last instant emitted before it (nan: none yet)
    streams: tuple          #: the streams with no sample at the first instant missed
    span: tuple             #: (from, to) s of the silence (to nan while it lasts)
    resumed: float = math.nan  #: s, the first instant emitted after it


class _Stream:
    """One stream's buffer: accepted samples (stamps ns, one row of values per sample)."""

    def __init__(self, name: str, topic: str, channels):
        self.name, self.topic = name, topic
        #: (rig joint, field index) of each value the detector takes, in column order
        self.channels = tuple(channels)
        self.width = len(self.channels)
        self.fields = tuple(sorted({f for _, f in self.channels}))
        self.layouts: dict = {}
        self.label = f"{name} ({topic})" if topic.lstrip("/") != name else topic
        self.t = np.zeros(0, dtype=np.int64)          # kept, sorted, unique
        self.v = np.zeros((0, self.width))
        self.chunks: list = []                         # (stamps, values) arrays not merged yet
        self.stamps: list = []                         # single messages not merged yet
        self.rows: list = []
        self.newest: int | None = None                 # ns, the newest stamp accepted
        self.first: int | None = None                  # ns, the earliest stamp accepted
        self.unsorted = False
        self.period_ns = 0.0                           # its own sample interval (once the grid is fixed)
        self.stalled = False
        self.bridged_gaps = 0                          # since the last report
        self.bridged_longest = 0.0
        self.stats = {"received": 0, "accepted": 0, "repeated": 0, "late": 0, "bad": 0, "bridged_gaps": 0}

    def resolve(self, names: tuple):
        """Column map of a names layout: ((field, index), ...), or the reason it has none."""
        where = {n: j for j, n in enumerate(names)}
        cols = []
        for joint, f in self.channels:
            j = where.get(joint)
            if j is None:
                return (f"no joint '{joint}' (its joints: {', '.join(names) or 'none'}; "
                        "map yours with --remap TWIN_JOINT:=RIG_JOINT)")
            cols.append((f, j))
        cols = tuple(cols)
        self.layouts[names] = cols
        return cols

    def merge(self) -> None:
        """Put the samples added since the last merge into ``t``/``v`` (sorted, repeats dropped)."""
        if not self.chunks and not self.stamps:
            return
        ts, vs = [self.t], [self.v]
        for t, v in self.chunks:
            ts.append(t)
            vs.append(v)
        if self.stamps:
            ts.append(np.array(self.stamps, dtype=np.int64))
            vs.append(np.array(self.rows, dtype=np.float64).reshape(-1, self.width))
        self.chunks, self.stamps, self.rows = [], [], []
        t, v = np.concatenate(ts), np.concatenate(vs)
        if self.unsorted:
            order = np.argsort(t, kind="stable")
            t, v = t[order], v[order]
            keep = np.concatenate(([True], np.diff(t) > 0))
            if not keep.all():
                self.stats["repeated"] += int((~keep).sum())
                self.stats["accepted"] -= int((~keep).sum())
                t, v = t[keep], v[keep]
            self.unsorted = False
        self.t, self.v = t, v

    def keep_from(self, ns: int) -> None:
        """Drop the samples not needed for instants at or after ``ns`` (the one before it stays)."""
        i = int(np.searchsorted(self.t, ns, side="left")) - 1
        if i > 0:
            self.t, self.v = self.t[i:], self.v[i:]


class _Reporter:
    """Warnings, each kind per topic at most once every ``interval`` ns of stamps (with the count held back)."""

    def __init__(self, interval_ns: int):
        self.interval = int(interval_ns)
        self.last: dict = {}
        self.held: dict = {}
        self.lines: list = []

    def warn(self, key, text: str, at_ns: int, count: int = 1) -> None:
        last = self.last.get(key)
        if last is not None and at_ns - last < self.interval:
            self.held[key] = self.held.get(key, 0) + count
            return
        held = self.held.pop(key, 0)
        self.lines.append(text + (f" ({held} more since the last report)" if held else ""))
        self.last[key] = at_ns


class SensorFrontEnd:
    """Resample three JointState streams onto the detector's grid (see the module docstring).

    Parameters
    ----------
    spin_joints : sequence of str
        The model's spin joints (``rotor/state``), drive shaft first: the blocks'
        ``joint_speed`` columns.
    whirl_names : sequence of str
        The model's whirl coordinates (``rotor/whirl``): the blocks' ``whirl`` columns.
    torque_drive : bool
        An ideal torque source: ``motor/state``'s armature effort is the torque (N·m) and
        no current is measured (the blocks' current is 0).
    names : StreamNames, optional
        The rig's topics and joints (default: the twin's).
    settings : FrontEndSettings, optional

    Feed it with :meth:`add` (one decoded message), :meth:`add_cdr` (one raw CDR
    message) or :meth:`add_columns` (many messages of one topic); take the blocks with
    :meth:`blocks` after each (it returns at once while none is due) and
    :meth:`flush` at the end of a recording; read :meth:`take_warnings`.
    """

    def __init__(self, spin_joints, whirl_names, torque_drive: bool = False, names: StreamNames | None = None,
                 settings: FrontEndSettings | None = None):
        self.settings = s = settings or FrontEndSettings()
        self.names = names or StreamNames()
        self.spin_joints, self.whirl_names = tuple(spin_joints), tuple(whirl_names)
        self.torque_drive = bool(torque_drive)
        j = self.names.joint
        #: the current is the rotor stream's last column (the twin's armature coupling), else the motor's second
        self._rotor_current = not torque_drive and self.names.current == ROTOR_STATE.name
        motor = [(j("armature"), 2)] + ([] if torque_drive or self._rotor_current else [(j("armature"), 1)])
        rotor = [(j(n), 1) for n in self.spin_joints] + ([(j("armature"), 1)] if self._rotor_current else [])
        self._streams = {
            MOTOR_STATE.name: _Stream(MOTOR_STATE.name, self.names.topic(MOTOR_STATE.name), motor),
            ROTOR_STATE.name: _Stream(ROTOR_STATE.name, self.names.topic(ROTOR_STATE.name), rotor),
            ROTOR_WHIRL.name: _Stream(ROTOR_WHIRL.name, self.names.topic(ROTOR_WHIRL.name),
                                      [(j(n), 0) for n in self.whirl_names]),
        }
        self._list = list(self._streams.values())
        self._period_ns = int(round(s.control_period * 1e9))
        self._reorder_ns = int(round(s.reorder_window * 1e9))
        self._latency_ns = int(round(s.latency * 1e9))
        self._max_gap_ns = float(round(s.max_gap * 1e9))
        self._reporter = _Reporter(int(round(s.report_interval * 1e9)))
        self._names_of: dict = {}   # raw JointState header bytes -> names
        #: ns, the absolute stamp of t = 0 (None until the grid is fixed)
        self.origin_ns: int | None = None
        #: samples per block n and the grid step h in s (None until the grid is fixed)
        self.per_block: int | None = None
        self.sample_step: float | None = None
        self._step_ns: int | None = None  # h in whole ns, when it is one
        self._next_k = 0                  # the next grid instant to emit
        self._started = False             # inside a run of blocks
        self._due_ns = None               # absolute stamp every stream must pass for the next block
        self._clock_ns = None             # the newest stamp of any stream (the reports' clock)
        self._done_ns = None              # absolute stamp of the last instant emitted or skipped
        self._last_k = None               # the last grid instant emitted
        #: the long gaps met so far
        self.breaks: list[GapBreak] = []
        self.blocks_emitted = 0

    @classmethod
    def for_scenario(cls, scenario, names: StreamNames | None = None,
                     settings: FrontEndSettings | None = None) -> "SensorFrontEnd":
        """The front-end of a scenario's model (its spin joints, whirl coordinates and drive)."""
        m = scenario.model
        return cls(m.spin_joints, m.whirl_names, scenario.drive is None, names, settings)

    # -- what it is told -----------------------------------------------------------------------
    @property
    def streams(self) -> tuple:
        return STREAMS

    def topic(self, stream: str) -> str:
        """The topic ``stream`` is read from."""
        return self._stream(stream).topic

    def stream_of(self, topic: str) -> str | None:
        """The stream read from ``topic``, or None."""
        q = qualified(topic)
        return next((s.name for s in self._list if s.topic == q), None)

    @property
    def stats(self) -> dict:
        """Per stream: messages received, accepted, repeated, late and bad; gaps bridged."""
        return {s.name: dict(s.stats) for s in self._list}

    def take_warnings(self) -> list[str]:
        """The warnings since the last call, oldest first (each names its topic)."""
        out, self._reporter.lines = self._reporter.lines, []
        return out

    def _stream(self, stream: str) -> _Stream:
        s = self._streams.get(stream)
        if s is None:
            raise ValueError(f"not a stream of the front-end: {stream!r} (its streams: {', '.join(STREAMS)})")
        return s

    def _time(self, ns: int) -> str:
        """A stamp as the warnings give it: s from the origin once there is one."""
        if self.origin_ns is None:
            return f"stamp {ns * 1e-9:.3f} s"
        return f"t = {(ns - self.origin_ns) * 1e-9:.3f} s"

    def _bad(self, s: _Stream, kind: str, text: str, stamp_ns: int, count: int = 1) -> None:
        s.stats["bad" if kind != "late" else "late"] += count
        at = stamp_ns if self._clock_ns is None else max(self._clock_ns, stamp_ns)
        self._reporter.warn((s.name, kind), f"{s.label}: {text}", at, count)

    # -- input ----------------------------------------------------------------------------------
    def add(self, stream: str, stamp_ns: int, names, position, velocity, effort=()) -> bool:
        """One JointState message of ``stream``: its ``header.stamp`` in ns, its joint names
        and its position, velocity and effort arrays (any sequences of floats).  Returns
        whether it was taken (else it was a repeat, late or bad: see :meth:`take_warnings`)."""
        s = self._streams.get(stream) or self._stream(stream)
        s.stats["received"] += 1
        key = names if type(names) is tuple else tuple(names)
        cols = s.layouts.get(key)
        if cols is None:
            cols = s.resolve(key)
        if type(cols) is str:
            self._bad(s, "joint", cols, stamp_ns)
            return False
        arrays = (position, velocity, effort)
        n = len(key)
        for f in s.fields:
            if len(arrays[f]) != n:
                self._bad(s, "layout", f"{_FIELDS[f]} has {len(arrays[f])} values for {n} joints "
                                       "(not the JointState layout the detector reads)", stamp_ns)
                return False
        vals = [arrays[f][j] for f, j in cols]
        for x in vals:
            if not math.isfinite(x):
                self._bad(s, "nan", f"non-finite {', '.join(self._describe(s, cols, vals))} at "
                                    f"{self._time(stamp_ns)}: message dropped", stamp_ns)
                return False
        newest, done = s.newest, self._done_ns
        if newest is not None and stamp_ns <= newest:
            if stamp_ns == newest:
                s.stats["repeated"] += 1
                if stamp_ns == 0:
                    self._bad(s, "stamp", "unstamped messages (header.stamp 0 again): dropped", 0)
                return False
            if stamp_ns < newest - self._reorder_ns:
                self._bad(s, "late", f"stamp {self._time(stamp_ns)} goes back {(newest - stamp_ns) * 1e-9:.4f} s "
                                     f"behind the topic's newest, beyond the reorder window "
                                     f"({self.settings.reorder_window:g} s): message dropped", stamp_ns)
                return False
            s.unsorted = True
        if done is not None and stamp_ns <= done:
            self._bad(s, "late", f"stamp {self._time(stamp_ns)} arrived after its block was emitted (the topic "
                                 f"was more than the latency, {self.settings.latency:g} s, behind): dropped", stamp_ns)
            return False
        if newest is None or stamp_ns > newest:
            s.newest = stamp_ns
            if self._clock_ns is None or stamp_ns > self._clock_ns:
                self._clock_ns = stamp_ns
        if s.first is None or stamp_ns < s.first:
            s.first = stamp_ns
        s.stamps.append(stamp_ns)
        s.rows.append(vals)
        s.stats["accepted"] += 1
        return True

    @staticmethod
    def _describe(s: _Stream, cols, vals) -> list:
        return [f"{_FIELDS[f]}[{s.channels[c][0]}] = {x!r}" for c, ((f, _), x) in enumerate(zip(cols, vals))
                if not math.isfinite(x)]

    def add_cdr(self, stream: str, payload) -> bool:
        """One raw (CDR) JointState message of ``stream``, as a raw subscription or a bag
        holds it; a payload that is not a little-endian JointState is dropped with a warning."""
        try:
            f, v = unpack_joint_state(payload)
            names = self._names_of.get(f.header)
            if names is None:
                names = self._names_of[f.header] = joint_state_layout(payload).names
        except Exception as exc:  # noqa: BLE001 - any malformed payload is one warning
            s = self._stream(stream)
            s.stats["received"] += 1
            self._bad(s, "cdr", f"not a readable JointState ({exc}): dropped", self._clock_ns or 0)
            return False
        (p, w, e), (np_, nv, ne) = f.starts, f.counts
        return self.add(stream, v[0] * 1_000_000_000 + v[1], names, v[p:p + np_], v[w:w + nv], v[e:e + ne])

    def add_columns(self, stream: str, stamps_ns, names, position, velocity, effort=None) -> int:
        """Many messages of ``stream`` in the order they arrived (the offline path: a bag's
        topic decoded by :func:`~sommer_twin.interface.cdr.decode_joint_states`):
        stamps (N,) ns, joint names, (N, n_names) position, velocity and effort arrays
        (NaN where a message left a value out).  The same checks as :meth:`add`, vectorised;
        returns the count taken."""
        s = self._stream(stream)
        t = np.asarray(stamps_ns, dtype=np.int64).ravel()
        count = int(t.size)
        s.stats["received"] += count
        if not count:
            return 0
        key = tuple(names)
        cols = s.layouts.get(key) or s.resolve(key)
        if type(cols) is str:
            self._bad(s, "joint", cols, int(t[-1]), count)
            return 0
        arrays = [None if a is None else np.asarray(a, dtype=np.float64) for a in (position, velocity, effort)]
        for f in s.fields:
            a = arrays[f]
            if a is None or a.ndim != 2 or a.shape != (count, len(key)):
                shape = "none" if a is None else "x".join(map(str, a.shape))
                self._bad(s, "layout", f"{_FIELDS[f]} is {shape}, not {count}x{len(key)} (not the JointState "
                                       "layout the detector reads)", int(t[-1]), count)
                return 0
        v = np.column_stack([arrays[f][:, j] for f, j in cols])
        ok = np.isfinite(v).all(axis=1)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            self._bad(s, "nan", f"{bad.size} messages with a non-finite or missing value (first at "
                                f"{self._time(int(t[bad[0]]))}): dropped", int(t[bad[0]]), bad.size)
        # arrival order: each stamp against the newest before it (the live rule, vectorised)
        floor = -(2 ** 62)
        before = np.maximum.accumulate(np.concatenate(([s.newest if s.newest is not None else floor],
                                                        np.where(ok, t, floor))))[:-1]
        repeat = ok & (t == before)
        if np.any(repeat & (t == 0)):
            self._bad(s, "stamp", f"{int(np.sum(repeat & (t == 0)))} unstamped messages (header.stamp 0 again): "
                                  "dropped", 0, int(np.sum(repeat & (t == 0))))
        late = ok & (t < before - self._reorder_ns)
        if self._done_ns is not None:
            late |= ok & (t <= self._done_ns)
        if late.any():
            first = int(np.flatnonzero(late)[0])
            self._bad(s, "late", f"{int(late.sum())} messages whose stamp goes back beyond the reorder window "
                                 f"({self.settings.reorder_window:g} s; first at {self._time(int(t[first]))}): "
                                 "dropped", int(t[first]), int(late.sum()))
        s.stats["repeated"] += int(repeat.sum())
        take = ok & ~repeat & ~late
        if not take.any():
            return 0
        tt, vv = t[take], v[take]
        if np.any(tt < before[take]) or np.any(np.diff(tt) < 0):
            s.unsorted = True
        s.chunks.append((tt, vv))
        newest = int(tt.max())
        s.newest = newest if s.newest is None else max(s.newest, newest)
        self._clock_ns = s.newest if self._clock_ns is None else max(self._clock_ns, s.newest)
        s.first = int(tt.min()) if s.first is None else min(s.first, int(tt.min()))
        s.stats["accepted"] += int(tt.size)
        return int(tt.size)

    # -- output ---------------------------------------------------------------------------------
    def blocks(self) -> list[FrontEndBlock]:
        """The blocks due now, oldest first (usually none or one; cheap while none is due)."""
        due = self._due_ns
        if due is not None:
            lowest = min(s.newest for s in self._list)
            if lowest < due and self._clock_ns - lowest <= self._latency_ns:
                return []
        return self._emit(final=False)

    def flush(self) -> list[FrontEndBlock]:
        """The end of the input: every block the data allow, not waiting for more."""
        return self._emit(final=True)

    def _grid_ns(self, k):
        """Stamp of grid instant(s) ``k`` relative to the origin, ns (whole; an array for an array)."""
        if self._step_ns is not None:
            return k * self._step_ns
        return (k * self._period_ns) // self.per_block

    def _fix_grid(self, final: bool) -> bool:
        """Origin and step, once every stream has data (enough to know its rate)."""
        silent = [s for s in self._list if s.newest is None]
        few = silent
        if not silent:
            for s in self._list:
                s.merge()
            need = 2 if final or self.settings.sample_rate_hz else PROBE_SAMPLES
            few = [s for s in self._list if s.t.size < need]
        if few:
            if final:
                for s in few:
                    self._reporter.warn((s.name, "none"), f"{s.label}: {'no' if s.newest is None else 'too few'} "
                                        "messages: no block can be formed", self._clock_ns or 0)
                return False
            lead = [s for s in self._list if s.newest is not None]
            if silent and lead and self._clock_ns - min(x.first for x in lead) > 2 * self._latency_ns:
                # bound what the others hold while one stream is silent
                for s in silent:
                    self._reporter.warn((s.name, "none"), f"{s.label}: no message yet ({len(lead)} other "
                                        "streams running): waiting for it", self._clock_ns)
                for s in lead:
                    s.merge()
                    s.keep_from(self._clock_ns - self._latency_ns)
                    s.first = int(s.t[0])
            return False
        for s in self._list:
            s.merge()
            s.period_ns = _period(s.t[:200])
        period = self.settings.control_period
        if self.settings.sample_rate_hz:
            rate = self.settings.sample_rate_hz
        else:
            rate = 1e9 / min(s.period_ns for s in self._list)
        n = max(1, int(round(period * rate)))
        self.per_block = n
        self._step_ns = self._period_ns // n if self._period_ns % n == 0 else None
        self.sample_step = self._step_ns * 1e-9 if self._step_ns is not None else period / n
        self.origin_ns = min(int(s.t[0]) for s in self._list)
        for s in self._list:
            if s.period_ns > self._max_gap_ns:
                self._reporter.warn((s.name, "rate"), f"{s.label} arrives every {s.period_ns * 1e-6:.1f} ms, "
                                    f"longer than max_gap ({self.settings.max_gap * 1e3:g} ms): every instant is "
                                    "a gap; raise max_gap", self._clock_ns)
        return True

    def describe(self) -> str:
        """One line: the grid and each stream's rate."""
        if self.sample_step is None:
            return "grid not fixed yet (waiting for every stream)"
        rates = ", ".join(f"{s.label} {1e9 / s.period_ns:.0f} Hz" for s in self._list if s.period_ns > 0)
        return (f"grid h = {self.sample_step * 1e3:.4g} ms ({1 / self.sample_step:.0f} Hz, {self.per_block} samples "
                f"per {self.settings.control_period * 1e3:g} ms block); {rates}")

    def _emit(self, final: bool) -> list[FrontEndBlock]:
        if self.origin_ns is None and not self._fix_grid(final):
            return []
        for s in self._list:
            s.merge()
        origin, streams = self.origin_ns, self._list
        newest = [int(s.t[-1]) - origin if s.t.size else -1 for s in streams]
        clock = max(newest)
        # the horizon: every stream final up to it, a stream lagging beyond the latency excluded
        if final:  # the recording ends where its first stream ends
            horizon = min(newest)
            short = [(s, x) for s, x in zip(streams, newest) if clock - x > self._max_gap_ns]
            for s, x in short:
                self._reporter.warn((s.name, "end"), f"{s.label} ends at t = {x * 1e-9:.3f} s, "
                                    f"{(clock - x) * 1e-9:.3f} s before the others: the blocks end there",
                                    clock + origin)
        else:
            live = [x for x in newest if clock - x <= self._latency_ns]
            horizon = min(live) - self._reorder_ns
            for s, x in zip(streams, newest):
                lagging = clock - x > self._latency_ns
                if lagging and not s.stalled:
                    self._reporter.warn((s.name, "stall"), f"{s.label}: nothing since "
                                        f"t = {x * 1e-9:.3f} s, {(clock - x) * 1e-9:.3f} s behind the other topics "
                                        f"(latency {self.settings.latency:g} s): a gap from there",
                                        clock + origin)
                s.stalled = lagging
        n = self.per_block
        k_last = int(horizon * n // self._period_ns) if self._step_ns is None else horizon // self._step_ns
        while k_last >= 0 and self._grid_ns(k_last) > horizon:  # the integer floor, whatever the rounding
            k_last -= 1
        out: list[FrontEndBlock] = []
        if k_last >= self._next_k:
            out = self._cut(np.arange(self._next_k, k_last + 1, dtype=np.int64))
        nxt = self._grid_ns(self._next_k)
        for s in streams:
            s.keep_from(nxt + origin)
        # the next block is due once every stream passes its end (plus the reorder window)
        end = -(-self._next_k // n) * n
        self._due_ns = None if final else origin + self._grid_ns(end) + self._reorder_ns
        if self._next_k > 0:
            self._done_ns = origin + self._grid_ns(self._next_k - 1)
        self._report_bridged()
        self.blocks_emitted += len(out)
        return out

    def _cut(self, ks: np.ndarray) -> list[FrontEndBlock]:
        """Blocks of the grid instants ``ks`` (consecutive, all final): valid instants only,
        runs broken at long gaps."""
        g = self._grid_ns(ks)
        gf = g.astype(np.float64)
        valid = np.ones(ks.size, dtype=bool)
        bridged = np.zeros(ks.size, dtype=np.int32)
        width = np.zeros(ks.size)
        values, why = [], []
        for s in self._list:
            t = (s.t - self.origin_ns).astype(np.float64)
            m = t.size
            i = np.searchsorted(t, gf, side="left")
            ic = np.minimum(i, m - 1)
            exact = (i < m) & (t[ic] == gf)
            inside = (i > 0) & (i < m)
            w = np.where(inside, t[ic] - t[np.maximum(i - 1, 0)], np.inf)
            ok = exact | (inside & (w <= self._max_gap_ns))
            br = ok & ~exact & (w > _BRIDGE * s.period_ns)
            if br.any():
                gaps = np.unique(i[br])
                s.bridged_gaps += int(gaps.size)
                s.stats["bridged_gaps"] += int(gaps.size)
                s.bridged_longest = max(s.bridged_longest, float(w[br].max()) * 1e-9)
                bridged += br
                width = np.maximum(width, np.where(br, w, 0.0))
            valid &= ok
            why.append((ok, i, t))
            values.append(np.column_stack([np.interp(gf, t, s.v[:, c]) for c in range(s.width)])
                          if m else np.zeros((ks.size, s.width)))
        n = self.per_block
        control = ks % n == 0
        out, pos, size = [], 0, ks.size
        while pos < size:
            if not self._started:
                cand = np.flatnonzero(valid[pos:] & control[pos:])
                if not cand.size:
                    pos = size
                    break
                j = pos + int(cand[0])
                out.append(self._block(ks, values, bridged, width, j, j + 1, restart=True))
                self._started = True
                if self.breaks and math.isnan(self.breaks[-1].resumed):
                    b = self.breaks[-1]
                    self.breaks[-1] = GapBreak(b.last, b.streams, b.span, float(ks[j] * self.sample_step))
                    self._reporter.lines.append(f"blocks resume at t = {ks[j] * self.sample_step:.3f} s after the gap "
                                                f"in {', '.join(b.streams)}: the detector starts afresh")
                pos = j + 1
                continue
            bad = np.flatnonzero(~valid[pos:])
            stop = pos + int(bad[0]) if bad.size else size
            ctrl = np.flatnonzero(control[pos:stop])
            if ctrl.size:
                last = pos + int(ctrl[-1])
                for a in range(pos, last + 1, n):
                    out.append(self._block(ks, values, bridged, width, a, a + n))
                pos = last + 1
            if stop >= size:
                break
            self._gap(ks, stop, why, valid)
            self._started = False
            pos = stop
        self._next_k = int(ks[pos]) if pos < size else int(ks[-1]) + 1
        return out

    def _gap(self, ks, at: int, why, valid) -> None:
        """Record and report the long gap met at index ``at`` of ``ks`` (the blocks stop):
        every stream silent at some instant from there to the next instant all have data."""
        after = np.flatnonzero(valid[at:])
        upto = at + int(after[0]) if after.size else ks.size
        names, starts, ends = [], [], []
        for s, (ok, i, t) in zip(self._list, why):
            miss = np.flatnonzero(~ok[at:upto])
            if not miss.size:
                continue
            names.append(s.label)
            first, last = int(i[at + miss[0]]), int(i[at + miss[-1]])
            starts.append(t[first - 1] if first > 0 else float(self._grid_ns(ks[at + miss[0]])))
            ends.append(t[last] if last < t.size else math.nan)
        lo = min(starts) * 1e-9
        hi = max(ends) * 1e-9 if all(math.isfinite(e) for e in ends) else math.nan
        last = self._last_k * self.sample_step if self._last_k is not None else math.nan
        self.breaks.append(GapBreak(float(last), tuple(names), (lo, hi)))
        lasting = f"{lo:.3f}-{hi:.3f} s ({hi - lo:.3f} s)" if math.isfinite(hi) else f"since {lo:.3f} s"
        self._reporter.lines.append(f"{', '.join(names)}: no sample {lasting}, longer than max_gap "
                                    f"({self.settings.max_gap:g} s): the blocks stop at t = {last:.3f} s; nothing "
                                    "is made up across the gap")

    def _block(self, ks, values, bridged, width, a: int, b: int, restart: bool = False) -> FrontEndBlock:
        m, r, w = values
        k = ks[a:b]
        if self.torque_drive:
            command, current = m[a:b, 0].copy(), np.zeros(b - a)
        elif self._rotor_current:
            command, current, r = m[a:b, 0].copy(), r[:, -1][a:b].copy(), r[:, :-1]
        else:
            command, current = m[a:b, 0].copy(), m[a:b, 1].copy()
        last = self._last_k = int(k[-1])
        return FrontEndBlock(k * self.sample_step, command, current, np.ascontiguousarray(r[a:b]),
                             np.ascontiguousarray(w[a:b]), index=last,
                             stamp_ns=int(self.origin_ns + self._grid_ns(last)), restart=restart,
                             bridged=int(np.count_nonzero(bridged[a:b])), longest_gap=float(width[a:b].max()) * 1e-9)

    def _report_bridged(self) -> None:
        for s in self._list:
            if s.bridged_gaps and self._clock_ns is not None:
                key = (s.name, "bridged")
                last = self._reporter.last.get(key)
                if last is None or self._clock_ns - last >= self._reporter.interval:
                    self._reporter.warn(key, f"{s.label}: {s.bridged_gaps} short gaps (up to "
                                        f"{s.bridged_longest * 1e3:.1f} ms) bridged by linear interpolation",
                                        self._clock_ns)
                    s.bridged_gaps, s.bridged_longest = 0, 0.0


def _period(t) -> float:
    """A stream's own sample interval (ns) from its stamps: the mean interval without the
    dropped messages' (longer than 1.75 x the median), unbiased by jitter."""
    d = np.diff(np.asarray(t, dtype=np.float64))
    if not d.size:
        return math.inf
    d = d[d <= 1.75 * np.median(d)]
    return float(d.mean())


class MeasuredDetection:
    """The capture detector on measured streams: a :class:`SensorFrontEnd` feeding a
    :class:`~.detector.CaptureDetector` built with the front-end's sample step; a block
    that restarts the run (after a long gap) gets a fresh detector (the same zones).

    Parameters
    ----------
    scenario : Scenario
        The model the detector is given.
    names : StreamNames, optional
    settings : FrontEndSettings, optional
    detector_settings : DetectorSettings, optional
    zones : ZonePrediction, optional
        Precomputed zones of ``scenario``.

    A node feeds it as it feeds the front-end (:meth:`add`, :meth:`add_cdr`) and
    publishes each ``(block, status)`` of :meth:`update` stamped ``block.stamp_ns``.
    """

    def __init__(self, scenario, names: StreamNames | None = None, settings: FrontEndSettings | None = None,
                 detector_settings=None, zones=None):
        from ..analyses.zones import predict_zones

        self.scenario = scenario
        self.frontend = SensorFrontEnd.for_scenario(scenario, names, settings)
        self.detector_settings = detector_settings
        self.zones = zones if zones is not None else predict_zones(scenario)
        self.detector: CaptureDetector | None = None
        #: the detectors' transitions, every run of blocks in turn
        self.transitions: list = []
        self.runs = 0
        self.add = self.frontend.add
        self.add_cdr = self.frontend.add_cdr
        self.add_columns = self.frontend.add_columns
        self.take_warnings = self.frontend.take_warnings

    def warm_up(self) -> None:
        """Load the detector's compiled kernels now (a throwaway detector on two blocks of
        rest), so the first real block does not stall the stream for the load."""
        detector = CaptureDetector(self.scenario, 1e-3, self.detector_settings, self.zones)
        m = self.scenario.model
        for n in (1, 20):
            t = np.arange(n, dtype=float) * 1e-3
            detector.update(SampleBlock(t, np.zeros(n), np.zeros(n), np.zeros((n, len(m.spin_joints))),
                                        np.zeros((n, len(m.whirl_names)))))

    def update(self) -> list:
        """``(block, status)`` of every block due now."""
        return self._run(self.frontend.blocks())

    def flush(self) -> list:
        """``(block, status)`` of every block left at the end of the input."""
        return self._run(self.frontend.flush())

    def _run(self, blocks) -> list:
        out = []
        for block in blocks:
            if block.restart or self.detector is None:
                if self.detector is not None:
                    self.transitions += self.detector.transitions
                self.detector = CaptureDetector(self.scenario, self.frontend.sample_step, self.detector_settings,
                                                self.zones)
                self.runs += 1
            out.append((block, self.detector.update(block)))
        return out

    def all_transitions(self) -> list:
        """Every transition so far (the present detector's included)."""
        return self.transitions + (self.detector.transitions if self.detector is not None else [])
