"""The executables' own parameters, written down once: default, unit, range, and whether
a running node takes a new value.

Every node declares its parameters from this table (:func:`sommer_twin.ros.params.declare`
turns a spec into a ROS ``ParameterDescriptor``: ``ros2 param describe`` prints the
description, unit and constraint; read-only parameters refuse ``ros2 param set``).  What
can safely change while the twin runs -- supply limits and slew, the real-time factor,
the stop time, the timeouts, the supervisor's target -- is ``runtime`` and takes effect at
the next exchange; what fixes the run -- the scenario, the model, the exchange rate, the
control period, the extrapolation -- is read-only (restart the node to change it).  The
scenario's own keys (``structure.*``, ``drive.*``, ...) are read-only too, described from
the scenario schema.  ``--help`` of every executable is generated from here.

No ROS imports: ``setup.py``, documentation and tests read it anywhere.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .topics import NODES, TOPICS

__all__ = ["ParameterSpec", "NODE_PARAMETERS", "parameter_spec", "help_text"]


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of an executable.

    ``low``/``high`` bound a number (``low_open``: strictly greater); ``runtime`` True
    means a running node applies a new value (at its next exchange), False that the
    parameter is read-only once the node runs.  ``default`` None: the node computes it
    from the scenario (``kind`` then says what it is: number, string, list, bool).
    """

    name: str
    default: object
    unit: str
    description: str
    runtime: bool = False
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    integer: bool = False
    kind: str = ""
    nan_ok: bool = False  # NaN means "none" (the supervisor's speed_target)

    @property
    def value_kind(self) -> str:
        if self.kind:
            return self.kind
        d = self.default
        if isinstance(d, bool):
            return "bool"
        if isinstance(d, (int, float)):
            return "number"
        if isinstance(d, str):
            return "string"
        return "list"

    @property
    def constraint(self) -> str:
        """The range in words (``ros2 param describe``'s "additional constraints")."""
        if self.value_kind != "number":
            return ""
        parts = ["an integer" if self.integer else ("finite or NaN" if self.nan_ok else "finite")]
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"<= {self.high:g}")
        return ", ".join(parts)

    def describe(self) -> str:
        unit = f" [{self.unit}]" if self.unit else ""
        when = ("takes effect at the next exchange when set at run time" if self.runtime
                else "read-only while the node runs: restart the node to change it")
        return f"{self.description}{unit}; {when}"

    def check(self, value) -> str | None:
        """Why ``value`` is not acceptable (one line), or None."""
        kind = self.value_kind
        if kind == "bool":
            return None if isinstance(value, bool) else f"{self.name} must be true or false, got {value!r}"
        if kind == "number":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number, got {value!r}"
            if self.integer and float(value) != int(value):
                return f"{self.name} must be an integer, got {value!r}"
            if math.isnan(value) and self.nan_ok:
                return None
            if not math.isfinite(value):
                return f"{self.name} must be finite, got {value!r}"
            if self.low is not None and (value <= self.low if self.low_open else value < self.low):
                return f"{self.name} must be {'>' if self.low_open else '>='} {self.low:g} {self.unit}, got {value!r}"
            if self.high is not None and value > self.high:
                return f"{self.name} must be <= {self.high:g} {self.unit}, got {value!r}"
            return None
        if kind == "string":
            return None if isinstance(value, str) else f"{self.name} must be a string, got {value!r}"
        ok = not isinstance(value, (str, bytes)) and hasattr(value, "__len__")
        return None if ok else f"{self.name} must be a list, got {value!r}"


def _p(*args, **kwargs) -> ParameterSpec:
    return ParameterSpec(*args, **kwargs)


#: the rates (docs/timing.md, "Rates"): the exchange, the state topics' record, /clock -- 250 Hz is the
#: fidelity table's (sommer_twin.cosim.steppers.DEFAULT_EXCHANGE_RATE_HZ is the same number)
EXCHANGE_RATE = _p("exchange_rate_hz", 250.0, "Hz", "rate of the motor/rotor exchange: the lockstep's time grid "
                   "(every node of a twin must use the same); costs per exchange a step of each side and a "
                   "motor/state, rotor/state and rotor/whirl message; 250 Hz holds every escape threshold of "
                   "docs/timing.md's table to the monolithic kernel's (armature coupling)", low=0.0, low_open=True)
