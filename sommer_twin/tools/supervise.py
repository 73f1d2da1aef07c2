"""``sommer-twin supervise``: motor, rotor, clock, detector and supervisor in one process.

The five nodes run in lockstep on one executor as fast as they go (the motor in
supervised mode), the target is the supervisor's ``speed_target`` parameter (taking
effect at ``--at`` s of simulated time), and a small probe node keeps what the outcome
needs: the reported speed, the whirl magnitude, the applied command and the power drawn
from the supply.  The motor and rotor run the *plant* (the scenario, ``--set`` and
``--plant-set``), the detector and supervisor the *model* (the scenario and ``--set``
only) and see the plant through their sensors.  The outcome is the ROS-free loop's
(:func:`~sommer_twin.supervision.harness.summarize`): the supervisor's word, and the
plant's record.  With ``--bag`` an in-process recorder writes the run, detector and
supervisor topics included.  Speeds rad/s, energy J, times s.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..interface.parameters import EXCHANGE_RATE

__all__ = ["supervise", "SupervisedGraphRun"]


class _Probe:
    """Raw-CDR subscriber keeping speed, whirl and supply power by exchange instant (the
    supply's current: the rotor's armature joint where ``rotor/state`` has it -- the
    armature coupling's, the twin's -- else ``motor/state``'s)."""

    def __init__(self, context, scenario, period_ns: int):
        from rclpy.node import Node

        from ..interface import topics as itf
        from ..interface.cdr import decode_joint_state
        from ..physics.structure import whirl_magnitude
        from ..ros.topics import create_subscription

        self.node = Node("sommer_twin_supervise_probe", context=context)
        self.decode, self.mag = decode_joint_state, whirl_magnitude
        model = scenario.model
        self.joint = next(j for j, (_, w) in enumerate(model.spin_joint_index) if w == model.reported_speed_index)
        self.torque_drive = scenario.drive is None
        self.n_spin = len(model.spin_joints)
        self.period = period_ns
        self.speed, self.whirl, self.power, self.command, self.current = {}, {}, {}, {}, {}
        create_subscription(self.node, itf.ROTOR_STATE, self._rotor, raw=True)
        create_subscription(self.node, itf.ROTOR_WHIRL, self._whirl, raw=True)
        create_subscription(self.node, itf.MOTOR_STATE, self._motor, raw=True)

    def _k(self, stamp):
        k, rem = divmod(stamp, self.period)
        return None if rem else k

    def _rotor(self, raw):
        stamp, _, _, vel, _ = self.decode(raw)
        k = self._k(stamp)
        if k is not None:
            self.speed[k] = vel[self.joint]
            if len(vel) > self.n_spin and not self.torque_drive:  # the armature joint: i_a, A
                self.current[k] = vel[self.n_spin]

    def _whirl(self, raw):
        stamp, _, pos, _, _ = self.decode(raw)
        k = self._k(stamp)
        if k is not None:
            self.whirl[k] = float(self.mag(pos))

    def _motor(self, raw):
        stamp, _, _, vel, eff = self.decode(raw)
        k = self._k(stamp)
        if k is not None:
            self.power[k] = eff[0] * (vel[1] if self.torque_drive else vel[0])
            self.command[k] = eff[0]

    def arrays(self, step: float):
        """(time, speed, whirl, command, power) at the instants every topic has reached."""
        ks = sorted(set(self.speed) & set(self.whirl) & set(self.power))
        t = np.array(ks, dtype=float) * step
        power = [self.command[k] * self.current[k] if k in self.current else self.power[k] for k in ks]
        return (t, np.array([self.speed[k] for k in ks]), np.array([self.whirl[k] for k in ks]),
                np.array([self.command[k] for k in ks]), np.array(power))


class SupervisedGraphRun(dict):
    """The outcome of ``sommer-twin supervise`` (a JSON-ready dict)."""


def supervise(scenario: str, overrides=None, target: float = math.nan, duration: float = 40.0,
              target_time: float = 0.0, voltage: float | None = None, sensors=None, plant_overrides=None,
              exchange_rate_hz: float = EXCHANGE_RATE.default, bag: str | None = None, domain_id: int | None = None,
              timeout: float = 600.0) -> SupervisedGraphRun:
    """Run the five-node graph for ``duration`` s of simulated time; returns the outcome.

    The graph is private (no other process sees or disturbs it) unless ``domain_id`` is
    given: then it runs on that ROS domain, visible to ROS tools.

    ``plant_overrides`` (KEY=VALUE) make the machine differ from the model;
    ``sensors`` (:class:`~sommer_twin.supervision.sensors.SensorSettings`) is what the
    detector measures it with.
    """
    from ..nodes.graph import InProcessTwin
    from ..physics.parameter_set import ParameterError
    from ..simulation.scenario import load_scenario
    from ..supervision.harness import summarize
    from ..supervision.sensors import SensorSettings

    model = load_scenario(scenario, overrides)
    plant = model.replace(list(plant_overrides)) if plant_overrides else model
    for name, v in (("--target", target), ("--duration", duration), ("--at", target_time)):
        if not math.isfinite(v):
            raise ParameterError(f"{name} must be finite, got {v!r}")
    if target < 0:
        raise ParameterError(f"--target must be a speed >= 0 rad/s, got {target!r}")
    if target > model.rated_speed:
        raise ParameterError(f"--target {target:g} rad/s is above the machine's rated speed {model.rated_speed:g} "
                             f"rad/s (machine.rated_speed)")
    if not duration > 0:
        raise ParameterError(f"--duration must be > 0 s, got {duration!r}")
    if not 0 <= target_time < duration:
        raise ParameterError(f"--at must be in [0, duration), got {target_time!r}")
    sensors = sensors or SensorSettings()
    params = {"speed_target": float(target), "speed_target_time": float(target_time), "stop_time": float(duration),
              "measurement_noise": float(sensors.noise), "sensor_rate_hz": float(sensors.rate_hz),
              "measurement_delay": float(sensors.delay), "noise_seed": int(sensors.seed),
              "exchange_rate_hz": float(exchange_rate_hz),
              # one executor: a detector that falls behind only in wall time is merely slow
              "detector_timeout_clock": "simulated"}
    if voltage is not None:
        params["voltage_profile"] = [0.0, float(voltage)]
    holder = {}

    def probe(ctx):
        from ..cosim.steppers import ExchangeClock

        holder["probe"] = _Probe(ctx, plant, ExchangeClock.from_rate(exchange_rate_hz).period_ns)
        return holder["probe"].node

    def recorder(ctx):
        from ..nodes.recorder_node import RecorderNode

        if Path(bag).exists():
            raise ParameterError(f"--bag {bag} exists already, not overwriting")
        holder["recorder"] = RecorderNode(out=str(bag), scenario=scenario, overrides=list(overrides or []), context=ctx)
        return holder["recorder"]

    extra = [probe] + ([recorder] if bag else [])
    # a private graph unless a domain is asked for (to watch it with ROS tools): any number of
    # runs at once, beside any twin, each gives the answer it gives alone
    with InProcessTwin(scenario, overrides, node_parameters=params, extra_nodes=extra, domain_id=domain_id,
                       supervised=True, plant_overrides=plant_overrides, private=domain_id is None) as twin:
        twin.run_until(duration, timeout=timeout)
        step = twin.motor.clock_grid.step
        twin.spin_until(lambda: len(holder["probe"].speed) >= int(round(twin.latest_time / step)) + 1, 30.0)
        if bag:
            twin.wait_until_recorded(holder["recorder"].recorder, timeout=60)
            holder["recorder"].close()
        sup, det = twin.supervisor.supervisor, twin.detector.detector
        t, w, a, u, p = holder["probe"].arrays(step)
        run = summarize(model, plant, float(target), target_time, sup, det, t, w, a, u, float(np.sum(p) * step),
                        bool(twin.failed), sensors, list(overrides or []))
        result = SupervisedGraphRun(run.to_dict(), simulated_s=float(twin.latest_time), bag=str(bag) if bag else None)
    return result
