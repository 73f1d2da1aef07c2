"""What ``ros2 launch sommer_twin twin.launch.py`` starts, decided without ROS launch.

``launch/twin.launch.py`` declares :data:`LAUNCH_ARGUMENTS` and hands their values (the
strings ``ros2 launch`` resolved) to :func:`plan_twin`, which checks every one of them
and returns the node set as plain data (:class:`TwinPlan`): the same nodes and the same
parameters ``sommer-twin up`` starts (:func:`~sommer_twin.tools.launch.twin_node_parameters`,
:func:`~sommer_twin.ros.params.scenario_parameter_values`), plus the recorder.  The launch
file only turns the plan into ``launch_ros`` ``Node`` actions, so this module (and its
test) needs neither ``launch`` nor ``launch_ros``, which are not on PyPI.

Bad arguments raise a one-line :class:`~sommer_twin.physics.parameter_set.ParameterError`
naming the argument; ``ros2 launch`` prints it as ``Caught exception in launch ...: <it>``.
"""
from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..interface import topics as itf
from ..interface.parameters import CLOCK_RATE, COUPLING, EXCHANGE_RATE

__all__ = ["LaunchArgument", "LAUNCH_ARGUMENTS", "PlannedNode", "TwinPlan", "launch_arguments", "plan_twin",
           "scenario_path"]

PACKAGE = "sommer_twin"


@dataclass(frozen=True)
class LaunchArgument:
    """One ``DeclareLaunchArgument`` of the launch file (``ros2 launch ... --show-args``)."""

    name: str
    default: str
    description: str
    #: the values ``ros2 launch`` accepts (it refuses others itself); None: any
    choices: tuple | None = None


#: the launch file's arguments, in the order ``--show-args`` lists them (``{scenarios}``
#: in a description is filled in with the names found in ``config/``)
LAUNCH_ARGUMENTS = (
    LaunchArgument("scenario", "second_kind",
                   "scenario: a name in the package's config/ ({scenarios}) or a path to a scenario YAML file"),
    LaunchArgument("set", "",
                   "scenario overrides KEY=VALUE separated by spaces, as `sommer-twin up --set` "
                   "(e.g. 'drive.resistance=4.5 structure.external_damping=50'; SI units)"),
    LaunchArgument("plant_set", "",
                   "how the machine differs from the model: KEY=VALUE on top of set, separated by spaces, for "
                   "motor_node and rotor_node only (the detector and supervisor are told the scenario and set), "
                   "as `sommer-twin up --plant-set` (e.g. 'drive.torque_constant=0.55')"),
    LaunchArgument("namespace", "",
                   "namespace of the twin's nodes and topics ('' = root; /clock and /diagnostics stay absolute)"),
    LaunchArgument("supervised", "false",
                   "true: also start capture_detector_node and supervisor_node, the motor in supervised lockstep",
                   ("true", "false")),
    LaunchArgument("speed_target", "",
                   "the supervisor's speed target from t = 0, rad/s (needs supervised:=true); '' = none until "
                   "one is published on supervisor/speed_target"),
    LaunchArgument("record", "false",
                   "true: also start the recorder (rosbag2/MCAP bag of every interface topic; Ctrl-C finalises it)",
                   ("true", "false")),
    LaunchArgument("record_out", "",
                   "bag directory of record:=true, must not exist ('' = ./sommer_twin_YYYYmmdd_HHMMSS)"),
    LaunchArgument("real_time_factor", "1.0",
                   "simulated s per wall-clock s: 1 = wall-clock pace, 0 = as fast as the graph allows"),
    LaunchArgument("exchange_rate_hz", f"{EXCHANGE_RATE.default:g}",
                   "motor-rotor exchange rate of the lockstep, Hz (docs/timing.md, \"Rates\": each exchange costs "
                   "a step of each side and a message on each state topic)"),
    LaunchArgument("state_rate_hz", "0.0",
                   "rate of the state topics, Hz: 0 = every exchange; a whole multiple of exchange_rate_hz (1000: "
                   "the 1 kHz record) adds the integration's own states between exchanges, a message each"),
    LaunchArgument("clock_rate_hz", f"{CLOCK_RATE.default:g}",
                   "/clock rate, Hz (one per control period; it must divide exchange_rate_hz): for tools on "
                   "use_sim_time and the recorder"),
    LaunchArgument("coupling", COUPLING.default,
                   "what the rotor takes from the motor: armature (it integrates the armature circuit) or "
                   "extrapolated (the motor's extrapolated torque)", ("armature", "extrapolated")),
    LaunchArgument("voltage", "",
                   "terminal voltage command from t = 0, V (N·m for a torque drive); '' = the scenario's "
                   "input.command, until a command on motor/voltage_cmd (e.g. sommer-twin voltage set 60)"),
    LaunchArgument("respawn", "true",
                   "true: a node that exits is started again after respawn_delay s (at most "
                   "respawn_max_retries times) and rejoins the running twin, as `sommer-twin up` restarts a "
                   "crashed node; false: the exit of any node stops the launch (the recorder's always does)",
                   ("true", "false")),
    LaunchArgument("use_sim_time", "false",
                   "use_sim_time of every node: true puts their ROS clocks on the twin's /clock (the twin "
                   "itself steps in simulated time either way; its timers are wall-clock)", ("true", "false")),
    LaunchArgument("stop_time", "0.0",
                   "simulated time at which the lockstep stops, s (0 = runs until Ctrl-C; the processes stay up "
                   "until Ctrl-C either way)"),
)

