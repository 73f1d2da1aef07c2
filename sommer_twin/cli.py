"""``sommer-twin``: command-line front end of the twin.

Subcommands
-----------
simulate   one transient of a scenario (step, ramp or profile input) and its summary
threshold  least step input that escapes a capture zone, by bisection on transients
reproduce  the chapter reproduction report (report.md, report.json, figures)
analyze    Campbell, response, steady-state, stability, stability-map, ujoint

Every subcommand takes ``--scenario NAME`` (a file in ``config/`` or a path) and
``--set KEY=VALUE`` overrides with the dotted keys of the scenario file, e.g.
``--set structure.external_damping=100 --set drive.resistance=5.1``.  Bad input
prints one ``error: ...`` line and exits with status 2.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from .physics.parameter_set import ParameterError

__all__ = ["main"]

SET_HELP = (
    "override a scenario value with its dotted key, e.g. structure.external_damping=100, "
    "drive.resistance=5.1, initial.spin_speed=200, simulation.time_step=5e-5 (repeatable)"
)


def _add_scenario_args(p: argparse.ArgumentParser):
    p.add_argument("--scenario", required=True, help="scenario name in config/ or a YAML path")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)


def _write_json(path, payload):
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(payload, indent=2, default=_json_default))


def _json_default(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    return str(o)


def _number(name, check, requirement):
    """argparse type: a float passing ``check``, else a one-line error naming ``name``."""
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got '{text}'") from None
        if not check(v):
            raise argparse.ArgumentTypeError(f"{name} must be {requirement}, got '{text}'")
        return v
    return parse


def _positive(name):
    return _number(name, lambda v: v > 0 and math.isfinite(v), "> 0")


def _finite(name):
    return _number(name, math.isfinite, "finite")


# -- simulate ------------------------------------------------------------------------
def _cmd_simulate(args) -> int:
    from .simulation.profiles import InputProfile
    from .simulation.scenario import load_scenario
    from .simulation.transient import simulate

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
    _write_json(args.json, {"scenario": scenario.name, **result.to_dict(samples=args.samples)})
    if args.plot:
        result.plot(args.plot)
        print(f"  plot              {args.plot}")
    return 1 if summary.diverged else 0


# -- threshold -----------------------------------------------------------------------
def _cmd_threshold(args) -> int:
    from .simulation.scenario import load_scenario
    from .simulation.threshold import escape_threshold

    scenario = load_scenario(args.scenario, args.overrides)
    workers = args.workers if args.workers else min(2, os.cpu_count() or 1)
    if args.all_edges:  # every edge in [lo, hi]: scan, then bisect each (issue 12)
        from .simulation.threshold import escape_windows
        result = escape_windows(scenario, args.lo, args.hi, n_scan=args.scan, tol=args.tol,
                                duration=args.duration, time_step=args.dt, workers=workers)
    else:
        result = escape_threshold(scenario, args.lo, args.hi, tol=args.tol, duration=args.duration,
                                  time_step=args.dt, workers=workers)
    print(result.text())
    _write_json(args.json, result.to_dict())
    return 0


# -- reproduce -----------------------------------------------------------------------
def _cmd_reproduce(args) -> int:
    from .reproduce.run import reproduce

    checks, md, _ = reproduce(Path(args.out), quick=args.quick, workers=args.workers)
    failed = [c for c in checks if not c.passed]
    print(f"{len(checks) - len(failed)} of {len(checks)} checks pass; report: {md}")
    for c in failed:
        print(f"  FAIL {c.id}: chapter {c.chapter} twin {c.twin} tolerance {c.tolerance}")
    return 1 if failed else 0


# -- demo, up, voltage ------------------------------------------------------------------
def _cmd_demo(args) -> int:
    from .tools.demo import demo

    return demo(domain_id=args.domain_id, real_time_factor=args.real_time_factor)


def _cmd_up(args) -> int:
    from .tools.launch import up

    return up(args.scenario, args.overrides, namespace=args.namespace, domain_id=args.domain_id,
              localhost_only=not args.any_host, real_time_factor=args.real_time_factor,
              exchange_rate_hz=args.exchange_rate_hz, duration=args.duration or 0.0, voltage=args.voltage,
              status=not args.quiet)


def _cmd_voltage(args) -> int:
    from .tools.voltage import send_voltage

    return send_voltage(args.action, value=getattr(args, "value", None) if args.action == "set" else getattr(args, "to", None),
                        rate=getattr(args, "rate", None), start=getattr(args, "start", None),
                        profile_file=getattr(args, "file", None), namespace=args.namespace,
                        domain_id=args.domain_id, timeout=args.timeout)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sommer-twin", description="Digital twin of non-ideally driven rotors (Sommerfeld effect)."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", help="one transient of a scenario")
    _add_scenario_args(p)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--voltage", type=_finite("--voltage"), help="step voltage in V (motor drive)")
    src.add_argument("--torque", type=_finite("--torque"), help="step torque in N·m (torque drive)")
    src.add_argument("--profile", help="YAML/CSV profile file of (time s, command) points")
    src.add_argument("--ramp-rate", type=_positive("--ramp-rate"), help="ramp rate in V/s (or N·m/s)")
    p.add_argument("--ramp-to", type=_finite("--ramp-to"), help="ramp target command")
    p.add_argument("--ramp-from", type=_finite("--ramp-from"), help="ramp start command (default input.command)")
    p.add_argument("--ramp-at", type=float, default=0.0, help="ramp start time in s")
    p.add_argument("--hold", type=float, default=0.0, help="hold time at the ramp target in s")
    p.add_argument("--back-to", type=_finite("--back-to"), help="ramp back down to this command after the hold")
    p.add_argument("--step-from", type=_finite("--step-from"), help="command before the step at t=0 (coast-down)")
    p.add_argument("--duration", type=_positive("--duration"), help="simulated time in s")
    p.add_argument("--dt", type=_positive("--dt"), help="RK4 step in s")
    p.add_argument("--window", type=_positive("--window"), help="summary window in s")
    p.add_argument("--json", help="write the summary (and --samples) as JSON")
    p.add_argument("--samples", action="store_true", help="include the recorded samples in --json")
    p.add_argument("--plot", help="write a PNG of speed, whirl and command")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("threshold", help="least step input that escapes (bisection)")
    _add_scenario_args(p)
    p.add_argument("--lo", type=_finite("--lo"), required=True, help="a captured step input (V or N·m)")
    p.add_argument("--hi", type=_finite("--hi"), required=True, help="an escaping step input (V or N·m)")
    p.add_argument("--tol", type=_positive("--tol"), default=0.01, help="bracket width to stop at")
    p.add_argument("--duration", type=_positive("--duration"), help="transient length in s")
    p.add_argument("--dt", type=_positive("--dt"), help="RK4 step in s")
    p.add_argument("--workers", type=int, default=0, help="parallel transients per round (default: cores, max 2)")
    p.add_argument("--json", help="write escape_voltage/escape_torque and the bracketing runs")
    p.add_argument("--all-edges", action="store_true",
                   help="every captured/escaped edge in [--lo, --hi]: a --scan point scan, each edge bisected to --tol")
    p.add_argument("--scan", type=int, default=41, help="with --all-edges: commands of the coarse scan (default 41)")
    p.set_defaults(func=_cmd_threshold)

    p = sub.add_parser("demo", help="the twin up as three processes: a capture and its escape")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: env or 0)")
    p.add_argument("--real-time-factor", type=_positive("--real-time-factor"), default=10.0)
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("up", help="bring the node set up as separate processes")
    _add_scenario_args(p)
    p.add_argument("--namespace", default="", help="namespace of the twin's topics (default: root)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: env or 0)")
    p.add_argument("--any-host", action="store_true", help="do not restrict discovery to localhost")
    p.add_argument("--real-time-factor", type=float, default=1.0, help="1 = wall-clock pace, 0 = as fast as possible")
    p.add_argument("--exchange-rate-hz", type=_positive("--exchange-rate-hz"), default=1000.0)
    p.add_argument("--duration", type=_positive("--duration"), help="stop after this simulated time in s")
    p.add_argument("--voltage", type=_finite("--voltage"), help="initial voltage command in V (default 0)")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.set_defaults(func=_cmd_up)

    p = sub.add_parser("voltage", help="command a running twin's motor voltage")
    vsub = p.add_subparsers(dest="action", required=True)
    for name, helptext in (("set", "one voltage command (V)"), ("ramp", "a ramp from the present voltage"),
                           ("profile", "a YAML/CSV profile, times relative to now")):
        q = vsub.add_parser(name, help=helptext)
        q.add_argument("--namespace", default="")
        q.add_argument("--domain-id", type=int, default=None)
        q.add_argument("--timeout", type=_positive("--timeout"), default=10.0, help="s to wait for the motor node")
        if name == "set":
            q.add_argument("value", type=_finite("voltage"), help="V")
        elif name == "ramp":
            q.add_argument("--rate", type=_positive("--rate"), required=True, help="V/s")
            q.add_argument("--to", type=_finite("--to"), required=True, help="target V")
            q.add_argument("--from", dest="start", type=_finite("--from"), help="start V (default: present)")
        else:
            q.add_argument("file", help="profile file")
        q.set_defaults(func=_cmd_voltage)

    p = sub.add_parser("reproduce", help="chapter reproduction report")
    p.add_argument("--quick", action="store_true", help="the fast subset (< 2 min)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.set_defaults(func=_cmd_reproduce)

    from .analyses.cli import register as register_analyses
    from .logging.cli import register as register_logging

    register_analyses(sub)
    register_logging(sub)
    from .sweep.cli import register as register_sweep

    register_sweep(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
