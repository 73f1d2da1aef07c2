"""Rig-like bags: a perturbed plant recorded the way a test rig's logger would record it.

:func:`record_rig_bag` runs a monolithic transient (:func:`~sommer_twin.simulation.
transient.simulate`) of a scenario with plant overrides (``drive.torque_constant=0.55``:
the machine differs from the model), samples it at ``rate_hz`` with optional stamp
jitter, adds Gaussian sensor noise to every recorded field and writes a rosbag2/MCAP bag
of JointStates with the twin's field layout, under any topic and joint names, with
optional gaps, an extra topic, no ``/clock`` and no ``custom_data``.  These bags are
what the fit is evaluated on (:mod:`.evaluation`), and ``bags/rig_second_kind`` is one::

    python -m sommer_twin.calibration.rig --out bags/rig_second_kind     # the sample bag

Noise: ``noise`` is the 1-sigma of additive white Gaussian noise as a fraction of each
recorded field's RMS over the run (1 %: 0.6 V on a 60 V supply, 0.9 rad/s on
90 rad/s, 0.15 mm on a 15 mm whirl); angles get ``noise`` rad.  ``offsets`` adds a
constant to a channel after the noise (a current probe's zero error, a tachometer's
calibration error), in the channel's unit.  Stamps are the sampling instants, shifted
by ``origin`` s (a rig's wall clock); log times trail them by 1 ms.

The integrator (``integrator``):

``"rk4"`` (default)
    The scenario's compiled RK4 kernel at its own step (the fit's model, Eq. 22-27 with
    the motor of Eq. 25 for Section 5), recorded at every step; each stamp is rounded to
    the nearest step, so it is an exact instant of the plant -- and lies on the grid of
    the fit's own model.
``"dop853"``
    ``scipy.integrate.solve_ivp(method="DOP853")`` on the same equations of motion (the
    structure's ``derivative`` and :func:`~sommer_twin.physics.motor.motor_derivative`,
    the functions the kernel composes), rtol 1e-9, integrated piece by piece between the
    input's knots (so a step of the supply is a boundary, not an error) and read at the
    exact stamps through its dense output; the armature charge is integrated with the
    states.  An integrator independent of the fit's and stamps off its grid: a bag of
    this kind tests the fit (or a detector) against data its own simulator did not make
    (e.g. at 487 Hz, which is no multiple of any step).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..interface.cdr import joint_state_payloads
from ..interface.topics import MOTOR_JOINTS, MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL
from ..physics.integrator import schedule_value
from ..physics.motor import STATIC_MOTOR, TORQUE_SOURCE, drive_array, motor_derivative, steady_current
from ..physics.parameter_set import ParameterError
from ..recording.bag_writer import BagWriter, custom_data_for
from ..simulation.profiles import InputProfile
from ..simulation.scenario import load_scenario
from ..simulation.transient import simulate

__all__ = ["RigRecipe", "record_rig_bag", "SAMPLE_RIG_BAG", "main", "INTEGRATORS", "DOP853_RTOL"]

JOINT_STATE = "sensor_msgs/msg/JointState"
TEMPERATURE = "sensor_msgs/msg/Temperature"
#: the plant's integrators (:attr:`RigRecipe.integrator`)
INTEGRATORS = ("rk4", "dop853")
#: relative tolerance of the DOP853 integration
DOP853_RTOL = 1e-9
#: its absolute tolerance, per state (m, rad, m/s, rad/s, A: every state of the models is larger)
DOP853_ATOL = 1e-12
#: channel -> (twin topic, twin joint or None for a model's own joint, field) of the fields an offset may shift
_OFFSET_FIELDS = {"terminal_voltage": (MOTOR_STATE.name, "armature", "effort"),
                  "armature_current": (MOTOR_STATE.name, "armature", "velocity"),
                  "shaft_speed": (MOTOR_STATE.name, "shaft", "velocity"),
                  "shaft_angle": (MOTOR_STATE.name, "shaft", "position")}


@dataclass(frozen=True)
class RigRecipe:
    """How a rig-like bag is made (SI units).

    Attributes
    ----------
    scenario : str
        The scenario the plant is made from.
    plant : tuple of str
        ``KEY=VALUE`` overrides that make the plant differ from the model.
    profile : list of float
        The input, ``[t0, v0, t1, v1, ...]`` (V, or N·m for a torque drive); one value
        is a step from rest.
    duration : float
        s recorded.
    rate_hz : float
        Nominal sample rate of every state topic.
    noise : float
        Sensor noise sigma as a fraction of each field's RMS (angles: in rad).
    jitter : float
        Stamp jitter, uniform within +- this fraction of a sample period (0: even).
    gaps : tuple of (float, float)
        Spans (s) in which the logger wrote nothing.
    topics : dict
        Twin topic name -> the bag's topic name (default the twin's, ``/motor/state``...).
    joints : dict
        Twin joint name -> the bag's joint name.
    extra_topic : bool
        Also log a ``sensor_msgs/Temperature`` topic at 10 Hz (a rig logs more than the twin needs).
    twin_metadata : bool
        Write the twin's ``custom_data`` (scenario and plant overrides), as a twin's bag has.
    origin : float
        s added to every stamp (a rig's wall clock).
    seed : int
    integrator : str
        ``"rk4"``: the scenario's RK4 kernel, stamps on its step grid; ``"dop853"``: scipy's
        DOP853 on the same equations (rtol 1e-9), stamps where the rate puts them (module
        docstring).
    offsets : dict
        Channel -> constant added to it after the noise, in the channel's unit
        (``{"armature_current": 0.05}``: A; ``{"shaft_speed": 1.5}``: rad/s): the motor's
        ``terminal_voltage``, ``armature_current``, ``shaft_speed``, ``shaft_angle`` and a
        rotor joint's ``J_speed``, ``J_angle``.
    """

    scenario: str
    plant: tuple = ()
    profile: tuple = (60.0,)
    duration: float = 20.0
    rate_hz: float = 500.0
    noise: float = 0.01
    jitter: float = 0.0
    gaps: tuple = ()
    topics: dict = field(default_factory=dict)
    joints: dict = field(default_factory=dict)
    extra_topic: bool = False
    twin_metadata: bool = True
    origin: float = 0.0
    seed: int = 1
    integrator: str = "rk4"
    offsets: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ParameterError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r}")
        if not (self.rate_hz > 0 and np.isfinite(self.rate_hz)):
            raise ParameterError(f"rate_hz must be > 0 Hz, got {self.rate_hz!r}")
        for name, value in self.offsets.items():
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)):
                raise ParameterError(f"offsets: {name} must be a finite number, got {value!r}")

    def input_profile(self) -> InputProfile:
        p = [float(v) for v in self.profile]
        if len(p) == 1:
            return InputProfile.constant(p[0])
        if len(p) % 2:
            raise ParameterError("profile needs [t0, v0, t1, v1, ...] pairs or one step value")
        return InputProfile.from_points(np.reshape(p, (-1, 2)))


#: the sample rig bag of bags/: a Section 5 rig whose motor differs from Table 5 (k_m 0.55, R_m 5.2),
#: 1 % noise, 500 Hz with jittered stamps, its own topic names, a 0.3 s logging gap, an extra topic
SAMPLE_RIG_BAG = RigRecipe(
    scenario="second_kind", plant=("drive.torque_constant=0.55", "drive.resistance=5.2"), profile=(60.0,),
    duration=24.0, rate_hz=500.0, noise=0.01, jitter=0.2, gaps=((14.0, 14.3),),
    topics={"motor/state": "/rig/drive/joint_states", "rotor/state": "/rig/rotor/joint_states",
            "rotor/whirl": "/rig/rotor/proximity"},
    extra_topic=True, twin_metadata=False, origin=1_765_000_000.0, seed=7)


def _sample_times(duration: float, rate: float, jitter: float, rng) -> np.ndarray:
    """Sampling instants in s: every 1/rate from 0, each moved by up to +- ``jitter``
    periods (the first kept at 0), within [0, duration]."""
    period = 1.0 / rate
    nominal = np.arange(0.0, duration + 1e-9, period)
    if jitter > 0:
        nominal = nominal + rng.uniform(-jitter, jitter, nominal.size) * period
        nominal[0] = 0.0
    return nominal


def _sample_indices(n_grid: int, dt: float, duration: float, rate: float, jitter: float, rng) -> np.ndarray:
    idx = np.clip(np.round(_sample_times(duration, rate, jitter, rng) / dt).astype(np.int64), 0, n_grid - 1)
    return np.unique(idx)


def _noisy(values: np.ndarray, fraction: float, rng, angle: bool = False) -> np.ndarray:
    if fraction <= 0:
        return values
    scale = fraction if angle else fraction * np.sqrt(np.mean(values ** 2, axis=0))
    return values + scale * rng.standard_normal(values.shape)


@dataclass
class _Samples:
    """The plant at one topic's sampling instants (SI units): time s, composite states
    (structure, then armature current A), command V or N·m, drive and load torque N·m,
    armature charge C."""

    time: np.ndarray
    states: np.ndarray
    command: np.ndarray
    drive_torque: np.ndarray
    load_torque: np.ndarray
    charge: np.ndarray

    def take(self, i) -> "_Samples":
        return _Samples(self.time[i], self.states[i], self.command[i], self.drive_torque[i], self.load_torque[i],
                        self.charge[i])


def _topic_times(recipe: RigRecipe, rng, grid_dt: float | None, n_grid: int = 0) -> dict:
    """Topic -> its sampling instants (s; on the RK4 grid when ``grid_dt`` is given, as grid
    indices), without those in the recipe's gaps."""
    out = {}
    for topic in (MOTOR_STATE.name, ROTOR_STATE.name, ROTOR_WHIRL.name):
        if grid_dt is not None:
            idx = _sample_indices(n_grid, grid_dt, recipe.duration, recipe.rate_hz, recipe.jitter, rng)
            t = idx * grid_dt
        else:
            # the stamps a bag can hold (ns), so the plant is read where the fit will place the sample
            t = np.unique(np.clip(np.round(_sample_times(recipe.duration, recipe.rate_hz, recipe.jitter, rng) * 1e9)
                                  * 1e-9, 0.0, recipe.duration))
            idx = t
        keep = np.ones(t.size, bool)
        for a, b in recipe.gaps:
            keep &= ~((t > a) & (t < b))
        out[topic] = idx[keep]
    return out


def _rk4_samples(plant, recipe: RigRecipe, rng) -> dict:
    """The plant by its own RK4 kernel at every step, read at each topic's grid instants."""
    dt = plant.settings.time_step
    plant = plant.replace({"simulation.record_rate_hz": 1.0 / dt})
    res = simulate(plant, recipe.input_profile(), duration=recipe.duration)
    t_grid = res.time
    current = res.armature_current
    charge = np.concatenate([[0.0], np.cumsum(0.5 * (current[1:] + current[:-1]) * np.diff(t_grid))])
    whole = _Samples(t_grid, res.states, res.command, res.drive_torque, res.load_torque, charge)
    return {topic: whole.take(i) for topic, i in _topic_times(recipe, rng, dt, t_grid.size).items()}


def _dop853_samples(plant, recipe: RigRecipe, rng) -> dict:
    """The plant by ``solve_ivp(method="DOP853")`` on the kernel's equations, read at each
    topic's instants from the dense output.

    The right-hand side is the one :func:`~sommer_twin.physics.integrator.coupled_rhs`
    composes -- the structure's ``derivative`` driven by the motor's torque, the armature
    circuit of Eq. 17/25 (:func:`~sommer_twin.physics.motor.motor_derivative`; the static
    circuit's current from :func:`~sommer_twin.physics.motor.steady_current`) -- plus the
    armature charge dq/dt = i_a.  The input is a straight line on each piece between its
    knots (what the kernels' schedule is), and each piece is integrated on its own."""
    from scipy.integrate import solve_ivp

    m = plant.model
    n = m.n_states
    spin = m.spin_index
    ps, pd = plant.structure.to_array(), drive_array(plant.drive)
    kind = int(pd[0])
    profile = recipe.input_profile()
    sched_t, sched_v = profile.times, profile.values
    times = _topic_times(recipe, rng, None)
    t_all = np.unique(np.concatenate(list(times.values())))
    knots = np.unique(np.concatenate([[0.0], sched_t[(sched_t > 0.0) & (sched_t < recipe.duration)],
                                      [recipe.duration]]))
    ds = np.empty(n + 1)
    state = np.empty(n + 1)

    def current_of(s, u):
        if kind == STATIC_MOTOR:
            return steady_current(pd, u, s[spin])
        return 0.0 if kind == TORQUE_SOURCE else s[n]

    y = np.append(plant.initial_state(), 0.0)  # composite state, then the charge
    rows = np.empty((t_all.size, n + 2))
    u_rows = np.empty(t_all.size)
    for a, b in zip(knots[:-1], knots[1:]):
        # the input's straight line on (a, b), read off two interior instants (a step at a knot is its own side's)
        t1, t2 = a + (b - a) / 3.0, a + 2.0 * (b - a) / 3.0
        u1, u2 = schedule_value(sched_t, sched_v, t1), schedule_value(sched_t, sched_v, t2)
        slope = (u2 - u1) / (t2 - t1)

        def rhs(t, yy, u1=u1, t1=t1, slope=slope):
            u = u1 + slope * (t - t1)
            state[:] = yy[:n + 1]
            state[n] = current_of(state, u)
            di, torque = motor_derivative(pd, state[n], u, state[spin])
            m.derivative(t, state, torque, ps, ds)
            out = np.empty(n + 2)
            out[:n] = ds[:n]
            out[n] = di
            out[n + 1] = state[n]
            return out

        last = b == knots[-1]
        sel = (t_all >= a) & ((t_all <= b) if last else (t_all < b))
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=DOP853_RTOL, atol=DOP853_ATOL, dense_output=True)
        if not sol.success:
            raise ParameterError(f"the DOP853 plant failed at {sol.t[-1]:.4g} s: {sol.message}")
        if np.any(sel):
            rows[sel] = sol.sol(t_all[sel]).T
            u_rows[sel] = u1 + slope * (t_all[sel] - t1)
        y = sol.y[:, -1]
    states = rows[:, :n + 1].copy()
    drive_torque = np.empty(t_all.size)
    load_torque = np.empty(t_all.size)
    for k in range(t_all.size):
        states[k, n] = current_of(states[k], u_rows[k])
        _, drive_torque[k] = motor_derivative(pd, states[k, n], u_rows[k], states[k, spin])
        load_torque[k] = m.derivative(t_all[k], states[k], drive_torque[k], ps, ds)
    whole = _Samples(t_all, states, u_rows, drive_torque, load_torque, rows[:, n + 1].copy())
    return {topic: whole.take(np.searchsorted(t_all, t)) for topic, t in times.items()}


