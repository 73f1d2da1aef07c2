"""The twin as a free-running machine: the stand-in of a rig, for hardware-in-the-loop runs.

The lockstep twin waits for its supervisor at every control instant; a machine does not.
:class:`StandInMachine` is the machine as a plain object (in the spirit of ros2_control's
mock hardware: the hardware logic without ROS I/O; ``machine_node`` is its plumbing):

* **the plant**: structure and drive integrated together by the monolithic RK4 kernel
  (:class:`~.plant.MonolithicPlant`, at the scenario's own time step, so every sensor
  sample is an exact instant of the plant), advanced to whatever machine time its owner
  asks for (:meth:`StandInMachine.advance_to`) -- a node asks for the wall clock times the
  real-time factor.  Motor and rotor are coupled in memory, as a rig's drive and shaft
  are coupled mechanically: across DDS without a lockstep the physics would depend on
  the scheduler;
* **the drive**: the motor node's own supply (:class:`~sommer_twin.cosim.voltage.
  VoltageSupply`: the machine's supply limit, slew limit, a command taking effect at the
  next step after it arrives), its overspeed trip, and a **command watchdog** as real
  drives and ros2_control's controllers have: once commanded, a drive that hears no
  command for ``command_timeout`` s falls back to ``safe_command`` with an ERROR, and
  takes commands again when they come (before its first command the start-up command
  holds);
* **the sensors** (:class:`RigSensors`): each stream sampled at ``rate_hz`` with a
  uniform stamp jitter, additive Gaussian noise scaled by each field's running RMS (the
  rig bags' model, :mod:`sommer_twin.calibration.rig`; angles get ``noise`` rad),
  dropped samples, and a delivery ``delay``.

The streams carry the twin's field layout (what ``sommer-twin fit`` and the detector's
front-end read): ``motor/state`` joints ``armature`` (position: charge C, velocity:
current A, effort: terminal voltage V) and ``shaft`` (angle rad, speed rad/s, drive torque
N·m); ``rotor/state`` the spin joints (angle rad, speed rad/s; no effort: a rig measures
no load torque); ``rotor/whirl`` the whirl coordinates (position m or rad, velocity).
Times are s of machine time from the start; stamps add the machine clock's ``origin``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..cosim.voltage import OverspeedTrip, SupplyLimits
from ..interface.topics import MOTOR_JOINTS, MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL
from ..physics.parameter_set import ParameterError
from .plant import MonolithicPlant
from .sensors import RunningRms

__all__ = ["RigSensorSettings", "RigSensors", "SensorSample", "StandInMachine", "STREAM_TOPICS"]

#: the three streams a rig publishes, by their twin names
STREAM_TOPICS = (MOTOR_STATE.name, ROTOR_STATE.name, ROTOR_WHIRL.name)


@dataclass(frozen=True)
class RigSensorSettings:
    """A rig's sensors (SI units).

    Attributes
    ----------
    rate_hz : float
        Nominal sample rate of every stream, Hz.
    jitter : float
        s: each sampling instant moves by up to +- this (uniform); 0: on the nominal grid.
    noise : float
        1-sigma additive noise as a fraction of each field's running RMS (angles: rad).
    drop : float
        Probability that a sample is lost (never delivered).
    delay : float
        s from a sample's instant to its delivery.
    seed : int
        Seed of the jitter, noise and drops.
    """

    rate_hz: float = 500.0
    jitter: float = 0.0
    noise: float = 0.0
    drop: float = 0.0
    delay: float = 0.0
    seed: int = 0

    def __post_init__(self):
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 1.0e5):
            raise ParameterError(f"sensor rate must be in [1, 1e5] Hz, got {self.rate_hz!r}")
        if not (math.isfinite(self.jitter) and 0.0 <= self.jitter < 0.5 / self.rate_hz):
            raise ParameterError(f"stamp jitter must be in [0, half a sample period {0.5 / self.rate_hz:g} s), "
                                 f"got {self.jitter!r}")
        if not (math.isfinite(self.noise) and 0.0 <= self.noise < 0.5):
            raise ParameterError(f"sensor noise must be a fraction in [0, 0.5), got {self.noise!r}")
        if not (math.isfinite(self.drop) and 0.0 <= self.drop < 1.0):
            raise ParameterError(f"drop rate must be in [0, 1), got {self.drop!r}")
        if not (math.isfinite(self.delay) and 0.0 <= self.delay <= 10.0):
            raise ParameterError(f"sensor delay must be in [0, 10] s, got {self.delay!r}")

    def describe(self) -> str:
        parts = [f"{self.rate_hz:g} Hz"]
        if self.jitter:
            parts.append(f"+-{self.jitter * 1e3:g} ms jitter")
        parts.append(f"{self.noise:.3g} additive noise" if self.noise else "no noise")
        if self.drop:
            parts.append(f"{self.drop:.3g} dropped")
        parts.append(f"{self.delay * 1e3:g} ms delay" if self.delay else "no delay")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        return {"rate_hz": self.rate_hz, "jitter_s": self.jitter, "noise": self.noise, "drop": self.drop,
                "delay_s": self.delay, "seed": self.seed}


@dataclass
class SensorSample:
    """One message of one stream: delivered at ``deliver`` (s of machine time), stamped
    ``time`` (s, the sampling instant), with JointState's fields (lists, SI)."""

    deliver: float
    stream: str
    time: float
    names: tuple
    position: list
    velocity: list
    effort: list = field(default_factory=list)


