"""``sommer-twin up --machine``: the twin as a free-running machine, supervised in machine timing.

The hardware-in-the-loop stand-in of a rig: ``machine_node`` (the plant, its drive with
watchdog, rig-like sensors: :mod:`sommer_twin.supervision.standin`) runs on the wall
clock times the real-time factor and waits for nobody; ``capture_detector_node`` and
``supervisor_node`` run with ``timing: machine`` -- the same detector and supervisor a rig
gets (``launch/machine.launch.py``): the detector reads the machine's JointState topics
through its front-end, the supervisor decides on each status at its measured instant
and sends ``motor/voltage_cmd`` every control period of its own clock.

Two parameter files, as with ``--plant-set``: the machine's (the scenario with the plant's
overrides, its sensors, its watchdog) and the model's (the scenario as the supervision
knows it).  A real-time factor other than 1 makes the machine publish ``/clock`` and the
supervision run with ``use_sim_time``: a slow or a fast machine, on one clock.
``rig_names`` publishes on :data:`RIG_TOPICS` (a rig's names, those of
``bags/rig_second_kind``) and remaps the detector to them.
"""
from __future__ import annotations

import math
import sys
import time

from ..interface import topics as itf
from .launch import (ParamsFile, StatusMonitor, TwinProcesses, check_domain_id, graph_environment, running_twin,
                     watch_children)
from .respawn import RespawnPolicy, Respawner

__all__ = ["up_machine", "machine_parameters", "RIG_TOPICS"]

#: the rig's topic names (``bags/rig_second_kind``): twin stream -> rig topic
RIG_TOPICS = {itf.MOTOR_STATE.name: "/rig/drive/joint_states", itf.ROTOR_STATE.name: "/rig/rotor/joint_states",
              itf.ROTOR_WHIRL.name: "/rig/rotor/proximity", itf.VOLTAGE_CMD.name: "/rig/drive/voltage_cmd"}


def machine_parameters(real_time_factor: float = 1.0, sensors=None, voltage: float | None = None,
                       duration: float = 0.0, command_timeout: float = 0.2) -> tuple[dict, dict]:
    """(the machine's node parameters, the supervision's) of ``up --machine``: the sensors
    (:class:`~sommer_twin.supervision.standin.RigSensorSettings`), the start-up command
    (V; None: the scenario's ``input.command``), the stop (s of machine time, 0 = never)."""
    from ..physics.parameter_set import ParameterError
    from ..supervision.standin import RigSensorSettings

    if not (math.isfinite(real_time_factor) and real_time_factor > 0):
        raise ParameterError(f"--real-time-factor must be > 0 for a machine (it runs on the wall clock), "
                             f"got {real_time_factor!r}")
    sensors = sensors or RigSensorSettings(jitter=2.0e-4, noise=0.01)
    clock = real_time_factor != 1.0
    machine = {"real_time_factor": float(real_time_factor), "sensor_rate_hz": float(sensors.rate_hz),
               "stamp_jitter": float(sensors.jitter), "measurement_noise": float(sensors.noise),
               "drop_rate": float(sensors.drop), "measurement_delay": float(sensors.delay),
               "noise_seed": int(sensors.seed), "command_timeout": float(command_timeout),
               "publish_clock": clock, "stop_time": float(duration)}
    supervision = {"timing": "machine", "use_sim_time": clock}
    if voltage is not None:
        machine["voltage_profile"] = [0.0, float(voltage)]
        supervision["idle_command"] = float(voltage)
    return machine, supervision


def up_machine(scenario: str, overrides=None, plant_overrides=None, namespace: str = "", domain_id: int | None = None,
               localhost_only: bool = True, real_time_factor: float = 1.0, sensors=None, voltage: float | None = None,
               duration: float = 0.0, rig_names: bool = False, status: bool = True, respawn: bool = True,
               out=sys.stdout) -> int:
    """Run the stand-in and its supervision until Ctrl-C / SIGTERM / ``duration`` (s of
    machine time); returns the exit status (1: a child crashed for good)."""
    from ..physics.parameter_set import ParameterError
    from ..ros.session import RosSession

    env = graph_environment(domain_id, localhost_only)
    dom = check_domain_id(env["ROS_DOMAIN_ID"])
    machine, supervision = machine_parameters(real_time_factor, sensors, voltage, duration)
    plant_set = list(overrides or []) + list(plant_overrides or [])
    remaps = {}
    if rig_names:
        streams = [f"{twin}:={rig}" for twin, rig in RIG_TOPICS.items()]
        remaps = {"machine_node": streams, "capture_detector_node": streams[:3], "supervisor_node": streams[3:]}
    names = [n.executable for n in itf.MACHINE_NODES]
    with ParamsFile(scenario, overrides, supervision) as params, ParamsFile(scenario, plant_set, machine) as plant:
        with RosSession(domain_id=dom) as ros:
            present = running_twin(ros, namespace)
            if present:
                raise ParameterError(f"a twin is already running on ROS_DOMAIN_ID={dom}, namespace "
                                     f"'/{namespace.strip('/')}' ({', '.join(present)}): pick another --domain-id "
                                     f"(0-232) or --namespace")
            print(f"sommer_twin up --machine: scenario {scenario}, ROS_DOMAIN_ID={dom}, a free-running machine at "
                  f"real-time factor {real_time_factor:g}"
                  f"{' (/clock, use_sim_time)' if machine['publish_clock'] else ''}, sensors "
                  f"{machine['sensor_rate_hz']:g} Hz, detector and supervisor in machine timing"
                  f"{', plant ' + ' '.join(plant_overrides) if plant_overrides else ''}"
                  f"{', rig topic names' if rig_names else ''}; Ctrl-C to stop", file=out, flush=True)
            procs = TwinProcesses(params, env, namespace, nodes=names, plant_params_file=plant, remaps=remaps)
            respawner = Respawner(RespawnPolicy()) if respawn else None
            try:
                procs.start()
                for name in procs.procs:
                    if respawner is not None:
                        respawner.started(name, time.monotonic())
                print("sommer_twin up --machine: " + ", ".join(f"{n} pid {p.pid}" for n, p in procs.procs.items()),
                      file=out, flush=True)
                mon = StatusMonitor(ros.context, namespace, supervised=True, machine=True,
                                    remaps=remaps.get("machine_node", ()))
                ros.add(mon.node)
                code, why = watch_children(ros, procs, mon, respawner, duration, status, out)
            finally:
                procs.stop()
    print(f"sommer_twin up --machine: stopped ({why}); all node processes ended", file=out, flush=True)
    return code
