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


def _positive(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got '{text}'") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got '{text}'")
        return v
    return parse


def _finite(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got '{text}'") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got '{text}'")
        return v
    return parse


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


# -- demo ----------------------------------------------------------------------------
def _cmd_demo(args) -> int:
    """Second kind: captured at 60 V, escapes at 85 V (monolithic transients)."""
    from .simulation.scenario import load_scenario
    from .simulation.transient import simulate

    scenario = load_scenario("second_kind")
    print("sommer_twin demo: Sommerfeld effect of the second kind (chapter Section 5)")
    print(f"  unstable speed band of the asymmetric shaft: {scenario.structure.principal_frequencies[0]:.2f}"
          f"-{scenario.structure.principal_frequencies[1]:.2f} rad/s (undamped bounds)")
    for volts in (40.0, 60.0, 85.0):
        s = simulate(scenario, volts, duration=40.0).summary()
        verdict = ("captured at the lower instability bound" if s.captured
                   else f"runs at V/k_m = {volts / scenario.drive.torque_constant:.1f} rad/s")
        print(f"  step to {volts:5.1f} V: mean speed {s.mean_speed:7.2f} rad/s, "
              f"whirl {s.whirl_amplitude * 1e3:7.3f} mm -> {verdict}")
    return 0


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
    p.set_defaults(func=_cmd_threshold)

    p = sub.add_parser("demo", help="a short demonstration of capture and escape")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("reproduce", help="chapter reproduction report")
    p.add_argument("--quick", action="store_true", help="the fast subset (< 2 min)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.set_defaults(func=_cmd_reproduce)

    try:
        from .analyses.cli import register
    except ModuleNotFoundError as exc:  # only while the analyses package is absent
        if exc.name not in ("sommer_twin.analyses.cli", "sommer_twin.analyses"):
            raise
    else:
        register(sub)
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