class _Stream:
    """One stream's sampling instants, fields and running RMS."""

    def __init__(self, name, names, angle_columns, settings, rng):
        self.name, self.names = name, tuple(names)
        self.settings, self.rng = settings, rng
        self.period = 1.0 / settings.rate_hz
        self.next_j = 0
        self.next_t = 0.0
        self._angle = angle_columns  # (field, column) pairs that are angles
        self._rms: dict = {}  # field -> its running RMS (sensors.RunningRms)

    def instants_until(self, t_end: float) -> list:
        """The sampling instants in [next, t_end] (s), each jittered, in order."""
        out = []
        s = self.settings
        while True:
            nominal = self.next_j * self.period
            t = nominal if (s.jitter == 0 or self.next_j == 0) else nominal + self.rng.uniform(-s.jitter, s.jitter)
            if t > t_end + 1e-12:
                return out
            out.append(t)
            self.next_j += 1

    def noisy(self, fld: str, values: np.ndarray) -> np.ndarray:
        """``values`` (one row per sample) with the additive noise of their columns."""
        noise = self.settings.noise
        if noise <= 0 or values.size == 0:
            return values
        rms = self._rms.setdefault(fld, RunningRms())
        return rms.add_noise(values, noise, self.rng, absolute=[c for f, c in self._angle if f == fld])


