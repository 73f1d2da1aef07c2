"""``sommer-twin analyze <analysis>``: the analyses from the command line.

    sommer-twin analyze campbell --scenario first_kind_lateral --json c.json --plot fig3.png

Every analysis takes ``--scenario NAME``, ``--set KEY=VALUE`` (repeatable dotted
overrides, see :func:`~sommer_twin.simulation.scenario.load_scenario`), ``--json FILE``
and ``--plot FILE.png``.  Invalid input prints one ``error: ...`` line to stderr and
returns 2.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..physics.parameter_set import ParameterError
from ..simulation.scenario import load_scenario
from .common import write_json

__all__ = ["register", "run_analysis", "ANALYSES"]

#: analysis name -> default scenario
ANALYSES = {
    "campbell": "first_kind_lateral",
    "response": "first_kind_lateral",
    "steady-state": "first_kind_lateral",
    "stability": "second_kind",
    "stability-map": "second_kind",
    "ujoint": "first_kind_torsional",
}

_HELP = {
    "campbell": "whirl frequencies vs spin speed and critical speeds (Eq. 2, Fig. 3)",
    "response": "unbalance frequency response, amplitudes and phases (Eq. 2, Fig. 4)",
    "steady-state": "energy balance W_m = W_d: V(omega), jumps, unreachable bands (Eq. 6-7, Figs. 5-6)",
    "stability": "stability boundaries of the asymmetric shaft by Floquet / rotating frame (Eq. 21, 27)",
    "stability-map": "unstable region over (kappa, Omega*) or (kappa, xi, Omega*) (Figs. 17-19, 25-26)",
    "ujoint": "Fourier coefficients of the Cardan speed ratio, omega_n0, Zone A/B (Eq. 18)",
}


def _read_path(file) -> tuple:
    """A voltage-speed path from CSV (two columns: voltage V, speed rad/s) or JSON."""
    p = Path(file)
    if not p.is_file():
        raise ParameterError(f"--path: no such file '{file}'")
    try:
        if p.suffix.lower() == ".json":
            d = json.loads(p.read_text())
            if isinstance(d, dict) and "path" in d:
                d = d["path"]
            if isinstance(d, dict):
                v = d.get("voltage", d.get("voltage_V"))
                s = d.get("speed", d.get("speed_rad_s"))
                return np.asarray(v, float), np.asarray(s, float)
            arr = np.asarray(d, float)
        else:
            arr = np.loadtxt(p, delimiter=",", ndmin=2, comments="#")
    except (ValueError, TypeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"--path: cannot read '{file}' ({str(exc).splitlines()[0]})") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ParameterError(f"--path: '{file}' must hold two columns: voltage (V), speed (rad/s)")
    return arr[:, 0], arr[:, 1]


def _speeds(args, default_points):
    if args.speed_min is None:
        return None
    if args.speed_max is None:
        raise ParameterError("--speed-min needs --speed-max")
    if not args.speed_max > args.speed_min:
        raise ParameterError("--speed-max must exceed --speed-min")
    return np.linspace(args.speed_min, args.speed_max, args.points or default_points)


def run_analysis(name: str, scenario, args) -> object:
    """Compute one analysis for a loaded scenario with the parsed CLI options."""
    from ..analyses import (campbell_diagram, stability, stability_map_for, steady_state, unbalance_response,
                   ujoint_spectrum)

    st = scenario.structure
    label = scenario.name
    if name == "campbell":
        return campbell_diagram(st, speeds=_speeds(args, 400), speed_max=args.speed_max,
                                n_speeds=args.points or 400, scenario=label, definition=args.definition)
    if name == "response":
        return unbalance_response(st, speeds=_speeds(args, 800), speed_max=args.speed_max,
                                  n_speeds=args.points or 800, scenario=label)
    if name == "steady-state":
        return steady_state(st, scenario.drive, speeds=_speeds(args, 2000), speed_max=args.speed_max,
                            n_speeds=args.points or 2000, voltages=args.voltage or (), scenario=label)
    if name == "stability":
        return stability(st, speeds=_speeds(args, 1201), speed_max=args.speed_max,
                         n_speeds=args.points or 1201, method=args.method, scenario=label)
    if name == "stability-map":
        if not 0 < args.kappa_max < 1:
            raise ParameterError("--kappa-max must be in (0, 1)")
        if args.kappa_points < 2 or args.omega_points < 2:
            raise ParameterError("--kappa-points and --omega-points must be >= 2")
        if not 0 <= args.omega_star_min < args.omega_star_max:
            raise ParameterError("need 0 <= --omega-star-min < --omega-star-max")
        kappa = np.linspace(0.0, args.kappa_max, args.kappa_points)
        omega = np.linspace(max(args.omega_star_min, 1e-3), args.omega_star_max, args.omega_points)
        xi = None
        if args.xi_points:
            if args.xi_max is None or args.xi_max <= 0:
                raise ParameterError("--xi-points needs --xi-max > 0")
            xi = np.linspace(0.0, args.xi_max, args.xi_points)
        elif args.xi:
            xi = np.asarray(args.xi, float)
        path = _read_path(args.path) if args.path else None
        return stability_map_for(st, kappa, omega, xi, method=args.method, path=path, scenario=label)
    if name == "ujoint":
        return ujoint_spectrum(st, n_harmonics=args.harmonics, scenario=label)
    raise ParameterError(f"unknown analysis '{name}'")


def _handler(name):
    def run(args) -> int:
        try:
            scenario = load_scenario(args.scenario or ANALYSES[name], args.set)
            result = run_analysis(name, scenario, args)
        except ParameterError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(result.summary())
        for target, write in ((args.json, lambda f: write_json(f, result.to_dict())),
                              (args.plot, result.plot)):
            if not target:
                continue
            try:
                write(target)
            except OSError as exc:  # unwritable output path: one line, not a traceback
                print(f"error: cannot write '{target}': {exc.strerror or exc}", file=sys.stderr)
                return 2
            print(f"wrote {target}")
        return 0

    return run


def _common(p, name):
    p.add_argument("--scenario", metavar="NAME", default=None,
                   help=f"scenario name in config/ or a YAML path (default {ANALYSES[name]})")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a scenario value, e.g. structure.external_damping=100 (repeatable)")
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="draw the figure")


def _speed_range(p, points_help):
    p.add_argument("--speed-min", type=float, metavar="RAD_S", help="lowest spin speed in rad/s")
    p.add_argument("--speed-max", type=float, metavar="RAD_S", help="highest spin speed in rad/s")
    p.add_argument("--points", type=int, metavar="N", help=points_help)


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``analyze`` subcommand with one sub-subcommand per analysis."""
    parser = subparsers.add_parser(
        "analyze", help="steady-state and stability analyses (Campbell, response, energy balance, ...)",
        description="Library analyses of the chapter's rotors; each prints a summary and can write "
                    "JSON and a PNG figure.")
    sub = parser.add_subparsers(dest="analysis", metavar="ANALYSIS")
    sub.required = True
    for name in ANALYSES:
        p = sub.add_parser(name, help=_HELP[name], description=_HELP[name])
        _common(p, name)
        if name == "campbell":
            _speed_range(p, "number of speeds (default 400)")
            p.add_argument("--definition", choices=("natural", "damped"), default="natural",
                           help="whirl frequency |s| (default) or Im(s) of each eigenvalue s")
        elif name == "response":
            _speed_range(p, "number of speeds (default 800)")
        elif name == "steady-state":
            _speed_range(p, "number of speeds (default 2000)")
            p.add_argument("--voltage", type=float, action="append", metavar="V",
                           help="list all operating points at this voltage (N·m for a torque drive); repeatable")
        elif name == "stability":
            _speed_range(p, "number of speeds of the scan (default 1201)")
            p.add_argument("--method", choices=("floquet", "rotating", "both"), default="floquet",
                           help="Floquet monodromy (chapter), rotating-frame eigenvalues, or both with a cross-check")
        elif name == "stability-map":
            p.add_argument("--kappa-max", type=float, default=0.9, help="largest kappa (default 0.9)")
            p.add_argument("--kappa-points", type=int, default=200, help="kappa points (default 200)")
            p.add_argument("--omega-star-min", type=float, default=0.01, help="smallest Omega* (default 0.01)")
            p.add_argument("--omega-star-max", type=float, default=2.0, help="largest Omega* (default 2)")
            p.add_argument("--omega-points", type=int, default=200, help="Omega* points (default 200)")
            p.add_argument("--xi", type=float, action="append", metavar="XI",
                           help="damping ratio c/(2 m Omega_avg); repeatable (default: the scenario's)")
            p.add_argument("--xi-max", type=float, help="with --xi-points: 3-D map over xi in [0, XI_MAX]")
            p.add_argument("--xi-points", type=int, help="number of xi values of the 3-D map")
            p.add_argument("--method", choices=("rotating", "floquet"), default="rotating",
                           help="rotating-frame eigenvalues (fast, default) or Floquet monodromy")
            p.add_argument("--path", metavar="FILE",
                           help="overlay a motor voltage-speed path: CSV 'voltage,speed' or JSON")
        elif name == "ujoint":
            p.add_argument("--harmonics", type=int, default=4, help="number of even harmonics a_2..a_2n (default 4)")
        p.set_defaults(func=_handler(name))
    return parser
