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
90 rad/s, 0.15 mm on a 15 mm whirl); angles get ``noise`` rad.  Stamps are the
sampling instants (on the plant's RK4 grid), shifted by ``origin`` s (a rig's wall
clock); log times trail them by 1 ms.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..interface.cdr import joint_state_payloads
from ..interface.topics import MOTOR_JOINTS, MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL
from ..physics.parameter_set import ParameterError
from ..recording.bag_writer import BagWriter, custom_data_for
from ..simulation.profiles import InputProfile
from ..simulation.scenario import load_scenario
from ..simulation.transient import simulate

__all__ = ["RigRecipe", "record_rig_bag", "SAMPLE_RIG_BAG", "main"]

JOINT_STATE = "sensor_msgs/msg/JointState"
TEMPERATURE = "sensor_msgs/msg/Temperature"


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


def _sample_indices(n_grid: int, dt: float, duration: float, rate: float, jitter: float, rng) -> np.ndarray:
    period = 1.0 / rate
    nominal = np.arange(0.0, duration + 1e-9, period)
    if jitter > 0:
        nominal = nominal + rng.uniform(-jitter, jitter, nominal.size) * period
        nominal[0] = 0.0
    idx = np.clip(np.round(nominal / dt).astype(np.int64), 0, n_grid - 1)
    return np.unique(idx)


def _noisy(values: np.ndarray, fraction: float, rng, angle: bool = False) -> np.ndarray:
    if fraction <= 0:
        return values
    scale = fraction if angle else fraction * np.sqrt(np.mean(values ** 2, axis=0))
    return values + scale * rng.standard_normal(values.shape)


def record_rig_bag(path, recipe: RigRecipe, compression_level: int = 3) -> Path:
    """Simulate ``recipe``'s plant and write its rig-like bag to ``path`` (a new directory).

    Returns the bag directory.  The plant is integrated with the scenario's own RK4
    step and recorded at every step, so each stamp is an exact instant of the plant.
    """
    plant = load_scenario(recipe.scenario, list(recipe.plant))
    dt = plant.settings.time_step
    plant = plant.replace({"simulation.record_rate_hz": 1.0 / dt})
    res = simulate(plant, recipe.input_profile(), duration=recipe.duration)
    rng = np.random.default_rng(recipe.seed)
    m = plant.model
    t_grid = res.time
    idx_all = {}
    for topic in (MOTOR_STATE.name, ROTOR_STATE.name, ROTOR_WHIRL.name):
        idx = _sample_indices(t_grid.size, dt, recipe.duration, recipe.rate_hz, recipe.jitter, rng)
        t = t_grid[idx]
        keep = np.ones(idx.size, bool)
        for a, b in recipe.gaps:
            keep &= ~((t > a) & (t < b))
        idx_all[topic] = idx[keep]

    states, current = res.states, res.armature_current
    # motor/state: charge, shaft angle | current, shaft speed | terminal voltage, torque
    charge = np.concatenate([[0.0], np.cumsum(0.5 * (current[1:] + current[:-1]) * np.diff(t_grid))])
    ps = plant.structure.to_array()
    rates = np.zeros((t_grid.size, m.n_states))
    whirl_rate_missing = [k for k, r in enumerate(m.whirl_rate_index) if r is None]
    if whirl_rate_missing:  # a coordinate whose rate is not a state (the coupler twist)
        sel = idx_all[ROTOR_WHIRL.name]
        ds = np.empty(m.n_states + 1)
        for i in sel:
            m.derivative(t_grid[i], states[i], res.drive_torque[i], ps, ds)
            rates[i] = ds[:m.n_states]

    def names(twin):
        return tuple(recipe.joints.get(j, j) for j in twin)

    streams = {}
    i = idx_all[MOTOR_STATE.name]
    a, w = m.spin_joint_index[0]
    streams[MOTOR_STATE.name] = (
        i, names(MOTOR_JOINTS),
        np.column_stack([_noisy(charge[i], recipe.noise, rng), _noisy(states[i, a], recipe.noise, rng, angle=True)]),
        np.column_stack([_noisy(current[i], recipe.noise, rng), _noisy(states[i, w], recipe.noise, rng)]),
        np.column_stack([_noisy(res.command[i], recipe.noise, rng), _noisy(res.drive_torque[i], recipe.noise, rng)]))
    i = idx_all[ROTOR_STATE.name]
    eff = np.array([m.joint_efforts(states[k], res.load_torque[k], plant.structure) for k in i]).reshape(i.size, -1)
    streams[ROTOR_STATE.name] = (
        i, names(m.spin_joints),
        np.column_stack([_noisy(states[i, a], recipe.noise, rng, angle=True) for a, _ in m.spin_joint_index]),
        np.column_stack([_noisy(states[i, w], recipe.noise, rng) for _, w in m.spin_joint_index]),
        np.column_stack([_noisy(eff[:, k], recipe.noise, rng) for k in range(eff.shape[1])]))
    i = idx_all[ROTOR_WHIRL.name]
    pos = np.column_stack([_noisy(states[i, q], recipe.noise, rng) for q in m.whirl_index])
    vel = np.column_stack([_noisy(states[i, r] if r is not None else rates[i, q], recipe.noise, rng)
                           for q, r in zip(m.whirl_index, m.whirl_rate_index)])
    streams[ROTOR_WHIRL.name] = (i, names(m.whirl_names), pos, vel, None)

    out = Path(path)
    if out.exists():
        import shutil

        shutil.rmtree(out)
    custom = custom_data_for(recipe.scenario, list(recipe.plant), source="rig") if recipe.twin_metadata else None
    origin_ns = int(round(recipe.origin * 1e9))
    messages = []
    with BagWriter(out, custom, chunk_interval=2.0, compression_level=compression_level) as writer:
        for twin_topic, (i, joint_names, p, v, e) in streams.items():
            topic = recipe.topics.get(twin_topic, "/" + twin_topic)
            writer.add_topic(topic, JOINT_STATE)
            stamps = origin_ns + np.round(t_grid[i] * 1e9).astype(np.int64)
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
