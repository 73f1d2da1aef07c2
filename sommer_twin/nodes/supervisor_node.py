"""``supervisor``: speed targets through escape plans, on top of the capture detector.

The scenario it is given is its *model*: the plans come from it, every decision after
the first from what the detector measures (the machine -- motor and rotor nodes -- may
run other parameters, ``sommer-twin up --plant-set``).

Subscribes ``supervisor/speed_target`` (std_msgs/Float64, rad/s) and ``capture/status``
(which carries the motor's applied command at each instant), and ``rotor/samples`` while
the detector is missing.  Each detector status (one per control period, stamped t_c) is a tick
of :class:`~sommer_twin.supervision.supervisor.Supervisor`; a command it decides goes out
on ``motor/voltage_profile`` (times relative to the instant it takes effect), then its
status, stamped t_c, on ``supervisor/status`` (mode, target, plan, reason,
commands_sent) and on ``/diagnostics`` (once a second and on every change).  The motor
node, with ``supervised: true``, waits at t_c + control_period for this status and
applies the command there: the supervised graph is deterministic in simulated time.

Its place in the twin is a :class:`~sommer_twin.supervision.seat.SupervisorSeat` (no
ROS; the rules are in that module): it decides on the present, never on the detector's
history; restarted, it resumes its target, outcome and command count from the motor's
``supervisor/last_status``; a second supervisor on the twin stands by with an ERROR
naming both (and takes over should the first fall silent); with no detector status for
``detector_timeout`` s of its own awake time while the rotor has a block the detector
has not answered (``detector_timeout_clock`` ``simulated``: never, for a graph in one
process), it stops any ramp, holds the present voltage with an ERROR, and keeps the
motor going by ticking on ``rotor/samples`` itself until the detector is back.  Each
status declares ``safe_command``, what the motor falls back to should this supervisor
fall silent.

Parameters (besides the scenario's): ``exchange_rate_hz`` (1000), ``control_period``
(s, 0.02), ``max_voltage`` (V, the machine's supply limit) and ``max_slew_v_per_s`` (V/s, 1e5) -- the motor's,
from the same parameter file --, ``detector_timeout`` (s, 2), ``speed_target`` (rad/s,
NaN: none until one is published), ``speed_target_time`` (s of simulated time at
which that target takes effect, 0) and ``process_niceness`` (0; above 0, run alone in a
process, the node lowers its priority to it -- its work has a control period of slack).

    ros2 run sommer_twin supervisor --ros-args \
        --params-file $(ros2 pkg prefix sommer_twin)/share/sommer_twin/config/second_kind.yaml
    ros2 topic pub --once supervisor/speed_target std_msgs/msg/Float64 "{data: 130.0}"
"""
from __future__ import annotations

import dataclasses
import math
import secrets
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from ..cosim.steppers import ExchangeClock
from ..interface import topics as itf
from ..interface.cdr import (DiagnosticDecoder, DiagnosticEncoder, decode_diagnostic, decode_float64_array,
                             diagnostic_value)
from ..interface.samples import SamplesCodec, exchange_index_ns
from ..interface.status import CAPTURE_KEYS, CAPTURE_PARSES, SUPERVISOR_FORMATS, SUPERVISOR_KEYS, SupervisorKey
from ..physics.parameter_set import ParameterError
from ..ros.diagnostics import ERROR, diagnostic
from ..ros.params import declare, freeze_other_parameters, scenario_from_parameters, watch_parameters
from ..ros.session import node_main
from ..ros.throttle import ThrottledLog
from ..ros.topics import OnDemandSubscription, count_published, create_publisher, create_subscription, qos_profile
from ..supervision.detector import CaptureStatus
from ..supervision.seat import Resume, SupervisorSeat
from ..supervision.machine import MachineSupervisor
from ..supervision.supervisor import Supervisor, supervisor_fields, supervisor_settings

__all__ = ["SupervisorNode", "main", "ALONE_FOR", "SAMPLES_DROP_AFTER", "OTHERS_DEPTH"]

#: s a supervisor commands as the only publisher on supervisor/status before it stops reading it
#: (short: running faster than real time, each wall second of reading for nothing is many
#: control periods with a message more each; a second supervisor shows on the graph, and
#: the new subscription, volatile, gets its live statuses)
ALONE_FOR = 0.2
#: statuses of another supervisor kept unread (volatile: its live statuses only, 1 s of them)
OTHERS_DEPTH = 50
#: s the seat has not needed the rotor's blocks before the supervisor stops reading them
#: (the need itself has its hysteresis: the detector silent SAMPLES_AFTER s)
SAMPLES_DROP_AFTER = 0.2


