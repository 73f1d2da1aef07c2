"""``motor_node``: the PMDC motor (or ideal torque source) of the twin.

Subscribes ``motor/voltage_cmd`` (std_msgs/Float64, V), ``motor/voltage_profile``
(std_msgs/Float64MultiArray ``[t0, v0, t1, v1, ...]``, s relative to the next exchange)
and the peer's ``rotor/state``; publishes ``motor/state`` every exchange, in lockstep (and
at the record instants between exchanges when ``state_rate_hz`` asks for more; the
rotor's between instants it skips).  In the armature coupling (the rotor's ``coupling``)
its current and torque are its prediction from the extrapolated shaft speed; the twin's
current is the rotor's (``rotor/state``'s ``armature`` joint).

Parameters (besides the scenario's, e.g. ``--params-file config/second_kind.yaml``):
``exchange_rate_hz`` (250), ``state_rate_hz`` (0 = every exchange),
``real_time_factor`` (0 = as fast as the graph allows),
``extrapolation_order`` (2), ``max_voltage`` (V, the machine's supply limit), ``max_slew_v_per_s`` (V/s, 1e5),
``voltage_profile`` ([t0, v0, ...] absolute s; default: 0 V), ``stop_time`` (s, 0 = run
forever), ``peer_timeout`` (s between warnings while waiting for ``rotor/state``),
``shutdown_ack_timeout`` (s, 2: at shutdown, wait this long for reliable subscribers
such as a recorder to acknowledge every message), ``supervised`` (false) and
``control_period`` (s, 0.02), ``supervisor_wait`` (s, 5), ``supervisor_join_wait`` (s, 120).

Supervised lockstep (``supervised: true``): the motor steps past a control instant
t_k = t_c + control_period only once it holds the supervisor's ``supervisor/status``
stamped t_c (or later) and has received every voltage command that status counts
(``commands_sent``); voltage commands received meanwhile, from the supervisor or any
tool, take effect at the next control instant (profile times relative to it).  The
supervisor's decisions therefore land at the same simulated instant in every run
(:class:`~sommer_twin.cosim.participant.CommandGate`).  Before its first control
instant it waits for the supervisor to join (its first status) at most
``supervisor_join_wait`` s of wall time, and exits with status 1 and an ERROR if none
does.  From then on it waits for the supervisor at most ``supervisor_wait`` s of wall
time at a control instant (the lease): then it steps on without it
(ERROR on ``/diagnostics`` naming it) under the ``safe_command`` the supervisor's last
status declared, and waits for it again once its statuses catch up.  It follows one
supervisor (the ``identity`` on its statuses); another's statuses are ignored with an
ERROR.

The node keeps the rotor's last raw ``rotor/state`` and ``rotor/whirl`` messages, from
which it offers a restarted rotor its last state on ``rotor/last_state`` (every joint
``rotor/state`` carried: the armature current too), and the
supervisor's newest status, which it offers on ``supervisor/last_status`` while it waits
for the supervisor (a restarted supervisor resumes from it).
"""
from __future__ import annotations

import sys

from ..cosim.participant import CommandGate
from ..cosim.steppers import MotorStepper
from ..cosim.voltage import OverspeedTrip, SupplyLimits
from ..interface import topics as itf
from ..interface.cdr import DiagnosticDecoder, decode_joint_state
from ..interface.status import SUPERVISOR_KEYS, SupervisorKey
from ..interface.samples import (RECORD_ONLY, MotorStateCodec, RecentMessages, RotorMirror, decode_motor_state,
                                 decode_shaft_speed)
from ..physics.parameter_set import ParameterError
from ..ros.params import declare
from ..ros.session import node_main
from ..ros.throttle import ThrottledLog
from ..ros.topics import StandbyReader, create_publisher, create_subscription
from .lockstep_node import LockstepNode

__all__ = ["MotorNode", "main"]

#: where the supervised gate's three keys are among a supervisor/status's values
_GATE_KEYS = tuple(list(SUPERVISOR_KEYS.values()).index(key) for key in
                   (SupervisorKey.COMMANDS_SENT, SupervisorKey.IDENTITY, SupervisorKey.SAFE_COMMAND))
#: rotor/whirl exchange instants the middleware keeps for the rotor's mirror (taken only to mirror;
#: times the record instants per exchange: the whirl of every record instant comes too)
WHIRL_KEPT = 16