_NS_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class PlannedNode:
    """One node process: ``ros2 run sommer_twin <executable>`` with these parameters."""

    executable: str
    namespace: str                      # '' (root) or '/a/b'
    parameters: dict
    remappings: tuple = ()              # (from, to) topic names


@dataclass(frozen=True)
class TwinPlan:
    """The node set of one launch and what it was made of."""

    scenario: str                       # as given: a name in config/ or a path
    scenario_file: Path
    namespace: str
    supervised: bool
    record_out: Path | None
    domain_id: int
    nodes: tuple = field(default=())
    plant_set: tuple = ()               # KEY=VALUE the motor and rotor get on top of the model's
    respawn: bool = False               # restart an exited node (all but the recorder)

    def summary(self) -> str:
        """One line in the spirit of ``sommer-twin up``'s first line."""
        p = self.nodes[0].parameters if self.nodes else {}
        volt = p.get("voltage_profile")
        where = "" if str(self.scenario_file) == self.scenario else f" ({self.scenario_file})"
        return (f"sommer_twin: scenario {self.scenario}{where}, ROS_DOMAIN_ID={self.domain_id}, "
                f"namespace '{self.namespace or '/'}', real-time factor {p.get('real_time_factor', 1.0):g}, "
                f"exchange {p.get('exchange_rate_hz', EXCHANGE_RATE.default):g} Hz, "
                f"{volt[1] if volt else p.get('input.command', 0.0):g} V from t = 0"
                f"{'' if volt else ' (the scenario input.command)'}"
                f"{', supervised (capture_detector_node, supervisor_node)' if self.supervised else ''}"
                f"{', plant ' + ' '.join(self.plant_set) if self.plant_set else ''}"
                f"{f', recording to {self.record_out}' if self.record_out else ''}"
                f"{', crashed nodes restarted' if self.respawn else ''}; "
                f"nodes {', '.join(n.executable for n in self.nodes)}; Ctrl-C to stop")


def launch_arguments(config_dir: Path | None = None) -> tuple:
    """:data:`LAUNCH_ARGUMENTS` with the scenario names of ``config_dir`` in the descriptions."""
    names = ", ".join(sorted(p.stem for p in Path(config_dir).glob("*.yaml"))) if config_dir else ""
    return tuple(LaunchArgument(a.name, a.default, a.description.replace("{scenarios}", names or "none found"),
                                a.choices) for a in LAUNCH_ARGUMENTS)


def _error(text: str):
    from ..physics.parameter_set import ParameterError

    return ParameterError(text)


def _flag(name: str, text: str) -> bool:
    value = str(text).strip()
    if value not in ("true", "false"):
        raise _error(f"{name} must be true or false, got {text!r}")
    return value == "true"


def _number(name: str, text: str, ok, what: str) -> float:
    try:
        value = float(str(text).strip())
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and ok(value)):
        raise _error(f"{name} must be {what}, got {text!r}")
    return value


