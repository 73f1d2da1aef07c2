"""``sommer-twin up``, ``voltage``, ``target``, ``demo`` and ``warm``: the node set as processes, and commands to it."""
from __future__ import annotations

import math

from ..interface.parameters import parameter_spec
from .common import add_plant_args, add_scenario_args, domain_id, finite, number, positive

__all__ = ["register"]


def _cmd_demo(args) -> int:
    from ..tools.demo import demo

    return demo(domain_id=args.domain_id, real_time_factor=args.real_time_factor)


def _cmd_up(args) -> int:
    from ..tools.launch import up

    if args.machine:
        from ..supervision.standin import RigSensorSettings
        from ..tools.machine import up_machine

        for flag in ("join", "supervised"):
            if getattr(args, flag):
                from ..physics.parameter_set import ParameterError

                raise ParameterError(f"--machine runs the stand-in with its supervision: --{flag} is the lockstep "
                                     "twin's")
        sensors = RigSensorSettings(args.sensor_rate_hz, args.jitter, args.noise, args.drop, args.delay)
        return up_machine(args.scenario, args.overrides, args.plant_overrides, namespace=args.namespace,
                          domain_id=args.domain_id, localhost_only=not args.any_host,
                          real_time_factor=args.real_time_factor, sensors=sensors, voltage=args.voltage,
                          duration=args.duration or 0.0, rig_names=args.rig_names, status=not args.quiet,
                          respawn=not args.no_respawn)
    rates = {name: value for name, value in (("state_rate_hz", args.state_rate_hz), ("clock_rate_hz", args.clock_rate_hz),
                                             ("coupling", args.coupling)) if value is not None}
    return up(args.scenario, args.overrides, namespace=args.namespace, domain_id=args.domain_id,
              localhost_only=not args.any_host, real_time_factor=args.real_time_factor,
              exchange_rate_hz=args.exchange_rate_hz, duration=args.duration or 0.0, voltage=args.voltage,
              status=not args.quiet, supervised=args.supervised, join=args.join,
              plant_overrides=args.plant_overrides, respawn=not args.no_respawn, extra_parameters=rates)


def _cmd_voltage(args) -> int:
    from ..tools.voltage import send_voltage

    value = args.value if args.action == "set" else getattr(args, "to", None)
    return send_voltage(args.action, value=value, rate=getattr(args, "rate", None), start=getattr(args, "start", None),
                        profile_file=getattr(args, "file", None), namespace=args.namespace,
                        domain_id=args.domain_id, timeout=args.timeout)


def _cmd_target(args) -> int:
    from ..tools.target import send_target

    return send_target(args.value, namespace=args.namespace, domain_id=args.domain_id, timeout=args.timeout)


def _cmd_warm(args) -> int:
    from ..tools.warm import warm

    return warm()


