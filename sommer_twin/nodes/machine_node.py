"""``machine_node``: the twin as a free-running machine, the stand-in of a rig.

The logic is :class:`~sommer_twin.supervision.standin.StandInMachine` (no ROS: the plant,
its drive with supply limits, overspeed trip and command watchdog, rig-like sensors);
this node is its plumbing.  A 1 ms steady timer advances the machine to the wall clock
times ``real_time_factor`` and publishes what the sensors have delivered by then, on the
twin's state topics with the twin's field layout (``motor/state``, ``rotor/state``,
``rotor/whirl``; remap them to a rig's names, ``-r motor/state:=/rig/drive/joint_states``),
each stamped with its sampling instant.  It waits for nobody: ``motor/voltage_cmd``
(std_msgs/Float64, V; N·m for a torque drive) takes effect at the next step after it
arrives, and once commanded, a drive that hears no command for ``command_timeout`` s
falls back to ``safe_voltage`` with an ERROR on ``/diagnostics``.

Stamps are the machine's clock: the system clock at start plus machine time, or -- with
``publish_clock`` (a real-time factor other than 1: a slow or fast machine) -- machine
time alone, published on ``/clock`` every step for nodes run with ``use_sim_time``.

    ros2 run sommer_twin machine_node --ros-args --params-file .../config/second_kind.yaml \\
        -p drive.torque_constant:=0.55 -p measurement_noise:=0.01 -p measurement_delay:=0.005
"""
from __future__ import annotations

import math
import sys
import time

from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..interface import topics as itf
from ..interface.cdr import JointStateEncoder, encode_clock
from ..physics.parameter_set import ParameterError
from ..ros.diagnostics import ERROR, diagnostic
from ..ros.params import declare, freeze_other_parameters, scenario_from_parameters
from ..ros.session import node_main
from ..ros.throttle import ThrottledLog
from ..ros.topics import create_publisher, create_subscription
from ..supervision.standin import RigSensorSettings, StandInMachine

__all__ = ["MachineNode", "main", "STEP_PERIOD"]

#: s of wall time between two steps of the machine (its sensors deliver at this resolution)
STEP_PERIOD = 0.001


class MachineNode(Node):
    EXECUTABLE = "machine_node"

    def __init__(self, name: str = "machine_node", **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        #: set by node_main: ends the spin (the machine has run to its stop_time)
        self.on_exit_request = None
        self.scenario = scenario_from_parameters(self)
        self.rtf = float(declare(self, "real_time_factor"))
        sensors = RigSensorSettings(float(declare(self, "sensor_rate_hz")), float(declare(self, "stamp_jitter")),
                                    float(declare(self, "measurement_noise")), float(declare(self, "drop_rate")),
                                    float(declare(self, "measurement_delay")), int(declare(self, "noise_seed")))
        profile = list(declare(self, "voltage_profile", [0.0, float(self.scenario.command)]))
        if len(profile) != 2 or profile[0] != 0.0:
            raise ParameterError("machine_node's voltage_profile is its start-up command [0.0, V]")
        stop = float(declare(self, "stop_time"))
        self.stop_time = stop if stop > 0 else math.inf
        self.machine = StandInMachine(self.scenario, sensors, float(declare(self, "command_timeout")),
                                      float(declare(self, "safe_voltage")), float(profile[1]),
                                      float(declare(self, "max_voltage", self.scenario.supply_limit)),
                                      float(declare(self, "max_slew_v_per_s")))
        self.publish_clock = bool(declare(self, "publish_clock"))
        freeze_other_parameters(self)
        self.pubs = {itf.MOTOR_STATE.name: create_publisher(self, itf.MOTOR_STATE),
                     itf.ROTOR_STATE.name: create_publisher(self, itf.ROTOR_STATE),
                     itf.ROTOR_WHIRL.name: create_publisher(self, itf.ROTOR_WHIRL)}
        self.clock_pub = create_publisher(self, itf.CLOCK) if self.publish_clock else None
        self.diag_pub = create_publisher(self, itf.DIAGNOSTICS)
        self._encoders: dict = {}
        self.throttle = ThrottledLog(self.get_logger())
        #: messages published so far, by stream
        self.published = {s: 0 for s in self.pubs}
        create_subscription(self, itf.VOLTAGE_CMD, self._on_command)
        # machine time 0 is now, on both clocks: the stamps are the system clock's present
        self._wall0 = time.monotonic()
        #: ns added to machine time in the stamps (the system clock at start; 0 with /clock)
        self.origin_ns = 0 if self.publish_clock else time.time_ns()
        self._stopped = False
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(STEP_PERIOD, self._step, clock=steady)
        self.create_timer(0.5, self.throttle.tick, clock=steady)
        self.get_logger().info(
            f"scenario {self.scenario.name}: a free-running machine at real-time factor {self.rtf:g}; sensors "
            f"{sensors.describe()}; command watchdog {self.machine.command_timeout:g} s -> "
            f"{self.machine.safe_command:g}; stamps {'machine time on /clock' if self.publish_clock else 'system clock'}")

    @property
    def machine_time(self) -> float:
        """s of machine time now (the wall clock times the real-time factor)."""
        return min(self.rtf * (time.monotonic() - self._wall0), self.stop_time)

    def _on_command(self, msg) -> None:
        self.machine.command(msg.data, itf.VOLTAGE_CMD.name)
        self._flush()

    def _step(self) -> None:
        if self._stopped:
            return
        for smp in self.machine.advance_to(self.machine_time):
            enc = self._encoders.get(smp.stream)
            if enc is None:
                enc = self._encoders[smp.stream] = JointStateEncoder(
                    smp.names, len(smp.position), len(smp.velocity), len(smp.effort))
            self._send(self.pubs[smp.stream], enc.encode(self.origin_ns + int(round(smp.time * 1e9)),
                                                         smp.position, smp.velocity, smp.effort))
            self.published[smp.stream] += 1
        if self.clock_pub is not None:
            self._send(self.clock_pub, encode_clock(self.origin_ns + int(round(self.machine.time * 1e9))))
        self._flush()
        if self.machine.plant.diverged:
            self._stopped = True
            self._error(f"simulation stopped at t = {self.machine.time:.3f} s: the plant's state became "
                        "non-finite or its whirl exceeded simulation.whirl_limit")
            self.exit_code = 1
        elif self.machine.time >= self.stop_time - 0.5 * self.machine.plant.clock.step:
            self._stopped = True
            self.get_logger().info(f"stop_time {self.stop_time:g} s reached: the machine stops")
            if self.on_exit_request is not None:
                self.on_exit_request("stop_time reached")

    def _flush(self) -> None:
        for level, text in self.machine.events:
            if level == "error":
                self._error(text)
            else:
                self.get_logger().info(text)
        self.machine.events.clear()
        warnings = self.machine.plant.supply.warnings
        for line in warnings:
            self.throttle.log("supply warnings", "warning", line)
        warnings.clear()

    def _error(self, text: str) -> None:
        self.get_logger().error(text)
        stamp = self.origin_ns + int(round(self.machine.time * 1e9))
        self._send(self.diag_pub, diagnostic(self.get_name(), ERROR, text, {"scenario": self.scenario.name},
                                             stamp_ns=stamp))

    def _send(self, pub, message) -> None:
        try:
            pub.publish(message)
        except RCLError as exc:  # a last publish may race the context at shutdown
            if self.context.ok() and "context is invalid" not in str(exc):
                raise


def main(args=None):
    sys.exit(node_main(MachineNode, args))


if __name__ == "__main__":
    main()
