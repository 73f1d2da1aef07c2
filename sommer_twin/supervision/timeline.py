"""The capture timeline of a recorded run: the detector over measured streams, offline.

:func:`detect_streams` feeds the three state streams of a recording (decoded JointState
columns, a topic at a time) through the same :class:`~.frontend.MeasuredDetection` a
node feeds message by message, flushes it at the end and keeps each control period's
status: the transitions, the intervals the detector held ``captured``, the long gaps
(after each the detector starts afresh) and the front-end's warnings.  Times are s from
the recording's first sample (the front-end's origin).  ``sommer-twin detect`` is its
command line (:mod:`sommer_twin.cli.detect`).  Speeds rad/s, whirl m or rad.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .detector import STATES
from .frontend import STREAMS, FrontEndSettings, MeasuredDetection, StreamNames

__all__ = ["CaptureTimeline", "detect_streams"]


@dataclass
class CaptureTimeline:
    """What the detector said over a recorded run, one status per control period.

    Attributes
    ----------
    scenario : str
        The model the detector was given.
    time : ndarray
        s from the first sample, each status's instant.
    state : ndarray
        Index into :data:`~.detector.STATES` of each status.
    speed, free_speed, whirl : ndarray
        rad/s, rad/s, m or rad: the status's measured speed, vibration-free speed and whirl.
    restart : ndarray
        bool: the status began a run of blocks (the start, or after a long gap).
    transitions : list of dict
        ``t`` (s), ``state``, ``kind``, ``zone``, ``reason`` of every change of state.
    captured_intervals : list of [float, float]
        s: from each ``captured`` to the status that left it (or the last status before a
        long gap or the end).
    gaps : list of GapBreak
    warnings : list of str
    """

    scenario: str
    sample_step: float
    per_block: int
    origin_ns: int
    time: np.ndarray
    state: np.ndarray
    speed: np.ndarray
    free_speed: np.ndarray
    whirl: np.ndarray
    restart: np.ndarray
    transitions: list
    captured_intervals: list
    gaps: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    grid: str = ""
    seconds: float = 0.0     #: wall s the detection took (front-end and detector)
    whirl_unit: str = "m"    #: of ``whirl``: m (a radius), rad (a twist)

    @property
    def duration(self) -> float:
        """s of recording the statuses span."""
        return float(self.time[-1] - self.time[0]) if self.time.size else 0.0

    def to_dict(self) -> dict:
        def num(x):
            return None if not math.isfinite(x) else round(float(x), 6)

        return {
            "transitions": [{"t": num(d["t"]), "state": d["state"], "kind": d["kind"], "zone": d["zone"],
                             "reason": d["reason"]} for d in self.transitions],
            "captured_intervals": [[num(a), num(b)] for a, b in self.captured_intervals],
            "gaps": [{"from": num(g.span[0]), "to": num(g.span[1]), "last": num(g.last), "resumed": num(g.resumed),
                      "topics": list(g.streams)} for g in self.gaps],
            "scenario": self.scenario, "sample_step_s": self.sample_step, "samples_per_block": self.per_block,
            "origin_ns": self.origin_ns, "duration_s": num(self.duration), "warnings": list(self.warnings),
            "streams": self.stats,
        }

    def text(self) -> str:
        """The timeline as a table, then the captured intervals, gaps and warnings."""
        lines = [f"model {self.scenario}; {self.grid}",
                 f"{'t s':>9}  {'state':<12} {'kind':<7} {'zone':<11} {'speed rad/s':>11}  reason"]
        speed = dict(zip(np.round(self.time, 9), self.speed))
        for d in self.transitions:
            w = speed.get(round(d["t"], 9), math.nan)
            lines.append(f"{d['t']:9.3f}  {d['state']:<12} {d['kind']:<7} {d['zone']:<11} {w:11.1f}  {d['reason']}")
        if not self.transitions:
            lines.append("          (no change of state: none throughout)")
        kinds = {}
        for d in self.transitions:
            if d["state"] == "captured":
                kinds[round(d["t"], 9)] = f"{d['kind']} kind, {d['zone']}"
        cap = [f"{a:.2f}-{b:.2f} s ({kinds.get(round(a, 9), '')})" for a, b in self.captured_intervals]
        lines.append("captured: " + (", ".join(cap) if cap else "never"))
        for g in self.gaps:
            hi = f"{g.span[1]:.3f}" if math.isfinite(g.span[1]) else "the end"
            after = f", resumed at {g.resumed:.3f} s" if math.isfinite(g.resumed) else ", not resumed"
            lines.append(f"gap: {g.span[0]:.3f}-{hi} s in {', '.join(g.streams)}: statuses stop at "
                         f"{g.last:.3f} s{after} (a fresh detector)")
        for w in self.warnings:
            lines.append(f"warning: {w}")
        rate = self.duration / self.seconds if self.seconds > 0 else math.inf
        lines.append(f"{self.time.size} statuses over {self.duration:.2f} s of recording in {self.seconds:.2f} s "
                     f"({rate:.0f}x real time)")
        return "\n".join(lines)

    def plot(self, path) -> None:
        """Speed (measured and vibration-free), whirl and the state over time, to ``path`` (PNG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2, 1.2]})
        t = self.time
        breaks = np.flatnonzero(self.restart[1:]) + 1  # no line across a long gap

        def line(ax, y, **kw):
            for i, (a, b) in enumerate(zip(np.r_[0, breaks], np.r_[breaks, t.size])):
                ax.plot(t[a:b], y[a:b], **(kw if i == 0 else {k: v for k, v in kw.items() if k != "label"}))

        line(axes[0], self.speed, color="C0", label="measured speed")
        line(axes[0], self.free_speed, color="C1", ls="--", label="vibration-free speed (model)")
        axes[0].set_ylabel("speed (rad/s)")
        axes[0].legend(loc="lower right")
        line(axes[1], self.whirl, color="C2")
        axes[1].set_ylabel(f"whirl ({self.whirl_unit})")
        line(axes[2], self.state.astype(float), color="k", drawstyle="steps-post")
        axes[2].set_yticks(range(len(STATES)), STATES)
        axes[2].set_ylabel("state")
        axes[2].set_xlabel("t (s from the first sample)")
        for ax in axes:
            for a, b in self.captured_intervals:
                ax.axvspan(a, b, color="C3", alpha=0.12, lw=0)
            for g in self.gaps:
                hi = g.span[1] if math.isfinite(g.span[1]) else t[-1]
                ax.axvspan(g.span[0], hi, color="0.5", alpha=0.3, lw=0)
        axes[0].set_title(f"capture timeline, model {self.scenario} (red: captured, grey: gaps)")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def detect_streams(scenario, streams: dict, names: StreamNames | None = None,
                   settings: FrontEndSettings | None = None, detector_settings=None, zones=None) -> CaptureTimeline:
    """Run the detector over a recording's three streams.

    Parameters
    ----------
    scenario : Scenario
        The model the detector is given.
    streams : dict
        Twin stream name (``motor/state``, ``rotor/state``, ``rotor/whirl``) -> its
        messages in arrival order: an object with ``stamp_ns``, ``names``, ``position``,
        ``velocity`` and ``effort`` (:class:`~sommer_twin.interface.cdr.JointColumns`).
    names : StreamNames, optional
        The recording's topic and joint names.
    settings : FrontEndSettings, optional
    detector_settings : DetectorSettings, optional
    zones : ZonePrediction, optional

    Returns
    -------
    CaptureTimeline
    """
    missing = [s for s in STREAMS if s not in streams]
    if missing:
        from ..physics.parameter_set import ParameterError

        raise ParameterError(f"no {', '.join(missing)} stream to detect on")
    run = MeasuredDetection(scenario, names, settings, detector_settings, zones)
    t0 = _time.perf_counter()
    for name in STREAMS:
        c = streams[name]
        run.add_columns(name, c.stamp_ns, c.names, c.position, c.velocity, c.effort)
    pairs = run.flush()
    seconds = _time.perf_counter() - t0
    fe = run.frontend
    n = len(pairs)
    code = {s: i for i, s in enumerate(STATES)}
    times = np.empty(n)
    state = np.empty(n, dtype=np.int8)
    speed, free, whirl = np.empty(n), np.empty(n), np.empty(n)
    restart = np.zeros(n, dtype=bool)
    transitions, intervals = [], []
    prev, entered, last_t = "none", None, math.nan
    for i, (block, st) in enumerate(pairs):
        times[i], state[i] = st.time, code[st.state]
        speed[i], free[i], whirl[i] = st.speed, st.free_speed, st.whirl
        restart[i] = block.restart
        if block.restart and i > 0:  # a fresh detector after a long gap
            if entered is not None:
                intervals.append([entered, last_t])
                entered = None
            if st.state != prev:
                transitions.append({"t": st.time, "state": st.state, "kind": st.kind, "zone": st.zone,
                                    "reason": f"{st.reason} (a fresh detector after the gap)".lstrip(" ")})
        elif st.state != prev:
            transitions.append({"t": st.time, "state": st.state, "kind": st.kind, "zone": st.zone,
                                "reason": st.reason})
        if st.state == "captured" and entered is None:
            entered = st.time
        elif st.state != "captured" and entered is not None:
            intervals.append([entered, st.time])
            entered = None
        prev, last_t = st.state, st.time
    if entered is not None:
        intervals.append([entered, last_t])
    return CaptureTimeline(scenario.name, fe.sample_step or math.nan, fe.per_block or 0, fe.origin_ns or 0, times,
                           state, speed, free, whirl, restart, transitions, intervals, list(fe.breaks),
                           run.take_warnings(), fe.stats, fe.describe(), seconds,
                           "m" if len(scenario.model.whirl_names) >= 2 else "rad")
