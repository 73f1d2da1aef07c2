"""The lockstep samples on the wire: co-simulation samples <-> raw CDR of the state topics.

``motor/state`` carries a :class:`~sommer_twin.cosim.steppers.MotorSample`; ``rotor/state``
and ``rotor/whirl`` carry a :class:`~sommer_twin.cosim.steppers.RotorSample` (layouts in
:mod:`sommer_twin.interface.topics`).  Stamps are the exchange instants in ns of simulated
time; a message off the exchange grid or malformed decodes to None.
"""
from __future__ import annotations

from ..cosim.steppers import MotorSample, RotorSample, ShaftSample
from .cdr import JointStateEncoder, decode_joint_state
from .topics import MOTOR_JOINTS

__all__ = ["exchange_index_ns", "MotorStateCodec", "RotorStateCodec", "decode_motor_state",
           "decode_shaft_speed"]


def exchange_index_ns(stamp_ns: int, period_ns: int) -> int | None:
    """Exchange index k of a stamp, or None if it is off the exchange grid."""
    k, rem = divmod(stamp_ns, period_ns)
    return k if rem == 0 else None


class MotorStateCodec:
    """``motor/state``: position [charge C, angle rad], velocity [current A, speed rad/s],
    effort [terminal voltage V, torque N·m]."""

    def __init__(self):
        self._encoder = JointStateEncoder(MOTOR_JOINTS, 2, 2, 2)

    def encode(self, sample: MotorSample, stamp_ns: int) -> bytes:
        return self._encoder.encode(stamp_ns, (sample.charge, sample.shaft_angle),
                                    (sample.current, sample.shaft_speed), (sample.voltage, sample.torque))


class RotorStateCodec:
    """``rotor/state`` (spin joints) and ``rotor/whirl`` (whirl coordinates) of one model."""

    def __init__(self, model):
        spin, whirl = model.spin_joints, model.whirl_names
        self._state = JointStateEncoder(spin, len(spin), len(spin), len(spin))
        self._whirl = JointStateEncoder(whirl, len(whirl), len(whirl), 0)

    def encode(self, sample: RotorSample, stamp_ns: int) -> tuple[bytes, bytes]:
        """(``rotor/state`` payload, ``rotor/whirl`` payload)."""
        return (self._state.encode(stamp_ns, sample.joint_position, sample.joint_velocity, sample.joint_effort),
                self._whirl.encode(stamp_ns, sample.whirl_position, sample.whirl_velocity))


def _decode_on_grid(buf, period_ns: int):
    """``(k, stamp_ns, position, velocity, effort)`` of a raw JointState on the exchange
    grid, or None if it is malformed or its stamp is off-grid."""
    try:
        stamp_ns, _, pos, vel, eff = decode_joint_state(buf)
    except Exception:
        return None
    k = exchange_index_ns(stamp_ns, period_ns)
    return None if k is None else (k, stamp_ns, pos, vel, eff)


def decode_motor_state(buf, period_ns: int):
    """``(k, MotorSample)`` from raw ``motor/state``, or None if malformed or off-grid."""
    got = _decode_on_grid(buf, period_ns)
    if got is None:
        return None
    k, stamp_ns, pos, vel, eff = got
    if len(pos) < 2 or len(vel) < 2 or len(eff) < 2:
        return None
    return k, MotorSample(k=k, time=stamp_ns * 1e-9, charge=pos[0], shaft_angle=pos[1], current=vel[0],
                          shaft_speed=vel[1], voltage=eff[0], torque=eff[1])


def decode_shaft_speed(buf, period_ns: int):
    """``(k, ShaftSample)`` from raw ``rotor/state`` (its first joint), or None."""
    got = _decode_on_grid(buf, period_ns)
    if got is None or not got[3]:
        return None
    k, stamp_ns, _, vel, _ = got
    return k, ShaftSample(k, stamp_ns * 1e-9, vel[0])
