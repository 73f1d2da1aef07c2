"""The twin's ROS 2 interface, written down once: topics, types, QoS, joints, executables.

Everything else is derived from these tables: the nodes' publishers and subscriptions
(:mod:`sommer_twin.ros.topics`), the recorder's topic set and the bags'
``offered_qos_profiles`` (:mod:`sommer_twin.recording.topics`), the Rerun bridge's
topics, the launcher's node list and the console scripts (``setup.py`` reads
:data:`NODES` from this file).  Adding a topic or a node is an edit here.

This module imports no ROS (and nothing outside the standard library), so bag readers,
``setup.py`` and documentation tools can use it anywhere.  Topic names without a leading
``/`` are relative: they follow a node's namespace (``sommer-twin up --namespace``).
All messages are stamped with simulated time; values are SI.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "QosSpec", "TopicSpec", "NodeSpec", "STATE_QOS", "COMMAND_QOS", "CLOCK_QOS", "EVENT_QOS",
    "VOLTAGE_CMD", "VOLTAGE_PROFILE", "MOTOR_STATE", "ROTOR_STATE", "ROTOR_WHIRL", "CLOCK", "DIAGNOSTICS",
    "SPEED_TARGET", "CAPTURE_STATUS", "SUPERVISOR_STATUS", "STATUS_QOS", "STATUS_TOPICS", "LATCHED_QOS",
    "MOTOR_LAST", "ROTOR_LAST", "SUPERVISOR_LAST", "ROTOR_SAMPLES", "SAMPLES_QOS",
    "TOPICS", "STATE_TOPICS", "RECORDED_TOPICS", "BRIDGED_TOPICS", "MOTOR_JOINTS", "STAMPED_TYPES",
    "NODES", "GRAPH_NODES", "SUPERVISION_NODES", "MACHINE_NODES", "TWIN", "MACHINE", "Reader",
    "topic_spec", "qualified", "console_scripts",
    "Reader", "PER_EXCHANGE", "PER_CLOCK_PERIOD", "PER_CONTROL_PERIOD", "ON_DEMAND", "ON_STALL", "TOOLS",
]


def qualified(topic: str) -> str:
    """Fully qualified topic name in the root namespace (``motor/state`` -> ``/motor/state``)."""
    return topic if topic.startswith("/") else "/" + topic


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data: KEEP_LAST ``depth``, reliability and durability."""

    depth: int
    reliable: bool = True
    transient_local: bool = False

    def describe(self) -> str:
        return (f"{'reliable' if self.reliable else 'best effort'}, "
                f"{'transient-local' if self.transient_local else 'volatile'}, depth {self.depth}")


#: state topics: reliable, and transient-local so a late-joining peer still receives
#: the start of a run; depth 10,000 messages: 40 s of simulated time at the default 250 Hz, 10 s of
#: a 1 kHz record (``state_rate_hz``)
STATE_QOS = QosSpec(depth=10000, reliable=True, transient_local=True)
#: commands: reliable, volatile (a command is for now, not for late joiners); the
#: default QoS of ``ros2 topic pub`` matches
COMMAND_QOS = QosSpec(depth=100, reliable=True, transient_local=False)
#: /clock: reliable and transient-local, so a late joiner learns the present simulated time at
#: once (compatible with rclpy's best-effort, volatile TimeSource); as deep as the state
#: topics (200 s at the default 50 Hz), so a recorder gets every instant they have (a shallow
#: history overwrites what a lagging reader has not yet acknowledged)
CLOCK_QOS = QosSpec(depth=10000, reliable=True, transient_local=True)
#: events (diagnostics): reliable, volatile, a short queue
EVENT_QOS = QosSpec(depth=10, reliable=True, transient_local=False)
#: the lockstep pair's mirrors of each other: the latest only, kept for a late joiner
LATCHED_QOS = QosSpec(depth=1, reliable=True, transient_local=True)
#: the rotor's control-period blocks for the detector: reliable, transient-local with 1 s of
#: history at 50 Hz (a detector that matches a moment after the first block still gets it;
#: one that joins a running twin starts from the present)
SAMPLES_QOS = QosSpec(depth=50, reliable=True, transient_local=True)
#: the detector's and supervisor's per-control-period statuses: reliable, and transient-local
#: with 20 s of history at 50 Hz, so that a consumer that joins late (a supervisor still
#: computing its plan tables when the detector's first status went out) gets every status
#: it missed -- the supervised lockstep waits on each of them
STATUS_QOS = QosSpec(depth=1000, reliable=True, transient_local=True)