STATE_RATE = _p("state_rate_hz", 0.0, "Hz", "rate of the state topics (motor/state, rotor/state, rotor/whirl), "
                "the twin's record: 0 (default) every exchange; a whole multiple of exchange_rate_hz (1000 at 250 "
                "Hz: the 1 kHz record) adds the integration's own states between exchanges (every exchange is on "
                "them still: the peer steps on it); costs each state topic a message per record instant and "
                "each side (m - 1)/2 intervals of RK4 work per exchange for m instants per exchange", low=0.0)
CLOCK_RATE = _p("clock_rate_hz", 50.0, "Hz", "rate of /clock (for tools on use_sim_time and the recorder; the "
                "lockstep, the detector and the supervisor do not read it): its period a whole number of exchange "
                "intervals; 50 Hz, one per control period, and at the stop time; costs a message per period",
                low=0.0, low_open=True)
COUPLING = _p("coupling", "armature", "", "what the structure takes from the drive: 'armature' (default; it "
              "integrates the armature circuit under the motor's extrapolated terminal voltage, rotor/state carrying "
              "its armature current) or 'extrapolated' (the motor's extrapolated torque)")
CONTROL_PERIOD = _p("control_period", 0.02, "s", "period of the detector's statuses and the supervisor's "
                    "decisions (a whole number of exchanges)", low=0.0, low_open=True)
SCENARIO_FILE = _p("scenario_file", "", "", "the scenario: a name in the package's config/ or a YAML path "
                   "(default second_kind); the scenario's keys override it")
#: the supervision nodes' work has a control period of slack (the motor waits for the status of
#: t_c only at t_c + control_period), the motor/rotor pair's none: a niceness lets the scheduler
#: prefer the pair.  Off by default: it does not speed the five-process graph
#: (bench/bench_graph.py measures it), and on a machine busy with other work a niced
#: supervisor is the one starved.
PROCESS_NICENESS = _p("process_niceness", 0, "", "Unix niceness this node's process lowers itself to when "
                      "the node runs alone in it (ros2 run, ros2 launch, sommer-twin up; never in a process "
                      "shared with other nodes): its work has a control period of slack, the motor/rotor "
                      "pair's none, so on a busy machine the pair keeps the CPU; 0 (default) leaves the process as started",
                      low=0, high=19, integer=True)

TIMING = _p("timing", "twin", "", "'twin': the lockstep twin (rotor/samples, the motor's gate); 'machine': a "
            "machine on its own clock (its JointState topics; the supervisor sends motor/voltage_cmd every "
            "control period and never waits)")

STOP_TIME = _p("stop_time", 0.0, "s", "simulated time at which the node stops stepping (0: never)", runtime=True,
               low=0.0)

LOCKSTEP = (
    EXCHANGE_RATE,
    STATE_RATE,
    _p("extrapolation_order", 2, "", "order of the peer variable's extrapolation over an exchange "
       "(0 hold, 1 linear, 2 quadratic)", low=0, high=2, integer=True),
    STOP_TIME,
    _p("real_time_factor", 0.0, "", "pace: simulated seconds per wall-clock second (0: as fast as the "
       "peer allows)", runtime=True, low=0.0),
    _p("peer_timeout", 2.0, "s", "wall-clock silence of the peer before a warning (and before a "
       "restarted peer is followed)", runtime=True, low=0.0, low_open=True),
    _p("shutdown_ack_timeout", 2.0, "s", "wall-clock wait at shutdown for reliable subscribers (a recorder) "
       "to acknowledge every state message", runtime=True, low=0.0),
    _p("join_wait", 5.0, "s", "wall-clock wait at start for a peer to appear before starting a new run from "
       "t = 0 (a peer that is starting too starts with it, a running twin is rejoined; 0: start at once)", low=0.0),
    SCENARIO_FILE,
)

