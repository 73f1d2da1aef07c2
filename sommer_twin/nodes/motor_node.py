"""``motor_node``: the PMDC motor (or ideal torque source) of the twin.

Subscribes ``motor/voltage_cmd`` (std_msgs/Float64, V), ``motor/voltage_profile``
(std_msgs/Float64MultiArray ``[t0, v0, t1, v1, ...]``, s relative to the next exchange)
and the peer's ``rotor/state``; publishes ``motor/state`` every exchange, in lockstep.

Parameters (besides the scenario's, e.g. ``--params-file config/second_kind.yaml``):
``exchange_rate_hz`` (1000), ``real_time_factor`` (0 = as fast as the graph allows),
``extrapolation_order`` (2), ``max_voltage`` (V, 5000), ``max_slew_v_per_s`` (V/s, 1e5),
``voltage_profile`` ([t0, v0, ...] absolute s; default: 0 V), ``stop_time`` (s, 0 = run
forever), ``peer_timeout`` (s between warnings while waiting for ``rotor/state``),
``shutdown_ack_timeout`` (s, 2: at shutdown, wait this long for reliable subscribers
such as a recorder to acknowledge every message).
"""
from __future__ import annotations

import sys

from ..cosim.steppers import MotorStepper
from ..cosim.voltage import SupplyLimits
from ..interface import topics as itf
from ..interface.samples import MotorStateCodec, decode_shaft_speed
from ..physics.parameter_set import ParameterError
from ..ros.params import declare
from ..ros.session import node_main
from ..ros.topics import create_publisher, create_subscription
from .lockstep_node import LockstepNode

__all__ = ["MotorNode", "main"]


class MotorNode(LockstepNode):
    def __init__(self, name: str = "motor_node", **kwargs):
        super().__init__(name, itf.ROTOR_STATE, **kwargs)
        limits = SupplyLimits(float(declare(self, "max_voltage", 5000.0)),
                              float(declare(self, "max_slew_v_per_s", 1.0e5)))
        self.motor = self.stepper = MotorStepper(self.scenario, self.clock_grid, limits, self.extrapolation_order)
        profile = list(declare(self, "voltage_profile", [0.0, 0.0]))
        if len(profile) % 2 or not profile:
            raise ParameterError("voltage_profile must be [t0, v0, t1, v1, ...]")
        self.motor.supply.schedule(profile[0::2], profile[1::2])
        self._codec = MotorStateCodec()
        self.state_pub = create_publisher(self, itf.MOTOR_STATE)
        period = self.clock_grid.period_ns
        create_subscription(self, itf.ROTOR_STATE, lambda raw: self._receive(decode_shaft_speed(raw, period)),
                            raw=True)
        create_subscription(self, itf.VOLTAGE_CMD, self._on_voltage)
        create_subscription(self, itf.VOLTAGE_PROFILE, self._on_profile)
        self._publish(self.motor.start())
        self._flush_warnings()
        self.get_logger().info(
            f"scenario {self.scenario.name}: {self.scenario.command_kind} drive, exchange "
            f"{self.clock_grid.rate_hz:g} Hz, real-time factor {self.lockstep.rtf:g}"
        )

    def _on_voltage(self, msg):
        self.motor.supply.command(msg.data, itf.VOLTAGE_CMD.name, self.motor.clock.time(self.motor.k))
        self._flush_warnings()

    def _on_profile(self, msg):
        self.motor.supply.profile(msg.data, itf.VOLTAGE_PROFILE.name, self.motor.clock.time(self.motor.k))
        self._flush_warnings()

    def _publish(self, sample):
        self.state_pub.publish(self._codec.encode(sample, self.clock_grid.ns(sample.k)))
        self._count(self.state_pub)
        if self.motor.supply.warnings:
            self._flush_warnings()

    def _flush_warnings(self):
        for text in self.motor.supply.warnings:
            self.get_logger().warning(text)
        self.motor.supply.warnings.clear()


def main(args=None):
    sys.exit(node_main(MotorNode, args))


if __name__ == "__main__":
    main()
