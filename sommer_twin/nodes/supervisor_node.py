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

With no detector status for ``detector_timeout`` s (wall clock; ``detector_timeout_clock``
``simulated`` for a graph in one process, where no gap can open) the supervisor stops any
ramp, holds the present voltage with an ERROR, and keeps the motor going by ticking on
``rotor/samples`` itself until the detector is back.

Parameters (besides the scenario's): ``exchange_rate_hz`` (1000), ``control_period``
(s, 0.02), ``max_voltage`` (V, 5000) and ``max_slew_v_per_s`` (V/s, 1e5) -- the motor's,
from the same parameter file --, ``detector_timeout`` (s, 2), ``speed_target`` (rad/s,
NaN: none until one is published) and ``speed_target_time`` (s of simulated time at
which that target takes effect, 0).

    ros2 run sommer_twin supervisor --ros-args \
        --params-file $(ros2 pkg prefix sommer_twin)/share/sommer_twin/config/second_kind.yaml
    ros2 topic pub --once supervisor/speed_target std_msgs/msg/Float64 "{data: 130.0}"
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from ..cosim.steppers import ExchangeClock
from ..interface import topics as itf
from ..interface.cdr import decode_diagnostic, decode_float64_array, encode_diagnostic
from ..interface.samples import SamplesCodec, exchange_index_ns
from ..physics.parameter_set import ParameterError
from ..ros.params import declare, freeze_other_parameters, scenario_from_parameters, watch_parameters
from ..ros.session import node_main
from ..ros.throttle import ThrottledLog
from ..ros.topics import count_published, create_publisher, create_subscription
from ..supervision.detector import CaptureStatus
from ..supervision.supervisor import Supervisor, SupervisorSettings

__all__ = ["SupervisorNode", "main"]


class SupervisorNode(Node):
    EXECUTABLE = "supervisor"

    def __init__(self, name: str = "supervisor", **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        self.scenario = scenario_from_parameters(self)
        self.grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz")))
        self.period_n = self.grid.exchanges(float(declare(self, "control_period")))
        timeout = float(declare(self, "detector_timeout"))
        self.timeout_clock = str(declare(self, "detector_timeout_clock"))
        if self.timeout_clock not in ("wall", "simulated"):
            raise ParameterError(f"parameter detector_timeout_clock must be 'wall' or 'simulated', "
                                 f"got {self.timeout_clock!r}")
        settings = SupervisorSettings(max_voltage=float(declare(self, "max_voltage")),
                                      max_slew_v_per_s=float(declare(self, "max_slew_v_per_s")),
                                      detector_timeout=timeout)
        self.supervisor = Supervisor(self.scenario, settings).prepare()  # plan tables before the first tick
        self.profile_pub = create_publisher(self, itf.VOLTAGE_PROFILE)
        self.status_pub = create_publisher(self, itf.SUPERVISOR_STATUS)
        self.diag_pub = create_publisher(self, itf.DIAGNOSTICS)
        self._applied = 0.0                    # the motor's applied command, as last reported
        self._latest_k = -1
        self._ticked_k = -1                    # the last control instant a status went out for
        self._last_detector_wall = time.monotonic()
        self._last_diag = -math.inf
        self._last_mode = None
        self.ticks = 0
        self.targets_received = 0
        #: messages published so far, by fully qualified topic
        self.published: dict[str, int] = {}
        create_subscription(self, itf.SPEED_TARGET, self._on_target)
        create_subscription(self, itf.CAPTURE_STATUS, self._on_capture, raw=True)
        self._samples_sub = None  # rotor/samples, only while the detector is stale
        model = self.scenario.model
        self._samples = SamplesCodec(len(model.spin_joints), len(model.whirl_names))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.1, self._check_detector, clock=steady)
        self.log = ThrottledLog(self.get_logger())
        self._wrong_types: set = set()
        self.create_timer(1.0, self._check_target_publishers, clock=steady)
        self._scheduled = None
        initial = float(declare(self, "speed_target"))
        at = float(declare(self, "speed_target_time"))
        if not math.isnan(initial):
            self._scheduled = (at, initial)
        watch_parameters(self, {"detector_timeout": self._set_detector_timeout, "speed_target": self._set_target})
        freeze_other_parameters(self)
        zones = self.supervisor.zones.summary().replace("\n", "; ")
        self.get_logger().info(f"control period {self.period_n * self.grid.step:g} s; {zones}")

    # -- run-time parameters -------------------------------------------------------------------
    def _set_detector_timeout(self, value) -> None:
        self.supervisor.settings = dataclasses.replace(self.supervisor.settings, detector_timeout=float(value))

    def _set_target(self, value) -> None:
        """``ros2 param set /supervisor speed_target 130.0``: a new target now (refused with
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
        """While the detector is missing: the rotor's block of each control period keeps the
        supervisor ticking (and the motor's gate open) -- 50 messages a second, not the
        motor's 1 kHz state and its 10 s history."""
        try:
            got = self._samples.decode(decode_float64_array(msg)[1])
        except ValueError:
            got = None
        if got is None:
            return
        ks, voltage = got[0], got[1]
        k = int(ks[-1])
        self._applied, self._latest_k = float(voltage[-1]), max(self._latest_k, k)
        if self.supervisor.status.mode == "stale" and k % self.period_n == 0 and k > self._ticked_k:
            self._tick(k, None)  # keep the motor going while the detector is missing

    def _on_capture(self, msg):
        try:
            stamp, _, _, _, values = decode_diagnostic(msg)
        except ValueError:
            self.get_logger().warning(f"ignoring a malformed {itf.CAPTURE_STATUS.name} message")
            return
        k = exchange_index_ns(stamp, self.grid.period_ns)
        if k is None:
            return
        self._last_detector_wall = time.monotonic()
        status = CaptureStatus.from_values(k * self.grid.step, values)
        if math.isfinite(status.command):
            self._applied = status.command
        self._latest_k = max(self._latest_k, k)
        if self._samples_sub is not None:  # the detector is back
            self.destroy_subscription(self._samples_sub)
            self._samples_sub = None
        self._tick(k, status)

    def _check_detector(self):
        if self.timeout_clock == "simulated":
            return  # the motor waits for our statuses, and we for the detector's: no gap can open
        if (self.supervisor.status.mode != "stale"
                and time.monotonic() - self._last_detector_wall > self.supervisor.settings.detector_timeout
                and self._latest_k >= 0):
            # follow the motor ourselves, and release it from the control instant it waits at
            self._samples_sub = create_subscription(self, itf.ROTOR_SAMPLES, self._on_samples, raw=True)
            self._tick(max((self._latest_k // self.period_n) * self.period_n, self._ticked_k), None)

    # -- the control step ---------------------------------------------------------------------
    def _tick(self, k, detector_status):
        if self._scheduled is not None and k * self.grid.step >= self._scheduled[0] - 1e-9:
            self._on_target_value(self._scheduled[1], "parameter speed_target")
            self._scheduled = None
        cmd = self.supervisor.tick(k * self.grid.step, detector_status, self._applied)
        if cmd is not None:
            self.profile_pub.publish(Float64MultiArray(data=[float(x) for x in cmd.points]))
            count_published(self.published, itf.VOLTAGE_PROFILE)
        st = self.supervisor.status
        stamp = k * self.grid.period_ns
        text = f"{st.mode}: {st.plan}" if st.plan else st.mode
        msg = encode_diagnostic(stamp, st.level, self.get_name(), text, st.values())
        self.status_pub.publish(msg)
        count_published(self.published, itf.SUPERVISOR_STATUS)
        self._ticked_k = max(self._ticked_k, k)
        self.ticks += 1
        t = k * self.grid.step
        if st.mode != self._last_mode or t - self._last_diag >= 1.0 - 1e-9:
            self.diag_pub.publish(msg)
            count_published(self.published, itf.DIAGNOSTICS)
            self._last_diag = t
            if st.mode != self._last_mode:
                line = f"t = {t:.3f} s: {text} ({st.reason})"
                if st.level >= 2:
                    self.get_logger().error(line)
                else:
                    self.get_logger().info(line)
            self._last_mode = st.mode


def main(args=None):
    sys.exit(node_main(SupervisorNode, args))


if __name__ == "__main__":
    main()