NODE_PARAMETERS: dict[str, tuple[ParameterSpec, ...]] = {
    "motor_node": LOCKSTEP + (
        _p("max_voltage", None, "V", "supply limit: commands beyond +-max_voltage are limited (N·m for a "
           "torque drive); default and upper bound the machine's supply limit (machine.supply_voltage, "
           "machine.torque_limit)", runtime=True, low=0.0, low_open=True, kind="number"),
        _p("max_slew_v_per_s", 1.0e5, "V/s", "supply slew limit", runtime=True, low=0.0, low_open=True),
        _p("safe_voltage", 0.0, "V", "the drive's safe command (N·m for a torque drive): what the supply falls "
           "back to on an overspeed trip, above (1 + machine.overspeed_margin) x machine.rated_speed"),
        _p("voltage_profile", None, "s, V", "start-up schedule [t0, v0, t1, v1, ...], absolute simulated "
           "time (default: the scenario's input.command from t = 0); at run time publish motor/voltage_cmd "
           "or motor/voltage_profile", kind="list"),
        _p("supervised", False, "", "step in lockstep with the supervisor's control instants"),
        _p("supervisor_wait", 5.0, "s", "supervised: wall-clock wait at a control instant for the supervisor's "
           "status before stepping on without it, under the safe command it last declared (ERROR on "
           "/diagnostics); it is waited for again once its statuses catch up; counted from the supervisor's "
           "first status (before it, supervisor_join_wait applies)", runtime=True, low=0.0, low_open=True),
        _p("supervisor_join_wait", 120.0, "s", "supervised: wall-clock wait at the first control instant for "
           "the supervisor to join (its first supervisor/status: a supervisor still starting is not a dead "
           "one); if none joins, an ERROR and the node exits with status 1", runtime=True, low=0.0,
           low_open=True),
        CONTROL_PERIOD,
    ),
    "rotor_node": LOCKSTEP + (
        _p("model", None, "", "structure model (default: the scenario's structure.model)", kind="string"),
        COUPLING,
        CONTROL_PERIOD,
    ),
    "clock_node": (EXCHANGE_RATE, CLOCK_RATE,
                   _p("stop_time", 0.0, "s", "the lockstep pair's stop time (0: never): its last instant gets a "
                      "/clock too", runtime=True, low=0.0)),
    "capture_detector_node": (
        EXCHANGE_RATE, CONTROL_PERIOD, SCENARIO_FILE, PROCESS_NICENESS,
        _p("measurement_noise", 0.0, "", "sensor noise: additive Gaussian noise on every measured channel "
           "(voltage, current, speeds, whirl), 1-sigma as a fraction of each channel's running RMS -- a rig's "
           "sensors, the rig bags' model: a whirl that has died out still reads as the probe's noise floor",
           low=0.0, high=0.49),
        _p("sensor_rate_hz", 0.0, "Hz", "sensor sample rate (0: every exchange instant; must divide the "
           "exchange rate)", low=0.0),
        _p("measurement_delay", 0.0, "s", "sensor delay: a sample of time t reaches the detector at t + delay",
           low=0.0),
        _p("noise_seed", 0, "", "seed of the sensor noise", low=0, integer=True),
        TIMING,
        _p("joint_names", [""], "", "timing machine: the rig's joint names, TWIN:=RIG (e.g. armature:=drive); "
           "remap the topics with ROS remapping (-r motor/state:=/rig/drive/joint_states)"),
        _p("sensor_qos", "best_effort", "", "timing machine: reliability of its subscriptions to the machine's "
           "topics, 'best_effort' (matches any publisher, as sensor data usually are) or 'reliable'"),
    ),
    "supervisor_node": (
        EXCHANGE_RATE, CONTROL_PERIOD, SCENARIO_FILE, PROCESS_NICENESS,
        _p("detector_timeout", 2.0, "s", "wall-clock silence of the detector before the supervisor holds the "
           "present voltage", runtime=True, low=0.0, low_open=True),
        _p("detector_timeout_clock", "wall", "", "'wall': the detector is stale after detector_timeout s of "
           "wall-clock silence (node processes); 'simulated': only when its statuses fall behind in simulated "
           "time, which a supervised lockstep in one process never lets happen (sommer-twin supervise)"),
        _p("max_voltage", None, "V", "the motor's supply limit the plans are built against (from the "
           "motor's parameter file; default the machine's supply limit, machine.supply_voltage or "
           "machine.torque_limit)", low=0.0, low_open=True, kind="number"),
        _p("max_slew_v_per_s", 1.0e5, "V/s", "the motor's slew limit the plans are built against",
           low=0.0, low_open=True),
        _p("speed_target", math.nan, "rad/s", "speed target (NaN: none); setting it at run time is a new "
           "target, as publishing supervisor/speed_target is", runtime=True, nan_ok=True),
        _p("speed_target_time", 0.0, "s", "simulated time at which the start-up speed_target takes effect "
           "(timing machine: s of measured time from the first status)", low=0.0),
        TIMING,
        _p("idle_command", math.nan, "V", "timing machine: the command sent before any decision (NaN: the "
           "first measured terminal voltage: it holds what the drive does)", nan_ok=True),
    ),
    "machine_node": (
        SCENARIO_FILE,
        _p("real_time_factor", 1.0, "", "machine seconds per wall-clock second (1: a real machine; 0.5 a slow "
           "one, 2 a fast one: set publish_clock and use_sim_time on its controllers)", low=0.0, low_open=True),
        _p("sensor_rate_hz", 500.0, "Hz", "sample rate of each of its three sensor streams", low=1.0,
           high=1.0e5),
        _p("stamp_jitter", 2.0e-4, "s", "each sample's instant moves by up to +- this (uniform)", low=0.0),
        _p("measurement_noise", 0.01, "", "additive Gaussian sensor noise, 1-sigma as a fraction of each "
           "field's running RMS (angles: rad)", low=0.0, high=0.49),
        _p("drop_rate", 0.0, "", "probability that a sample is lost", low=0.0, high=0.99),
        _p("measurement_delay", 0.0, "s", "s from a sample's instant to its publication", low=0.0, high=10.0),
        _p("noise_seed", 0, "", "seed of the jitter, noise and drops", low=0, integer=True),
        _p("voltage_profile", None, "s, V", "the start-up command [0.0, V] (default: the scenario's "
           "input.command); then motor/voltage_cmd", kind="list"),
        _p("command_timeout", 0.2, "s", "the drive's command watchdog: once commanded, no command for this long "
           "and it falls back to safe_voltage with an ERROR (0: no watchdog)", low=0.0),
        _p("safe_voltage", 0.0, "V", "the drive's safe command (N·m for a torque drive): the watchdog's and "
           "the overspeed trip's"),
        _p("max_voltage", None, "V", "supply limit (default and upper bound: the machine's, "
           "machine.supply_voltage or machine.torque_limit)", low=0.0, low_open=True, kind="number"),
        _p("max_slew_v_per_s", 1.0e5, "V/s", "supply slew limit", low=0.0, low_open=True),
        _p("publish_clock", False, "", "publish /clock with machine time and stamp with it (for a real-time "
           "factor other than 1: its controllers run with use_sim_time); false: stamps are the system clock"),
        _p("stop_time", 0.0, "s", "machine time at which it stops (0: never)", low=0.0),
    ),
    "recorder_node": (
        _p("out", "", "", "bag directory (must not exist; default sommer_twin_<date>_<time>)"),
        _p("topics", [""], "", "topics to record (default: every interface topic)"),
        _p("scenario", "", "", "scenario name stored in the bag (the replay draws its reference lines)"),
        _p("overrides", [""], "", "the scenario's KEY=VALUE overrides, stored in the bag"),
        _p("chunk_interval", 0.25, "s", "simulated time per MCAP chunk", low=0.0, low_open=True),
        _p("flush_period", 0.25, "s", "wall-clock period of flushing to disk", low=0.0, low_open=True),
        _p("compression_level", 3, "", "zstd level", low=1, high=22, integer=True),
        _p("message_index", True, "", "write MCAP message indexes"),
    ),
    "rerun_bridge_node": (
        _p("save", "", "", ".rrd file to write (empty: none)"),
        _p("connect", "", "", "Rerun viewer to stream to (e.g. rerun+http://127.0.0.1:9876/proxy)"),
        _p("spawn", False, "", "spawn a local Rerun viewer"),
        _p("scenario", "", "", "scenario whose reference lines are drawn (default: from the graph)"),
        _p("overrides", [""], "", "the scenario's KEY=VALUE overrides"),
        _p("period", 0.1, "s", "wall-clock period of sending batches to Rerun", low=0.0, low_open=True),
    ),
}