class SupervisorNode(Node):
    EXECUTABLE = "supervisor_node"

    def __init__(self, name: str = "supervisor_node", **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        self.scenario = scenario_from_parameters(self)
        self.grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz")))
        self.period_n = self.grid.exchanges(float(declare(self, "control_period")))
        #: niceness its process lowers itself to when the node runs alone in it (node_main)
        self.process_niceness = int(declare(self, "process_niceness"))
        timeout = float(declare(self, "detector_timeout"))
        self.timeout_clock = str(declare(self, "detector_timeout_clock"))
        if self.timeout_clock not in ("wall", "simulated"):
            raise ParameterError(f"parameter detector_timeout_clock must be 'wall' or 'simulated', "
                                 f"got {self.timeout_clock!r}")
        settings = supervisor_settings(self.scenario, float(declare(self, "max_voltage", self.scenario.supply_limit)),
                                       float(declare(self, "max_slew_v_per_s")), detector_timeout=timeout)
        self.supervisor = Supervisor(self.scenario, settings).prepare()  # plan tables before the first tick
        #: this supervisor on supervisor/status: name/random token, and when it started (system clock)
        self.identity = f"{self.get_name()}/{secrets.token_hex(4)}"
        self.supervisor.status.identity = self.identity
        self.supervisor.status.started = round(time.time(), 3)
        self.timing = str(declare(self, "timing"))
        if self.timing not in ("twin", "machine"):
            raise ParameterError(f"parameter timing must be 'twin' (the lockstep twin) or 'machine' (a machine on its "
                                 f"own clock), got {self.timing!r}")
        self._encoder = DiagnosticEncoder(SUPERVISOR_KEYS.values(), SUPERVISOR_FORMATS)
        self._capture = DiagnosticDecoder(CAPTURE_KEYS.values(), CAPTURE_PARSES)
        self._name = self.get_name()
        self.status_pub = create_publisher(self, itf.SUPERVISOR_STATUS)
        self.diag_pub = create_publisher(self, itf.DIAGNOSTICS)
        self._applied = 0.0                    # the motor's applied command, as last reported
        self._last_diag = -math.inf
        self._last_event = None
        self.ticks = 0
        self.targets_received = 0
        #: messages published so far, by fully qualified topic
        self.published: dict[str, int] = {}
        create_subscription(self, itf.SPEED_TARGET, self._on_target)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.log = ThrottledLog(self.get_logger())
        self._wrong_types: set = set()
        self.create_timer(1.0, self._check_target_publishers, clock=steady)
        self._scheduled = None
        initial = float(declare(self, "speed_target"))
        at = float(declare(self, "speed_target_time"))
        if not math.isnan(initial):
            why = self.supervisor.check_target(initial, "parameter speed_target")
            if why:  # at start-up a bad target is bad input: one line, exit 2
                raise ParameterError(why.replace("; keeping no target", ""))
            self._scheduled = (at, initial)
        idle = float(declare(self, "idle_command"))
        if self.timing == "machine":
            self._init_machine(timeout, idle, steady)
        else:
            self._init_twin(timeout, steady)
        watch_parameters(self, {"detector_timeout": self._set_detector_timeout, "speed_target": self._set_target})
        freeze_other_parameters(self)
        zones = self.supervisor.zones.summary().replace("\n", "; ")
        period = self.period_n * self.grid.step
        how = ("machine timing: decides on each status at its measured instant, sends motor/voltage_cmd every "
               "control period" if self.timing == "machine" else "twin timing (lockstep)")
        self.get_logger().info(f"{self.identity}: control period {period:g} s, {how}; {zones}")

    def _init_twin(self, timeout: float, steady) -> None:
        """The lockstep twin: a tick per detector status, the motor's gate waiting for each."""
        self.seat = SupervisorSeat(self.identity, self.supervisor.status.started, self.period_n,
                                   timeout if self.timeout_clock == "wall" else math.inf)
        self.profile_pub = create_publisher(self, itf.VOLTAGE_PROFILE)
        create_subscription(self, itf.CAPTURE_STATUS, self._on_capture, raw=True)
        # read only while needed (see _check): the rotor's blocks, another supervisor's statuses
        self._samples_sub = OnDemandSubscription(self, itf.ROTOR_SAMPLES, self._on_samples, SAMPLES_DROP_AFTER)
        # another supervisor's *live* statuses (volatile: its 1000-deep kept history would come
        # first, seconds of it on a loaded machine, and a second supervisor waiting for it to
        # end ticked and published before it heard the first; a dead one's history says nothing)
        self._others_sub = OnDemandSubscription(self, itf.SUPERVISOR_STATUS, self._on_supervisor_status, ALONE_FOR,
                                                qos=qos_profile(itf.QosSpec(OTHERS_DEPTH, reliable=True,
                                                                        transient_local=False)))
        self._status_topic = self.status_pub.topic_name
        create_subscription(self, itf.SUPERVISOR_LAST, self._on_last_status, raw=True)
        model = self.scenario.model
        self._samples = SamplesCodec(len(model.spin_joints), len(model.whirl_names))
        self.create_timer(0.1, self._check, clock=steady)

    def _init_machine(self, timeout: float, idle: float, steady) -> None:
        """A machine on its own clock: decisions on each status's measured instant, the command
        every control period of this node's clock (wall time, or /clock with use_sim_time)."""
        self.machine = MachineSupervisor(self.supervisor, self.period_n * self.grid.step, timeout, idle)
        self.cmd_pub = create_publisher(self, itf.VOLTAGE_CMD)
        self._origin_ns = None  # the first status's stamp: measured time counts from it
        create_subscription(self, itf.CAPTURE_STATUS, self._on_capture_measured, raw=True)
        self.create_timer(self.period_n * self.grid.step, self._heartbeat)  # the node's clock: sim time or wall
        self.create_timer(0.1, self.log.tick, clock=steady)

    # -- run-time parameters -------------------------------------------------------------------
    def _set_detector_timeout(self, value) -> None:
        self.supervisor.settings = dataclasses.replace(self.supervisor.settings, detector_timeout=float(value))
        if self.timing == "machine":
            self.machine.detector_timeout = float(value)
        elif self.timeout_clock == "wall":
            self.seat.detector_timeout = float(value)

    def _set_target(self, value) -> None:
        """``ros2 param set /supervisor_node speed_target 130.0``: a new target now (refused with
        the supervisor's reason, the last target kept)."""
        warning = self.supervisor.set_target(value, "parameter speed_target")
        if warning:
            raise ParameterError(warning)
        self._scheduled = None
        self.get_logger().info(f"speed target {float(value):g} rad/s from parameter speed_target")

    # -- inputs --------------------------------------------------------------------------------
    def _on_target(self, msg):
        self.targets_received += 1
        self._on_target_value(msg.data, itf.SPEED_TARGET.name)

    def _on_target_value(self, value, source):
        before = self.supervisor.target
        warning = self.supervisor.set_target(value, source)
        if warning:
            self.log.log("rejected targets", "warning", warning)
        elif self.supervisor.target != before:
            self.log.log("new targets", "info", f"speed target {float(value):g} rad/s from {source}")

    def _check_target_publishers(self):
        """A publisher of another type on the target topic never matches (DDS drops it without
        a word): name it once, with an ERROR."""
        expected = itf.SPEED_TARGET.msgtype
        for info in self.get_publishers_info_by_topic(self.resolve_topic_name(itf.SPEED_TARGET.name)):
            if info.topic_type != expected and (info.node_name, info.topic_type) not in self._wrong_types:
                self._wrong_types.add((info.node_name, info.topic_type))
                self.get_logger().error(f"{info.node_namespace.rstrip('/')}/{info.node_name} publishes "
                                        f"{itf.SPEED_TARGET.name} as {info.topic_type}: ignored, the supervisor "
                                        f"takes {expected}")

    def _on_samples(self, msg):
        """The rotor's block of each control period: where the twin is (and, while the
        detector is missing, what keeps the supervisor ticking and the motor's gate open)."""
        try:
            got = self._samples.last(decode_float64_array(msg)[1])
        except ValueError:
            got = None
        if got is None:
            return
        self._applied = got[1]
        self._act(self.seat.on_samples(got[0]))

    def _on_capture(self, msg):
        try:
            stamp, _, _, _, fields = self._capture.decode(msg)
        except ValueError:
            self.get_logger().warning(f"ignoring a malformed {itf.CAPTURE_STATUS.name} message")
            return
        k = exchange_index_ns(stamp, self.grid.period_ns)
        if k is None:
            return
        status = CaptureStatus.from_fields(k * self.grid.step, fields)
        self._act(self.seat.on_capture(k, status))

    def _other_status(self, msg):
        """(identity, k, values) of a status on supervisor/status or supervisor/last_status
        that is not this supervisor's own; None otherwise."""
        try:
            if diagnostic_value(msg, SupervisorKey.IDENTITY)[1] == self.identity:
                return None  # our own, back from the topic
            stamp, _, _, _, values = decode_diagnostic(msg)
        except ValueError:
            return None
        k = exchange_index_ns(stamp, self.grid.period_ns)
        identity = values.get(SupervisorKey.IDENTITY, "")
        return None if k is None or not identity else (identity, k, values)

    def _on_supervisor_status(self, msg):
        other = self._other_status(msg)
        if other is not None:
            identity, k, values = other
            try:
                started = float(values.get(SupervisorKey.STARTED) or "nan")
            except ValueError:
                started = math.nan
            self.seat.on_other(identity, started, k, values)
            self._notes()

    def _on_last_status(self, msg):
        other = self._other_status(msg)
        if other is not None:  # taken late only by a supervisor that has done nothing yet
            idle = (self.supervisor.target is None and self._scheduled is None
                    and self.supervisor.status.commands_sent == 0)
            self._act(self.seat.on_mirror(*other, idle=idle))

    def _check(self):
        self.log.tick()
        self.seat.on_graph(self.status_pub.get_subscription_count() > 0,
                           self.count_publishers(self._status_topic) - 1)
        self._act(self.seat.check())
        now = time.monotonic()
        # rotor/samples only while the seat needs them (joining, the detector silent or stale,
        # just after a pause), so a supervisor whose detector answers takes one message per
        # control period, not two
        self._samples_sub.update(self.seat.needs_samples, now)
        # supervisor/status only while another supervisor may be on it (dropped ALONE_FOR s
        # after it is not; a second publisher's kept history comes with a new subscription)
        self._others_sub.update(self.seat.needs_others, now)

    # -- machine timing -----------------------------------------------------------------------
    def _now(self) -> float:
        """s on this node's clock (wall time, or /clock with use_sim_time)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_capture_measured(self, msg):
        """A detector status of a machine: one decision at its measured instant."""
        try:
            stamp, _, _, _, fields = self._capture.decode(msg)
        except ValueError:
            self.get_logger().warning(f"ignoring a malformed {itf.CAPTURE_STATUS.name} message")
            return
        if self._origin_ns is None:
            self._origin_ns = stamp
        t = (stamp - self._origin_ns) * 1e-9  # measured time from the first status
        if self._scheduled is not None and t >= self._scheduled[0] - 1e-9:
            self._on_target_value(self._scheduled[1], "parameter speed_target")
            self._scheduled = None
        self.machine.on_status(CaptureStatus.from_fields(t, fields), self._now(), stamp * 1e-9)
        self.ticks += 1

    def _heartbeat(self):
        """Every control period of this node's clock: the present command to the drive, and
        the status (stamped now)."""
        now = self._now()
        value = self.machine.heartbeat(now)
        if value is not None:
            self.cmd_pub.publish(Float64(data=float(value)))
            count_published(self.published, itf.VOLTAGE_CMD)
        self._publish_status(int(round(now * 1e9)), self.supervisor.status.time)  # logged in measured time

    # -- the control step ---------------------------------------------------------------------
    def _act(self, actions) -> None:
        for action in actions:
            if isinstance(action, Resume):
                line = self.supervisor.resume(action.values, action.k * self.grid.step)
                self._scheduled = None
                self.get_logger().info(line)
            else:
                if action.status is not None and math.isfinite(action.status.command):
                    self._applied = action.status.command
                self._tick(action.k, action.status)
        self._notes()

    def _notes(self) -> None:
        for level, text in self.seat.take_notes():
            if level == "error":
                self.get_logger().error(text)
                self.diag_pub.publish(diagnostic(self.get_name(), ERROR, text, {"identity": self.identity},
                                                 stamp_ns=max(self.seat.ticked_k, 0) * self.grid.period_ns))
                count_published(self.published, itf.DIAGNOSTICS)
            else:
                self.get_logger().info(text)

    def _tick(self, k, detector_status):
        if self._scheduled is not None and k * self.grid.step >= self._scheduled[0] - 1e-9:
            self._on_target_value(self._scheduled[1], "parameter speed_target")
            self._scheduled = None
        cmd = self.supervisor.tick(k * self.grid.step, detector_status, self._applied)
        if cmd is not None:
            self.profile_pub.publish(Float64MultiArray(data=[float(x) for x in cmd.points]))
            count_published(self.published, itf.VOLTAGE_PROFILE)
        self.ticks += 1
        self._publish_status(k * self.grid.period_ns, k * self.grid.step)

    def _publish_status(self, stamp: int, t: float) -> None:
        """The supervisor's status on supervisor/status stamped ``stamp`` (ns), and on
        /diagnostics on every change and once a second of ``t`` (s)."""
        st = self.supervisor.status
        text = f"{st.mode}: {st.plan}" if st.plan else st.mode
        msg = self._encoder.encode(stamp, st.level, self._name, text, supervisor_fields(st))
        self.status_pub.publish(msg)
        count_published(self.published, itf.SUPERVISOR_STATUS)
        # an event: a new mode, target or outcome (a target change while holding is one too)
        event = (st.mode, st.target, st.outcome)
        if event != self._last_event or t - self._last_diag >= 1.0 - 1e-9:
            self.diag_pub.publish(msg)
            count_published(self.published, itf.DIAGNOSTICS)
            self._last_diag = t
            if event != self._last_event:
                line = f"t = {t:.3f} s: {text} ({st.reason})"
                if st.level >= 2:
                    self.get_logger().error(line)
                else:
                    self.get_logger().info(line)
            self._last_event = event


def main(args=None):
    sys.exit(node_main(SupervisorNode, args))


if __name__ == "__main__":
    main()
