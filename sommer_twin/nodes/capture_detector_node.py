"""``capture_detector``: online resonance-capture detection of the running twin.

Subscribes ``rotor/samples`` (the rotor's block of each control period: the instants'
terminal voltage, armature current, spin speeds and whirl -- what it measures, 50 blocks
a second instead of 3,000 state messages); every control period (``control_period`` s
of simulated time, on the exchange grid) it hands the period's samples to
:class:`~sommer_twin.supervision.detector.CaptureDetector` and publishes the
status stamped with the control instant on ``capture/status`` (a DiagnosticArray: level
OK/WARN/ERROR, message ``state: kind, zone bounds``, the evidence as key values), and
on ``/diagnostics`` once a second of simulated time and on every change of state.  At
start it logs the zones it predicts from the scenario's own parameters.

A detector that joins a running twin (restarted, or started late with ``ros2 run``)
starts from the present: its first block past instant 0 means a running twin, so it
warms its evidence up on the rotor's block history (1 s) without publishing, and after
:data:`JOIN_SETTLE` s publishes from the newest block on -- never a status of an instant
the supervisor has already decided (it reads ``supervisor/status`` stamps until the
supervisor has decided on one of its own statuses), so no instant gets two
``capture/status`` messages.

The scenario it is given is its *model* of the machine (the motor and rotor nodes may run
another, the plant).  It sees the machine through
:class:`~sommer_twin.supervision.sensors.Sensors`, as a rig's detector sees its machine.

Parameters (besides the scenario's): ``exchange_rate_hz`` (1000), ``control_period``
(s, 0.02), and the sensors: ``measurement_noise`` (fraction, 0: multiplicative noise on
voltage, current, speeds and whirl), ``sensor_rate_hz`` (Hz, 0 = every exchange),
``measurement_delay`` (s, 0) and ``noise_seed`` (0); ``process_niceness`` (0; above 0, run
alone in a process, the node lowers its priority to it -- its work has a control period of slack).

    ros2 run sommer_twin capture_detector --ros-args \
        --params-file $(ros2 pkg prefix sommer_twin)/share/sommer_twin/config/second_kind.yaml
"""
from __future__ import annotations

import math
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..cosim.steppers import ExchangeClock
from ..interface import topics as itf
from ..interface.cdr import DiagnosticEncoder, diagnostic_values
from ..interface.samples import SamplesCodec, exchange_index_ns
from ..interface.status import CAPTURE_FORMATS, CAPTURE_KEYS, SupervisorKey
from ..physics.parameter_set import ParameterError
from ..ros.params import declare, freeze_other_parameters, scenario_from_parameters
from ..ros.session import node_main
from ..ros.throttle import ThrottledLog
from ..ros.topics import OnDemandSubscription, count_published, create_publisher, create_subscription
from ..supervision.detector import CaptureDetector, SampleBlock, capture_fields
from ..supervision.sensors import Sensors, SensorSettings

__all__ = ["CaptureDetectorNode", "main", "JOIN_SETTLE"]

#: s a detector joining a running twin takes the rotor's block history in before publishing
JOIN_SETTLE = 0.5


