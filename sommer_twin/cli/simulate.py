"""``sommer-twin simulate`` and ``sommer-twin threshold``: monolithic transients."""
from __future__ import annotations

import os

from ..physics.parameter_set import ParameterError
from .common import add_scenario_args, finite, positive, write_json

__all__ = ["register"]


def _cmd_simulate(args) -> int:
    from ..simulation.profiles import InputProfile
    from ..simulation.scenario import load_scenario
    from ..simulation.transient import simulate

    scenario = load_scenario(args.scenario, args.overrides)
    if args.profile:
        profile = InputProfile.from_file(args.profile)
    elif args.ramp_rate is not None:
        start = scenario.command if args.ramp_from is None else args.ramp_from
        target = args.ramp_to
        if target is None:
            raise ParameterError("--ramp-rate needs --ramp-to")
        profile = InputProfile.ramp(args.ramp_rate, target, start=start, at=args.ramp_at,
                                    hold=args.hold, back_to=args.back_to)
    else:
        value = args.voltage if args.voltage is not None else args.torque
        if args.voltage is not None and scenario.drive is None:
            raise ParameterError(f"scenario {scenario.name} has a torque drive: use --torque")
        if args.torque is not None and scenario.drive is not None:
            raise ParameterError(f"scenario {scenario.name} has a motor drive: use --voltage")
        if value is None:
            value = scenario.command
        if args.step_from is not None:
            profile = InputProfile.step(args.step_from, value, at=0.0)
        else:
            profile = InputProfile.constant(value)
    duration = args.duration if args.duration is not None else max(scenario.settings.duration, profile.end_time)
    result = simulate(scenario, profile, duration=duration, time_step=args.dt, window=args.window)
    summary = result.summary()
    print(summary.text())
    write_json(args.json, {"scenario": scenario.name, **result.to_dict(samples=args.samples)})
    if args.plot:
        result.plot(args.plot)
        print(f"  plot              {args.plot}")
    return 1 if summary.diverged else 0


def _cmd_threshold(args) -> int:
    from ..simulation.scenario import load_scenario
    from ..simulation.threshold import escape_threshold

    scenario = load_scenario(args.scenario, args.overrides)
    workers = args.workers if args.workers else min(2, os.cpu_count() or 1)
    if args.all_edges:  # every edge in [lo, hi]: scan, then bisect each
        from ..simulation.threshold import escape_windows

        result = escape_windows(scenario, args.lo, args.hi, n_scan=args.scan, tol=args.tol,
                                duration=args.duration, time_step=args.dt, workers=workers)
    else:
        result = escape_threshold(scenario, args.lo, args.hi, tol=args.tol, duration=args.duration,
                                  time_step=args.dt, workers=workers)
    print(result.text())
    write_json(args.json, result.to_dict())
    return 0


def register(sub) -> None:
    p = sub.add_parser("simulate", help="one transient of a scenario")
    add_scenario_args(p)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--voltage", type=finite("--voltage"), help="step voltage in V (motor drive)")
    src.add_argument("--torque", type=finite("--torque"), help="step torque in N·m (torque drive)")
    src.add_argument("--profile", help="YAML/CSV profile file of (time s, command) points")
    src.add_argument("--ramp-rate", type=positive("--ramp-rate"), help="ramp rate in V/s (or N·m/s)")
    p.add_argument("--ramp-to", type=finite("--ramp-to"), help="ramp target command")
    p.add_argument("--ramp-from", type=finite("--ramp-from"), help="ramp start command (default input.command)")
    p.add_argument("--ramp-at", type=float, default=0.0, help="ramp start time in s")
    p.add_argument("--hold", type=float, default=0.0, help="hold time at the ramp target in s")
    p.add_argument("--back-to", type=finite("--back-to"), help="ramp back down to this command after the hold")
    p.add_argument("--step-from", type=finite("--step-from"), help="command before the step at t=0 (coast-down)")
    p.add_argument("--duration", type=positive("--duration"), help="simulated time in s")
    p.add_argument("--dt", type=positive("--dt"), help="RK4 step in s")
    p.add_argument("--window", type=positive("--window"), help="summary window in s")
    p.add_argument("--json", help="write the summary (and --samples) as JSON")
    p.add_argument("--samples", action="store_true", help="include the recorded samples in --json")
    p.add_argument("--plot", help="write a PNG of speed, whirl and command")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("threshold", help="least step input that escapes (bisection)")
    add_scenario_args(p)
    p.add_argument("--lo", type=finite("--lo"), required=True, help="a captured step input (V or N·m)")
    p.add_argument("--hi", type=finite("--hi"), required=True, help="an escaping step input (V or N·m)")
    p.add_argument("--tol", type=positive("--tol"), default=0.01, help="bracket width to stop at")
    p.add_argument("--duration", type=positive("--duration"), help="transient length in s")
    p.add_argument("--dt", type=positive("--dt"), help="RK4 step in s")
    p.add_argument("--workers", type=int, default=0, help="parallel transients per round (default: cores, max 2)")
    p.add_argument("--json", help="write escape_voltage/escape_torque and the bracketing runs")
    p.add_argument("--all-edges", action="store_true",
                   help="every captured/escaped edge in [--lo, --hi]: a --scan point scan, each edge bisected to --tol")
    p.add_argument("--scan", type=int, default=41, help="with --all-edges: commands of the coarse scan (default 41)")
    p.set_defaults(func=_cmd_threshold)