def _offset(recipe: RigRecipe, topic: str, joint: str, fld: str, values: np.ndarray) -> np.ndarray:
    """``values`` of one field plus the recipe's offset of its channel (if any)."""
    for name, value in recipe.offsets.items():
        spec = _OFFSET_FIELDS.get(name)
        if spec is None and topic == ROTOR_STATE.name:
            for suffix, f in (("_speed", "velocity"), ("_angle", "position")):
                if name == f"{joint}{suffix}" and fld == f:
                    return values + value
        elif spec == (topic, joint, fld):
            return values + value
    return values


def record_rig_bag(path, recipe: RigRecipe, compression_level: int = 3) -> Path:
    """Simulate ``recipe``'s plant and write its rig-like bag to ``path`` (a new directory).

    Returns the bag directory.  With ``integrator="rk4"`` the plant is integrated with
    the scenario's own RK4 step and recorded at every step, so each stamp is an exact
    instant of the plant; with ``"dop853"`` it is integrated by scipy's DOP853 and read at
    the stamps (module docstring).

    Raises
    ------
    ParameterError
        One line: an offset of a channel the rig does not write, a bad plant override, a
        DOP853 integration that fails.
    """
    plant = load_scenario(recipe.scenario, list(recipe.plant))
    m = plant.model
    writable = set(_OFFSET_FIELDS) | {f"{j}{x}" for j in m.spin_joints for x in ("_speed", "_angle")}
    for name in recipe.offsets:
        if name not in writable:
            raise ParameterError(f"offsets: {name} is not a channel this rig writes an offset on "
                                 f"({', '.join(sorted(writable))})")
    rng = np.random.default_rng(recipe.seed)
    samples = (_dop853_samples if recipe.integrator == "dop853" else _rk4_samples)(plant, recipe, rng)
    ps = plant.structure.to_array()
    whirl_rate_missing = [k for k, r in enumerate(m.whirl_rate_index) if r is None]
    w_s = samples[ROTOR_WHIRL.name]
    rates = np.zeros((w_s.time.size, m.n_states))
    if whirl_rate_missing:  # a coordinate whose rate is not a state (the coupler twist)
        ds = np.empty(m.n_states + 1)
        for k in range(w_s.time.size):
            m.derivative(w_s.time[k], w_s.states[k], w_s.drive_torque[k], ps, ds)
            rates[k] = ds[:m.n_states]

    def names(twin):
        return tuple(recipe.joints.get(j, j) for j in twin)

    def shifted(topic, joint, fld, values):
        return _offset(recipe, topic, joint, fld, values)

    streams = {}
    x = samples[MOTOR_STATE.name]
    a, w = m.spin_joint_index[0]
    mt = MOTOR_STATE.name
    streams[mt] = (
        x.time, names(MOTOR_JOINTS),
        np.column_stack([_noisy(x.charge, recipe.noise, rng),
                         shifted(mt, "shaft", "position", _noisy(x.states[:, a], recipe.noise, rng, angle=True))]),
        np.column_stack([shifted(mt, "armature", "velocity", _noisy(x.states[:, -1], recipe.noise, rng)),
                         shifted(mt, "shaft", "velocity", _noisy(x.states[:, w], recipe.noise, rng))]),
        np.column_stack([shifted(mt, "armature", "effort", _noisy(x.command, recipe.noise, rng)),
                         _noisy(x.drive_torque, recipe.noise, rng)]))
    x = samples[ROTOR_STATE.name]
    rt = ROTOR_STATE.name
    eff = np.array([m.joint_efforts(x.states[k], x.load_torque[k], plant.structure)
                    for k in range(x.time.size)]).reshape(x.time.size, -1)
    streams[rt] = (
        x.time, names(m.spin_joints),
        np.column_stack([shifted(rt, j, "position", _noisy(x.states[:, a], recipe.noise, rng, angle=True))
                         for j, (a, _) in zip(m.spin_joints, m.spin_joint_index)]),
        np.column_stack([shifted(rt, j, "velocity", _noisy(x.states[:, w], recipe.noise, rng))
                         for j, (_, w) in zip(m.spin_joints, m.spin_joint_index)]),
        np.column_stack([_noisy(eff[:, k], recipe.noise, rng) for k in range(eff.shape[1])]))
    x = w_s
    pos = np.column_stack([_noisy(x.states[:, q], recipe.noise, rng) for q in m.whirl_index])
    vel = np.column_stack([_noisy(x.states[:, r] if r is not None else rates[:, q], recipe.noise, rng)
                           for q, r in zip(m.whirl_index, m.whirl_rate_index)])
    streams[ROTOR_WHIRL.name] = (x.time, names(m.whirl_names), pos, vel, None)

    out = Path(path)
    if out.exists():
        import shutil

        shutil.rmtree(out)
    custom = custom_data_for(recipe.scenario, list(recipe.plant), source="rig") if recipe.twin_metadata else None
    origin_ns = int(round(recipe.origin * 1e9))
    messages = []
    with BagWriter(out, custom, chunk_interval=2.0, compression_level=compression_level) as writer:
        for twin_topic, (t, joint_names, p, v, e) in streams.items():
            topic = recipe.topics.get(twin_topic, "/" + twin_topic)
            writer.add_topic(topic, JOINT_STATE)
            stamps = origin_ns + np.round(t * 1e9).astype(np.int64)
            payloads = joint_state_payloads(stamps, joint_names, p, v, e)
            messages += [(int(s) + 1_000_000, topic, data) for s, data in zip(stamps, payloads)]
        if recipe.extra_topic:
            messages += _temperature_messages(writer, origin_ns, recipe.duration, rng)
        messages.sort(key=lambda x: x[0])
        for log_ns, topic, data in messages:
            writer.write(topic, log_ns, data)
    return out