def _namespace(text: str) -> str:
    stripped = str(text).strip().strip("/")
    tokens = stripped.split("/") if stripped else []
    if not all(_NS_TOKEN.match(t) for t in tokens):
        raise _error(f"namespace must be ROS name tokens (letters, digits, _; not starting with a digit) "
                     f"separated by /, got {text!r}")
    return "/" + "/".join(tokens) if tokens else ""


def scenario_path(scenario: str, config_dir: Path) -> Path:
    """The scenario file of ``scenario``: a name in ``config_dir`` (``second_kind``) or a
    path to a YAML file; a one-line error naming the known scenarios otherwise."""
    text = str(scenario).strip()
    path = Path(text).expanduser()
    if path.suffix or os.sep in text:
        if not path.is_file():
            raise _error(f"scenario: no such scenario file {text!r}")
        return path.resolve()
    path = Path(config_dir) / f"{text}.yaml"
    if not text or not path.is_file():
        known = ", ".join(sorted(p.stem for p in Path(config_dir).glob("*.yaml"))) or f"none in {config_dir}"
        raise _error(f"scenario: unknown scenario {text!r} (known: {known}; or give a path to a YAML file)")
    return path


def _record_out(text: str, cwd: Path) -> Path:
    out = Path(text).expanduser() if str(text).strip() else Path(time.strftime("sommer_twin_%Y%m%d_%H%M%S"))
    out = out if out.is_absolute() else cwd / out
    if out.exists():
        raise _error(f"record_out: {out} exists already, not overwriting")
    if not out.parent.is_dir():
        raise _error(f"record_out: the directory {out.parent} does not exist")
    return out


