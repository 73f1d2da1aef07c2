"""Online detection of resonance capture: the logic of the ``capture_detector_node``.

The detector takes the samples of the twin's state topics (``motor/state``,
``rotor/state``, ``rotor/whirl``) one control period at a time (:class:`SampleBlock`)
and keeps a :class:`CaptureStatus`: a state, the kind of Sommerfeld effect and the
zone, with the evidence that decided them.

Evidence (all from the block history, SI units)

* **speed deficit**: the measured (reported) speed against a vibration-free twin of the
  drive (:class:`~sommer_twin.supervision.reference.FreeRunningModel`) fed the same
  applied command.  ``speed_ratio`` = speed / free speed; captured runs sit below the
  capture rule's ``capture_ratio`` (0.9);
* **stagnation** (``closing``): the speed's rate of change (a regression over the
  window) against the acceleration the drive's own torque would give a rigid rotor at
  this speed, (T - b w) / J from the electromagnetic torque T estimated from the measured
  current with the model's drive constants (k_m i; k_m (V - k_m w) / R for a static
  motor; the command for a torque source): the fraction of
  the net drive torque that still accelerates the rotor.  A held rotor is near 0 (the
  vibration takes the rest), a free or merely slow one near 1; no lag, whatever the
  drive's time constant;
* **whirl amplitude and growth**: radius (m) or |twist| (rad) and d ln(amplitude)/dt
  (1/s) over 1 s;
* **whirl frequency against spin**: the precession rate of the (x, y) orbit (or the
  oscillation frequency of the twist) over the drive-shaft speed: ~1 for a synchronous
  (first-kind, forced or second-kind parametric) whirl, ~omega_n/Omega < 1 for the
  sub-synchronous whirl of the third kind, 2 in the Cardan line's Zone A;
* **power balance**: the electromagnetic power k_m i w (T w for a torque drive) minus the
  drive's own losses (spin damping b w^2 and the rotor's kinetic-energy change): the
  power the vibration swallows, as a fraction of the input power V i.

States and what decides them (docs/supervision.md has the reasoning)

``captured``    the speed is held: below ``capture_ratio`` x the free speed within
                ``zone_margin`` of a predicted zone's band (a deficit far from every
                zone is the model's error -- more damping, less gain -- not a capture),
                or sitting in a predicted zone, between its low edge and its capture speed,
                while the drive asks for more (looser bounds on the next two); *and*
                not closing the gap (stagnant) *and* the vibration takes a real share of
                the power -- for ``confirm_time`` s without a break.  The zone is the
                predicted one that holds the speed; its kind is the zone's.
``escaping``    after ``captured`` (or ``approaching``): the speed rises out of the zone
                closing the gap at more than ``escape_closing`` of the free rate.
``escaped``     after ``escaping``: above the zone with the deficit gone.
``approaching`` the free speed lies in or past a zone the measured speed has not
                reached yet and the speed is within ``approach_margin`` below it (or the
                whirl grows near a zone): a capture is possible.
``none``        otherwise.

The evidence of one period is computed in one compiled call
(:mod:`~sommer_twin.supervision.detector_kernels`); the states are decided here.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np

from ..analyses.zones import ZonePrediction, predict_zones
from ..interface.status import CAPTURE_FORMATS, CAPTURE_KEYS, CAPTURE_PARSES
from ..physics.parameter_set import ParameterError
from .detector_kernels import INDUCTIVE_MOTOR, STATIC_MOTOR, TORQUE_SOURCE, period_evidence
from .reference import FreeRunningModel

__all__ = ["DetectorSettings", "SampleBlock", "CaptureStatus", "CaptureDetector", "STATES", "LEVELS"]

STATES = ("none", "approaching", "captured", "escaping", "escaped")
#: DiagnosticStatus level of each state (0 OK, 1 WARN, 2 ERROR)
LEVELS = {"none": 0, "approaching": 1, "captured": 2, "escaping": 1, "escaped": 0}


@dataclass(frozen=True)
class DetectorSettings:
    """Thresholds of the detector (dimensionless unless a unit is given)."""

    capture_ratio: float = 0.9   #: speed / free speed below this is a deficit (the capture rule's)
    at_zone: float = 0.02        #: |speed - zone capture speed| / capture speed counted as "at the zone"
    stagnant_closing: float = 0.15  #: closing (fraction of the drive's free acceleration) below which the speed is held
    escape_closing: float = 0.4  #: closing above which a held rotor is escaping
    vibration_power: float = 0.1  #: share of the input power the vibration must take
    confirm_time: float = 0.4    #: s the capture conditions must hold
    window: float = 1.0          #: s of history for rates, growth and frequency (at least tau/4)
    approach_margin: float = 0.12  #: fraction below a zone's speed that counts as approaching
    growth_rate: float = 0.5     #: 1/s whirl growth that counts as an instability near a zone
    zone_margin: float = 0.1     #: a speed deficit is a capture only within this fraction of a predicted band

    def __post_init__(self):
        for name in ("capture_ratio", "at_zone", "stagnant_closing", "escape_closing", "vibration_power",
                     "approach_margin", "zone_margin"):
            v = getattr(self, name)
            if not (0.0 < v < 1.0):
                raise ParameterError(f"detector {name} must be in (0, 1), got {v!r}")
        for name in ("confirm_time", "window", "growth_rate"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(f"detector {name} must be > 0, got {v!r}")


@dataclass
class SampleBlock:
    """The measured samples of one control period, one row per sample instant (SI).

    ``joint_speed`` has one column per spin joint of ``rotor/state`` (drive shaft first);
    ``whirl`` one column per whirl coordinate of ``rotor/whirl``.  What a rig measures:
    no torque (the detector estimates it from the current and the model's drive constants, Eq. 3,
    17, 25: :func:`~.detector_kernels.period_evidence`).
    """

    time: np.ndarray        #: s
    command: np.ndarray     #: V (or N·m for a torque drive), the terminal voltage (applied command)
    current: np.ndarray     #: A (0 for a torque drive)
    joint_speed: np.ndarray  #: rad/s, (n, n_joints)
    whirl: np.ndarray       #: m or rad, (n, n_whirl)

    def __len__(self):
        return self.time.size


#: the status's fields in the order of their keys (capture/status's values)
capture_fields = operator.attrgetter(*CAPTURE_KEYS)


@dataclass
class CaptureStatus:
    """What the detector says at one instant (its evidence included; SI units).  The
    fields after ``time`` are in the order of their keys on ``capture/status``
    (:data:`~sommer_twin.interface.status.CAPTURE_KEYS`)."""

    time: float
    state: str = "none"
    kind: str = ""              #: "first", "second", "third" or "" (no zone)
    zone: str = ""              #: zone name, e.g. "1BW", "parametric", "B"
    zone_low: float = math.nan  #: rad/s
    zone_high: float = math.nan  #: rad/s (inf: unbounded)
    speed: float = math.nan     #: rad/s, reported speed (block mean)
    mean_speed: float = math.nan  #: rad/s, reported speed over the detector's window
    free_speed: float = math.nan  #: rad/s, vibration-free twin
    speed_ratio: float = math.nan
    closing: float = math.nan   #: speed rate / the drive's free acceleration (T - b w) / J
    acceleration: float = math.nan  #: rad/s^2
    whirl: float = math.nan     #: m or rad, amplitude over the block
    whirl_growth: float = math.nan  #: 1/s
    whirl_frequency_ratio: float = math.nan  #: whirl (precession) frequency / drive-shaft speed
    command: float = math.nan   #: V (or N·m), the applied command at the instant
    input_power: float = math.nan  #: W
    vibration_power: float = math.nan  #: W
    since: float = 0.0          #: s, when the present state began
    reason: str = ""

    @property
    def level(self) -> int:
        return LEVELS[self.state]

    def values(self) -> dict:
        """Key values for diagnostic_msgs/KeyValue (strings, SI units in the keys:
        :data:`~sommer_twin.interface.status.CAPTURE_KEYS`)."""
        return dict(zip(CAPTURE_KEYS.values(), self.value_strings()))

    def value_strings(self) -> list:
        """The values of :meth:`values`, in the keys' order (each by its key's format,
        :data:`~sommer_twin.interface.status.CAPTURE_FORMATS`: what the node encodes)."""
        return [fmt(x) for fmt, x in zip(CAPTURE_FORMATS, capture_fields(self))]

    @property
    def message(self) -> str:
        """One line: state, kind and zone (the DiagnosticStatus message)."""
        if not self.zone:
            return self.state
        hi = "inf" if math.isinf(self.zone_high) else f"{self.zone_high:.1f}"
        return f"{self.state}: {self.kind} kind, {self.zone} {self.zone_low:.1f}-{hi} rad/s"

    @classmethod
    def from_values(cls, time: float, values: dict) -> "CaptureStatus":
        """Rebuild a status from its :meth:`values` (as ``capture/status`` carries them)."""
        return cls.from_fields(time, [parse(values.get(key)) for key, parse in zip(CAPTURE_KEYS.values(),
                                                                                    CAPTURE_PARSES)])

    @classmethod
    def from_fields(cls, time: float, fields) -> "CaptureStatus":
        """A status from its fields in the keys' order (what
        :data:`~sommer_twin.interface.status.CAPTURE_PARSES` make of the values)."""
        return cls(time, *fields)

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items()}
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return d


#: columns of the detector's history: one row per control period
_T, _SPEED, _FREE, _LOGWHIRL, _ANGLE, _DRIVE, _PIN, _PEM, _TORQUE = range(9)


class _Now:
    """Named view of the newest history row."""

    __slots__ = ("t", "speed", "free", "whirl", "p_in")

    def __init__(self, row):
        row = row.tolist()
        self.t, self.speed, self.free = row[_T], row[_SPEED], row[_FREE]
        self.whirl, self.p_in = math.exp(row[_LOGWHIRL]), row[_PIN]



class CaptureDetector:
    """Feed :meth:`update` one :class:`SampleBlock` per control period; read the status.

    Parameters
    ----------
    scenario : Scenario
        The twin's scenario (its own parameters give the zones and the free twin).
    exchange_step : float
        Exchange interval h in s (sample spacing).
    settings : DetectorSettings, optional
    zones : ZonePrediction, optional
        Precomputed :func:`~sommer_twin.analyses.zones.predict_zones` of ``scenario``.
    """

    def __init__(self, scenario, exchange_step: float, settings: DetectorSettings | None = None,
                 zones: ZonePrediction | None = None):
        self.scenario = scenario
        self.settings = settings or DetectorSettings(capture_ratio=scenario.settings.capture_ratio)
        self.zones = zones if zones is not None else predict_zones(scenario)
        self.reference = FreeRunningModel(scenario, exchange_step)
        model = scenario.model
        self.reported_joint = next(j for j, (_, w) in enumerate(model.spin_joint_index)
                                   if w == model.reported_speed_index)
        self.planar = len(model.whirl_names) >= 2
        st = scenario.structure
        self.inertia, self.damping = float(st.spin_inertia), float(st.spin_damping_coefficient)
        d = scenario.drive  # how the drive torque is estimated from what a rig measures (the kernel)
        self._drive_kind = (TORQUE_SOURCE if d is None else STATIC_MOTOR if d.inductance == 0.0
                            else INDUCTIVE_MOTOR)
        self._km = float(d.torque_constant) if d is not None else 0.0
        self._resistance = float(d.resistance) if d is not None else 1.0
        #: s of history for the rates: the settings' window, longer for a slow drive (a
        #: eighth of its time constant) so noise does not look like acceleration
        self.window = max(self.settings.window, 0.125 * self.reference.time_constant)
        self.status = CaptureStatus(time=0.0)
        self._row = np.zeros(9)   # the newest history row, filled by _block_row
        self._evidence = np.zeros(6)  # the window's rates, filled by _window_evidence
        self._hist = None  # block summaries of the window, oldest first (grows as needed)
        self._rows = 0
        self._started = False
        self._angle = 0.0
        self._last_xy = None
        self._twist_sign = 0
        self._hold_since = None
        self._release_since = None
        self._leave_since = None
        self._zone = None
        self.transitions: list[CaptureStatus] = []

    # -- evidence ----------------------------------------------------------------------------
    def update(self, block: SampleBlock) -> CaptureStatus:
        """Take one control period of samples; return the status at its last instant."""
        if len(block) == 0:
            return self.status
        first = not self._started
        ref = self.reference
        if first:
            ref.reset(float(block.joint_speed[0, self.reported_joint]), float(block.current[0]),
                      float(block.command[0]))
            self._started = True
        if self._hist is None:
            self._hist = np.empty((256, 9))
        elif self._rows == self._hist.shape[0]:  # full: twice the room (a long window of short blocks)
            self._hist = np.concatenate([self._hist, np.empty_like(self._hist)])
        has_last = self._last_xy is not None
        # one array type for the kernel whatever the caller holds (a node's blocks are read-only
        # column views of a message, one row first, then strided): each other layout or flag is
        # a numba specialization of its own, compiled -- seconds, on a cold cache -- at first use
        time_, command, current, joint_speed, whirl = (np.require(a, np.float64, ("C", "W")) for a in (
            block.time, block.command, block.current, block.joint_speed, block.whirl))
        rows, u_last, last_xy, twist_sign, finite = period_evidence(
            time_, command, current, joint_speed, whirl, self.reported_joint,
            self._drive_kind, self._km, self._resistance, ref.x, ref.phi, ref.gamma0, ref.gamma1,
            float(block.command[0]) if ref.last_command is None else ref.last_command, first, self.planar, has_last,
            self._last_xy if has_last else 0.0, self._twist_sign, self._angle, self._hist, self._rows,
            self.window, self.damping, self.inertia, self._row, self._evidence)
        if not finite:
            raise FloatingPointError("reference model became non-finite")
        ref.stepped_to(u_last)
        self._rows = rows
        self._angle = float(self._row[4])
        if self.planar:
            self._last_xy = last_xy
        else:
            self._twist_sign = twist_sign
        self.status = self._decide(self._hist[rows - 1])
        self.status.command = float(block.command[-1])
        return self.status

    @property
    def history(self) -> np.ndarray:
        """Block summaries in the window (rows: t, speed, free speed, log whirl, angle,
        drive speed, input power, electromagnetic power, torque)."""
        return self._hist[:self._rows] if self._hist is not None else np.empty((0, 9))

    def _decide(self, row: np.ndarray) -> CaptureStatus:
        s, z = self.settings, self.zones
        acc, free_acc, growth, freq_ratio, p_vib, mean_speed = self._evidence.tolist()
        p = _Now(row)
        ratio = p.speed / p.free if p.free > 1e-9 else math.nan
        closing = acc / free_acc if math.isfinite(acc) and math.isfinite(free_acc) and free_acc > 1e-9 else math.nan
        vib_share = p_vib / p.p_in if p.p_in > 1e-9 and math.isfinite(p_vib) else math.nan
        prev = self.status
        state, reason, zone = prev.state, prev.reason, self._zone

        # where is the speed, and which zone could hold it
        at = None  # held where a zone holds a rotor: from its low edge up to its capture speed
        for zz in z.zones:
            lo, top = min(zz.low, zz.capture_speed) * (1 - s.at_zone), zz.capture_speed * (1 + s.at_zone)
            if lo <= p.speed <= top and p.free > top:
                at = zz
        holding = z.zone_at(p.speed, s.at_zone)
        # a deficit near no predicted zone is the model's error (more damping, less gain), not a capture
        deficit = math.isfinite(ratio) and ratio < s.capture_ratio and z.zone_at(p.speed, s.zone_margin) is not None
        # at a predicted capture speed the analyses back the evidence: a looser stagnation bound
        bound = s.stagnant_closing * (1.6 if at is not None else 1.0)
        held = (deficit or at is not None) and math.isfinite(closing) and closing < bound
        # ... and a smaller share of the power (Zone B's torque drive loses 8 % to the twist)
        swallowing = math.isfinite(vib_share) and vib_share > s.vibration_power * (0.6 if at is not None else 1.0)
        h, rows = self._hist, self._rows
        full = rows >= 3 and p.t - h[0, _T] >= self.window * 0.95
        capture_now = full and held and swallowing

        if capture_now:
            if self._hold_since is None:
                self._hold_since = p.t
        else:
            self._hold_since = None

        rising = math.isfinite(closing) and acc > 0 and closing > s.stagnant_closing
        ahead = [zz for zz in z.zones if p.free >= zz.low * (1 - s.at_zone)
                 and zz.low * (1 - s.approach_margin) <= p.speed <= zz.high]
        unstable = holding is not None and math.isfinite(growth) and growth > s.growth_rate and p.whirl > 0
        if capture_now and p.t - self._hold_since >= s.confirm_time - 1e-9:
            self._release_since = None
            if state != "captured":
                zone = at or holding or z.zone_at(p.speed, 0.1)  # a violent whirl moves the mean speed
                why = f"speed ratio {ratio:.3f}" if deficit else f"held at {zone.capture_speed:.1f} rad/s"
                state = "captured"
                reason = (f"{why}, accelerating at {closing:.2f} of the drive's free rate, vibration takes "
                          f"{vib_share:.0%} of {p.p_in:.0f} W")
        elif state == "captured":
            out_of_hold = zone is None or p.speed > zone.capture_speed * (1 + s.at_zone)
            if rising and closing > s.escape_closing and out_of_hold:
                state, reason = "escaping", f"speed rising at {acc:.1f} rad/s^2 ({closing:.2f} of the drive's free rate)"
            elif not held and not rising:
                # released (e.g. a voltage dip): only once it lasts, so noise does not toggle it
                if self._release_since is None:
                    self._release_since = p.t
                elif p.t - self._release_since >= s.confirm_time - 1e-9:
                    state, reason, zone = "none", "speed released", None
            else:
                self._release_since = None
        elif state == "escaping":
            past = zone is None or p.speed > zone.high or (math.isfinite(ratio) and ratio >= s.capture_ratio)
            if past:
                state, reason = "escaped", f"past {zone.name if zone else 'the zone'} at {p.speed:.1f} rad/s, " \
                                           f"speed ratio {ratio:.3f}"
            elif math.isfinite(acc) and acc < 0:
                state, reason, zone = "none", "fell back", None
        if state not in ("captured", "escaping"):
            if state == "escaped":  # a zone left behind is not ahead any more
                ahead = [zz for zz in ahead if zz is not zone]
            if state == "escaped" and zone is not None and not ahead and p.speed > zone.low * (1 - s.approach_margin):
                pass  # stays escaped while past (or just around) the zone it left
            elif ahead or unstable:
                self._leave_since = None
                new_zone = ahead[0] if ahead else holding
                if state != "approaching" or new_zone is not zone:
                    reason = (f"free speed {p.free:.1f} rad/s beyond {new_zone.name} at {new_zone.low:.1f} rad/s"
                              if ahead else f"whirl growing at {growth:.2f}/s in {new_zone.name}")
                state, zone = "approaching", new_zone
            elif state == "approaching":
                # a speed rippling across a zone's edge (the Cardan line's) would toggle it
                # every few exchanges: leave only once it has been clear for confirm_time
                if self._leave_since is None:
                    self._leave_since = p.t
                elif p.t - self._leave_since >= s.confirm_time - 1e-9:
                    state, reason, zone = "none", "", None
            elif state != "none":
                state, reason, zone = "none", "", None

        if state != "approaching":
            self._leave_since = None
        self._zone = zone if state != "none" else None
        since = prev.since if state == prev.state else p.t
        status = CaptureStatus(
            time=p.t, state=state,
            kind=zone.kind if zone is not None and state != "none" else "",
            zone=zone.name if zone is not None and state != "none" else "",
            zone_low=zone.low if zone is not None and state != "none" else math.nan,
            zone_high=zone.high if zone is not None and state != "none" else math.nan,
            speed=p.speed, mean_speed=mean_speed, free_speed=p.free, speed_ratio=ratio, closing=closing, acceleration=acc,
            whirl=p.whirl, whirl_growth=growth, whirl_frequency_ratio=freq_ratio, input_power=p.p_in,
            vibration_power=p_vib, reason=reason, since=since)
        if state != prev.state:
            self.transitions.append(status)
        return status