#: message types whose CDR payload starts with a builtin_interfaces/Time (directly or as
#: std_msgs/Header.stamp): their log time in a bag is that stamp
STAMPED_TYPES = frozenset({
    "sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock", "diagnostic_msgs/msg/DiagnosticArray",
    "std_msgs/msg/Header",
})


#: ``publisher`` of a topic any tool may publish (``sommer-twin voltage``, ``ros2 topic pub``)
TOOLS = "tools"
#: how often the machine stand-in's sensors publish each stream (its ``sensor_rate_hz``)
SENSOR_RATE = "500 Hz (the sensors' rate, jittered)"

#: how often a topic carries a message, at the default ``exchange_rate_hz`` (250),
#: ``state_rate_hz`` (0: every exchange), ``clock_rate_hz`` (50) and ``control_period`` (0.02 s)
PER_EXCHANGE = "250 Hz (every exchange; state_rate_hz: more)"
PER_CLOCK_PERIOD = "50 Hz (every clock_rate_hz period of rotor/state, and its stop instant)"
PER_CONTROL_PERIOD = "50 Hz (every control period)"
ON_DEMAND = "on demand"
ON_STALL = "once per stall (latched)"


#: the two ways the nodes run (the ``timing`` parameter of the detector and the supervisor)
TWIN, MACHINE = "twin", "machine"


