"""``sommer-twin fit``: calibrate a scenario from a recorded run (a rosbag2/MCAP bag).

::

    sommer-twin fit BAG --scenario NAME --free KEY [--free KEY ...] [--set KEY=VALUE ...]
        [--window T0:T1] [--remap TWIN:=BAG ...] [--bias CHANNEL ...] [--out FITTED.yaml]
        [--json FILE] [--plot FILE.png]

Exit status: 0 when the fit converged (warnings about what the data do not constrain are
printed, not failures: the estimate is a minimum and says where it cannot tell); 1 when
it stalled or ran out of iterations -- the point reached is not a minimum, so its
estimates and standard errors are no calibration -- with the text, ``--json``, ``--out``
and ``--plot`` written all the same (to look at, or to restart from with ``--scenario
FITTED.yaml``) and one line on stderr saying so; 2 for bad input (one ``error:`` line).

The walk-through is ``docs/calibration.md``, the estimate and its numerics
``docs/fitting.md``; the logic is :mod:`sommer_twin.calibration` (no ROS).
"""
from __future__ import annotations

import argparse
import sys

from .common import SET_HELP, write_json

__all__ = ["register"]


def _cmd_fit(args) -> int:
    from ..calibration.fit import fit
    from ..calibration.recorded import parse_window

    window = parse_window(args.window) if args.window is not None else None
    progress = (lambda line: print(line, file=sys.stderr, flush=True)) if args.verbose else None
    result = fit(args.bag, args.scenario, args.free, overrides=args.overrides, window=window, remap=args.remap,
                 segment=args.segment, channels=args.channel or None, bias=args.bias,
                 input_draws=args.input_draws, progress=progress)
    print(result.text())
    write_json(args.json, result.to_dict())
    if args.out:
        result.write_scenario(args.out)
        print(f"  fitted scenario   {args.out}  (--scenario {args.out}, --ros-args --params-file {args.out})")
    if args.plot:
        result.plot(args.plot)
        print(f"  plot              {args.plot}")
    if not result.converged:
        # a script that goes on to supervise with --out must not take a non-minimum for a calibration
        what = "stalled" if result.stalled else "did not converge"
        print(f"sommer-twin fit: the fit {what} ({result.message}); its estimates are not a minimum "
              "(exit status 1)", file=sys.stderr)
        return 1
    return 0


def _segment(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--segment must be a number of s, got '{text}'") from None
    if not (v >= 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"--segment must be >= 0 s, got '{text}'")
    return v


def _draws(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--input-draws must be an integer, got '{text}'") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"--input-draws must be >= 0, got '{text}'")
    return v


def register(sub) -> None:
    p = sub.add_parser(
        "fit", help="estimate scenario parameters from a recorded run (a rosbag2/MCAP bag)",
        description="Estimate the --free scenario keys from what a bag measured (motor/state: terminal voltage, "
                    "armature current, shaft speed; rotor/state: spin speeds; rotor/whirl: whirl), driving the "
                    "model with the recorded terminal voltage (or torque). Prints each estimate with its standard "
                    "error, the correlations and the residual per channel; --out writes the fitted scenario.")
    p.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (or its .mcap file)")
    p.add_argument("--scenario", required=True, metavar="NAME",
                   help="the model: a scenario name in config/ or a YAML path (its values are the starting values)")
    p.add_argument("--free", action="append", required=True, metavar="KEY",
                   help="a dotted scenario key to estimate, e.g. drive.torque_constant, structure.external_damping "
                        "(repeatable)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument("--window", metavar="T0:T1", help="fit only T0-T1 s from the bag's first sample (either side "
                                                     "may be empty)")
    p.add_argument("--remap", action="append", default=[], metavar="TWIN:=BAG",
                   help="the bag's name for a twin topic or joint, e.g. motor/state:=/rig/drive/joint_states or "
                        "shaft:=motor_shaft (repeatable)")
    p.add_argument("--channel", action="append", default=[], metavar="NAME",
                   help="fit only these channels (e.g. armature_current, spin_speed, whirl_x; default: every "
                        "measured channel the model predicts)")
    p.add_argument("--bias", action="append", default=[], metavar="CHANNEL",
                   help="estimate a constant offset of this channel's sensor with the parameters, e.g. "
                        "armature_current (A) or shaft_speed (rad/s) (repeatable)")
    p.add_argument("--segment", type=_segment, default=None, metavar="S",
                   help="multiple-shooting segment length in s (default 0.5; 0: one segment over the window)")
    p.add_argument("--input-draws", type=_draws, default=16, metavar="N",
                   help="draws of the input's noise carried into the standard errors (default 16; 0: off)")
    p.add_argument("--out", metavar="FITTED.yaml", help="write the fitted scenario (a ROS 2 parameter file)")
    p.add_argument("--json", metavar="FILE", help="write estimates, correlation, residuals as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="measured against fitted per channel, with the residuals")
    p.add_argument("-v", "--verbose", action="store_true", help="one progress line per iteration on stderr")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from ..calibration.problem import DEFAULT_SEGMENT

    if args.segment is None:
        args.segment = DEFAULT_SEGMENT
    return _cmd_fit(args)

