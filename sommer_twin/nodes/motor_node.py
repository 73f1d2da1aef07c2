"""``motor_node``: the PMDC motor (or ideal torque source) of the twin.

Subscribes ``motor/voltage_cmd`` (std_msgs/Float64, V), ``motor/voltage_profile``
(std_msgs/Float64MultiArray ``[t0, v0, t1, v1, ...]``, s relative to the next exchange)
and the peer's ``rotor/state``; publishes ``motor/state`` every exchange, in lockstep.

Parameters (besides the scenario's, e.g. ``--params-file config/second_kind.yaml``):
``exchange_rate_hz`` (1000), ``real_time_factor`` (0 = as fast as the graph allows),
``extrapolation_order`` (2), ``max_voltage`` (V, 5000), ``max_slew_v_per_s`` (V/s, 1e5),
``voltage_profile`` ([t0, v0, ...] absolute s; default: 0 V), ``stop_time`` (s, 0 = run
forever), ``peer_timeout`` (s between warnings while waiting for ``rotor/state``).
"""
from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy._rclpy_pybind11 import RCLError
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from ..cosim.lockstep import Lockstep
from ..cosim.steppers import ExchangeClock, MotorStepper
from ..cosim.voltage import SupplyLimits
from ..physics.parameter_set import ParameterError
from ..ros import interface as itf
from ..ros.codec import decode_shaft_speed, encode_motor_state, motor_state_encoder
from .common import declare, diagnostic, node_main, scenario_from_parameters

__all__ = ["MotorNode", "main"]


class MotorNode(Node):
    def __init__(self, name: str = "motor_node", **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        self.scenario = scenario_from_parameters(self)
        self.clock_grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz", 1000.0)))
        limits = SupplyLimits(float(declare(self, "max_voltage", 5000.0)),
                              float(declare(self, "max_slew_v_per_s", 1.0e5)))
        order = int(declare(self, "extrapolation_order", 2))
        stop = float(declare(self, "stop_time", 0.0))
        self.lockstep = Lockstep(self.clock_grid.step, float(declare(self, "real_time_factor", 0.0)),
                                 stop if stop > 0 else math.inf)
        self.peer_timeout = float(declare(self, "peer_timeout", 2.0))
        self.motor = MotorStepper(self.scenario, self.clock_grid, limits, order)
        profile = list(declare(self, "voltage_profile", [0.0, 0.0]))
        if len(profile) % 2 or not profile:
            raise ParameterError("voltage_profile must be [t0, v0, t1, v1, ...]")
        self.motor.supply.schedule(profile[0::2], profile[1::2])

        self.state_pub = self.create_publisher(JointState, itf.MOTOR_STATE, itf.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS, 10)
        self._encoder = motor_state_encoder()
        self.create_subscription(JointState, itf.ROTOR_STATE, self._on_rotor, itf.STATE_QOS, raw=True)
        self.create_subscription(Float64, itf.VOLTAGE_CMD, self._on_voltage, itf.COMMAND_QOS)
        self.create_subscription(Float64MultiArray, itf.VOLTAGE_PROFILE, self._on_profile, itf.COMMAND_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._warn_timer = self.create_timer(max(0.1, self.peer_timeout), self._check_peer, clock=steady)
        self._pace_timer = None
        if self.lockstep.rtf > 0:
            self._pace_timer = self.create_timer(min(0.001, self.clock_grid.step), self._advance, clock=steady)
        self._publish(self.motor.start())
        self._flush_warnings()
        self.get_logger().info(
            f"scenario {self.scenario.name}: {self.scenario.command_kind} drive, exchange "
            f"{self.clock_grid.rate_hz:g} Hz, real-time factor {self.lockstep.rtf:g}"
        )

    # -- callbacks --------------------------------------------------------------------
    def _on_rotor(self, raw: bytes):
        got = decode_shaft_speed(raw, self.clock_grid.period_ns)
        if got is None:
            self.get_logger().warning(f"ignoring a malformed or off-grid {itf.ROTOR_STATE} message")
            return
        self.lockstep.receive(*got)
        self._advance()

    def _on_voltage(self, msg: Float64):
        self.motor.supply.command(msg.data, itf.VOLTAGE_CMD, self.motor.clock.time(self.motor.k))
        self._flush_warnings()

    def _on_profile(self, msg: Float64MultiArray):
        self.motor.supply.profile(msg.data, itf.VOLTAGE_PROFILE, self.motor.clock.time(self.motor.k))
        self._flush_warnings()

    # -- stepping ---------------------------------------------------------------------
    def _advance(self):
        try:
            self._advance_ready()
        except RCLError as exc:
            if self.context.ok() and "context is invalid" not in str(exc):
                raise  # a real failure; at shutdown a last publish may race the context

    def _advance_ready(self):
        while self.context.ok():
            speed = self.lockstep.next_step()
            if speed is None:
                return
            sample = self.motor.step(self.lockstep.k, speed)
            self.lockstep.advanced()
            if not (math.isfinite(sample.current) and math.isfinite(sample.torque)):
                self._fail(f"armature state became non-finite at t = {sample.time:.6f} s")
                return
            self._publish(sample)
            if self.motor.supply.warnings:
                self._flush_warnings()

    def _publish(self, sample):
        self.state_pub.publish(encode_motor_state(self._encoder, sample, self.clock_grid.ns(sample.k)))

    def _fail(self, text: str):
        self.get_logger().error(f"simulation stopped: {text}")
        self.diag_pub.publish(diagnostic(self.get_name(), 2, f"simulation stopped: {text}"))
        self.lockstep.stop_time = self.motor.clock.time(self.motor.k) - self.clock_grid.step
        self.exit_code = 1

    def _flush_warnings(self):
        for text in self.motor.supply.warnings:
            self.get_logger().warning(text)
        self.motor.supply.warnings.clear()

    def _check_peer(self):
        if self.lockstep.waiting_for_peer() and self.lockstep.seconds_since_peer() >= self.peer_timeout:
            t = self.motor.clock.time(self.lockstep.k)
            self.get_logger().warning(
                f"waiting for {itf.ROTOR_STATE} at t = {t:.3f} s: no message for "
                f"{self.lockstep.seconds_since_peer():.1f} s (is rotor_node running?)"
            )


def main(args=None):
    sys.exit(node_main(MotorNode, args))


if __name__ == "__main__":
    main()
