"""What every ``sommer-twin`` subcommand shares: scenario options, number parsers, JSON."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["SET_HELP", "PLANT_HELP", "add_scenario_args", "add_plant_args", "write_json", "json_default", "number", "positive", "finite",
           "domain_id"]

SET_HELP = (
    "override a scenario value with its dotted key, e.g. structure.external_damping=100, "
    "drive.resistance=5.1, initial.spin_speed=200, simulation.time_step=5e-5 (repeatable)"
)


PLANT_HELP = ("how the machine (motor and rotor) differs from the model, a dotted KEY=VALUE on top of the "
              "scenario and --set, e.g. drive.torque_constant=0.55 (repeatable); the detector and supervisor "
              "are told only the scenario and --set")


def add_plant_args(p: argparse.ArgumentParser) -> None:
    """Repeatable ``--plant-set KEY=VALUE``: the plant (motor, rotor) apart from the model."""
    p.add_argument("--plant-set", dest="plant_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help=PLANT_HELP)


def add_scenario_args(p: argparse.ArgumentParser, required: bool = True, default: str | None = None):
    """``--scenario NAME`` and repeatable ``--set KEY=VALUE``."""
    help_text = "scenario name in config/ or a YAML path" + (f" (default {default})" if default else "")
    p.add_argument("--scenario", required=required and default is None, default=default, metavar="NAME",
                   help=help_text)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)


def json_default(o):
    """JSON encoder fallback: numpy scalars and arrays, non-finite floats as null."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def write_json(path, payload) -> None:
    """Write ``payload`` as JSON (NaN and inf become null); nothing when ``path`` is empty."""
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(_clean(payload), indent=2, default=json_default))


class OneLineParser(argparse.ArgumentParser):
    """argparse with the twin's error convention: one ``error: ...`` line, exit status 2
    (argparse's default prints the whole usage first).  Sub-commands inherit it."""

    def error(self, message):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def number(name, check, requirement):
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


def positive(name):
    return number(name, lambda v: v > 0 and math.isfinite(v), "> 0")


def finite(name):
    return number(name, math.isfinite, "finite")


def domain_id(text):
    """argparse type of ``--domain-id``: an integer Fast DDS accepts (0-232)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--domain-id must be an integer, got '{text}'") from None
    if not 0 <= v <= 232:
        raise argparse.ArgumentTypeError(f"--domain-id must be in 0-232 (Fast DDS port range), got {v}")
    return v