class MotorNode(LockstepNode):
    EXECUTABLE = "motor_node"

    def __init__(self, name: str = "motor_node", **kwargs):
        super().__init__(name, itf.ROTOR_STATE, itf.MOTOR_LAST, **kwargs)
        limits = SupplyLimits.for_machine(self.scenario, float(declare(self, "max_voltage", self.scenario.supply_limit)),
                                          float(declare(self, "max_slew_v_per_s")))
        self.motor = MotorStepper(self.scenario, self.clock_grid, limits, self.extrapolation_order, self.records)
        safe = float(declare(self, "safe_voltage"))
        if abs(safe) > limits.max_voltage:
            raise ParameterError(f"safe_voltage {safe:g} is beyond max_voltage {limits.max_voltage:g}")
        self.motor.trip = OverspeedTrip.for_machine(self.scenario, safe)
        # the scenario's input.command is the start-up command unless a profile is given
        profile = list(declare(self, "voltage_profile", [0.0, float(self.scenario.command)]))
        if len(profile) % 2 or not profile:
            raise ParameterError("voltage_profile must be [t0, v0, t1, v1, ...]")
        self.motor.supply.schedule(profile[0::2], profile[1::2])
        self.runtime_parameters.update(max_voltage=self._set_max_voltage, max_slew_v_per_s=self._set_max_slew)
        self.throttle = ThrottledLog(self.get_logger())  # a flood of bad commands: a few lines a second and a count
        self.create_timer(0.5, self.throttle.tick, clock=self._steady)
        self._codec = MotorStateCodec(frame_id=self.identity)
        #: the rotor's mirror encoders, without and with the armature joint (as rotor/state has it)
        self._mirrors = {armature: RotorMirror(self.scenario.model, armature=armature) for armature in (False, True)}
        self.state_pub = create_publisher(self, itf.MOTOR_STATE)
        self.mirror_pub = create_publisher(self, itf.ROTOR_LAST)
        self._rotor_raw, self._whirl_raw = RecentMessages(), RecentMessages(8 * self.records)  # for the rotor's mirror
        create_subscription(self, itf.ROTOR_STATE, self._on_rotor, raw=True)
        self._whirl_reader = StandbyReader(self, itf.ROTOR_WHIRL, WHIRL_KEPT * self.records)
        create_subscription(self, itf.MOTOR_LAST, self._on_mirror, raw=True)
        create_subscription(self, itf.VOLTAGE_CMD, self._on_voltage)
        create_subscription(self, itf.VOLTAGE_PROFILE, self._on_profile)
        gate = None
        self._supervisor_raw: dict = {}  # supervisor identity -> (k, raw) of its newest status
        if declare(self, "supervised"):
            gate = CommandGate(self.clock_grid.exchanges(float(declare(self, "control_period"))))
            self._statuses = DiagnosticDecoder(SUPERVISOR_KEYS.values())
            create_subscription(self, itf.SUPERVISOR_STATUS, self._on_supervisor, raw=True)
            self.supervisor_mirror_pub = create_publisher(self, itf.SUPERVISOR_LAST)
        self._timing["gate_wait"] = float(declare(self, "supervisor_wait"))
        self._timing["gate_join_wait"] = float(declare(self, "supervisor_join_wait"))
        self.runtime_parameters["supervisor_wait"] = lambda v: setattr(self.participant, "gate_wait", float(v))
        self.runtime_parameters["supervisor_join_wait"] = lambda v: setattr(self.participant, "gate_join_wait",
                                                                            float(v))
        self._begin(self.motor, gate)
        self._flush_warnings()
        self.get_logger().info(
            f"scenario {self.scenario.name}: {self.scenario.command_kind} drive, exchange "
            f"{self.clock_grid.rate_hz:g} Hz, real-time factor {self.lockstep.rtf:g}"
        )

    # -- messages in -------------------------------------------------------------------------------
    def _on_rotor(self, raw):
        got = decode_shaft_speed(raw, self.clock_grid.period_ns, self.record_ns)
        if got is None:
            self.get_logger().warning(f"ignoring a malformed or off-grid {itf.ROTOR_STATE.name} message")
            return
        if got is RECORD_ONLY:  # a record instant between two exchanges: not stepped on
            return
        self._rotor_raw.add(raw)
        self.participant.peer_sample(*got)

    def _on_mirror(self, raw):
        if self.announced(raw):
            return
        got = decode_motor_state(raw, self.clock_grid.period_ns)
        if got is not None:
            self.participant.own_mirror(got[0], got[1])

    def _on_voltage(self, msg):
        supply, data = self.motor.supply, msg.data
        self.participant.command_arrived(lambda t: supply.command(data, itf.VOLTAGE_CMD.name, t))
        self._flush_warnings()

    def _on_profile(self, msg):
        supply, data = self.motor.supply, msg.data
        self.participant.command_arrived(lambda t: supply.profile(data, itf.VOLTAGE_PROFILE.name, t))
        self._flush_warnings()

    def _on_supervisor(self, raw):
        try:  # the gate needs the instant and three keys (a status repeats them: read once)
            stamp, _, _, _, values = self._statuses.decode(raw)
            sent, identity, safe = (values[i] for i in _GATE_KEYS)
            sent, identity, safe = int(sent or "0"), identity or "", float(safe or "nan")
        except ValueError:
            self.get_logger().warning(f"ignoring a malformed {itf.SUPERVISOR_STATUS.name} message")
            return
        k, rem = divmod(stamp, self.clock_grid.period_ns)
        if rem:
            return
        if k > self._supervisor_raw.get(identity, (-1,))[0]:
            self._supervisor_raw[identity] = (k, bytes(raw))
        self.participant.status_arrived(k, sent, identity, safe)
        self._flush_warnings()

    def publish_gate_mirror(self) -> bool:
        """The followed supervisor's newest status on ``supervisor/last_status``."""
        got = self._supervisor_raw.get(self.participant.gate.identity)
        if got is None:
            return False
        self._send(self.supervisor_mirror_pub, got[1])
        return True

    def fallback(self, command: float, at: float) -> None:
        """The supervisor is gone: its declared safe command, from ``at`` (s)."""
        self.motor.supply.command(command, "the supervisor's safe command", at)
        self._flush_warnings()

    def _set_max_voltage(self, value) -> None:
        supply = self.motor.supply
        supply.set_limits(SupplyLimits.for_machine(self.scenario, float(value), supply.limits.max_slew_v_per_s))
        self._flush_warnings()

    def _set_max_slew(self, value) -> None:
        supply = self.motor.supply
        supply.set_limits(SupplyLimits(supply.limits.max_voltage, float(value)))

    # -- what the participant asks for -------------------------------------------------------------
    def _send_sample(self, sample) -> None:
        codec, ns = self._codec, self.clock_grid.ns(sample.k)
        if self.motor.between:  # the record instants inside the interval just stepped, oldest first
            start, step = ns - self.clock_grid.period_ns, self.record_ns
            for j, between in enumerate(self.motor.between, 1):
                self._send(self.state_pub, codec.encode(between, start + j * step))
        self._send(self.state_pub, codec.encode(sample, ns))
        if self.motor.supply.warnings or self.motor.events:
            self._flush_warnings()

    def publish_mirror(self, k: int) -> bool:
        """The rotor's state of exchange ``k`` on ``rotor/last_state``, from its raw messages."""
        stamp, rotor = self.clock_grid.ns(k), self.participant.peer_identity
        for raw in self._whirl_reader.take():
            self._whirl_raw.add(raw)
        state, whirl = self._rotor_raw.find(stamp, rotor), self._whirl_raw.find(stamp, rotor)
        if state is None or whirl is None:
            return False  # the whirl may still be on its way: tried again at the next tick
        _, _, jp, jv, je = decode_joint_state(state)
        _, _, wp, wv, _ = decode_joint_state(whirl)
        mirror = self._mirrors[len(jp) > len(self.scenario.model.spin_joints)]  # the armature joint: i_a too
        self._send(self.mirror_pub, mirror.encode(self.clock_grid.ns(k), jp, jv, je, wp, wv))
        return True

    def destroy_node(self):
        self._whirl_reader.destroy()
        return super().destroy_node()

    def _flush_warnings(self) -> None:
        events, self.motor.events = self.motor.events, []
        for level, text in events:  # the overspeed trip: an ERROR on /diagnostics, its reset a line
            if level == "error":
                self.error(text, self.clock_grid.ns(self.motor.k))
            else:
                self.get_logger().info(text)
        warnings = self.motor.supply.warnings
        for line in warnings:
            self.throttle.log("supply warnings", "warning", line)
        warnings.clear()


def main(args=None):
    sys.exit(node_main(MotorNode, args))


if __name__ == "__main__":
    main()