@dataclass(frozen=True)
class Reader:
    """One executable's subscription to a topic, as the node graph shows it.

    ``waits`` says what the reader waits for on the topic: it steps or decides only once
    the message it needs has arrived (empty: it takes messages as they come).  ``when``
    limits the subscription to a phase or a configuration (empty: always).  ``timing``:
    the timings it reads the topic in (:data:`TWIN`, the lockstep twin; :data:`MACHINE`,
    a machine on its own clock).
    """

    executable: str
    waits: str = ""
    when: str = ""
    timing: tuple = (TWIN,)


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the interface.

    ``name`` is relative (namespaced) unless it starts with ``/``; ``publisher`` names
    the executables that publish it, comma-separated (``"tools"``: any tool, e.g.
    ``ros2 topic pub``); ``rate`` is how often it carries a message at the default rates;
    ``readers`` are the twin's own subscriptions to it (the recorder's and the Rerun
    bridge's are :data:`RECORDED_TOPICS` and :data:`BRIDGED_TOPICS`).
    """

    name: str
    msgtype: str
    qos: QosSpec
    publisher: str
    content: str
    rate: str = ""
    readers: tuple = ()
    #: who publishes it in machine timing (comma-separated; empty: nobody), and how often
    machine_publisher: str = ""
    machine_rate: str = ""

    @property
    def qualified(self) -> str:
        """The name in the root namespace, as a bag stores it (``/motor/state``)."""
        return qualified(self.name)

    def publishers_in(self, timing: str = TWIN) -> tuple:
        """The executables publishing it in ``timing`` (``"tools"``: any tool)."""
        text = self.publisher if timing == TWIN else self.machine_publisher
        return tuple(p.strip() for p in text.split(",") if p.strip())

    def readers_in(self, timing: str = TWIN) -> tuple:
        return tuple(r for r in self.readers if timing in r.timing)

    @property
    def publishers(self) -> tuple:
        """The publishing executables in either timing (``"tools"``: any tool)."""
        out = list(self.publishers_in(TWIN))
        out += [p for p in self.publishers_in(MACHINE) if p not in out]
        return tuple(out)

    @property
    def stamped(self) -> bool:
        return self.msgtype in STAMPED_TYPES


VOLTAGE_CMD = TopicSpec(
    "motor/voltage_cmd", "std_msgs/msg/Float64", COMMAND_QOS, TOOLS,
    "terminal voltage command, V (N·m for a torque drive); applies at the next exchange (supervised: at the "
    "next control instant)", ON_DEMAND,
    (Reader("motor_node"),
     Reader("machine_node", timing=(MACHINE,),
            waits="once commanded, a command every command_timeout (0.2 s) of machine time, else it falls "
                  "back to safe_voltage (its watchdog)")),
    machine_publisher=f"{TOOLS}, supervisor_node", machine_rate="50 Hz (every control period: the heartbeat)")
VOLTAGE_PROFILE = TopicSpec(
    "motor/voltage_profile", "std_msgs/msg/Float64MultiArray", COMMAND_QOS, f"{TOOLS}, supervisor_node",
    "[t0, v0, t1, v1, ...], s relative to the next exchange (supervised: to the next control instant); "
    "executed exactly in simulated time; what the supervisor commands with", ON_DEMAND, (Reader("motor_node"),))
#: the detector in machine timing reads each of a machine's three sensor streams so
_MEASURED = Reader("capture_detector_node", timing=(MACHINE,),
                   waits="its front-end: a block once every stream is past its end (or lags 0.25 s)")
MOTOR_STATE = TopicSpec(
    "motor/state", "sensor_msgs/msg/JointState", STATE_QOS, "motor_node",
    'names ["armature", "shaft"]; position = [charge C, shaft angle rad]; velocity = [current A, '
    "shaft speed rad/s]; effort = [terminal voltage V, electromagnetic torque N·m]; header.frame_id = "
    "the publishing node's identity (name/token): peers take one publisher's samples only", PER_EXCHANGE,
    (Reader("rotor_node", waits="every exchange (lockstep): steps t_k -> t_k+1 only holding the motor's "
                                "sample of t_k"),
     _MEASURED),
    machine_publisher="machine_node", machine_rate=SENSOR_RATE)
ROTOR_STATE = TopicSpec(
    "rotor/state", "sensor_msgs/msg/JointState", STATE_QOS, "rotor_node",
    "spin joints (spin; or input_shaft, output_shaft): position rad, velocity rad/s, effort = load "
    "torque N·m (output shaft: its load-damping torque); in the armature coupling then the joint armature: "
    "velocity = the armature current A the structure integrates (the twin's; motor/state's is the motor's "
    "prediction), position and effort 0", PER_EXCHANGE,
    (Reader("motor_node", waits="every exchange (lockstep): steps t_k -> t_k+1 only holding the rotor's "
                                "sample of t_k"),
     Reader("clock_node", waits="follows it: a /clock at the rotor/state of each clock_rate_hz period (and of "
                                "the stop instant), at its stamp"), _MEASURED),
    machine_publisher="machine_node", machine_rate=SENSOR_RATE)
ROTOR_WHIRL = TopicSpec(
    "rotor/whirl", "sensor_msgs/msg/JointState", STATE_QOS, "rotor_node",
    "generalised whirl coordinates (x, y, phi_x, phi_y; x, y; or twist): position m or rad, "
    "velocity m/s or rad/s", PER_EXCHANGE,
    (Reader("motor_node", when="kept unread by the middleware, taken only to mirror a stalled rotor"), _MEASURED),
    machine_publisher="machine_node", machine_rate=SENSOR_RATE)
CLOCK = TopicSpec("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, "clock_node",
                  "simulated time (tools use use_sim_time)", PER_CLOCK_PERIOD,
                  machine_publisher="machine_node", machine_rate="1 kHz of wall time (with publish_clock)")
DIAGNOSTICS = TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", EVENT_QOS,
                        "motor_node, rotor_node, capture_detector_node, supervisor_node",
                        "the nodes' DiagnosticStatus (ERROR when a simulation stops; the detector's and "
                        "supervisor's status once a second of simulated time and on every change)",
                        "on events (the statuses: 1 Hz of simulated time and on every change)",
                        machine_publisher="machine_node, capture_detector_node, supervisor_node",
                        machine_rate="on events")
MOTOR_LAST = TopicSpec(
    "motor/last_state", "sensor_msgs/msg/JointState", LATCHED_QOS, "rotor_node",
    "the last motor/state sample the rotor stepped with, offered while the rotor waits for the motor: "
    "a restarted motor_node resumes from it; a rotor_node waiting to join says so here (a JointState stamped 0 "
    "named joining, then started, with no values)", ON_STALL,
    (Reader("motor_node", when="joining a running twin: resumes from it"),))
ROTOR_LAST = TopicSpec(
    "rotor/last_state", "sensor_msgs/msg/JointState", LATCHED_QOS, "motor_node",
    "the last rotor sample the motor stepped with (the joints of rotor/state, the armature current among "
    "them, then whirl coordinates: positions, velocities; efforts of the joints), offered while the motor waits for the rotor: a "
    "restarted rotor_node resumes from it; a motor_node waiting to join says so here (joining, then started)",
    ON_STALL, (Reader("rotor_node", when="joining a running twin: resumes from it"),))
SUPERVISOR_LAST = TopicSpec(
    "supervisor/last_status", "diagnostic_msgs/msg/DiagnosticArray", LATCHED_QOS, "motor_node",
    "the last supervisor/status the motor's gate took, offered while the motor waits for the supervisor: "
    "a restarted supervisor resumes its target, outcome and command count from it", ON_STALL,
    (Reader("supervisor_node", when="before it has done anything: resumes from it"),))
ROTOR_SAMPLES = TopicSpec(
    "rotor/samples", "std_msgs/msg/Float64MultiArray", SAMPLES_QOS, "rotor_node",
    "one message per control period: the period's exchange instants (k - N, k] (instant 0 alone first) as "
    "rows [k, terminal voltage V (N·m for a torque drive), armature current A (the rotor's own in the "
    "armature coupling), spin speeds rad/s, whirl coordinates m or rad] -- what the capture detector "
    "measures, off the state topics (layout.dim: instants, columns; not recorded: the state topics hold "
    "the same values)", PER_CONTROL_PERIOD,
    (Reader("capture_detector_node", waits="every control period: measures each block and publishes the "
                                           "status of its instant"),
     Reader("supervisor_node", when="joining, after a pause, or the detector silent 0.3 s")))
SPEED_TARGET = TopicSpec("supervisor/speed_target", "std_msgs/msg/Float64", COMMAND_QOS, TOOLS,
                         "speed target for the supervisor, rad/s (of the reported speed)", ON_DEMAND,
                         (Reader("supervisor_node", timing=(TWIN, MACHINE)),), machine_publisher=TOOLS,
                         machine_rate=ON_DEMAND)
CAPTURE_STATUS = TopicSpec(
    "capture/status", "diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS, "capture_detector_node",
    "one DiagnosticStatus per control period, stamped with its instant: level OK/WARN/ERROR "
    "(none, escaped / approaching, escaping / captured), message = state, kind and zone, values = "
    "the evidence (speed_rad_s, free_speed_rad_s, speed_ratio, closing, whirl, whirl_growth_1_s, "
    "whirl_frequency_ratio, input_power_w, vibration_power_w, zone_low_rad_s, zone_high_rad_s, reason, ...)",
    PER_CONTROL_PERIOD,
    (Reader("supervisor_node", waits="every control period: decides on each status, at its instant; silent for "
                                     "detector_timeout (2 s) of its awake time, the detector is stale and the "
                                     "supervisor ticks on rotor/samples, holding the voltage"),
     Reader("supervisor_node", timing=(MACHINE,), when="decides on each at its measured instant; silent for "
                                                        "detector_timeout, it holds the voltage")),
    machine_publisher="capture_detector_node", machine_rate="50 Hz (every control period of the measurements)")
SUPERVISOR_STATUS = TopicSpec(
    "supervisor/status", "diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS, "supervisor_node",
    "one DiagnosticStatus per control period, stamped with its instant: values mode, target_rad_s, "
    "goal_rad_s, outcome, plan, reason, command, attempt, commands_sent, safe_command (what the motor falls "
    "back to should the supervisor fall silent, V or N·m), identity (supervisor_node/ and a random token per "
    "process: one supervisor per twin), started (s since the epoch: the earlier of two supervisors commands)", PER_CONTROL_PERIOD,
    (Reader("motor_node", when="supervised: true",
            waits="the supervisor joining (its first status) before the first control instant -- at most "
                  "supervisor_join_wait (120 s) of wall time, then it exits 1 -- then at every control instant "
                  "t_c + P the status of t_c and every command it counts; after supervisor_wait (5 s) of wall "
                  "time it steps on under the last status's safe_command"),
     Reader("capture_detector_node", when="until the supervisor has decided on one of its statuses"),
     Reader("supervisor_node", when="while another supervisor may publish it: its live statuses (volatile)")),
    machine_publisher="supervisor_node", machine_rate="50 Hz (every control period of its clock)")

#: every topic, in the order docs/interface.md's generated table lists them
TOPICS = (VOLTAGE_CMD, VOLTAGE_PROFILE, MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL, CLOCK, DIAGNOSTICS, SPEED_TARGET,
          CAPTURE_STATUS, SUPERVISOR_STATUS, MOTOR_LAST, ROTOR_LAST, SUPERVISOR_LAST, ROTOR_SAMPLES)
#: the lockstep state streams (JointState, one per exchange)
STATE_TOPICS = (MOTOR_STATE, ROTOR_STATE, ROTOR_WHIRL)
#: what the recorder takes by default (fully qualified names)
RECORDED_TOPICS = tuple(t.qualified for t in TOPICS if t is not ROTOR_SAMPLES)
#: the detector's and supervisor's statuses (DiagnosticArray, one per control period)
STATUS_TOPICS = (CAPTURE_STATUS, SUPERVISOR_STATUS)
#: what the live Rerun bridge draws
BRIDGED_TOPICS = tuple(t.qualified for t in (*STATE_TOPICS, DIAGNOSTICS, *STATUS_TOPICS))

#: joint names of ``motor/state`` (the rotor's joints come from its structure model)
MOTOR_JOINTS = ("armature", "shaft")

_BY_NAME = {t.qualified: t for t in TOPICS}


def topic_spec(topic: str) -> TopicSpec | None:
    """The interface's spec of ``topic`` (relative or qualified), None if not ours."""
    return _BY_NAME.get(qualified(topic))


