"""``sommer-twin sweep``: maps of outcomes, escape windows and analyses over a grid.

::

    sommer-twin sweep --scenario second_kind --grid structure.external_damping=40:120:17 \\
        --quantity escape_windows --range 50:120 --out out/c_map
    sommer-twin sweep --scenario second_kind --grid input.command=40:100:31 \\
        --grid structure.external_damping=40:120:9 --quantity outcome --out out/outcome_map \\
        --scheduler tcp://10.0.0.5:8786

The main CLI calls :func:`register`; this module imports neither Dask nor pyarrow
until a sweep runs, so other subcommands do not pay for them.  Bad input prints one
``error: ...`` line and exits with status 2 before anything is written.
"""
from __future__ import annotations

import argparse
import signal
import sys

from ..physics.parameter_set import ParameterError

__all__ = ["register", "main"]


def _cmd_sweep(args) -> int:
    from .runner import run_sweep
    from .spec import SweepSpec

    if args.scheduler and args.workers is not None:
        raise ParameterError("--workers sizes the embedded cluster: omit it with --scheduler")
    if args.workers is not None and args.workers < 0:
        raise ParameterError(f"--workers must be >= 0 (0: serial, no Dask), got {args.workers}")
    if not args.grid:
        raise ParameterError("a sweep needs at least one --grid KEY=START:STOP:N")
    if not (args.connect_timeout > 0):
        raise ParameterError(f"--connect-timeout must be > 0 s, got {args.connect_timeout}")
    if args.chunk is not None and args.chunk < 1:
        raise ParameterError(f"--chunk must be >= 1, got {args.chunk}")
    spec = SweepSpec.create(args.scenario, args.grid, args.quantity, overrides=args.overrides,
                            command_range=args.command_range, scan_points=args.scan, tolerance=args.tol)

    def stop(signum, frame):  # SIGTERM ends the sweep like Ctrl-C: finished points stay stored
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop) if _main_thread() else None
    try:
        run = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                        progress=not args.quiet, connect_timeout=args.connect_timeout, chunk=args.chunk)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    stored = run.stored_before + run.computed
    if run.interrupted:
        print(f"interrupted: {stored} of {run.points_total} points stored in {run.out_dir}; "
              "run the same command with --resume to compute the rest", file=sys.stderr)
        return 130
    print(f"sweep {spec.quantity} of {spec.base_scenario().name}: {run.points_total} points "
          f"({run.stored_before} already stored, {run.computed} computed, {run.failed} failed or diverged) "
          f"in {run.elapsed_s:.1f} s on {run.mode}")
    print(f"  table    {run.table}")
    print(f"  summary  {run.summary}")
    if run.figure:
        print(f"  figure   {run.figure}")
    return 0


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to the main ``sommer-twin`` parser."""
    from .spec import QUANTITIES

    p = subparsers.add_parser(
        "sweep", help="maps over a parameter grid on Dask (outcome, escape windows, analyses)",
        description="One task per grid point on an embedded Dask LocalCluster (one worker per core) or an "
                    "existing cluster; rows stream to DIR/parts as they finish, DIR/results.parquet, "
                    "summary.json and a PNG at the end.")
    p.add_argument("--scenario", required=True, help="scenario name in config/ or a YAML path")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:N",
                   help="a grid axis over a dotted scenario key, N values from START to STOP (repeatable; "
                        "input.command included)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value for every point, e.g. simulation.duration=30 (repeatable)")
    p.add_argument("--quantity", required=True, metavar="Q",
                   help="what each point computes: " + "; ".join(f"{k}: {v}" for k, v in QUANTITIES.items()))
    p.add_argument("--range", dest="command_range", metavar="LO:HI",
                   help="escape_windows: step commands in V (N·m for a torque drive); "
                        "critical_speeds / stability_boundaries: spin speeds in rad/s")
    p.add_argument("--scan", type=int, default=41, help="escape_windows: commands of the coarse scan (default 41)")
    p.add_argument("--tol", type=float, default=0.01,
                   help="escape_windows: bisect each edge to this width in V or N·m (default 0.01)")
    p.add_argument("--out", required=True, metavar="DIR", help="result directory")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster, e.g. tcp://HOST:8786")
    p.add_argument("--workers", type=int, help="embedded cluster size (default: one per core); 0 = serial, no Dask")
    p.add_argument("--resume", action="store_true", help="skip the points already stored in DIR")
    p.add_argument("--connect-timeout", type=float, default=10.0, help="s to wait for the scheduler (default 10)")
    p.add_argument("--chunk", type=int, help="points per Dask task (default: ~0.25 s of work per task, "
                                             "escape_windows one point per task)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)
    return p


def main(argv=None) -> int:
    """Standalone entry point: ``python -m sommer_twin.sweep.cli sweep ...``."""
    parser = argparse.ArgumentParser(prog="sommer-twin")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