def register(sub) -> None:
    p = sub.add_parser("warm", help="compile the kernels and fill the plan caches once (make runs it), so every "
                                    "node starts warm")
    p.set_defaults(func=_cmd_warm)

    p = sub.add_parser("demo", help="the twin up as five processes: a capture, its escape, and the supervisor freeing the rotor")
    p.add_argument("--domain-id", type=domain_id, default=None, help="ROS_DOMAIN_ID (default: env or 0)")
    p.add_argument("--real-time-factor", type=positive("--real-time-factor"), default=10.0)
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("up", help="bring the node set up as separate processes")
    add_scenario_args(p)
    add_plant_args(p)
    p.add_argument("--namespace", default="", help="namespace of the twin's topics (default: root)")
    p.add_argument("--domain-id", type=domain_id, default=None, help="ROS_DOMAIN_ID (default: env or 0)")
    p.add_argument("--any-host", action="store_true", help="do not restrict discovery to localhost")
    p.add_argument("--real-time-factor", type=number("--real-time-factor", lambda v: math.isfinite(v) and v >= 0, ">= 0"),
                   default=1.0, help="1 = wall-clock pace, 0 = as fast as possible")
    rate = parameter_spec("rotor_node", "exchange_rate_hz").default
    p.add_argument("--exchange-rate-hz", type=positive("--exchange-rate-hz"), default=rate,
                   help=f"motor/rotor exchange rate, Hz ({rate:g}; the fidelity table of docs/timing.md): each "
                        "exchange costs a step of each side and a message on each state topic")
    p.add_argument("--state-rate-hz", type=number("--state-rate-hz", lambda v: math.isfinite(v) and v >= 0, ">= 0"),
                   help="the state topics' record, Hz (default: every exchange); a whole multiple of the exchange "
                        "rate (1000: the 1 kHz record) adds the integration's own states between exchanges, at the "
                        "cost of a message per instant on each state topic")
    p.add_argument("--clock-rate-hz", type=positive("--clock-rate-hz"),
                   help=f"/clock rate, Hz (default {parameter_spec('clock_node', 'clock_rate_hz').default:g}: one per "
                        "control period; it must divide the exchange rate): for tools on use_sim_time")
    p.add_argument("--coupling", choices=("armature", "extrapolated"),
                   help="what the rotor takes from the motor (default armature: it integrates the armature "
                        "circuit; extrapolated: the motor's extrapolated torque)")
    p.add_argument("--duration", type=positive("--duration"), help="stop after this simulated time in s")
    p.add_argument("--voltage", type=finite("--voltage"),
                   help="start-up voltage command in V (default: the scenario's input.command)")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.add_argument("--join", action="store_true",
                   help="a twin already runs on this domain and namespace: start only the nodes it lacks "
                        "(a restarted motor_node or rotor_node resumes from the present)")
    p.add_argument("--no-respawn", action="store_true",
                   help="a crashed node stops the twin (default: it is restarted, at most 5 times with "
                        "back-off from 0.5 s, and rejoins)")
    p.add_argument("--supervised", action="store_true",
                   help="also start capture_detector_node and supervisor_node (then: ros2 topic pub supervisor/speed_target "
                        "std_msgs/msg/Float64 \"{data: 130.0}\")")
    m = p.add_argument_group("a free-running machine (the stand-in of a rig, for hardware-in-the-loop runs)")
    m.add_argument("--machine", action="store_true",
                   help="machine_node (plant, drive with watchdog, rig-like sensors) on the wall clock, and the "
                        "detector and supervisor in machine timing: nothing waits for anything")
    m.add_argument("--sensor-rate-hz", type=positive("--sensor-rate-hz"), default=500.0, help="Hz (500)")
    m.add_argument("--jitter", type=number("--jitter", lambda v: math.isfinite(v) and v >= 0, ">= 0"),
                   default=2.0e-4, help="s of uniform stamp jitter (0.0002)")
    m.add_argument("--noise", type=number("--noise", lambda v: 0 <= v < 0.5, "in [0, 0.5)"), default=0.01,
                   help="additive sensor noise, a fraction of each field's RMS (0.01)")
    m.add_argument("--delay", type=number("--delay", lambda v: 0 <= v <= 10, "in [0, 10]"), default=0.0,
                   help="s from a sample's instant to its publication (0)")
    m.add_argument("--drop", type=number("--drop", lambda v: 0 <= v < 1, "in [0, 1)"), default=0.0,
                   help="probability that a sample is lost (0)")
    m.add_argument("--rig-names", action="store_true",
                   help="publish on a rig's topic names (/rig/drive/joint_states, /rig/rotor/joint_states, "
                        "/rig/rotor/proximity; commands on /rig/drive/voltage_cmd), the supervision remapped to them")
    p.set_defaults(func=_cmd_up)

    p = sub.add_parser("voltage", help="command a running twin's motor voltage")
    vsub = p.add_subparsers(dest="action", required=True)
    for name, helptext in (("set", "one voltage command (V)"), ("ramp", "a ramp from the present voltage"),
                           ("profile", "a YAML/CSV profile, times relative to now")):
        q = vsub.add_parser(name, help=helptext)
        q.add_argument("--namespace", default="")
        q.add_argument("--domain-id", type=domain_id, default=None)
        q.add_argument("--timeout", type=positive("--timeout"), default=10.0, help="s to wait for the motor node")
        if name == "set":
            q.add_argument("value", type=finite("voltage"), help="V")
        elif name == "ramp":
            q.add_argument("--rate", type=positive("--rate"), required=True, help="V/s")
            q.add_argument("--to", type=finite("--to"), required=True, help="target V")
            q.add_argument("--from", dest="start", type=finite("--from"), help="start V (default: present)")
        else:
            q.add_argument("file", help="profile file")
        q.set_defaults(func=_cmd_voltage)

    p = sub.add_parser("target", help="give a supervised twin a speed target (confirmed by the supervisor)")
    p.add_argument("value", type=number("target", lambda v: math.isfinite(v) and v >= 0, "a speed >= 0"), help="rad/s")
    p.add_argument("--namespace", default="")
    p.add_argument("--domain-id", type=domain_id, default=None)
    p.add_argument("--timeout", type=positive("--timeout"), default=10.0, help="s to wait for the supervisor")
    p.set_defaults(func=_cmd_target)