#: what each executable subscribes to (publishers are in the topic table)
SUBSCRIBES = {
    "motor_node": ("motor/voltage_cmd", "motor/voltage_profile", "rotor/state", "rotor/whirl",
                   "motor/last_state", "supervisor/status (supervised)"),
    "rotor_node": ("motor/state", "rotor/last_state"),
    "clock_node": ("rotor/state",),
    "capture_detector_node": ("rotor/samples", "supervisor/status (until the supervisor decides on its statuses)",
                              "motor/state (timing machine)", "rotor/state (timing machine)",
                              "rotor/whirl (timing machine)"),
    "supervisor_node": ("supervisor/speed_target", "capture/status", "supervisor/last_status",
                        "rotor/samples (joining, or the detector silent 0.3 s)",
                        "supervisor/status (while another supervisor may publish it)"),
    "machine_node": ("motor/voltage_cmd",),
    "recorder_node": ("every interface topic (parameter topics)",),
    "rerun_bridge_node": ("motor/state", "rotor/state", "rotor/whirl", "/diagnostics", "capture/status",
                     "supervisor/status"),
}

#: the package's installed scenario files (``ros2 pkg prefix`` prints the install prefix)
SHARE_CONFIG = "$(ros2 pkg prefix sommer_twin)/share/sommer_twin/config"