class CaptureDetectorNode(Node):
    EXECUTABLE = "capture_detector_node"

    def __init__(self, name: str = "capture_detector_node", **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        self.scenario = scenario_from_parameters(self)
        self.grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz")))
        self.period_n = self.grid.exchanges(float(declare(self, "control_period")))
        self.timing = str(declare(self, "timing"))
        if self.timing not in ("twin", "machine"):
            raise ParameterError(f"parameter timing must be 'twin' (the lockstep twin's rotor/samples) or 'machine' "
                                 f"(a machine's JointState topics), got {self.timing!r}")
        sensors = SensorSettings(float(declare(self, "measurement_noise")), float(declare(self, "sensor_rate_hz")),
                                 float(declare(self, "measurement_delay")), int(declare(self, "noise_seed")))
        #: niceness its process lowers itself to when the node runs alone in it (node_main)
        self.process_niceness = int(declare(self, "process_niceness"))
        joints = list(declare(self, "joint_names"))
        sensor_qos = str(declare(self, "sensor_qos"))
        freeze_other_parameters(self)
        self._encoder = DiagnosticEncoder(CAPTURE_KEYS.values(), CAPTURE_FORMATS)
        self._name = self.get_name()
        self.status_pub = create_publisher(self, itf.CAPTURE_STATUS)
        self.diag_pub = create_publisher(self, itf.DIAGNOSTICS)
        #: messages published so far, by fully qualified topic
        self.published: dict[str, int] = {}
        self._last_diag = -math.inf
        self._last_state = None
        self.blocks_received = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.timing == "machine":
            self._init_machine(sensors, joints, sensor_qos, steady)
        else:
            self._init_twin(sensors, steady)
        self.get_logger().info(self.zones.summary().replace("\n", "; "))

    def _init_twin(self, sensors, steady) -> None:
        """The lockstep twin: the rotor's blocks of each control period (rotor/samples)."""
        self.sensors = Sensors(sensors, self.grid.step)
        self.detector = CaptureDetector(self.scenario, self.sensors.step)
        self.zones = self.detector.zones
        model = self.scenario.model
        self.codec = SamplesCodec(len(model.spin_joints), len(model.whirl_names))
        self._next_k = None  # the control instant of the next block expected
        self._decided_k = -1      # the newest instant the supervisor has published a status for
        self._joining_since = None  # wall s: joining a running twin (first block past instant 0)
        self._held = None         # (status, instant) computed while joining, not yet published
        create_subscription(self, itf.ROTOR_SAMPLES, self._on_samples, raw=True)
        self._first_published = None  # the instant of its first status
        self._in_step = False  # the supervisor has decided on one of its statuses
        self._decided_sub = OnDemandSubscription(self, itf.SUPERVISOR_STATUS, self._on_supervisor, 0.0)
        self.create_timer(0.1, self._check_join, clock=steady)

    def _init_machine(self, sensors, joints, sensor_qos: str, steady) -> None:
        """A machine's own sensors: its three JointState topics (remap them to the rig's names),
        through the sensor front-end, stamped with what they measured."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from ..calibration.recorded import parse_remaps
        from ..supervision.frontend import FrontEndSettings, MeasuredDetection, StreamNames

        if sensor_qos not in ("best_effort", "reliable"):
            raise ParameterError(f"parameter sensor_qos must be 'best_effort' (takes any publisher) or 'reliable', "
                                 f"got {sensor_qos!r}")
        if sensors.noise or sensors.delay:
            raise ParameterError("measurement_noise and measurement_delay emulate sensors on the twin: a machine's "
                                 "topics carry its own (timing: machine takes them as they are)")
        topics, joint_map = parse_remaps([j for j in joints if j])
        if topics:
            raise ParameterError(f"joint_names maps joints (TWIN:=RIG), not topics ({', '.join(topics)}): remap "
                                 f"topics with ROS remapping, -r motor/state:=/rig/drive/joint_states")
        self.measured = MeasuredDetection(self.scenario, StreamNames(joints=joint_map),
                                          FrontEndSettings(control_period=self.period_n * self.grid.step,
                                                           sample_rate_hz=sensors.rate_hz))
        self.zones = self.measured.zones
        self.measured.warm_up()  # the kernels loaded before the first sample, not while samples queue
        # deep enough for a second of a fast sensor's samples while the first blocks are taken
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, durability=DurabilityPolicy.VOLATILE,
                         reliability=ReliabilityPolicy.BEST_EFFORT if sensor_qos == "best_effort"
                         else ReliabilityPolicy.RELIABLE)
        self.log = ThrottledLog(self.get_logger(), per_second=2)
        add = self.measured.add_cdr
        create_subscription(self, itf.MOTOR_STATE, lambda raw: add(itf.MOTOR_STATE.name, raw), raw=True, qos=qos)
        create_subscription(self, itf.ROTOR_STATE, lambda raw: add(itf.ROTOR_STATE.name, raw), raw=True, qos=qos)
        create_subscription(self, itf.ROTOR_WHIRL, lambda raw: add(itf.ROTOR_WHIRL.name, raw), raw=True, qos=qos)
        self.create_timer(0.005, self._on_measured, clock=steady)
        self.create_timer(0.5, self.log.tick, clock=steady)

    def _on_measured(self) -> None:
        """The blocks the machine's samples complete: detect, publish stamped with their instant."""
        for block, status in self.measured.update():
            self.blocks_received += 1
            self._publish_stamped(status, block.stamp_ns)
        for line in self.measured.take_warnings():
            self.log.log("sensor warnings", "warning", line)

    def _on_samples(self, raw):
        """One control period's samples (``rotor/samples``): measure, detect, publish."""
        try:
            got = self.codec.read(raw)
        except ValueError:
            got = None
        if got is None:
            self.get_logger().warning(f"ignoring a malformed {itf.ROTOR_SAMPLES.name} message")
            return
        ks, voltage, current, joint_speed, whirl = got
        k = int(ks[-1])
        if k % self.period_n or (self._next_k is not None and k < self._next_k):
            return  # off the control grid, or an instant already taken (a repeated history)
        if self._next_k is None and k > 0:
            self._joining_since = time.monotonic()  # a running twin: warm up on its history first
        self._next_k = k + self.period_n
        self.blocks_received += 1
        block = SampleBlock(ks * self.grid.step, voltage, current, joint_speed, whirl)
        status = self.detector.update(self.sensors.measure(block))
        # the command the motor applies at the instant: the supervisor's own output, not a reading
        status.command = float(voltage[-1])
        if self._joining_since is not None:
            self._held = (status, k)
        elif k > self._decided_k:  # stamped with the control instant, whatever the delay
            self._publish(status, k)

    def _on_supervisor(self, raw):
        """The supervisor's statuses: the instants already decided (not to be published again).

        Once the supervisor has decided on one of this detector's own statuses (not ticking
        without it), each later instant is decided after the detector has published it, so
        the subscription is dropped (the supervisor's 50 statuses a second are not read for
        nothing).  Only a detector paused for longer than the supervisor's
        ``detector_timeout`` may then publish an instant the supervisor has meanwhile decided
        without it; the supervisor ignores such a status."""
        try:
            stamp, (mode,) = diagnostic_values(raw, (SupervisorKey.MODE,))
            k = exchange_index_ns(stamp, self.grid.period_ns)
        except Exception:
            return
        if k is None:
            return
        if k > self._decided_k:
            self._decided_k = k
        if self._first_published is not None and k >= self._first_published and mode != "stale":
            self._in_step = True  # dropped by the next check (never from inside its own callback)

    def _check_join(self):
        self._decided_sub.update(not self._in_step, time.monotonic())
        if self._joining_since is None or time.monotonic() - self._joining_since < JOIN_SETTLE:
            return
        self._joining_since = None
        held, self._held = self._held, None
        if held is not None and held[1] > self._decided_k:
            self._publish(held[0], held[1])
        newest = (self._next_k - self.period_n) * self.grid.step
        self.get_logger().info(f"joined the running twin: publishing from t = {newest:.3f} s (the present)")

    def _publish(self, status, k: int):
        """The status of exchange ``k`` (a control instant) on capture/status."""
        if self._first_published is None:
            self._first_published = k
        self._publish_stamped(status, k * self.grid.period_ns)

    def _publish_stamped(self, status, stamp: int):
        """``status`` on capture/status stamped ``stamp`` (ns), and on /diagnostics on a change
        of state and once a second of its time."""
        raw = self._encoder.encode(stamp, status.level, self._name, status.message, capture_fields(status))
        self.status_pub.publish(raw)
        count_published(self.published, itf.CAPTURE_STATUS)
        if status.state != self._last_state or status.time - self._last_diag >= 1.0 - 1e-9:
            self.diag_pub.publish(raw)
            count_published(self.published, itf.DIAGNOSTICS)
            self._last_diag = status.time
            if status.state != self._last_state:
                self.get_logger().info(f"t = {status.time:.3f} s: {status.message}"
                                       + (f" ({status.reason})" if status.reason else ""))
            self._last_state = status.state


def main(args=None):
    sys.exit(node_main(CaptureDetectorNode, args))


if __name__ == "__main__":
    main()
