"""``rotor_node``: the rotor structure of the twin (one of the chapter's models).

Takes the drive torque from ``motor/state``; publishes ``rotor/state`` (spin joints)
and ``rotor/whirl`` (generalised whirl coordinates) every exchange, in lockstep.

Parameters (besides the scenario's): ``model`` (``lateral_rotor`` |
``cardan_driveline`` | ``jeffcott_shaft``; default the scenario's ``structure.model``;
the Jeffcott shaft covers both the second kind and, with
``structure.material_damping`` > 0, the third kind), ``exchange_rate_hz`` (1000),
``real_time_factor`` (0), ``extrapolation_order`` (2), ``stop_time`` (s, 0 = forever),
``peer_timeout`` (s), ``shutdown_ack_timeout`` (s).  A diverging state (non-finite, or whirl beyond
``simulation.whirl_limit``) stops the simulation with an ERROR on ``diagnostics``.
"""
from __future__ import annotations

import sys

from sensor_msgs.msg import JointState

from ..cosim.steppers import SimulationDiverged, StructureStepper
from ..ros import interface as itf
from ..ros.cdr import JointStateEncoder
from ..ros.codec import decode_motor_state
from .common import declare, node_main
from .lockstep_node import LockstepNode

__all__ = ["RotorNode", "main"]


class RotorNode(LockstepNode):
    def __init__(self, name: str = "rotor_node", **kwargs):
        super().__init__(name, itf.MOTOR_STATE, "motor_node", **kwargs)
        model = declare(self, "model", self.scenario.model.name)
        if model != self.scenario.model.name:
            self.scenario = self.scenario.replace({"structure.model": model})
        self.rotor = StructureStepper(self.scenario, self.clock_grid, self.extrapolation_order)
        spin, whirl = self.scenario.model.spin_joints, self.scenario.model.whirl_names
        self._state_encoder = JointStateEncoder(spin, len(spin), len(spin), len(spin))
        self._whirl_encoder = JointStateEncoder(whirl, len(whirl), len(whirl), 0)
        #: optional hook called with (k, t) after each publish, t None on failure
        self.on_step = None
        self.state_pub = self.create_publisher(JointState, itf.ROTOR_STATE, itf.STATE_QOS)
        self.whirl_pub = self.create_publisher(JointState, itf.ROTOR_WHIRL, itf.STATE_QOS)
        self.create_subscription(JointState, itf.MOTOR_STATE,
                                 lambda raw: self._receive(decode_motor_state(raw, self.clock_grid.period_ns)),
                                 itf.STATE_QOS, raw=True)
        self.rotor.start()
        self._publish()
        self.get_logger().info(f"scenario {self.scenario.name}: model {self.scenario.model.name}")

    def _step(self, motor_sample) -> bool:
        try:
            self.rotor.step(motor_sample)
        except SimulationDiverged as exc:
            self._fail(str(exc))
            if self.on_step is not None:
                self.on_step(self.rotor.k, None)
            return False
        self.lockstep.advanced()
        self._publish()
        return True

    def _publish(self):
        k = self.rotor.k
        stamp = self.clock_grid.ns(k)
        pos, vel, eff = self.rotor.spin_joints()
        self.state_pub.publish(self._state_encoder.encode(stamp, pos, vel, eff))
        wpos, wvel = self.rotor.whirl()
        self.whirl_pub.publish(self._whirl_encoder.encode(stamp, wpos, wvel))
        self._count(self.state_pub)
        self._count(self.whirl_pub)
        if self.on_step is not None:
            self.on_step(k, self.clock_grid.time(k))


def main(args=None):
    sys.exit(node_main(RotorNode, args))


if __name__ == "__main__":
    main()
