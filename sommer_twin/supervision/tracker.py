"""The supervisor's speed tracker: a PI controller on the measured speed, and the drive's gain it learns.

From the end of a boost (or at once when no zone is in the way) :class:`SpeedTracker`
follows a reference ramp from the present speed to the goal over ``ramp_time`` drive time
constants, then holds the goal.  Its command is

    u = feedforward(ref) + slope(ref) tau d ref/dt + Kp (ref - speed) + integral,

the feedforward being the model's hold command of ``ref / gain`` -- the model's steady
command curve (:meth:`~sommer_twin.analyses.zones.ZonePrediction.hold_command`) corrected
by the drive's **gain**, the measured speed over the model's speed for the command.  The
gain is estimated from a free run at the start of tracking and learned while the rotor
holds a goal free and settled; proportional and integral action (Kp = ``control_gain`` x
the hold slope, reset time = the drive's time constant) take out the rest of what the
model gets wrong.  The command stays within ``command_range`` of the feedforward, the
integral held where it saturates.

Speeds rad/s, commands V (or N·m), times s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["SpeedTracker", "Reference"]


@dataclass
class Reference:
    """One tracking run: a ramp from ``start`` at ``t0`` to the goal over ``ramp`` s."""

    t0: float          #: s
    start: float       #: rad/s
    goal: float        #: rad/s
    ramp: float        #: s
    integral: float    #: V (N·m): the PI's integral
    command: float     #: V (N·m): the last command computed

    def at(self, now: float) -> tuple[float, float]:
        """(reference speed rad/s, its rate rad/s^2) at ``now``."""
        frac = min(1.0, (now - self.t0) / self.ramp) if self.ramp > 0 else 1.0
        rate = (self.goal - self.start) / self.ramp if frac < 1.0 else 0.0
        return self.start + (self.goal - self.start) * frac, rate


class SpeedTracker:
    """The PI speed controller and the drive gain it learns (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The model (its vibration-free speed for a command).
    zones : ZonePrediction
        The model's zones: their ``hold_command`` is the feedforward.
    settings : SupervisorSettings
    tau : float
        s: the drive's time constant (the model's).
    """

    def __init__(self, scenario, zones, settings, tau: float):
        self.scenario = scenario
        self.zones = zones
        self.settings = settings
        self.tau = float(tau)
        #: the gain in use: measured speed / the model's speed for the applied command
        self.gain = 1.0
        #: the gain learned while holding a goal free and settled (None: not yet)
        self.measured_gain: float | None = None
        #: the present tracking run (None: not tracking)
        self.reference: Reference | None = None

    # -- the model, corrected by the gain ---------------------------------------------------------
    def hold_command(self, speed: float) -> float:
        """The model's steady command (V or N·m) for ``speed`` rad/s, capped at max_voltage."""
        return min(self.zones.hold_command(max(speed, 1e-6)), self.settings.max_voltage)

    def feedforward(self, speed: float) -> float:
        """The model's hold command for ``speed`` corrected by the gain."""
        return self.hold_command(speed / self.gain)

    def slope(self, speed: float) -> float:
        """d command / d speed of the corrected hold curve at ``speed`` (V·s/rad, > 0)."""
        d = max(0.01 * speed, 0.05)
        lo, hi = self.feedforward(max(speed - d, 1e-3)), self.feedforward(speed + d)
        slope = (hi - lo) / (2 * d) if speed > d else hi / (speed + d)
        return slope if slope > 0 and math.isfinite(slope) else self.hold_command(speed + 1.0) / (speed + 1.0)

    def model_speed(self, command: float, near: float) -> float:
        """The speed the model holds with ``command`` (the hold curve inverted near ``near``)."""
        w = max(near, 1e-3)
        for _ in range(8):
            f = self.hold_command(w) - command
            d = max(0.005 * w, 0.05)
            df = (self.hold_command(w + d) - self.hold_command(max(w - d, 1e-3))) / (2 * d)
            if not (df > 0 and math.isfinite(df)):
                return math.nan
            step = f / df
            w = max(w - step, 1e-3)
            if abs(step) < 1e-6 * w:
                break
        return w

    def planning_gain(self) -> float:
        """The gain a plan should count on: the learned one, else the one in use."""
        return self.measured_gain if self.measured_gain is not None else self.gain

    # -- the gain ---------------------------------------------------------------------------------
    def learn_gain(self, speed: float, command: float) -> None:
        """The rotor runs free and steady at ``speed`` with ``command``: keep the ratio to the
        model's speed for that command (used from the next tracking run on)."""
        model = self.model_speed(command, speed)
        if math.isfinite(model) and model > 0:
            lo, hi = self.settings.gain_limits
            self.measured_gain = min(hi, max(lo, speed / model))

    def estimate_gain(self, det, dwelled: bool) -> None:
        """At the start of a tracking run: take the learned gain, or estimate one from a free
        run -- after a dwell at the boost (the rotor ran free past the zone), or once the
        free reference has settled on the command: the speed over the model's free run."""
        if self.measured_gain is not None:
            self.gain = self.measured_gain
        if not (det.state in ("none", "escaped") and math.isfinite(det.speed_ratio)
                and math.isfinite(det.free_speed) and det.free_speed > 0 and math.isfinite(det.command)):
            return
        steady = self.scenario.vibration_free_speed(det.command)
        growing = math.isfinite(det.whirl_growth) and det.whirl_growth > 0.0
        settled = math.isfinite(steady) and abs(det.free_speed - steady) < self.settings.free_settled * steady
        if not growing and (settled or dwelled):
            lo, hi = self.settings.gain_limits
            self.gain = min(hi, max(lo, det.speed_ratio if dwelled and not settled else
                                    det.speed / self.model_speed(det.command, det.speed)))

    # -- tracking ---------------------------------------------------------------------------------
    def start(self, now: float, start: float, goal: float, applied: float, bumpless: bool) -> Reference:
        """Begin a tracking run from ``start`` to ``goal`` (rad/s) at ``now``.  ``bumpless``:
        on the way up from a boost that levelled off below the goal, take over from the
        command it needed there (the integral starts at its excess over the feedforward) --
        it says more about the machine than the model's hold."""
        ramp = self.settings.drive_time(self.settings.ramp_time, self.tau)
        integral = applied - self.feedforward(start) if bumpless and math.isfinite(applied) and \
            applied > self.feedforward(start) else 0.0
        self.reference = Reference(now, start, goal, ramp, integral, applied)
        return self.reference

    def stop(self) -> None:
        """Not tracking (a boost or a dip commands the drive)."""
        self.reference = None

    @property
    def active(self) -> bool:
        return self.reference is not None

    def ramp_done(self, now: float) -> bool:
        """Has the reference reached the goal (the ramp is over)?"""
        r = self.reference
        return r is not None and now - r.t0 >= r.ramp

    def step(self, now: float, speed: float, applied: float, period: float) -> float | None:
        """One PI step at ``now`` on the measured ``speed`` (rad/s) with ``applied`` the
        motor's applied command: the new command, or None when it differs from ``applied``
        by less than ``command_resolution``."""
        s, r = self.settings, self.reference
        ref, rate = r.at(now)
        speed = speed if math.isfinite(speed) else ref
        slope = self.slope(ref)
        kp = s.control_gain * slope
        ki = kp / max(self.tau, 1e-3)
        error = ref - speed
        ff = self.feedforward(ref)
        integral = r.integral + ki * error * period
        u = ff + slope * self.tau * rate + kp * error + integral
        low, high = s.command_range
        lo, hi = low * ff, min(high * ff + 1e-9, s.max_voltage)
        if u > hi or u < lo:  # anti-windup: keep the integral where the command saturates
            u = min(max(u, lo), hi)
            integral = r.integral
        r.integral = integral
        r.command = u
        if abs(u - applied) <= s.command_resolution * max(1.0, abs(applied)):
            return None
        return u
