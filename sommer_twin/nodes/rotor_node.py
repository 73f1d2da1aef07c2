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

from ..cosim.steppers import StructureStepper
from ..interface import topics as itf
from ..interface.samples import RotorStateCodec, decode_motor_state, decode_rotor_mirror
from ..ros.params import declare
from ..ros.session import node_main
from ..ros.topics import create_publisher, create_subscription
from .lockstep_node import LockstepNode

__all__ = ["RotorNode", "main"]


class RotorNode(LockstepNode):
    EXECUTABLE = "rotor_node"

    def __init__(self, name: str = "rotor_node", **kwargs):
        super().__init__(name, itf.MOTOR_STATE, **kwargs)
        model = declare(self, "model", self.scenario.model.name)
        if model != self.scenario.model.name:
            self.scenario = self.scenario.replace({"structure.model": model})
        self.rotor = self.stepper = StructureStepper(self.scenario, self.clock_grid, self.extrapolation_order)
        self._codec = RotorStateCodec(self.scenario.model, frame_id=self.identity)
        self.state_pub = create_publisher(self, itf.ROTOR_STATE)
        self.whirl_pub = create_publisher(self, itf.ROTOR_WHIRL)
        self.mirror_pub = create_publisher(self, itf.MOTOR_LAST)
        self.own_mirror = itf.ROTOR_LAST
        self._motor_raw: dict = {}  # recent raw motor/state, for the motor's mirror
        create_subscription(self, itf.MOTOR_STATE, self._on_motor, raw=True)
        create_subscription(self, itf.ROTOR_LAST, self._on_mirror, raw=True)
        self._begin()
        self.get_logger().info(f"scenario {self.scenario.name}: model {self.scenario.model.name}")

    def _on_motor(self, raw):
        got = decode_motor_state(raw, self.clock_grid.period_ns)
        if got is not None:
            self._motor_raw[got[0]] = bytes(raw)
            if len(self._motor_raw) > 8:
                del self._motor_raw[min(self._motor_raw)]
        self._receive(got)

    def _publish_mirror(self) -> bool:
        k = self.lockstep.k - 1
        if k not in self._motor_raw:
            return False
        self.mirror_pub.publish(self._motor_raw[k])
        return True

    def _on_mirror(self, raw):
        model = self.scenario.model
        got = decode_rotor_mirror(raw, self.clock_grid.period_ns, len(model.spin_joints))
        if got is not None:
            k, jp, jv, wp, wv = got
            self._on_own_mirror(k, model.state_from_topics(jp, jv, wp, wv))

    def _resume_from(self, k, own, earlier):
        self.rotor.resume(k, own, earlier)

    def _publish(self, sample):
        state, whirl = self._codec.encode(sample, self.clock_grid.ns(sample.k))
        # whirl first: whoever holds an instant's rotor/state (the motor steps on it) has
        # been sent its whirl too, so the motor can always mirror the full state
        self.whirl_pub.publish(whirl)
        self.state_pub.publish(state)
        self._count(self.whirl_pub)
        self._count(self.state_pub)


def main(args=None):
    sys.exit(node_main(RotorNode, args))


if __name__ == "__main__":
    main()
