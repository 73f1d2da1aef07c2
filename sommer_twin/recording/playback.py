"""What ``sommer-twin play`` publishes, and when: a bag's messages on a wall-clock schedule (ROS-free).

:func:`plan_playback` reads a bag (:class:`~.bag_reader.RecordedBag`) and lays its
messages out as ``ros2 bag play`` does: in log-time order, message i due
(log_i - log_0) / rate s of wall time after the start, each topic published under its
own name (or a remapped one) with the QoS it was offered with when it was recorded
(:meth:`~.bag_reader.BagTopic.qos_spec`).  Payloads are the recorded CDR, so every
header stamp is published as it was recorded.  :mod:`sommer_twin.tools.play` does the
publishing.  Times s (log times ns).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..interface.topics import CLOCK, qualified
from ..physics.parameter_set import ParameterError
from .bag_reader import RecordedBag

__all__ = ["PlaybackPlan", "plan_playback", "parse_play_remaps"]


@dataclass
class PlaybackPlan:
    """The messages to publish and their schedule (see the module docstring)."""

    bag: RecordedBag
    topics: list            #: the bag's topics played, in the order of ``published``
    published: list         #: the name each is published under
    msgtypes: list          #: ``pkg/msg/Type`` of each
    qos: list               #: :class:`~sommer_twin.interface.topics.QosSpec` of each
    times: np.ndarray       #: ns, log time of each message, sorted
    which: np.ndarray       #: index into ``topics`` of each message
    index: np.ndarray       #: index of each message within its topic
    rate: float = 1.0
    notes: list = field(default_factory=list)  #: topics left out, and why

    def __len__(self):
        return int(self.times.size)

    @property
    def start_ns(self) -> int:
        return int(self.times[0]) if self.times.size else 0

    @property
    def end_ns(self) -> int:
        return int(self.times[-1]) if self.times.size else 0

    @property
    def duration(self) -> float:
        """s of wall time from the first message to the last at ``rate``."""
        return (self.end_ns - self.start_ns) * 1e-9 / self.rate

    def offsets(self) -> np.ndarray:
        """s of wall time from the start at which each message is due."""
        return (self.times - self.start_ns) * (1e-9 / self.rate)

    def payload(self, i: int) -> bytes:
        """The recorded CDR of message ``i``."""
        return self.bag.topics[self.topics[int(self.which[i])]].payload(int(self.index[i]))

    def log_time_at(self, elapsed: float) -> int:
        """ns, the log time playing ``elapsed`` s of wall time after the start (the /clock
        to publish), within the played span."""
        t = self.start_ns + int(round(elapsed * self.rate * 1e9))
        return min(max(t, self.start_ns), self.end_ns)

    def describe(self) -> list[str]:
        lines = []
        for name, pub, msgtype, qos in zip(self.topics, self.published, self.msgtypes, self.qos):
            count = int(np.count_nonzero(self.which == self.topics.index(name)))
            alias = f" as {pub}" if pub != name else ""
            lines.append(f"{name}{alias}: {msgtype}, {count} messages, {qos.describe()}")
        return lines


def parse_play_remaps(items, bag_topics) -> dict:
    """``PUBLISHED:=BAG_TOPIC`` items -> {bag topic: published name} (the name published
    on the left, as ``fit --remap`` has the twin's name on the left)."""
    out = {}
    for item in items or ():
        if ":=" not in item:
            raise ParameterError(f"--remap expects PUBLISHED:=BAG_TOPIC, got '{item}'")
        dst, src = (x.strip() for x in item.split(":=", 1))
        if not dst or not src:
            raise ParameterError(f"--remap expects PUBLISHED:=BAG_TOPIC, got '{item}'")
        src = qualified(src)
        if src not in bag_topics:
            raise ParameterError(f"--remap {item}: the bag has no topic {src} (its topics: "
                                 f"{', '.join(sorted(bag_topics)) or 'none'})")
        out[src] = qualified(dst)
    published = list(out.values())
    twice = sorted({p for p in published if published.count(p) > 1})
    if twice:
        raise ParameterError(f"--remap: two bag topics published as {', '.join(twice)}")
    return out


def plan_playback(bag, rate: float = 1.0, remap=(), topics=None, window: tuple | None = None,
                  clock: bool = False, default_depth: int = 10) -> PlaybackPlan:
    """The playback of ``bag``.

    Parameters
    ----------
    bag : str, Path or RecordedBag
    rate : float
        Pace factor (2: twice as fast).
    remap : sequence of str
        ``PUBLISHED:=BAG_TOPIC`` (:func:`parse_play_remaps`).
    topics : sequence of str, optional
        Play only these topics of the bag.
    window : (float, float), optional
        s from the bag's first message (of the topics played): play only ``[t0, t1]``.
    clock : bool
        /clock will be published from the log time: the bag's own /clock is left out.
    default_depth : int
        KEEP_LAST depth where the bag offers none.
    """
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ParameterError(f"--rate must be > 0, got {rate!r}")
    recorded = bag if isinstance(bag, RecordedBag) else RecordedBag.read(bag)
    names = sorted(recorded.topics)
    if topics:
        chosen = []
        for t in topics:
            q = qualified(t)
            if q not in recorded.topics:
                raise ParameterError(f"--topics: the bag has no topic {q} (its topics: {', '.join(names)})")
            chosen.append(q)
        names = sorted(set(chosen))
    mapping = parse_play_remaps(remap, recorded.topics)
    notes = []
    if clock and CLOCK.qualified in names:
        names.remove(CLOCK.qualified)
        notes.append(f"{CLOCK.qualified}: the bag's own not played (--clock publishes it from the log time)")
    unnamed = [n for n in names if not recorded.topics[n].msgtype]
    for n in unnamed:
        names.remove(n)
        notes.append(f"{n}: no message type in the bag: not played")
    published = [mapping.get(n, n) for n in names]
    if clock and CLOCK.qualified in published:
        raise ParameterError(f"--remap publishes a topic as {CLOCK.qualified} and --clock publishes it too")
    start = end = None
    if window is not None:
        first = recorded.first_log_time(names)
        t0, t1 = window
        start = None if first is None else first + int(round(t0 * 1e9))
        end = None if first is None or not math.isfinite(t1) else first + int(round(t1 * 1e9))
    times, names, which, index = recorded.schedule(names, start, end)
    if not times.size:
        raise ParameterError(f"{recorded.path}: no message to play" + (" in the window" if window else ""))
    return PlaybackPlan(recorded, names, published, [recorded.topics[n].msgtype for n in names],
                        [recorded.topics[n].qos_spec(default_depth) for n in names], times, which, index,
                        float(rate), notes)