class RigSensors:
    """Sample a plant's exact instants the way a rig's sensors do (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The plant (its model's joints and whirl coordinates name the fields).
    settings : RigSensorSettings
    """

    def __init__(self, scenario, settings: RigSensorSettings):
        self.settings = settings
        self.model = scenario.model
        self.torque_drive = scenario.drive is None
        rng = np.random.default_rng(settings.seed)
        m = self.model
        self.streams = {
            MOTOR_STATE.name: _Stream(MOTOR_STATE.name, MOTOR_JOINTS, [("position", 1)], settings, rng),
            ROTOR_STATE.name: _Stream(ROTOR_STATE.name, m.spin_joints,
                                      [("position", j) for j in range(len(m.spin_joints))], settings, rng),
            ROTOR_WHIRL.name: _Stream(ROTOR_WHIRL.name, m.whirl_names,
                                      [("position", j) for j, n in enumerate(m.whirl_names)
                                       if n in ("phi_x", "phi_y", "twist")], settings, rng),
        }
        self._rng = rng
        self._spin_angle = [a for a, _ in m.spin_joint_index]
        self._spin_speed = [w for _, w in m.spin_joint_index]
        self._whirl = list(m.whirl_index)
        self._whirl_rate = list(m.whirl_rate_index)
        #: whirl coordinates whose rate is not a state (the Cardan line's coupler twist): their
        #: velocity is the structure's own time derivative at the sample (as the rig bags' is)
        self._derived_rate = [q for q, r in zip(m.whirl_index, m.whirl_rate_index) if r is None]
        self._ps = scenario.structure.to_array()

    def sample(self, t: np.ndarray, states: np.ndarray, command: np.ndarray, torque: np.ndarray,
               charge: np.ndarray) -> list[SensorSample]:
        """Every stream's samples whose instants fall within ``t`` (the plant's exact
        instants, s, increasing; rows of composite ``states``, ``command`` V or N·m,
        drive ``torque`` N·m, armature ``charge`` C), each at the plant instant nearest to
        its jittered sampling instant; dropped ones left out."""
        if t.size == 0:
            return []
        out = []
        s = self.settings
        m = self.model
        current = np.zeros(t.size) if self.torque_drive else states[:, -1]
        for stream in self.streams.values():
            instants = stream.instants_until(float(t[-1]))
            if not instants:
                continue
            ti = np.asarray(instants)
            idx = np.clip(np.searchsorted(t, ti), 0, t.size - 1)
            before = np.clip(idx - 1, 0, t.size - 1)
            idx = np.where(np.abs(t[before] - ti) < np.abs(t[idx] - ti), before, idx)
            keep = np.ones(ti.size, bool) if s.drop <= 0 else self._rng.random(ti.size) >= s.drop
            if not keep.any():
                continue
            ti, idx = ti[keep], idx[keep]
            x = states[idx]
            if stream.name == MOTOR_STATE.name:
                pos = np.column_stack([charge[idx], x[:, m.shaft_angle_index]])
                vel = np.column_stack([current[idx], x[:, m.spin_index]])
                eff = np.column_stack([command[idx], torque[idx]])
            elif stream.name == ROTOR_STATE.name:
                pos, vel, eff = x[:, self._spin_angle], x[:, self._spin_speed], None
            else:
                pos, vel, eff = x[:, self._whirl], self._whirl_rates(t[idx], x, torque[idx]), None
            pos = stream.noisy("position", pos)
            vel = stream.noisy("velocity", vel) if vel is not None else None
            eff = stream.noisy("effort", eff) if eff is not None else None
            for r in range(ti.size):
                out.append(SensorSample(float(ti[r]) + s.delay, stream.name, float(ti[r]), stream.names,
                                        pos[r].tolist(), [] if vel is None else vel[r].tolist(),
                                        [] if eff is None else eff[r].tolist()))
        out.sort(key=lambda smp: smp.deliver)
        return out

    def _whirl_rates(self, t, states, torque) -> np.ndarray:
        """The whirl coordinates' rates (m/s, rad/s) at the samples: a state where the
        model has one, else the structure's derivative of the coordinate (``torque``: the
        drive torque N·m at each sample)."""
        if not self._derived_rate:
            return states[:, self._whirl_rate]
        m = self.model
        ds = np.empty(m.n_states + 1)
        rates = np.empty((t.size, len(self._whirl)))
        for k in range(t.size):
            m.derivative(float(t[k]), states[k], float(torque[k]), self._ps, ds)
            rates[k] = [states[k, r] if r is not None else ds[q] for q, r in zip(self._whirl, self._whirl_rate)]
        return rates


