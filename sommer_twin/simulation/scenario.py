"""Scenario files: one YAML per chapter case, loadable both here and as ROS 2 params.

A scenario file is a ROS 2 parameter file (``/**: ros__parameters: ...``) so that the
same file configures the nodes with ``--params-file``.  Its sections:

``scenario``   ``name``, ``description``
``structure``  ``model`` (``lateral_rotor`` | ``cardan_driveline`` | ``jeffcott_shaft``)
               and that model's parameters (see the model's parameter dataclass)
``drive``      ``kind`` (``motor`` | ``torque``); for ``motor`` the
               :class:`~sommer_twin.physics.motor.MotorParameters` fields
``input``      ``command``: default step input, V for a motor, N·m for a torque drive
``initial``    initial values of state variables by name (m, m/s, rad, rad/s, A)
``simulation`` :class:`SimulationSettings` fields
``machine``    :class:`MachineRatings`: the machine's data sheet -- rated speed, supply
               limit, overspeed trip -- which the nodes and the supervisor enforce

Overrides use dotted keys of this layout (``structure.external_damping=100``).  Every
error is a :class:`~sommer_twin.physics.parameter_set.ParameterError` with a one-line
message that names the key.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from ..physics.motor import MotorParameters
from ..physics.models import StructureModel, get_model
from ..physics.parameter_set import ParameterError, check, from_mapping, param

__all__ = [
    "Scenario",
    "SimulationSettings",
    "MachineRatings",
    "load_scenario",
    "scenario_names",
    "parse_overrides",
    "CONFIG_DIR",
    "SECTIONS",
    "build_scenario",
    "describe_key",
]

def _config_dir() -> Path:
    """Where the shipped scenario files are: ``SOMMER_TWIN_CONFIG``, the source tree,
    or ``<prefix>/share/sommer_twin/config`` of a colcon / pip install."""
    import os

    env = os.environ.get("SOMMER_TWIN_CONFIG")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    source = here.parents[2] / "config"
    if source.is_dir():
        return source
    for parent in here.parents:  # .../lib/pythonX.Y/site-packages/sommer_twin/simulation
        if parent.name == "lib":
            share = parent.parent / "share" / "sommer_twin" / "config"
            if share.is_dir():
                return share
    # a sourced ROS 2 workspace: the ament index's prefixes, looked up as ament_index_python
    # does, without importing ROS into this ROS-free layer
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / "sommer_twin").is_file():
            share = Path(prefix) / "share" / "sommer_twin" / "config"
            if share.is_dir():
                return share
    return source


CONFIG_DIR = _config_dir()
SECTIONS = ("scenario", "structure", "drive", "input", "initial", "simulation", "machine")


@dataclass(frozen=True)
class SimulationSettings:
    """Integration and summary settings of a transient (SI units)."""

    time_step: float = param(1.0e-4, "s", "RK4 step of the compiled kernel", "positive")
    duration: float = param(60.0, "s", "default simulated duration", "positive")
    record_rate_hz: float = param(1000.0, "Hz", "rate at which states are recorded", "positive")
    summary_window: float = param(10.0, "s", "final window for the mean speed and amplitude", "positive")
    capture_ratio: float = param(
        0.9, "-", "captured when mean speed < capture_ratio x vibration-free speed", "fraction"
    )
    whirl_limit: float = param(10.0, "m or rad", "whirl/twist magnitude treated as divergence", "positive")
    max_command: float = param(
        5000.0, "V or N·m", "largest |input| a transient accepts (and the supply limit where machine.* states "
        "none)", "positive"
    )

    def __post_init__(self):
        check(self, "simulation.")

    def record_every(self) -> int:
        """Kernel steps between recorded samples (at least 1)."""
        return max(1, int(round(1.0 / (self.record_rate_hz * self.time_step))))


@dataclass(frozen=True)
class MachineRatings:
    """The machine's data sheet (SI units): what the twin's nodes and supervisor enforce.

    A rig's drive has a rated speed and a supply it cannot exceed; the twin's motor node,
    its supervisor and the command-line tools hold the same limits at the boundary:
    a speed target above ``rated_speed`` is refused, no escape plan carries the rotor
    past it, the motor trips to its safe command above ``(1 + overspeed_margin) x
    rated_speed``, and the supply never gives more than ``supply_voltage`` (a motor
    drive, V) or ``torque_limit`` (a torque source, N·m).  The shipped scenarios state
    them from the chapter's ranges with a margin (each file's comments say which); 0
    means "not stated": no speed limit, and the supply limit falls back to
    ``simulation.max_command``.
    """

    rated_speed: float = param(0.0, "rad/s", "rated speed of the reported shaft (0: not stated)", "nonnegative")
    supply_voltage: float = param(0.0, "V", "supply voltage limit of a motor drive (0: simulation.max_command)",
                                  "nonnegative")
    torque_limit: float = param(0.0, "N·m", "torque limit of a torque-source drive (0: simulation.max_command)",
                                "nonnegative")
    overspeed_margin: float = param(0.1, "-", "the drive trips at (1 + overspeed_margin) x rated_speed",
                                    "fraction")

    def __post_init__(self):
        check(self, "machine.")


@dataclass(frozen=True)
class Scenario:
    """A fully validated scenario: structure, drive, default input and initial state."""

    name: str
    description: str
    model: StructureModel
    structure: Any
    drive: MotorParameters | None
    command: float
    initial: dict = field(default_factory=dict)
    settings: SimulationSettings = field(default_factory=SimulationSettings)
    machine: MachineRatings = field(default_factory=MachineRatings)
    source: str = ""
    values: dict = field(default_factory=dict)  # the flat dotted-key mapping it was built from

    @property
    def command_kind(self) -> str:
        """``'voltage'`` (V) for a motor drive, ``'torque'`` (N·m) for a torque source."""
        return "torque" if self.drive is None else "voltage"

    @property
    def command_unit(self) -> str:
        return "N·m" if self.drive is None else "V"

    @property
    def rated_speed(self) -> float:
        """rad/s: the machine's rated speed (``machine.rated_speed``; inf if not stated)."""
        return self.machine.rated_speed if self.machine.rated_speed > 0 else math.inf

    @property
    def overspeed_trip(self) -> float:
        """rad/s above which the drive trips to its safe command (inf: no rated speed stated)."""
        return self.rated_speed * (1.0 + self.machine.overspeed_margin)

    @property
    def supply_limit(self) -> float:
        """The largest |command| the machine's supply gives: ``machine.supply_voltage`` V
        for a motor drive, ``machine.torque_limit`` N·m for a torque source, else
        ``simulation.max_command``."""
        stated = self.machine.torque_limit if self.drive is None else self.machine.supply_voltage
        return stated if stated > 0 else self.settings.max_command

    @property
    def supply_limit_key(self) -> str:
        """The scenario key :attr:`supply_limit` comes from (for messages)."""
        stated = self.machine.torque_limit if self.drive is None else self.machine.supply_voltage
        if stated <= 0:
            return "simulation.max_command"
        return "machine.torque_limit" if self.drive is None else "machine.supply_voltage"

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.model.state_names + ("armature_current",)

    def initial_state(self) -> np.ndarray:
        """Composite initial state: structure states then armature current (SI)."""
        s = np.zeros(len(self.state_names))
        for key, value in self.initial.items():
            s[self.state_names.index(key)] = value
        return s

    def vibration_free_speed(self, command: float) -> float:
        """Steady reported speed in rad/s if no energy went into vibration.

        Drive torque balances the structure's viscous spin resistance b:
        torque source ``T / b``; motor ``k_m V / (k_m^2 + R_m b)`` (= V / k_m when b = 0).
        """
        b = self.structure.spin_damping_coefficient
        if self.drive is None:
            return command / b if b > 0 else math.inf
        km, r = self.drive.torque_constant, self.drive.resistance
        return km * command / (km * km + r * b)

    def replace(self, overrides: dict | Iterable[str] | None) -> "Scenario":
        """A new scenario with dotted-key overrides applied (and re-validated)."""
        values = dict(self.values)
        values.update(_normalise_overrides(overrides))
        return build_scenario(values, self.source)


