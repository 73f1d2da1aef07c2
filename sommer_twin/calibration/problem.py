"""The calibration problem: free parameters, what the model predicts, and the segments.

Multiple shooting
-----------------
The recorded window is cut into segments (default 0.5 s, and at every gap of the input's
stamps).  Each segment is a transient of the scenario's compiled RK4 kernel
(:mod:`sommer_twin.physics.integrator`, the monolithic structure + drive of Eq. 8,
11-17 or 22-27 with the motor of Eq. 3/17/25) driven by the recorded input, started
from *its own* initial state.  Those initial states are unknowns of the fit
(nuisance parameters), guessed from the measured states at the segment's start
(:func:`~.conditioning.local_estimate`) and refined with the physical parameters.
Why: the whirl's phase is not reproducible over a long run -- a parametric whirl grows
exponentially from a seed nobody measured, and a captured rotor rings with a phase that
a 1 % parameter error shifts by half a period within seconds -- so one transient over
the whole record (single shooting) has a cost landscape full of local minima (measured:
from the nominal Section 5 model it stopped at k_m 2 % and R_m 9 % off).  Restarted
every 0.5 s from states fitted to the data, each segment only has to be right for
0.5 s.  Fitting the starts rather than copying them from the noisy samples keeps the
estimate unbiased (copying biased k_m, R_m by over 100 standard errors).  Why 0.5 s:
the Cardan line's U-joints make its response depend on the shaft angles to 1e-5 rad
(a 1 mrad error of the input angle grows into 1.6 rad/s of output speed within 2 s),
so 2 s segments did not converge even at the true parameters while 0.5 s ones did in
10 iterations; in Section 5 the 0.5 s segments also halved the standard errors (the
restarts absorb the slow drift that the input's residual noise causes) and Section 3's
(mechanical time constant 9.6 s) stayed within 2x.

States the bag does not measure (a rig without whirl probes) cannot be restarted: then
the window is one segment, those states start from the scenario's ``initial`` values,
and the measured ones are fitted as above.

Channels the model predicts (names of :mod:`.recorded`): ``armature_current`` (a motor
drive), ``shaft_speed`` and ``<joint>_speed`` (rad/s), ``whirl_<coordinate>`` (m or
rad) and, where the coordinate's rate is a state, ``whirl_<coordinate>_rate``.  The
model is recorded every ``stride`` kernel steps and brought to each sample's own
instant by 4-point Lagrange interpolation (exact on the step grid), so any stamps work.

Offsets
-------
A sensor may read with a constant offset (a current probe's zero, a tachometer's
calibration): measured = model + b_c.  The channels named in ``offsets`` get such a
b_c (in the channel's unit) as a further unknown, after the physical parameters.  The
residuals are linear in it, so its Jacobian column is exact (1/sigma on the channel's
rows) and costs no model evaluation.  Without it an offset on the armature current or
a speed is bought back by the physical parameters (Eq. 25: a current offset of i_0 is
read as R_m i_0 of voltage drop and k_m i_0 of torque).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..physics.motor import MotorParameters, drive_array
from ..physics.parameter_set import ParameterError
from ..simulation.scenario import Scenario
from .conditioning import local_estimate
from .recorded import INPUT_CHANNEL, RecordedRun

__all__ = ["FreeParameter", "free_parameters", "model_channels", "state_sources", "Segment", "SegmentedModel",
           "DEFAULT_SEGMENT"]

#: default segment length of the multiple shooting, s
DEFAULT_SEGMENT = 0.5
#: a switch, not a quantity: it cannot be estimated
_SWITCHES = {"structure.material_damping_torque"}


@dataclass(frozen=True)
class FreeParameter:
    """One estimated scenario key and how the optimiser sees it.

    The optimiser works on an unconstrained internal value phi: ``log(x)`` for a
    positive (or non-negative) parameter, a logit for a fraction or an angle in
    [0, pi/2), ``x`` itself for an unconstrained one.  Steps are then relative, and the
    scenario's validation can never reject an iterate.
    """

    key: str
    initial: float
    unit: str
    doc: str
    transform: str  # "log" | "logit" | "angle" | "none"

    def to_internal(self, x: float) -> float:
        if self.transform == "log":
            return math.log(x)
        if self.transform == "logit":
            return math.log(x / (1.0 - x))
        if self.transform == "angle":
            f = x / (0.5 * math.pi)
            return math.log(f / (1.0 - f))
        return x

    def from_internal(self, phi: float) -> float:
        if self.transform == "log":
            return math.exp(phi)
        if self.transform == "logit":
            return 1.0 / (1.0 + math.exp(-phi))
        if self.transform == "angle":
            return 0.5 * math.pi / (1.0 + math.exp(-phi))
        return phi

    def derivative(self, phi: float) -> float:
        """dx/dphi at ``phi`` (to carry standard errors back to the key's unit)."""
        x = self.from_internal(phi)
        if self.transform == "log":
            return x
        if self.transform == "logit":
            return x * (1.0 - x)
        if self.transform == "angle":
            f = x / (0.5 * math.pi)
            return 0.5 * math.pi * f * (1.0 - f)
        return 1.0

    @property
    def step(self) -> float:
        """Forward-difference step in phi."""
        return 1e-6 if self.transform != "none" else 1e-6 * max(abs(self.initial), 1.0)


def _field(scenario: Scenario, key: str):
    section, _, name = key.partition(".")
    cls = scenario.model.parameters if section == "structure" else MotorParameters
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f
    return None


def free_parameters(scenario: Scenario, keys) -> list[FreeParameter]:
    """The :class:`FreeParameter` of each dotted key, validated against the scenario.

    Raises
    ------
    ParameterError
        One line naming the key: unknown, not a number, not a model parameter
        (``initial.*``, ``input.*``, ``simulation.*``), a switch, a drive constant of a
        torque drive, a duplicate, or a starting value of 0 for a positive quantity.
    """
    out = []
    seen = set()
    if not keys:
        raise ParameterError("--free: name at least one scenario key to estimate, e.g. --free drive.torque_constant")
    for key in keys:
        key = str(key).strip()
        if key in seen:
            raise ParameterError(f"--free {key} given twice")
        seen.add(key)
        section = key.split(".", 1)[0]
        if section in ("initial",):
            raise ParameterError(f"--free {key}: the fit estimates every segment's initial state from the bag "
                                 "already; free structure.* or drive.* keys")
        if section == "input":
            raise ParameterError(f"--free {key}: the model is driven by the bag's recorded input, not input.command")
        if section in ("simulation", "scenario"):
            raise ParameterError(f"--free {key}: not a model parameter (free structure.* or drive.* keys)")
        if key not in scenario.values:
            known = sorted(k for k in scenario.values if k.split(".", 1)[0] in ("structure", "drive"))
            raise ParameterError(f"--free {key}: unknown key (model parameters of {scenario.name}: {', '.join(known)})")
        value = scenario.values[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"--free {key}: not a number ({value!r})")
        if key in _SWITCHES:
            raise ParameterError(f"--free {key}: a 0/1 switch, not a quantity to estimate")
        if section == "drive" and scenario.drive is None:
            raise ParameterError(f"--free {key}: the scenario's drive is an ideal torque source "
                                 "(--set drive.kind=motor for the motor)")
        f = _field(scenario, key)
        if f is None:
            raise ParameterError(f"--free {key}: not a number-valued model parameter")
        constraint = f.metadata.get("constraint", "finite")
        transform = {"positive": "log", "nonnegative": "log", "fraction": "logit", "angle": "angle"}.get(constraint,
                                                                                                      "none")
        x0 = float(value)
        if transform in ("log",) and not x0 > 0.0:
            raise ParameterError(f"--free {key}: its starting value is {x0:g}; give a positive one with "
                                 f"--set {key}=VALUE")
        if transform in ("logit", "angle") and not 0.0 < x0:
            raise ParameterError(f"--free {key}: its starting value is {x0:g}; give one inside its range with "
                                 f"--set {key}=VALUE")
        if key == "drive.inductance" and x0 == 0.0:
            raise ParameterError("--free drive.inductance: the scenario's motor is static (L_m = 0)")
        out.append(FreeParameter(key, x0, f.metadata.get("unit", ""), f.metadata.get("doc", ""), transform))
    return out


def model_channels(scenario: Scenario) -> dict[str, int]:
    """Channel name -> index of the composite state (structure states, then current)
    that the model predicts for it."""
    m = scenario.model
    out = {}
    if scenario.drive is not None:
        out["armature_current"] = m.n_states
    out["shaft_speed"] = m.spin_index
    for joint, (_, w) in zip(m.spin_joints, m.spin_joint_index):
        out[f"{joint}_speed"] = w
    for c, i, r in zip(m.whirl_names, m.whirl_index, m.whirl_rate_index):
        out[f"whirl_{c}"] = i
        if r is not None:
            out[f"whirl_{c}_rate"] = r
    return out


def state_sources(scenario: Scenario) -> list[tuple[str, tuple, str]]:
    """For each composite state: ``(state name, channels, how)``.

    ``how`` is ``"value"`` (the channel's value estimates the state), ``"rate"`` (the
    channel's time derivative does: a whirl rate from its coordinate), ``"integral"``
    (an angle from its joint's speed) or ``"none"`` (not a state the fit restarts:
    the armature current of a static motor or torque source).  Earlier channels are
    preferred.
    """
    m = scenario.model
    names = scenario.state_names
    out = [None] * len(names)
    for k, (joint, (a, w)) in enumerate(zip(m.spin_joints, m.spin_joint_index)):
        extra_angle = ("shaft_angle",) if k == 0 else ()
        extra_speed = ("shaft_speed",) if k == 0 else ()
        out[a] = (names[a], (f"{joint}_angle",) + extra_angle, "value")
        out[w] = (names[w], (f"{joint}_speed",) + extra_speed, "value")
    for c, i, r in zip(m.whirl_names, m.whirl_index, m.whirl_rate_index):
        out[i] = (names[i], (f"whirl_{c}",), "value")
        if r is not None:
            out[r] = (names[r], (f"whirl_{c}_rate",), "value")
    n = m.n_states
    drive = scenario.drive
    out[n] = (names[n], ("armature_current",), "value" if drive is not None and drive.inductance > 0 else "none")
    for q, item in enumerate(out):
        if item is None:
            raise ValueError(f"{m.name}: state {names[q]} has no measured counterpart")
    return out


@dataclass(frozen=True)
class Segment:
    """One shooting segment: model run from ``start`` s to ``end`` s (its last sample)."""

    start: float
    end: float


def _segment_starts(times: np.ndarray, t_end: float, length: float, at_gaps: bool = True) -> list[float]:
    """Segment start instants: input stamps about ``length`` s apart (none for 0), and
    with ``at_gaps`` every input stamp after a gap (> 10 sample periods and > 50 ms); a
    tail shorter than half a segment joins the segment before it."""
    if times.size < 2:
        raise ParameterError("the window holds fewer than two input samples")
    period = float(np.median(np.diff(times)))
    gap = max(10.0 * period, 0.05)
    after_gap = set(float(times[k + 1]) for k in np.flatnonzero(np.diff(times) > gap)) if at_gaps else set()
    starts = [float(times[0])]
    next_cut = starts[0] + length if length > 0 else math.inf
    for t in times[1:]:
        t = float(t)
        if t in after_gap or t >= next_cut - 1e-12:
            if t not in after_gap and t_end - t < 0.5 * length:
                break  # the tail joins the last segment
            starts.append(t)
            next_cut = t + length if length > 0 else math.inf
    return starts


class SegmentedModel:
    """The scenario's kernel run segment by segment against a recorded run.

    Parameters
    ----------
    scenario : Scenario
        The model (with ``--set`` overrides applied): starting values of the free keys
        and fixed values of the rest.
    free : list of FreeParameter
    run : RecordedRun
        The window to fit (its :data:`~.recorded.INPUT_CHANNEL` drives the model).
    input_values : ndarray
        The conditioned input (:func:`~.conditioning.condition_input`) at the input
        channel's stamps.
    channels : list of str
        The channels to fit (each predicted by :func:`model_channels`).
    sigma : dict
        Channel -> noise sigma (its unit) weighting its residuals.
    segment_length : float
        s; 0 = one segment (single shooting).
    offsets : sequence of str
        Channels (of ``channels``) read with a constant offset to estimate, in their
        unit; its values follow the physical parameters in the internal vector.
    """

    def __init__(self, scenario: Scenario, free, run: RecordedRun, input_values, channels, sigma: dict,
                 segment_length: float = DEFAULT_SEGMENT, offsets=()):
        self.scenario = scenario
        self.free = list(free)
        self.offsets = list(offsets)
        unknown = [c for c in self.offsets if c not in channels]
        if unknown:
            raise ParameterError(f"--bias {unknown[0]}: not a fitted channel (fitted: {', '.join(channels)})")
        self.run = run
        inp = run.channel(INPUT_CHANNEL)
        self.input_time = np.ascontiguousarray(inp.time, dtype=np.float64)
        self.input_values = np.ascontiguousarray(input_values, dtype=np.float64)
        self.channels = list(channels)
        predicted = model_channels(scenario)
        self.columns = [predicted[c] for c in self.channels]
        self.dt = scenario.settings.time_step
        t_end = max(float(run.channel(c).time[-1]) for c in self.channels)
        sources = state_sources(scenario)
        self.sources = sources
        # which composite states are restarted (nuisance) and whether all of them are measured
        self.nuisance_states = [q for q, (_, _, how) in enumerate(sources) if how != "none"]
        measured = {q: self._has_source(q) for q in self.nuisance_states}
        self.unmeasured = [sources[q][0] for q, ok in measured.items() if not ok]
        if self.unmeasured:
            segment_length = 0.0  # states nobody measured cannot be restarted: single shooting
            self.nuisance_states = [q for q in self.nuisance_states if measured[q]]
        self.segment_length = float(segment_length)
        # a state nobody measured cannot restart after a gap either
        starts = _segment_starts(self.input_time, t_end, self.segment_length, at_gaps=not self.unmeasured)
        ends = []
        for k, start in enumerate(starts):
            nxt = starts[k + 1] if k + 1 < len(starts) else math.inf
            last = [float(ch.time[ch.time < nxt][-1]) for ch in (run.channel(c) for c in self.channels)
                    if np.any((ch.time >= start) & (ch.time < nxt))]
            ends.append(max(last) if last else start)
        self.segments = [Segment(a, b) for a, b in zip(starts, ends)]
        self.stride = self._record_stride()
        self._build_rows(sigma)
        self._schedule = self.schedule(self.input_values)
        self.evaluations = 0

    # -- layout -------------------------------------------------------------------------------
    def _has_source(self, q: int) -> bool:
        _, names, _ = self.sources[q]
        if any(self.run.channel(c) is not None for c in names):
            return True
        m = self.scenario.model
        for joint, (a, w) in zip(m.spin_joints, m.spin_joint_index):  # an angle from its speed
            if q == a:
                return self._has_source(w)
        for c, i, r in zip(m.whirl_names, m.whirl_index, m.whirl_rate_index):  # a rate from its coordinate
            if q == r:
                return self.run.channel(f"whirl_{c}") is not None
        return False

    def _record_stride(self) -> int:
        """Kernel steps between recorded model states.

        Stamps on the RK4 grid (a twin's bag, or any logger whose period is a multiple of
        the step): the largest stride that still lands on every stamp, so the model is
        read off exactly.  Other stamps: a record every 0.4 ms at most (and a quarter of
        the sample period), where the 4-point interpolation errs by ~1e-4 of the signal
        on the fastest transient there is (the 2 ms armature current after a step)."""
        origin = min(float(s.start) for s in self.segments)
        steps = []
        for c in self.channels:
            u = (self.run.channel(c).time - origin) / self.dt
            k = np.round(u)
            if np.any(np.abs(u - k) > 1e-6):
                period = min(self.run.channel(c).period for c in self.channels)
                return max(1, min(int(0.4e-3 / self.dt + 1e-9), int(math.floor(0.25 * period / self.dt + 1e-9))))
            steps.append(k.astype(np.int64))
        offsets = np.concatenate(steps + [np.array([int(round((s.start - origin) / self.dt))
                                                     for s in self.segments])])
        g = int(np.gcd.reduce(offsets[offsets > 0])) if np.any(offsets > 0) else 1
        return max(1, g)

    def _build_rows(self, sigma: dict):
        h = self.stride * self.dt
        rec_rows, rows_t, rows_meas, rows_sig, rows_col, rows_chan, seg_rows = [], [], [], [], [], [], []
        idx4, w4 = [], []
        self.steps = []
        offset = 0
        start_row = 0
        bounds = [s.start for s in self.segments[1:]] + [math.inf]
        for k, seg in enumerate(self.segments):
            n_steps = self.stride * max(3, int(math.ceil((seg.end - seg.start) / h - 1e-9)))
            n_rec = n_steps // self.stride + 1
            self.steps.append(n_steps)
            for ci, name in enumerate(self.channels):
                ch = self.run.channel(name)
                sel = (ch.time >= seg.start - 1e-12) & (ch.time < bounds[k] - 1e-12)
                t = ch.time[sel]
                if not t.size:
                    continue
                u = (t - seg.start) / h
                j = np.floor(u + 1e-9).astype(np.int64)
                exact = np.abs(u - j) < 1e-6
                # 4-point Lagrange on records base..base+3 around u (3rd order; exact on the grid)
                base = np.clip(j - 1, 0, n_rec - 4)
                nodes = base[:, None] + np.arange(4)[None, :]
                w = np.ones((t.size, 4))
                for a in range(4):
                    for b in range(4):
                        if a != b:
                            w[:, a] *= (u - nodes[:, b]) / (a - b)
                on_grid = np.zeros((t.size, 4))
                on_grid[:, 0] = 1.0
                w = np.where(exact[:, None], on_grid, w)
                nodes = np.where(exact[:, None], np.clip(j, 0, n_rec - 1)[:, None], nodes)
                idx4.append(nodes + offset)
                w4.append(w)
                rows_t.append(t)
                rows_meas.append(ch.values[sel])
                rows_sig.append(np.full(t.size, sigma[name]))
                rows_col.append(np.full(t.size, self.columns[ci], dtype=np.int64))
                rows_chan.append(np.full(t.size, ci, dtype=np.int64))
            count = sum(a.size for a in rows_t) - start_row
            seg_rows.append(slice(start_row, start_row + count))
            start_row += count
            offset += n_rec
            rec_rows.append(n_rec)
        self.rec_offsets = np.concatenate([[0], np.cumsum(rec_rows)]).astype(np.int64)
        self.idx4 = np.concatenate(idx4)
        self.w4 = np.concatenate(w4)
        self.row_time = np.concatenate(rows_t)
        self.measured = np.concatenate(rows_meas)
        self.sigma_rows = np.concatenate(rows_sig)
        self.row_column = np.concatenate(rows_col)
        self.row_channel = np.concatenate(rows_chan)
        self.seg_rows = seg_rows
        self._record = np.empty((int(self.rec_offsets[-1]), self.scenario.model.n_states + 1))
        self._on_grid = bool(np.all(self.w4[:, 0] == 1.0) and not np.any(self.w4[:, 1:]))
        # row -> index of its channel's offset (len(offsets): none), for residuals' gather
        which = np.full(len(self.channels), len(self.offsets), dtype=np.int64)
        for b, name in enumerate(self.offsets):
            which[self.channels.index(name)] = b
        self.row_offset = which[self.row_channel]

    @property
    def n_rows(self) -> int:
        return int(self.measured.size)

    def set_sigma(self, sigma: dict):
        """New noise sigma per channel (the residual weights)."""
        for ci, name in enumerate(self.channels):
            self.sigma_rows[self.row_channel == ci] = sigma[name]

    # -- parameters and initial states -------------------------------------------------------------
    def initial_internal(self) -> np.ndarray:
        """Starting internal vector: the free keys' transformed values, then offsets of 0."""
        return np.array([p.to_internal(p.initial) for p in self.free] + [0.0] * len(self.offsets))

    def values(self, phi) -> dict:
        """Free key -> value at the internal vector ``phi`` (offsets not included)."""
        return {p.key: p.from_internal(float(v)) for p, v in zip(self.free, phi)}

    def offset_values(self, phi) -> dict:
        """Channel -> offset (its unit) at the internal vector ``phi``."""
        n = len(self.free)
        return {c: float(phi[n + b]) for b, c in enumerate(self.offsets)}

    def offset_jacobian(self) -> np.ndarray | None:
        """(rows, offsets): exact Jacobian of the residuals by the offsets (1/sigma on the
        offset channel's rows) under the present weights; None without offsets."""
        if not self.offsets:
            return None
        out = np.zeros((self.n_rows, len(self.offsets)))
        for b in range(len(self.offsets)):
            rows = self.row_offset == b
            out[rows, b] = 1.0 / self.sigma_rows[rows]
        return out

    def measured_prediction(self, phi, nuisance, input_values=None) -> np.ndarray | None:
        """What the sensors would read at every residual row: the model plus the offsets."""
        pred = self.predict(phi, nuisance, input_values)
        if pred is None or not self.offsets:
            return pred
        n = len(self.free)
        return pred + np.append(np.asarray(phi[n:], dtype=np.float64), 0.0)[self.row_offset]

    def scenario_for(self, phi) -> Scenario:
        """The scenario with the free keys at ``phi`` (validated)."""
        return self.scenario.replace(self.values(phi))

    def initial_guess(self) -> np.ndarray:
        """(segments, nuisance states) starting guess from the measurements."""
        sc = self.scenario
        m = sc.model
        s0 = sc.initial_state()
        out = np.empty((len(self.segments), len(self.nuisance_states)))
        for k, seg in enumerate(self.segments):
            for j, q in enumerate(self.nuisance_states):
                out[k, j] = self._estimate(q, seg.start, s0)
        # angles only matter modulo 2 pi (cos, sin of theta; cos^2 of the U-joint angle)
        for j, q in enumerate(self.nuisance_states):
            if any(q == a for a, _ in m.spin_joint_index):
                out[:, j] = np.mod(out[:, j], 2.0 * math.pi)
        return out

    def _estimate(self, q: int, at: float, s0) -> float:
        name, chans, _ = self.sources[q]
        for c in chans:
            ch = self.run.channel(c)
            if ch is not None and len(ch):
                return local_estimate(ch.time, ch.values, at, 5.0 * ch.period)[0]
        m = self.scenario.model
        for c, i, r in zip(m.whirl_names, m.whirl_index, m.whirl_rate_index):
            if q == r:
                ch = self.run.channel(f"whirl_{c}")
                return local_estimate(ch.time, ch.values, at, 5.0 * ch.period)[1]
        for joint, (a, w) in zip(m.spin_joints, m.spin_joint_index):
            if q == a:  # integrate the speed from the window start
                for c in self.sources[w][1]:
                    ch = self.run.channel(c)
                    if ch is not None and len(ch) > 1:
                        keep = ch.time <= at
                        tt, vv = ch.time[keep], ch.values[keep]
                        return float(s0[a] + (np.trapezoid(vv, tt) if tt.size > 1 else 0.0))
        return float(s0[q])

    def nuisance_scales(self, guess: np.ndarray) -> np.ndarray:
        """Typical size of each nuisance state (finite-difference steps, damping)."""
        m = self.scenario.model
        scales = np.sqrt(np.mean(guess ** 2, axis=0)) if guess.size else np.zeros(0)
        for j, q in enumerate(self.nuisance_states):
            if any(q == a for a, _ in m.spin_joint_index):
                scales[j] = 1.0
        floor = 1e-9
        return np.maximum(scales, floor)

    # -- evaluation --------------------------------------------------------------------------------
    def predict(self, phi, nuisance, input_values=None) -> np.ndarray | None:
        """Model values at every residual row, or None if the model diverged."""
        try:
            sc = self.scenario_for(phi)
        except ParameterError:
            return None
        self.evaluations += 1
        ps, pd = sc.structure.to_array(), drive_array(sc.drive)
        run = sc.model.kernels.run
        sched_t, sched_v, slices = self._schedule if input_values is None else self.schedule(input_values)
        base = sc.initial_state()
        rec = self._record
        for k, seg in enumerate(self.segments):
            s0 = base.copy()
            s0[self.nuisance_states] = nuisance[k]
            sl = slices[k]
            _, s, _, _, _, n, status = run(s0, seg.start, self.dt, self.steps[k], self.stride, sched_t[sl],
                                           sched_v[sl], ps, pd)
            a, b = self.rec_offsets[k], self.rec_offsets[k + 1]
            if status != 0 or n != b - a:
                return None
            rec[a:b] = s
        if self._on_grid:  # every stamp is a recorded instant: read it off
            pred = rec[self.idx4[:, 0], self.row_column]
        else:
            pred = np.einsum("ij,ij->i", rec[self.idx4, self.row_column[:, None]], self.w4)
        if not np.all(np.isfinite(pred)):
            return None
        return pred

    def schedule(self, values):
        """``(times, values, slices)``: the kernel's input schedule for input samples
        ``values`` at the input stamps, and each segment's slice of it.

        The schedule is piecewise linear between samples; samples inside a straight run
        (every sample of a hold after total-variation conditioning) are dropped, which
        leaves the same function with a handful of knots, and each segment gets only the
        knots around it: the kernels look the input up at every RK4 stage, at 230 ns a
        step with a few knots against 400 ns with 10,000."""
        t = self.input_time
        v = np.ascontiguousarray(values, dtype=np.float64)
        if v.size > 2:
            slope = np.diff(v) / np.diff(t)
            tol = 1e-12 * (float(np.max(np.abs(slope))) + 1e-300)
            keep = np.ones(v.size, bool)
            keep[1:-1] = np.abs(np.diff(slope)) > tol
            t, v = t[keep], v[keep]
        t = np.ascontiguousarray(t)
        v = np.ascontiguousarray(v)
        slices = []
        for seg in self.segments:
            lo = max(0, int(np.searchsorted(t, seg.start, "right")) - 1)
            hi = min(t.size, int(np.searchsorted(t, seg.end + self.stride * self.dt * 4, "left")) + 1)
            slices.append(slice(lo, max(hi, lo + 1)))
        return t, v, slices

    def propagate(self, phi, nuisance, k: int) -> np.ndarray | None:
        """The restarted states at the start of segment ``k + 1``, integrated from segment
        ``k``'s start (its last RK4 step shortened to land on the instant), or None."""
        sc = self.scenario_for(phi)
        seg, nxt = self.segments[k], self.segments[k + 1]
        n = max(1, int(math.ceil((nxt.start - seg.start) / self.dt - 1e-9)))
        dt = (nxt.start - seg.start) / n
        s0 = sc.initial_state()
        s0[self.nuisance_states] = nuisance[k]
        sched_t, sched_v, slices = self._schedule
        sl = slice(slices[k].start, slices[k + 1].stop)
        _, s, _, _, _, m, status = sc.model.kernels.run(s0, seg.start, dt, n, n, sched_t[sl], sched_v[sl],
                                                        sc.structure.to_array(), drive_array(sc.drive))
        if status != 0 or m != 2:
            return None
        return s[1][self.nuisance_states]

    def segment_misfit(self, r) -> np.ndarray:
        """Mean squared weighted residual of each segment (about 1 where the model follows
        the data)."""
        return np.array([float(np.mean(r[rows] ** 2)) if rows.stop > rows.start else 0.0 for rows in self.seg_rows])

    def residuals(self, phi, nuisance, input_values=None) -> np.ndarray | None:
        """Weighted residuals (model + offset - measured) / sigma, or None if the model diverged."""
        pred = self.measured_prediction(phi, nuisance, input_values)
        if pred is None:
            return None
        return (pred - self.measured) / self.sigma_rows