def plan_twin(arguments: dict, config_dir: Path, environ=None, cwd: Path | None = None) -> TwinPlan:
    """The node set of the launch arguments ``arguments`` (name -> string, missing ones
    take their default): checked, with the parameters every node gets.

    ``config_dir``: where the scenario names are (``share/sommer_twin/config``);
    ``environ``: for ``ROS_DOMAIN_ID`` (checked as the nodes check it); ``cwd``: what a
    relative ``record_out`` is relative to.
    """
    from ..ros.params import scenario_parameter_values
    from .launch import PLANT_EXECUTABLES, check_domain_id, twin_node_parameters

    known = {a.name for a in LAUNCH_ARGUMENTS}
    unknown = sorted(set(arguments) - known)
    if unknown:  # ros2 launch passes only declared ones; another caller may misspell
        raise _error(f"unknown launch arguments {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    args = {a.name: str(arguments.get(a.name, a.default)) for a in LAUNCH_ARGUMENTS}
    environ = os.environ if environ is None else environ
    domain_id = check_domain_id(environ.get("ROS_DOMAIN_ID", "0") or "0")

    supervised = _flag("supervised", args["supervised"])
    record = _flag("record", args["record"])
    respawn = _flag("respawn", args["respawn"])
    sim_time = _flag("use_sim_time", args["use_sim_time"])
    rtf = _number("real_time_factor", args["real_time_factor"], lambda v: v >= 0, "a number >= 0")
    rate = _number("exchange_rate_hz", args["exchange_rate_hz"], lambda v: v > 0, "a number > 0 (Hz)")
    rates = {"state_rate_hz": _number("state_rate_hz", args["state_rate_hz"], lambda v: v >= 0, "a number >= 0 (Hz)"),
             "clock_rate_hz": _number("clock_rate_hz", args["clock_rate_hz"], lambda v: v > 0, "a number > 0 (Hz)")}
    if args["coupling"] not in ("armature", "extrapolated"):
        raise _error(f"coupling must be armature or extrapolated, got {args['coupling']!r}")
    stop = _number("stop_time", args["stop_time"], lambda v: v >= 0, "a number >= 0 (s; 0 = forever)")
    voltage = (None if not args["voltage"].strip()
               else _number("voltage", args["voltage"], lambda v: True, "a number (V) or ''"))
    target = (None if not args["speed_target"].strip()
              else _number("speed_target", args["speed_target"], lambda v: v >= 0, "a number >= 0 (rad/s) or ''"))
    if target is not None and not supervised:
        raise _error("speed_target needs supervised:=true (the supervisor holds it)")
    if args["record_out"].strip() and not record:
        raise _error("record_out is given but record is false: add record:=true")
    namespace = _namespace(args["namespace"])
    overrides = args["set"].replace(",", " ").split()
    plant_set = args["plant_set"].replace(",", " ").split()
    path = scenario_path(args["scenario"], config_dir)

    extra = twin_node_parameters(rtf, rate, stop, voltage, supervised)
    extra.update(rates, coupling=args["coupling"])
    if respawn:  # a node started again runs the same command: the motor and rotor must rejoin, not
        extra.pop("join_wait", None)  # start a new run (at a fresh start they find each other at once)
    extra["use_sim_time"] = sim_time
    if target is not None:
        extra["speed_target"] = target
    params = scenario_parameter_values(str(path), overrides, extra)  # validates the scenario and every override
    if target is not None:
        from ..simulation.scenario import load_scenario

        rated = load_scenario(str(path), overrides).rated_speed
        if target > rated:
            raise _error(f"speed_target {target:g} rad/s is above the machine's rated speed {rated:g} rad/s "
                         f"(machine.rated_speed)")
    plant = scenario_parameter_values(str(path), overrides + plant_set, extra) if plant_set else params
    names = itf.GRAPH_NODES + (itf.SUPERVISION_NODES if supervised else ())
    nodes = [PlannedNode(n.executable, namespace, dict(plant if n.executable in PLANT_EXECUTABLES else params))
             for n in names]

    out = None
    if record:
        out = _record_out(args["record_out"], Path.cwd() if cwd is None else Path(cwd))
        given = args["scenario"].strip()
        rec = {"out": str(out), "scenario": given if path.parent == Path(config_dir) else str(path),
               "use_sim_time": sim_time}
        if overrides:
            rec["overrides"] = list(overrides)
        # the recorder's topic names are absolute (/motor/state, as a bag stores them): in a
        # namespace, remap each relative interface topic onto the twin's, so the bag reads as
        # a root-namespace twin's and the replay finds its topics
        remap = tuple((t.qualified, f"{namespace}/{t.name}") for t in itf.TOPICS
                      if namespace and not t.name.startswith("/"))
        nodes.append(PlannedNode("recorder_node", namespace, rec, remap))
    return TwinPlan(args["scenario"].strip(), path, namespace, supervised, out, domain_id, tuple(nodes),
                    tuple(plant_set), respawn)


# -- launch/machine.launch.py: the detector and supervisor on a machine ----------------------------

#: the machine launch file's arguments
MACHINE_ARGUMENTS = (
    LaunchArgument("scenario", "second_kind",
                   "the model the detector and supervisor are given: a name in the package's config/ "
                   "({scenarios}), a path, or a fitted model (sommer-twin fit --out fitted.yaml)"),
    LaunchArgument("set", "", "the model's overrides KEY=VALUE separated by spaces (SI units)"),
    LaunchArgument("remaps", "",
                   "a YAML file of the rig's names: topics (twin name: rig topic) and joints (twin joint: rig "
                   "joint); '' = the twin's names (e.g. the package's launch/rig_remaps.yaml for "
                   "bags/rig_second_kind's rig)"),
    LaunchArgument("speed_target", "", "a speed target from the start, rad/s ('' = none until one is published)"),
    LaunchArgument("idle_command", "",
                   "V the supervisor sends before any decision ('' = the first measured terminal voltage)"),
    LaunchArgument("standin", "false",
                   "true: also start machine_node, the twin as a free-running stand-in of the rig (hardware in the "
                   "loop without the hardware), publishing on the rig's names", ("true", "false")),
    LaunchArgument("plant_set", "",
                   "the stand-in's plant: KEY=VALUE on top of set (standin:=true; e.g. 'drive.torque_constant=0.55')"),
    LaunchArgument("use_sim_time", "false",
                   "true: the supervisor's control clock is /clock (a simulated machine that is slower or faster "
                   "than real time publishes it)", ("true", "false")),
    LaunchArgument("namespace", "", "namespace of the nodes ('' = root)"),
)


def read_remaps(path) -> tuple[dict, dict]:
    """(topics, joints) of a remap file (YAML: ``topics: {TWIN: RIG}``, ``joints: {TWIN: RIG}``)."""
    import yaml

    from ..supervision.frontend import STREAMS

    try:
        doc = yaml.safe_load(Path(path).expanduser().read_text()) or {}
    except OSError as exc:
        raise _error(f"remaps: {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise _error(f"remaps: {path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict) or set(doc) - {"topics", "joints"}:
        raise _error(f"remaps: {path}: expected 'topics:' and 'joints:' mappings, got {sorted(doc) if isinstance(doc, dict) else doc!r}")
    topics, joints = doc.get("topics") or {}, doc.get("joints") or {}
    known = set(STREAMS) | {itf.VOLTAGE_CMD.name}
    for name in topics:
        if name not in known:
            raise _error(f"remaps: {path}: topic {name!r} is not one the detector or supervisor uses "
                         f"(known: {', '.join(sorted(known))})")
    if not all(isinstance(v, str) and v for v in (*topics.values(), *joints.values(), *joints)):
        raise _error(f"remaps: {path}: every name must be a non-empty string")
    return dict(topics), dict(joints)


def plan_machine(arguments: dict, config_dir: Path, environ=None) -> TwinPlan:
    """The nodes of ``launch/machine.launch.py``: ``capture_detector_node`` and
    ``supervisor_node`` in machine timing, on the rig's names (the remap file), plus the
    stand-in ``machine_node`` with ``standin:=true``; every argument checked."""
    from ..ros.params import scenario_parameter_values
    from .launch import check_domain_id

    known = {a.name for a in MACHINE_ARGUMENTS}
    unknown = sorted(set(arguments) - known)
    if unknown:
        raise _error(f"unknown launch arguments {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    args = {a.name: str(arguments.get(a.name, a.default)) for a in MACHINE_ARGUMENTS}
    environ = os.environ if environ is None else environ
    domain_id = check_domain_id(environ.get("ROS_DOMAIN_ID", "0") or "0")
    standin = _flag("standin", args["standin"])
    sim_time = _flag("use_sim_time", args["use_sim_time"])
    namespace = _namespace(args["namespace"])
    overrides = args["set"].replace(",", " ").split()
    plant_set = args["plant_set"].replace(",", " ").split()
    if plant_set and not standin:
        raise _error("plant_set is the stand-in's: add standin:=true")
    path = scenario_path(args["scenario"], config_dir)
    topics, joints = read_remaps(args["remaps"]) if args["remaps"].strip() else ({}, {})
    extra = {"timing": "machine", "use_sim_time": sim_time}
    if joints:
        extra["joint_names"] = [f"{twin}:={rig}" for twin, rig in joints.items()]
    if args["speed_target"].strip():
        extra["speed_target"] = _number("speed_target", args["speed_target"], lambda v: v >= 0, "a number >= 0 (rad/s)")
    if args["idle_command"].strip():
        extra["idle_command"] = _number("idle_command", args["idle_command"], lambda v: True, "a number (V)")
    params = scenario_parameter_values(str(path), overrides, extra)
    if "speed_target" in extra:
        from ..simulation.scenario import load_scenario

        rated = load_scenario(str(path), overrides).rated_speed
        if extra["speed_target"] > rated:
            raise _error(f"speed_target {extra['speed_target']:g} rad/s is above the machine's rated speed "
                         f"{rated:g} rad/s (machine.rated_speed)")
    streams = tuple((f"{namespace}/{twin}" if namespace else twin, rig) for twin, rig in topics.items()
                    if twin != itf.VOLTAGE_CMD.name)
    command = tuple((itf.VOLTAGE_CMD.name, rig) for twin, rig in topics.items() if twin == itf.VOLTAGE_CMD.name)
    nodes = [PlannedNode("capture_detector_node", namespace, dict(params), streams),
             PlannedNode("supervisor_node", namespace, dict(params), command)]
    if standin:
        plant = scenario_parameter_values(str(path), overrides + plant_set,
                                          {"publish_clock": sim_time, "use_sim_time": False})
        nodes.insert(0, PlannedNode("machine_node", namespace, plant, streams + command))
    return TwinPlan(args["scenario"].strip(), path, namespace, True, None, domain_id, tuple(nodes), tuple(plant_set),
                    False)