def scenario_names() -> list[str]:
    """Names of the scenario files shipped in ``config/``."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def _flatten(tree: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def _read(path: Path) -> dict:
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0]
        raise ParameterError(f"{path.name}: not valid YAML ({first})") from None
    if not isinstance(doc, dict) or len(doc) != 1:
        raise ParameterError(f"{path.name}: expected one '/**:' node section with ros__parameters")
    (node_key, body), = doc.items()
    if not isinstance(body, dict) or "ros__parameters" not in body:
        raise ParameterError(f"{path.name}: section '{node_key}' has no ros__parameters")
    return _flatten(body["ros__parameters"])


def parse_overrides(items: Iterable[str]) -> dict:
    """Parse ``KEY=VALUE`` strings (VALUE as a YAML scalar) into a dict."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ParameterError(f"--set expects KEY=VALUE, got '{item}'")
        key, text = item.split("=", 1)
        key = key.strip()
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text
        if isinstance(value, str):
            # YAML 1.1 reads '5e-5' (no dot) as a string; users mean the number
            try:
                value = float(value)
            except ValueError:
                pass
        out[key] = value
    return out


def _normalise_overrides(overrides) -> dict:
    if overrides is None:
        return {}
    if isinstance(overrides, dict):
        return dict(overrides)
    return parse_overrides(overrides)