class StandInMachine:
    """A free-running machine: plant, drive with watchdog and trip, rig-like sensors.

    Parameters
    ----------
    scenario : Scenario
        The plant (the machine's own parameters, ``--plant-set`` included).
    sensors : RigSensorSettings, optional
    command_timeout : float
        s of machine time without a command, once one has come, after which the drive
        falls back to ``safe_command`` (0: no watchdog).
    safe_command : float
        V (N·m): the watchdog's and the overspeed trip's safe command.
    initial_command : float, optional
        The start-up command (default: the scenario's ``input.command``).
    max_voltage : float, optional
        The supply limit (default and upper bound: the machine's).
    """

    def __init__(self, scenario, sensors: RigSensorSettings | None = None, command_timeout: float = 0.2,
                 safe_command: float = 0.0, initial_command: float | None = None, max_voltage: float | None = None,
                 max_slew_v_per_s: float = 1.0e5):
        if not (math.isfinite(command_timeout) and command_timeout >= 0):
            raise ParameterError(f"command_timeout must be >= 0 s (0: no watchdog), got {command_timeout!r}")
        self.scenario = scenario
        limits = SupplyLimits.for_machine(scenario, max_voltage, max_slew_v_per_s)
        if not (math.isfinite(safe_command) and abs(safe_command) <= limits.max_voltage):
            raise ParameterError(f"safe command {safe_command!r} must be finite and within max_voltage "
                                 f"{limits.max_voltage:g}")
        rate = 1.0 / scenario.settings.time_step
        self.plant = MonolithicPlant(scenario, rate, limits)
        self.plant.trip = OverspeedTrip.for_machine(scenario, safe_command)
        start = scenario.command if initial_command is None else float(initial_command)
        self.plant.supply.schedule([0.0], [start])
        self.plant._applied = self.plant.supply.start(0.0)
        self.sensors = RigSensors(scenario, sensors or RigSensorSettings())
        self.command_timeout = float(command_timeout)
        self.safe_command = float(safe_command)
        #: ("error" | "info", text) to report: the watchdog's and the trip's
        self.events: list = []
        #: s of machine time of the last command (None: none yet, the start-up command holds)
        self.last_command = None
        self.timed_out = False
        self.commands = 0
        self._charge = 0.0
        self._i_last = float(scenario.initial_state()[-1])
        self._pending: list[SensorSample] = []
        self._unsampled: list = []  # (times, states, command, torque, charge) the sensors have not read
        first = self.sensors.sample(np.array([0.0]), self.plant.state[None, :], np.array([self.plant._applied]),
                                    np.array([0.0]), np.array([0.0]))
        self._pending.extend(first)

    @property
    def time(self) -> float:
        """s of machine time the plant has reached."""
        return self.plant.time

    def command(self, value, source: str = "motor/voltage_cmd") -> bool:
        """A command arrived now (at :attr:`time`): it takes effect from the next step;
        False if the supply refused it (its warning is in ``plant.supply.warnings``)."""
        self.last_command = self.time
        self.commands += 1
        if self.timed_out:
            self.timed_out = False
            self.events.append(("info", f"commands again at t = {self.time:.3f} s: the watchdog's safe command "
                                        f"no longer holds"))
        return self.plant.supply.command(value, source, self.time)

    def advance_to(self, t: float) -> list[SensorSample]:
        """Step the machine to ``t`` (s of machine time, whole steps); returns the sensor
        samples delivered by then (the sensors' delay included), oldest first."""
        plant = self.plant
        n = int(math.floor((t - plant.time) / plant.clock.step + 1e-9))
        while n > 0 and not plant.diverged:
            # the watchdog runs on the drive's own steps: the plant steps at most up to its
            # deadline, and the deadline is judged at the next call, once the commands that
            # arrived meanwhile are in -- a stand-in that lags the wall clock (its process not
            # scheduled) catches up in one call, and the commands queued meanwhile are no silence
            self._check_watchdog()
            todo = n
            deadline = False
            if self.command_timeout > 0 and self.last_command is not None and not self.timed_out:
                left = int(math.ceil((self.last_command + self.command_timeout - plant.time) / plant.clock.step
                                     - 1e-9))
                todo, deadline = (left, True) if left <= n else (n, False)
            plant.advance(todo)
            n -= todo
            times, states, command, torque = plant.last
            if times.size:
                current = states[:, -1] if self.scenario.drive is not None else np.zeros(times.size)
                prev = np.concatenate([[self._i_last], current[:-1]])
                charge = self._charge + np.cumsum(0.5 * (prev + current) * plant.clock.step)
                self._charge, self._i_last = float(charge[-1]), float(current[-1])
                self._unsampled.append((times, states, command, torque, charge))
            self.events.extend(plant.events)
            plant.events.clear()
            if deadline:
                break
        # the sensors read the plant's instants in batches, once the oldest unread one is due
        # (a sample is delivered its delay after its instant): the same samples, fewer calls
        if self._unsampled and self._unsampled[0][0][0] + self.sensors.settings.delay <= t + 1e-12:
            chunks, self._unsampled = self._unsampled, []
            self._pending.extend(self.sensors.sample(*(np.concatenate(c) for c in zip(*chunks))))
        self._pending.sort(key=lambda smp: smp.deliver)
        due = 0
        while due < len(self._pending) and self._pending[due].deliver <= t + 1e-12:
            due += 1
        out, self._pending = self._pending[:due], self._pending[due:]
        return out

    def _check_watchdog(self) -> None:
        if (self.command_timeout <= 0 or self.last_command is None or self.timed_out
                or self.time - self.last_command < self.command_timeout - 1e-12):
            return
        self.timed_out = True
        supply = self.plant.supply
        locked, supply.locked = supply.locked, None
        supply.command(self.safe_command, "the command watchdog", self.time)
        supply.locked = locked
        self.events.append(("error", f"no command for {self.command_timeout:g} s at t = {self.time:.3f} s: the drive "
                                     f"falls back to its safe command {self.safe_command:g}"))
