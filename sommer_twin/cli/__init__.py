"""``sommer-twin``: the command line of the twin, one module per command group.

=============  ==========================================================================
``simulate``   one transient of a scenario (step, ramp or profile input) and its summary
``threshold``  least step input that escapes a capture zone, by bisection on transients
``reproduce``  the chapter reproduction report (report.md, report.json, figures)
``analyze``    Campbell, response, steady-state, stability, stability-map, ujoint
``up``         the node set as separate processes, with a live status line
``voltage``    commands to a running twin's motor
``demo``       the twin up, a capture of the second kind and its escape
``supervise``  the five-node graph (detector and supervisor included) on a speed target
``evaluate``   the detector's and supervisor's evaluation suite
``record``     a running twin into a rosbag2/MCAP bag (``--recover`` a killed recorder's)
``replay``     a bag into Rerun with the twin's blueprint
``bags``       the sample bags in ``bags/``
``sweep``      grid maps of a quantity over one or two parameters, on Dask
``fit``        scenario parameters estimated from a recorded run (calibration)
``detect``     the capture detector over a recorded run (a twin's or a rig's bag), offline
``play``       a bag's messages published at their recorded pace (``ros2 bag play``'s stand-in)
=============  ==========================================================================

Every scenario command takes ``--scenario NAME`` (a file in ``config/`` or a path) and
``--set KEY=VALUE`` overrides with the dotted keys of the scenario file.  Bad input
prints one ``error: ...`` line and exits with status 2.
"""
from __future__ import annotations

import argparse
import sys

from ..physics.parameter_set import ParameterError
from ..sweep import cli as sweep
from . import analyze, detect, fit, play, record, reproduce, simulate, supervise, twin
from .common import OneLineParser

__all__ = ["main", "build_parser"]

#: command groups in the order ``--help`` lists them
GROUPS = (simulate, reproduce, twin, supervise, analyze, record, sweep, fit, detect, play)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="sommer-twin", description="Digital twin of non-ideally driven rotors (Sommerfeld effect)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that is missing, unreadable or unwritable, a full disk
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def run() -> None:
    """The process's entry (``sommer-twin``, ``python -m sommer_twin.cli``): :func:`main`,
    then exit with its status.  An interrupted command (130) exits so whatever is pressed
    while the interpreter shuts down: a second Ctrl-C (a user pressing again) would
    otherwise end it by the signal instead."""
    code = main()
    if code == 130:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