def _section(values: dict, name: str) -> dict:
    return {k[len(name) + 1:]: v for k, v in values.items() if k.startswith(name + ".")}


def build_scenario(values: dict, source: str) -> Scenario:
    for key in values:
        if key.split(".", 1)[0] not in SECTIONS or "." not in key:
            raise ParameterError(f"unknown key '{key}' (sections: {', '.join(SECTIONS)})")
    meta = _section(values, "scenario")
    for key in meta:
        if key not in ("name", "description"):
            raise ParameterError(f"unknown key 'scenario.{key}' (known: description, name)")

    structure_values = _section(values, "structure")
    model_name = structure_values.pop("model", None)
    if model_name is None:
        raise ParameterError("structure.model is required")
    model = get_model(str(model_name))
    structure = from_mapping(model.parameters, structure_values, "structure.")

    drive_values = _section(values, "drive")
    kind = drive_values.pop("kind", "motor")
    if kind == "motor":
        drive = from_mapping(MotorParameters, drive_values, "drive.")
    elif kind == "torque":
        # motor constants may stay in the file (so `--set drive.kind=motor` switches the
        # drive); they are still validated but an ideal torque source ignores them
        from_mapping(MotorParameters, drive_values, "drive.")
        drive = None
    else:
        raise ParameterError(f"drive.kind must be 'motor' or 'torque', got {kind!r}")

    input_values = _section(values, "input")
    for key in input_values:
        if key != "command":
            raise ParameterError(f"unknown key 'input.{key}' (known: command)")
    command = input_values.get("command", 0.0)
    if isinstance(command, bool) or not isinstance(command, (int, float)) or not math.isfinite(command):
        raise ParameterError(f"input.command must be a finite number, got {command!r}")

    state_names = model.state_names + ("armature_current",)
    initial = {}
    for key, value in _section(values, "initial").items():
        if key not in state_names:
            raise ParameterError(f"unknown key 'initial.{key}' (known: {', '.join(state_names)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParameterError(f"initial.{key} must be a finite number, got {value!r}")
        initial[key] = float(value)

    settings = from_mapping(SimulationSettings, _section(values, "simulation"), "simulation.")
    machine = from_mapping(MachineRatings, _section(values, "machine"), "machine.")
    for key in ("supply_voltage", "torque_limit"):  # a supply the transients refuse cannot be planned with
        if getattr(machine, key) > settings.max_command:
            raise ParameterError(f"machine.{key} {getattr(machine, key):g} is above simulation.max_command "
                                 f"{settings.max_command:g}: raise that too")
    return Scenario(
        name=str(meta.get("name", Path(source).stem if source else "custom")),
        description=str(meta.get("description", "")),
        model=model,
        structure=structure,
        drive=drive,
        command=float(command),
        initial=initial,
        settings=settings,
        machine=machine,
        source=source,
        values=values,
    )


def load_scenario(name_or_path: str | Path, overrides: dict | Iterable[str] | None = None) -> Scenario:
    """Load a scenario by name (``config/<name>.yaml``) or path, with dotted overrides.

    Raises
    ------
    ParameterError
        With a one-line message naming the key, for unknown scenarios, unknown keys
        and invalid values.
    """
    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ParameterError(
            f"unknown scenario '{name_or_path}' (known: {', '.join(scenario_names())})"
        )
    values = _read(path)
    values.update(_normalise_overrides(overrides))
    return build_scenario(values, str(path))


def describe_key(key: str) -> tuple[str, str]:
    """``(unit, description)`` of a dotted scenario key from the schema (``param`` metadata
    of the structure models, the motor and the settings); ``("", "")`` if unknown."""
    from ..physics.models import MODELS

    section, _, name = key.partition(".")
    fixed = {"structure.model": ("", "structure model"), "drive.kind": ("", "motor | torque"),
             "input.command": ("V or N·m", "the scenario's input: the motor node's start-up command"),
             "scenario.name": ("", "scenario name"), "scenario.description": ("", "what the scenario shows")}
    if key in fixed:
        return fixed[key]
    classes = {"structure": [m.parameters for m in MODELS.values()], "drive": [MotorParameters],
               "simulation": [SimulationSettings], "machine": [MachineRatings]}.get(section, [])
    for cls in classes:
        for f in dataclasses.fields(cls):
            if f.name == name and "unit" in f.metadata:
                return f.metadata["unit"], f.metadata["doc"]
    if section == "initial":
        return "SI", f"initial value of the state {name}"
    return "", ""