def _temperature_messages(writer: BagWriter, origin_ns: int, duration: float, rng) -> list:
    """A 10 Hz winding-temperature topic: something a rig logs that the fit must ignore."""
    from ..recording.topics import typestore

    ts = typestore()
    temperature, header, stamp = (ts.types[n] for n in (TEMPERATURE, "std_msgs/msg/Header",
                                                        "builtin_interfaces/msg/Time"))
    topic = "/rig/motor/winding_temperature"
    writer.add_topic(topic, TEMPERATURE)
    out = []
    for k in range(int(duration * 10) + 1):
        ns = origin_ns + k * 100_000_000
        sec, nsec = divmod(ns, 1_000_000_000)
        msg = temperature(header=header(stamp=stamp(sec=sec, nanosec=nsec), frame_id="winding"),
                          temperature=31.0 + 0.05 * k / 10 + 0.02 * float(rng.standard_normal()), variance=4e-4)
        out.append((ns + 1_000_000, topic, bytes(ts.serialize_cdr(msg, TEMPERATURE))))
    return out


def main(argv=None) -> int:
    """``python -m sommer_twin.calibration.rig --out DIR``: write the sample rig bag."""
    p = argparse.ArgumentParser(prog="python -m sommer_twin.calibration.rig",
                                description="write the sample rig bag (bags/rig_second_kind) of sommer-twin fit")
    p.add_argument("--out", default="bags/rig_second_kind", help="bag directory to write (replaced)")
    args = p.parse_args(argv)
    out = record_rig_bag(args.out, SAMPLE_RIG_BAG, compression_level=19)
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"{out}: {SAMPLE_RIG_BAG.duration:g} s of {SAMPLE_RIG_BAG.scenario} with plant "
          f"{' '.join(SAMPLE_RIG_BAG.plant)}, {size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