@dataclass(frozen=True)
class NodeSpec:
    """One executable of the package (``ros2 run sommer_twin <executable>``).

    One convention: the executable, the node's default name and the module
    (``sommer_twin.nodes.<executable>``) are one word ending in ``_node``; ``aliases`` are
    the names it had before (still installed, the same node).
    """

    executable: str
    module: str
    summary: str
    #: started by ``sommer-twin up`` (the lockstep node set)
    in_graph: bool = False
    #: started by ``sommer-twin up --supervised`` in addition
    supervision: bool = False
    #: former executable names, still installed (``ros2 run sommer_twin supervisor`` works)
    aliases: tuple = ()
    #: started by ``sommer-twin up --machine`` (with the detector and supervisor in machine timing)
    machine: bool = False

    @property
    def entry_points(self) -> list[str]:
        """The executable's and its aliases' ``console_scripts`` lines."""
        return [f"{name} = {self.module}:main" for name in (self.executable, *self.aliases)]


NODES = (
    NodeSpec("clock_node", "sommer_twin.nodes.clock_node", "/clock from the rotor's exchange instants", True),
    NodeSpec("motor_node", "sommer_twin.nodes.motor_node", "PMDC motor (or torque source) and its supply", True),
    NodeSpec("rotor_node", "sommer_twin.nodes.rotor_node", "the rotor structure of the scenario", True),
    NodeSpec("capture_detector_node", "sommer_twin.nodes.capture_detector_node",
             "online resonance-capture detection (state, kind, zone, evidence)", supervision=True,
             aliases=("capture_detector",)),
    NodeSpec("supervisor_node", "sommer_twin.nodes.supervisor_node",
             "speed targets through escape plans; refuses speeds the machine cannot hold", supervision=True,
             aliases=("supervisor",)),
    NodeSpec("machine_node", "sommer_twin.nodes.machine_node",
             "the twin as a free-running machine: plant, drive with watchdog, rig-like sensors", machine=True),
    NodeSpec("recorder_node", "sommer_twin.nodes.recorder_node", "rosbag2/MCAP recorder of the interface topics",
             aliases=("recorder",)),
    NodeSpec("rerun_bridge_node", "sommer_twin.nodes.rerun_bridge_node", "live Rerun views of the twin",
             aliases=("rerun_bridge",)),
)
#: the node set ``sommer-twin up`` starts, in start order
GRAPH_NODES = tuple(n for n in NODES if n.in_graph)
#: what ``sommer-twin up --supervised`` adds
SUPERVISION_NODES = tuple(n for n in NODES if n.supervision)
#: what ``sommer-twin up --machine`` starts: the stand-in, then the supervision in machine timing
MACHINE_NODES = tuple(n for n in NODES if n.machine) + SUPERVISION_NODES


def console_scripts() -> list[str]:
    """``console_scripts`` entry points of ``setup.py``: the CLI and every node."""
    return ["sommer-twin = sommer_twin.cli:run", *(e for n in NODES for e in n.entry_points)]
