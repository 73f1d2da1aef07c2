"""Machine timing: the supervisor commanding a drive that waits for nobody.

In the twin's lockstep the motor waits for the supervisor's status of every control
instant, so every decision lands at the same simulated instant.  A machine runs on its own
clock.  :class:`MachineSupervisor` wraps the same :class:`~.supervisor.Supervisor` for it
(ROS-free; ``supervisor_node`` with ``timing: machine`` is its plumbing, and the ROS-free
loop :func:`~.harness.run_machine` runs it too):

* **decisions on measured time**: each detector status (one per control period of the
  *measurements*, stamped with the instant its block ends) is one tick of the supervisor
  at that measured instant, with the applied command the status carries (the measured
  terminal voltage).  A late, lost or jittered sample changes a decision only by what it
  measured: the supervisor's timers (dwell, settle, attempt times) run on the
  measurements' clock, not on when a message happened to arrive;
* **a heartbeat on the control clock**: every control period of its own clock (wall
  time, or ``/clock`` with ``use_sim_time``) the supervisor sends its present command
  (:meth:`MachineSupervisor.heartbeat`), the value of its last command profile at that
  instant (:class:`CommandSchedule`: a ramp is sent as the ramp's present value, period by
  period).  It never waits for the machine; the drive's watchdog takes a silent supervisor
  to its safe command;
* **stale measurements**: no detector status for ``detector_timeout`` s of the control
  clock is a tick without one (the supervisor's ``stale``: ramps stopped, the present
  voltage held), repeated once per ``detector_timeout`` while it lasts;
* **what it measures of the link**: the sensors' age at each status (its clock minus the
  status's stamp: the sensors' delay, the detector's wait and the delivery) and the
  command latency (from a command step's heartbeat to the first measurement of the
  drive's terminal voltage halfway to it).

Before any target it holds what the drive does: ``idle_command`` if given, else the first
measured terminal voltage.  Times are s on the control clock (``now``) and s of measured
time (status times); stamps of both must come from the same clock for the ages to mean
anything (one host's system clock, or ``/clock``).
"""
from __future__ import annotations

import math

import numpy as np

from ..physics.parameter_set import ParameterError
from .detector import CaptureStatus
from .supervisor import Command, Supervisor

__all__ = ["CommandSchedule", "MachineSupervisor"]


class CommandSchedule:
    """A command profile ``[t0, v0, t1, v1, ...]`` (times relative to its start) played out
    on a clock: the value at any instant (held before and after), V or N·m."""

    def __init__(self, value: float = math.nan):
        self._t = np.array([0.0])
        self._v = np.array([float(value)])
        self.start = 0.0

    def set(self, command: Command, start: float) -> None:
        """Play ``command`` from ``start`` (s on the clock)."""
        pts = np.asarray(command.points, dtype=float)
        self._t, self._v, self.start = pts[0::2], pts[1::2], float(start)

    def hold(self, value: float, start: float) -> None:
        self.set(Command.step(value), start)

    def value(self, now: float) -> float:
        return float(np.interp(now - self.start, self._t, self._v))

    @property
    def final(self) -> float:
        return float(self._v[-1])


class MachineSupervisor:
    """The supervisor in machine timing (module docstring).

    Parameters
    ----------
    supervisor : Supervisor
    control_period : float
        s: the heartbeat's period on the control clock.
    detector_timeout : float
        s of the control clock without a detector status before the supervisor holds.
    idle_command : float, optional
        V (N·m) sent before any decision; NaN or None: the first measured terminal voltage.
    step_threshold : float
        A command change of more than this fraction of the supply limit is a step whose
        latency is measured.
    """

    def __init__(self, supervisor: Supervisor, control_period: float = 0.02, detector_timeout: float = 2.0,
                 idle_command: float | None = None, step_threshold: float = 0.02):
        for name, v in (("control_period", control_period), ("detector_timeout", detector_timeout)):
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be > 0 s, got {v!r}")
        self.supervisor = supervisor
        self.control_period = float(control_period)
        self.detector_timeout = float(detector_timeout)
        self.schedule = CommandSchedule()
        self._idle = None if idle_command is None or not math.isfinite(idle_command) else float(idle_command)
        if self._idle is not None:
            self.schedule.hold(self._idle, 0.0)
        self._step = float(step_threshold) * supervisor.settings.max_voltage
        #: s on the control clock at which the newest status arrived (None: none yet)
        self.status_arrived = None
        #: s of measured time of the newest status
        self.measured_time = math.nan
        #: s: the sensors' age at the newest status (its arrival minus its stamp)
        self.sensor_age = math.nan
        #: s: the last measured command latency (step sent -> drive halfway there), NaN: none yet
        self.command_latency = math.nan
        self._stale_ticked = None
        self._sent = math.nan        # the value the last heartbeat sent
        self._step_pending = None    # (sent at, from, to) of a step whose latency is awaited
        self.heartbeats = 0

    @property
    def status(self):
        return self.supervisor.status

    def on_status(self, status: CaptureStatus, now: float, stamp: float | None = None) -> Command | None:
        """A detector status arrived at ``now`` (s, control clock), of measured time
        ``status.time`` (s) and absolute ``stamp`` (s on the control clock's time base:
        for the sensor age and the latency; default ``status.time``).  One tick of the
        supervisor on the measurement; returns the command it decided, if any (already
        in the schedule the heartbeat plays)."""
        stamp = status.time if stamp is None else float(stamp)
        self.status_arrived, self.measured_time = float(now), float(status.time)
        self.sensor_age = float(now) - stamp
        self._stale_ticked = None
        applied = float(status.command)
        if not self.schedule_known and math.isfinite(applied):
            self.schedule.hold(applied, now)  # before any decision, hold what the drive does
            self._sent = applied
        if self._step_pending is not None and math.isfinite(applied):
            sent_at, v_from, v_to = self._step_pending
            if stamp >= sent_at and abs(applied - v_from) >= 0.5 * abs(v_to - v_from):
                self.command_latency = stamp - sent_at
                self._step_pending = None
        cmd = self.supervisor.tick(status.time, status, applied)
        if cmd is not None:
            self.schedule.set(cmd, now)
        self._report()
        return cmd

    def _report(self) -> None:
        st = self.supervisor.status
        st.sensor_age, st.command_latency = self.sensor_age, self.command_latency

    @property
    def schedule_known(self) -> bool:
        return self._idle is not None or math.isfinite(self.schedule.final)

    def heartbeat(self, now: float) -> float | None:
        """The command to send at ``now`` (s, control clock), every control period; None
        before anything is known (no idle command, no measurement yet).  A detector silent
        for ``detector_timeout`` s makes the supervisor hold (once per timeout)."""
        if self.status_arrived is not None:
            silent = now - self.status_arrived
            last = self._stale_ticked if self._stale_ticked is not None else self.status_arrived
            if silent >= self.detector_timeout and now - last >= self.detector_timeout:
                self._stale_ticked = now
                measured = self.measured_time + silent
                cmd = self.supervisor.tick(measured, None, self._sent if math.isfinite(self._sent) else 0.0)
                if cmd is not None:
                    self.schedule.set(cmd, now)
        if not self.schedule_known:
            return None
        value = self.schedule.value(now)
        if math.isfinite(self._sent) and abs(value - self._sent) > self._step and self._step_pending is None:
            self._step_pending = (float(now), self._sent, value)
        self._sent = value
        self.heartbeats += 1
        self._report()
        return value