EXAMPLES = {
    "motor_node": f"ros2 run sommer_twin motor_node --ros-args --params-file {SHARE_CONFIG}/second_kind.yaml "
                  "-p real_time_factor:=1.0 -p voltage_profile:=[0.0,60.0]",
    "rotor_node": f"ros2 run sommer_twin rotor_node --ros-args --params-file {SHARE_CONFIG}/second_kind.yaml "
                  "-p real_time_factor:=1.0",
    "clock_node": f"ros2 run sommer_twin clock_node --ros-args --params-file {SHARE_CONFIG}/second_kind.yaml",
    "capture_detector_node": f"ros2 run sommer_twin capture_detector_node --ros-args --params-file "
                        f"{SHARE_CONFIG}/second_kind.yaml",
    "supervisor_node": f"ros2 run sommer_twin supervisor_node --ros-args --params-file {SHARE_CONFIG}/second_kind.yaml; "
                  "ros2 param set /supervisor_node speed_target 130.0",
    "machine_node": f"ros2 run sommer_twin machine_node --ros-args --params-file {SHARE_CONFIG}/second_kind.yaml "
                    "-p drive.torque_constant:=0.55 -r motor/state:=/rig/drive/joint_states",
    "recorder_node": "ros2 run sommer_twin recorder_node --ros-args -p out:=runs/bag1 -p scenario:=second_kind",
    "rerun_bridge_node": "ros2 run sommer_twin rerun_bridge_node --ros-args -p spawn:=true -p scenario:=second_kind",
}


def parameter_spec(executable: str, name: str) -> ParameterSpec:
    """The spec of ``name`` for ``executable`` (KeyError: not a parameter of it)."""
    for spec in NODE_PARAMETERS[executable]:
        if spec.name == name:
            return spec
    raise KeyError(f"{executable} has no parameter {name!r}")


def _default_text(spec: ParameterSpec) -> str:
    d = spec.default
    if d is None:
        return "(scenario)"
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, float):
        return "NaN" if math.isnan(d) else f"{d:g}"
    if isinstance(d, (list, tuple)):
        return "[" + ", ".join(f"{x:g}" if isinstance(x, float) else repr(x) for x in d if x != "") + "]"
    return repr(d) if d == "" else str(d)


def help_text(executable: str) -> str:
    """``<executable> --help``: what it does, its topics, its parameters (unit, default,
    run-time or read-only) and an example."""
    node = next(n for n in NODES if n.executable == executable)
    published = [t for t in TOPICS if executable in t.publishers]
    lines = [f"{executable}: {node.summary} (sommer_twin)", "",
             f"usage: {executable} [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]", ""]
    if published:
        lines.append("publishes:")
        lines += [f"  {t.name:<26} {t.msgtype}" for t in published]
    lines.append("subscribes:")
    lines += [f"  {name}" for name in SUBSCRIBES.get(executable, ())]
    lines += ["", "parameters (SI units; '*' = takes effect when set at run time, others read-only):"]
    for spec in NODE_PARAMETERS[executable]:
        unit = f" {spec.unit}" if spec.unit and spec.default is not None else ""
        mark = "*" if spec.runtime else " "
        lines.append(f" {mark}{spec.name:<22} {_default_text(spec) + unit:<14} {spec.description}")
    if executable in ("motor_node", "rotor_node", "clock_node", "capture_detector_node", "supervisor_node",
                      "machine_node"):
        lines.append("  and the scenario's keys (structure.*, drive.*, input.*, initial.*, simulation.*, machine.*), "
                     "read-only, e.g. from --params-file config/<scenario>.yaml")
    lines += ["", "example:", f"  {EXAMPLES[executable]}"]
    return "\n".join(lines)
