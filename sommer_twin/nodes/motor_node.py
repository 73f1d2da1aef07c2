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
such as a recorder to acknowledge every message), ``supervised`` (false) and
``control_period`` (s, 0.02).

Supervised lockstep (``supervised: true``): the motor steps past a control instant
t_k = t_c + control_period only once it holds the supervisor's ``supervisor/status``
stamped t_c (or later) and has received every voltage command that status counts
(``commands_sent``); voltage commands received meanwhile, from the supervisor or any
tool, take effect at the next control instant (profile times relative to it).  The
supervisor's decisions therefore land at the same simulated instant in every run.
"""
from __future__ import annotations

import sys
import time

from ..cosim.steppers import MotorStepper
from ..cosim.voltage import SupplyLimits
from ..interface import topics as itf
from ..interface.cdr import decode_joint_state
from ..interface.samples import MotorStateCodec, RotorMirror, decode_motor_state, decode_shaft_speed
from ..physics.parameter_set import ParameterError
from ..ros.params import declare
from ..ros.session import node_main
from ..ros.topics import create_publisher, create_subscription
from .lockstep_node import LockstepNode

__all__ = ["MotorNode", "main"]


class MotorNode(LockstepNode):
    EXECUTABLE = "motor_node"

    def __init__(self, name: str = "motor_node", **kwargs):
        super().__init__(name, itf.ROTOR_STATE, **kwargs)
        limits = SupplyLimits(float(declare(self, "max_voltage")), float(declare(self, "max_slew_v_per_s")))
        self.motor = self.stepper = MotorStepper(self.scenario, self.clock_grid, limits, self.extrapolation_order)
        # the scenario's input.command is the start-up command unless a profile is given
        profile = list(declare(self, "voltage_profile", [0.0, float(self.scenario.command)]))
        if len(profile) % 2 or not profile:
            raise ParameterError("voltage_profile must be [t0, v0, t1, v1, ...]")
        self.motor.supply.schedule(profile[0::2], profile[1::2])
        self.runtime_parameters.update(max_voltage=self._set_max_voltage, max_slew_v_per_s=self._set_max_slew)
        self._codec = MotorStateCodec(frame_id=self.identity)
        self.state_pub = create_publisher(self, itf.MOTOR_STATE)
        self.mirror_pub = create_publisher(self, itf.ROTOR_LAST)
        self.own_mirror = itf.MOTOR_LAST
        self._mirror = RotorMirror(self.scenario.model)
        self._rotor_raw: dict = {}   # recent raw rotor/state and rotor/whirl, for the rotor's mirror
        self._whirl_raw: dict = {}
        create_subscription(self, itf.ROTOR_STATE, self._on_rotor, raw=True)
        create_subscription(self, itf.ROTOR_WHIRL, lambda raw: self._keep(self._whirl_raw, raw), raw=True)
        create_subscription(self, itf.MOTOR_LAST, self._on_mirror, raw=True)
        create_subscription(self, itf.VOLTAGE_CMD, self._on_voltage)
        create_subscription(self, itf.VOLTAGE_PROFILE, self._on_profile)
        self.supervised = bool(declare(self, "supervised"))
        self._resync_commands = False
        self._warn_window, self._warned, self._suppressed = time.monotonic(), 0, 0
        self._queued: list = []          # commands waiting for the next control instant
        self._commands_received = 0
        self._supervisor_k = -1          # exchange index of the latest supervisor status
        self._supervisor_sent = 0        # commands that status counts
        if self.supervised:
            from .capture_detector_node import control_exchanges

            self.control_n = control_exchanges(self.clock_grid, float(declare(self, "control_period")))
            create_subscription(self, itf.SUPERVISOR_STATUS, self._on_supervisor)
        self._begin()
        self._flush_warnings()
        self.get_logger().info(
            f"scenario {self.scenario.name}: {self.scenario.command_kind} drive, exchange "
            f"{self.clock_grid.rate_hz:g} Hz, real-time factor {self.lockstep.rtf:g}"
        )

    # -- the rotor's samples, and what a restarted rotor (or this node, restarted) needs ----------
    def _keep(self, store: dict, raw) -> int | None:
        from ..interface.cdr import decode_stamp_ns

        k, rem = divmod(decode_stamp_ns(raw), self.clock_grid.period_ns)
        if rem:
            return None
        store[k] = bytes(raw)
        if len(store) > 8:
            del store[min(store)]
        return k

    def _on_rotor(self, raw):
        self._keep(self._rotor_raw, raw)
        self._receive(decode_shaft_speed(raw, self.clock_grid.period_ns))

    def _publish_mirror(self) -> bool:
        k = self.lockstep.k - 1
        if k < 0 or k not in self._rotor_raw or k not in self._whirl_raw:
            return False  # the whirl may still be on its way: tried again at the next check
        _, _, jp, jv, je = decode_joint_state(self._rotor_raw[k])
        _, _, wp, wv, _ = decode_joint_state(self._whirl_raw[k])
        self.mirror_pub.publish(self._mirror.encode(self.clock_grid.ns(k), jp, jv, je, wp, wv))
        return True

    def _on_mirror(self, raw):
        got = decode_motor_state(raw, self.clock_grid.period_ns)
        if got is not None:
            self._on_own_mirror(got[0], got[1])

    def _set_max_voltage(self, value) -> None:
        supply = self.motor.supply
        supply.set_limits(SupplyLimits(float(value), supply.limits.max_slew_v_per_s))
        self._flush_warnings()

    def _set_max_slew(self, value) -> None:
        supply = self.motor.supply
        supply.set_limits(SupplyLimits(supply.limits.max_voltage, float(value)))

    def _resume_from(self, k, own, earlier):
        self.motor.resume(k, own, earlier)  # holds the terminal voltage the lost process applied
        self._resync_commands = True

    def _on_voltage(self, msg):
        self._command(self.motor.supply.command, msg.data, itf.VOLTAGE_CMD.name)

    def _on_profile(self, msg):
        self._command(self.motor.supply.profile, msg.data, itf.VOLTAGE_PROFILE.name)

    def _command(self, apply, data, topic):
        if self.supervised:
            self._queued.append((apply, data, topic))
            self._commands_received += 1
            self._advance()  # the motor may be waiting for this command
            return
        apply(data, topic, self.motor.clock.time(self.motor.k))
        self._flush_warnings()

    def _on_supervisor(self, msg):
        from ..ros.diagnostics import read_status

        stamp, _, _, _, values = read_status(msg)
        k, rem = divmod(stamp, self.clock_grid.period_ns)
        if rem or k <= self._supervisor_k:
            return
        self._supervisor_k = k
        try:
            self._supervisor_sent = int(values.get("commands_sent", "0"))
        except ValueError:
            self._supervisor_sent = 0
        if self._resync_commands:  # rejoined: the commands before now were the lost process's
            self._commands_received = max(self._commands_received, self._supervisor_sent)
            self._resync_commands = False
        self._advance()

    def _held_by(self) -> str | None:
        k = self.lockstep.k
        if (self.supervised and k % self.control_n == 0 and k >= self.control_n
                and k in self.lockstep.peer and not self._ready_check(k)):
            return (f"{itf.SUPERVISOR_STATUS.name} of t = {self.clock_grid.time(k - self.control_n):.3f} s "
                    f"(is the supervisor running?)")
        return None

    def _ready_check(self, k: int) -> bool:
        return not (self._supervisor_k < k - self.control_n or self._commands_received < self._supervisor_sent)

    def _ready(self, k: int) -> bool:
        if not self.supervised or k % self.control_n:
            return True
        if k >= self.control_n and not self._ready_check(k):
            return False
        now = self.motor.clock.time(k)
        for apply, data, topic in self._queued:  # they take effect at this control instant
            apply(data, topic, now)
        self._queued.clear()
        self._flush_warnings()
        return True

    def _publish(self, sample):
        self.state_pub.publish(self._codec.encode(sample, self.clock_grid.ns(sample.k)))
        self._count(self.state_pub)
        if self.motor.supply.warnings:
            self._flush_warnings()

    #: supply warnings logged per wall-clock second at most; the rest are counted
    WARNINGS_PER_SECOND = 5

    def _flush_warnings(self):
        """Log the supply's warnings, at most WARNINGS_PER_SECOND a second: a flood of bad
        commands costs a counter, not a log line (and a blocked lockstep) each."""
        now = time.monotonic()
        if now - self._warn_window >= 1.0:
            if self._suppressed:
                self.get_logger().warning(f"... and {self._suppressed} more supply warnings in the last second")
            self._warn_window, self._warned, self._suppressed = now, 0, 0
        for text in self.motor.supply.warnings:
            if self._warned < self.WARNINGS_PER_SECOND:
                self.get_logger().warning(text)
                self._warned += 1
            else:
                self._suppressed += 1
        self.motor.supply.warnings.clear()


def main(args=None):
    sys.exit(node_main(MotorNode, args))


if __name__ == "__main__":
    main()
