"""Exchange messages of the lockstep pair as raw CDR (see :mod:`sommer_twin.ros.cdr`)."""
from __future__ import annotations

from ..cosim.steppers import MotorSample
from .cdr import JointStateEncoder, decode_joint_state
from .interface import MOTOR_JOINTS

__all__ = ["motor_state_encoder", "decode_motor_state", "decode_shaft_speed", "exchange_index_ns"]


def exchange_index_ns(stamp_ns: int, period_ns: int) -> int | None:
    """Exchange index k of a stamp, or None if it is off the exchange grid."""
    k, rem = divmod(stamp_ns, period_ns)
    return k if rem == 0 else None


def motor_state_encoder() -> JointStateEncoder:
    return JointStateEncoder(MOTOR_JOINTS, 2, 2, 2)


def encode_motor_state(encoder: JointStateEncoder, sample: MotorSample, stamp_ns: int) -> bytes:
    """``motor/state``: position [charge, angle], velocity [current, speed], effort [V, torque]."""
    return encoder.encode(stamp_ns, (sample.charge, sample.shaft_angle), (sample.current, sample.shaft_speed),
                          (sample.voltage, sample.torque))


def _decode_on_grid(buf: bytes, period_ns: int):
    """``(k, stamp_ns, position, velocity, effort)`` of a raw JointState on the exchange
    grid, or None if it is malformed or its stamp is off-grid."""
    try:
        stamp_ns, _, pos, vel, eff = decode_joint_state(buf)
    except Exception:
        return None
    k = exchange_index_ns(stamp_ns, period_ns)
    return None if k is None else (k, stamp_ns, pos, vel, eff)


def decode_motor_state(buf: bytes, period_ns: int):
    """``(k, MotorSample)`` from raw ``motor/state``, or None if malformed or off-grid."""
    got = _decode_on_grid(buf, period_ns)
    if got is None:
        return None
    k, stamp_ns, pos, vel, eff = got
    if len(pos) < 2 or len(vel) < 2 or len(eff) < 2:
        return None
    return k, MotorSample(k=k, time=stamp_ns * 1e-9, charge=pos[0], shaft_angle=pos[1], current=vel[0],
                          shaft_speed=vel[1], voltage=eff[0], torque=eff[1])


def decode_shaft_speed(buf: bytes, period_ns: int):
    """``(k, drive-shaft speed rad/s)`` from raw ``rotor/state`` (first joint), or None."""
    got = _decode_on_grid(buf, period_ns)
    if got is None or not got[3]:
        return None
    return got[0], got[3][0]
