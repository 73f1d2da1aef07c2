"""``rotor_node``: the rotor structure of the twin (one of the chapter's models).

Takes the terminal voltage (armature coupling, the default: it integrates the armature
circuit beside the structure) or the drive torque (``coupling: extrapolated``) from
``motor/state``; publishes ``rotor/state`` (spin joints; in the armature coupling then
the ``armature`` joint, velocity = its armature current i_a in A) and ``rotor/whirl``
(generalised whirl coordinates) every exchange, in lockstep -- and at the record instants
between exchanges too when ``state_rate_hz`` asks for more (the RK4 sub-step states
there, :mod:`sommer_twin.cosim.steppers`) -- and once per control period
``rotor/samples``: the period's terminal voltage (the motor's), armature current (its
own in the armature coupling; the motor's samples' in the extrapolated one), spin speeds
and whirl coordinates at the exchange instants, which is all the capture detector
measures -- so nothing outside motor and rotor reads the state topics' stream.

Parameters (besides the scenario's): ``model`` (``lateral_rotor`` |
``cardan_driveline`` | ``jeffcott_shaft``; default the scenario's ``structure.model``;
the Jeffcott shaft covers both the second kind and, with
``structure.material_damping`` > 0, the third kind), ``exchange_rate_hz`` (250),
``state_rate_hz`` (Hz, 0 = every exchange), ``coupling`` (armature),
``real_time_factor`` (0), ``extrapolation_order`` (2), ``stop_time`` (s, 0 = forever),
``peer_timeout`` (s), ``shutdown_ack_timeout`` (s), ``control_period`` (s, 0.02: the
blocks of ``rotor/samples``).  A diverging state (non-finite, or whirl beyond
``simulation.whirl_limit``) stops the simulation with an ERROR on ``diagnostics``.
"""
from __future__ import annotations

import sys


from ..cosim.steppers import StructureStepper
from ..interface import topics as itf
from ..interface.cdr import encode_float64_array
from ..interface.samples import (RECORD_ONLY, PeriodRows, RecentMessages, RotorStateCodec, SamplesCodec,
                                 decode_motor_state, decode_rotor_mirror, rotor_joints)
from ..ros.params import declare
from ..ros.session import node_main
from ..ros.topics import create_publisher, create_subscription
from .lockstep_node import LockstepNode

__all__ = ["RotorNode", "main"]

class RotorNode(LockstepNode):
    EXECUTABLE = "rotor_node"

    def __init__(self, name: str = "rotor_node", **kwargs):
        super().__init__(name, itf.MOTOR_STATE, itf.ROTOR_LAST, **kwargs)
        model = declare(self, "model", self.scenario.model.name)
        if model != self.scenario.model.name:
            self.scenario = self.scenario.replace({"structure.model": model})
        self.rotor = StructureStepper(self.scenario, self.clock_grid, self.extrapolation_order,
                                      str(declare(self, "coupling")), self.records)
        self._armature = self.rotor.coupling == "armature"
        self._codec = RotorStateCodec(self.scenario.model, frame_id=self.identity, armature=self._armature)
        self._n_joints = len(rotor_joints(self.scenario.model, self._armature))
        self.state_pub = create_publisher(self, itf.ROTOR_STATE)
        self.whirl_pub = create_publisher(self, itf.ROTOR_WHIRL)
        self.mirror_pub = create_publisher(self, itf.MOTOR_LAST)
        self.samples_pub = create_publisher(self, itf.ROTOR_SAMPLES)
        model = self.scenario.model
        self._rows = PeriodRows(self.clock_grid.exchanges(float(declare(self, "control_period"))),
                                own_current=self._armature)
        self._samples = SamplesCodec(len(model.spin_joints), len(model.whirl_names), model.spin_joints,
                                     model.whirl_names)
        self._motor_raw = RecentMessages()  # for the motor's mirror
        create_subscription(self, itf.MOTOR_STATE, self._on_motor, raw=True)
        create_subscription(self, itf.ROTOR_LAST, self._on_mirror, raw=True)
        self._begin(self.rotor)
        self.get_logger().info(f"scenario {self.scenario.name}: model {self.scenario.model.name}, "
                               f"{self.rotor.coupling} coupling")

    def _on_motor(self, raw):
        got = decode_motor_state(raw, self.clock_grid.period_ns, self.record_ns)
        if got is None:
            self.get_logger().warning(f"ignoring a malformed or off-grid {itf.MOTOR_STATE.name} message")
            return
        if got is RECORD_ONLY:  # a record instant between two exchanges: not stepped on
            return
        self._motor_raw.add(raw)
        k, motor, identity = got
        if identity == self.participant.peer_identity or self.participant.peer_identity is None:
            self._send_block(self._rows.motor(k, motor.voltage, motor.current))
        self.participant.peer_sample(*got)

    def _on_mirror(self, raw):
        if self.announced(raw):
            return
        model = self.scenario.model
        got = decode_rotor_mirror(raw, self.clock_grid.period_ns, self._n_joints)
        if got is not None:
            k, jp, jv, wp, wv = got
            n = len(model.spin_joints)
            own = model.state_from_topics(jp[:n], jv[:n], wp, wv)
            if self._armature:  # the monolithic layout the armature coupling resumes from: states, then i_a
                own = list(own) + [jv[n]]
            self.participant.own_mirror(k, own)

    def _send_sample(self, sample) -> None:
        codec, ns = self._codec, self.clock_grid.ns(sample.k)
        if self.rotor.between:  # the record instants inside the interval just stepped, oldest first
            start, step = ns - self.clock_grid.period_ns, self.record_ns
            for j, between in enumerate(self.rotor.between, 1):
                pos, vel, eff = between.joint_state()
                wpos, wvel = between.whirl_state()
                state, whirl = codec.encode_arrays(start + j * step, pos, vel, eff, wpos, wvel,
                                                   between.armature_current)
                self._send(self.whirl_pub, whirl)
                self._send(self.state_pub, state)
        pos, vel, eff = sample.joint_state()
        wpos, wvel = sample.whirl_state()
        state, whirl = codec.encode_arrays(ns, pos, vel, eff, wpos, wvel, sample.armature_current)
        # whirl first: whoever holds an instant's rotor/state (the motor steps on it) has
        # been sent its whirl too, so the motor can always mirror the full state
        self._send(self.whirl_pub, whirl)
        self._send(self.state_pub, state)
        self._send_block(self._rows.own(sample.k, vel, wpos, sample.armature_current))

    def _send_block(self, block) -> None:
        """``rotor/samples`` of a control period complete: what the detector measures of it."""
        if block is not None:
            self._send(self.samples_pub, encode_float64_array(block, self._samples.dims(len(block) // self._samples.width)))

    def publish_mirror(self, k: int) -> bool:
        """The motor's sample of exchange ``k`` on ``motor/last_state`` (its raw message)."""
        raw = self._motor_raw.find(self.clock_grid.ns(k), self.participant.peer_identity)
        if raw is None:
            return False
        self._send(self.mirror_pub, raw)
        return True


def main(args=None):
    sys.exit(node_main(RotorNode, args))


if __name__ == "__main__":
    main()
