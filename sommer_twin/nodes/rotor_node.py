"""``rotor_node``: the rotor structure of the twin (one of the chapter's models).

Takes the drive torque from ``motor/state``; publishes ``rotor/state`` (spin joints)
and ``rotor/whirl`` (generalised whirl coordinates) every exchange, in lockstep.

Parameters (besides the scenario's): ``model`` (``lateral_rotor`` |
``cardan_driveline`` | ``jeffcott_shaft``; default the scenario's ``structure.model``;
the Jeffcott shaft covers both the second kind and, with
``structure.material_damping`` > 0, the third kind), ``exchange_rate_hz`` (1000),
``real_time_factor`` (0), ``extrapolation_order`` (2), ``stop_time`` (s, 0 = forever),
``peer_timeout`` (s).  A diverging state (non-finite, or whirl beyond
``simulation.whirl_limit``) stops the simulation with an ERROR on ``diagnostics``.
"""
from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy._rclpy_pybind11 import RCLError
from sensor_msgs.msg import JointState

from ..cosim.lockstep import Lockstep
from ..cosim.steppers import ExchangeClock, SimulationDiverged, StructureStepper
from ..ros import interface as itf
from ..ros.cdr import JointStateEncoder
from ..ros.codec import decode_motor_state
from .common import declare, diagnostic, node_main, scenario_from_parameters

__all__ = ["RotorNode", "main"]


class RotorNode(Node):
    def __init__(self, name: str = "rotor_node", **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        scenario = scenario_from_parameters(self)
        model = declare(self, "model", scenario.model.name)
        if model != scenario.model.name:
            scenario = scenario.replace({"structure.model": model})
        self.scenario = scenario
        self.clock_grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz", 1000.0)))
        order = int(declare(self, "extrapolation_order", 2))
        stop = float(declare(self, "stop_time", 0.0))
        self.lockstep = Lockstep(self.clock_grid.step, float(declare(self, "real_time_factor", 0.0)),
                                 stop if stop > 0 else math.inf)
        self.peer_timeout = float(declare(self, "peer_timeout", 2.0))
        self.rotor = StructureStepper(self.scenario, self.clock_grid, order)
        self.spin_names = self.scenario.model.spin_joints
        self.whirl_names = self.scenario.model.whirl_names
        #: optional hook called with each new RotorSample (in-process runners use it)
        self.on_step = None

        self.state_pub = self.create_publisher(JointState, itf.ROTOR_STATE, itf.STATE_QOS)
        self.whirl_pub = self.create_publisher(JointState, itf.ROTOR_WHIRL, itf.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS, 10)
        n_spin, n_whirl = len(self.spin_names), len(self.whirl_names)
        self._state_encoder = JointStateEncoder(self.spin_names, n_spin, n_spin, n_spin)
        self._whirl_encoder = JointStateEncoder(self.whirl_names, n_whirl, n_whirl, 0)
        self.create_subscription(JointState, itf.MOTOR_STATE, self._on_motor, itf.STATE_QOS, raw=True)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._warn_timer = self.create_timer(max(0.1, self.peer_timeout), self._check_peer, clock=steady)
        self._pace_timer = None
        if self.lockstep.rtf > 0:
            self._pace_timer = self.create_timer(min(0.001, self.clock_grid.step), self._advance, clock=steady)
        self.rotor.start()
        self._publish()
        self.get_logger().info(f"scenario {self.scenario.name}: model {self.scenario.model.name}")

    def _on_motor(self, raw: bytes):
        got = decode_motor_state(raw, self.clock_grid.period_ns)
        if got is None:
            self.get_logger().warning(f"ignoring a malformed or off-grid {itf.MOTOR_STATE} message")
            return
        self.lockstep.receive(*got)
        self._advance()

    def _advance(self):
        try:
            self._advance_ready()
        except RCLError as exc:
            if self.context.ok() and "context is invalid" not in str(exc):
                raise  # a real failure; at shutdown a last publish may race the context

    def _advance_ready(self):
        while self.context.ok():
            sample = self.lockstep.next_step()
            if sample is None:
                return
            try:
                self.rotor.step(sample)
            except SimulationDiverged as exc:
                self._fail(str(exc))
                return
            self.lockstep.advanced()
            self._publish()

    def _publish(self):
        k = self.rotor.k
        stamp = self.clock_grid.ns(k)
        pos, vel, eff = self.rotor.spin_joints()
        self.state_pub.publish(self._state_encoder.encode(stamp, pos, vel, eff))
        wpos, wvel = self.rotor.whirl()
        self.whirl_pub.publish(self._whirl_encoder.encode(stamp, wpos, wvel))
        if self.on_step is not None:
            self.on_step(k, self.clock_grid.time(k))

    def _fail(self, text: str):
        self.get_logger().error(f"simulation stopped: {text}")
        self.diag_pub.publish(diagnostic(self.get_name(), 2, f"simulation stopped: {text}",
                                         {"scenario": self.scenario.name}))
        self.lockstep.stop_time = self.rotor.clock.time(self.rotor.k) - self.clock_grid.step
        self.exit_code = 1
        if self.on_step is not None:
            self.on_step(self.rotor.k, None)

    def _check_peer(self):
        if self.lockstep.waiting_for_peer() and self.lockstep.seconds_since_peer() >= self.peer_timeout:
            t = self.rotor.clock.time(self.lockstep.k)
            self.get_logger().warning(
                f"waiting for {itf.MOTOR_STATE} at t = {t:.3f} s: no message for "
                f"{self.lockstep.seconds_since_peer():.1f} s (is motor_node running?)"
            )


def main(args=None):
    sys.exit(node_main(RotorNode, args))


if __name__ == "__main__":
    main()
