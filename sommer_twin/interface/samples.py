"""The lockstep samples on the wire: co-simulation samples <-> raw CDR of the state topics.

``motor/state`` carries a :class:`~sommer_twin.cosim.steppers.MotorSample`; ``rotor/state``
and ``rotor/whirl`` carry a :class:`~sommer_twin.cosim.steppers.RotorSample` (layouts in
:mod:`sommer_twin.interface.topics`).  In the armature coupling ``rotor/state`` has one
joint after the spin joints, :data:`ARMATURE_JOINT`, whose velocity is the armature
current i_a the structure integrates (A; position and effort 0): the twin's current,
of which ``motor/state``'s is the motor's prediction.  Stamps are the record instants in
ns of simulated time: the exchange instants, and with a ``state_rate_hz`` above the
exchange rate the instants between them (:data:`RECORD_ONLY`: the record's alone, which
the peer does not step on); ``header.frame_id`` is the publishing node's identity
(``name/token``), so a peer takes one publisher's samples only.  A message off the
exchange grid or malformed decodes to None.  The mirrors ``motor/last_state`` and
``rotor/last_state`` carry the same samples (the armature joint included) for a node that
restarts into a running twin; a node that starts and waits for its peer says so there
(:func:`encode_announcement`: a JointState stamped 0 with the one name ``joining``, or
``started`` once it steps, and no values).
"""
from __future__ import annotations

import math
import struct
from collections import deque

import numpy as np

from ..cosim.steppers import MotorSample, ShaftSample
from .cdr import (JointStateEncoder, decode_stamp_ns, float64_array_at, joint_state_layout, read_frame_id,
                  unpack_joint_state)
from .topics import MOTOR_JOINTS

__all__ = ["SamplesCodec", "PeriodRows", "exchange_index_ns", "stamp_and_identity", "MotorStateCodec", "RotorStateCodec",
           "decode_motor_state", "decode_shaft_speed", "RotorMirror", "decode_rotor_mirror", "RecentMessages",
           "ANNOUNCEMENTS", "encode_announcement", "decode_announcement", "ARMATURE_JOINT", "rotor_joints",
           "RECORD_ONLY"]

#: the joint of ``rotor/state`` (after the spin joints, armature coupling) whose velocity is the
#: armature current the structure integrates, A -- the name ``motor/state`` gives the circuit
ARMATURE_JOINT = MOTOR_JOINTS[0]
#: what the peer decoders return for a message of a record instant between two exchanges (the
#: state topics at a ``state_rate_hz`` above the exchange rate): the record's alone, not stepped on
RECORD_ONLY = "record only"


def rotor_joints(model, armature: bool) -> tuple:
    """The joint names of ``rotor/state``: the model's spin joints (drive shaft first), then
    :data:`ARMATURE_JOINT` in the armature coupling (``armature``)."""
    return tuple(model.spin_joints) + ((ARMATURE_JOINT,) if armature else ())


def exchange_index_ns(stamp_ns: int, period_ns: int) -> int | None:
    """Exchange index k of a stamp, or None if it is off the exchange grid."""
    k, rem = divmod(stamp_ns, period_ns)
    return k if rem == 0 else None


class MotorStateCodec:
    """``motor/state``: position [charge C, angle rad], velocity [current A, speed rad/s],
    effort [terminal voltage V, torque N·m]."""

    def __init__(self, frame_id: str = ""):
        self._encoder = JointStateEncoder(MOTOR_JOINTS, 2, 2, 2, frame_id=frame_id)

    def encode(self, sample: MotorSample, stamp_ns: int) -> bytes:
        return self._encoder.encode2(stamp_ns, sample.charge, sample.shaft_angle, sample.current, sample.shaft_speed,
                                     sample.voltage, sample.torque)


class RotorStateCodec:
    """``rotor/state`` (spin joints; then the armature joint with ``armature``) and
    ``rotor/whirl`` (whirl coordinates) of one model."""

    def __init__(self, model, frame_id: str = "", armature: bool = False):
        spin, whirl = rotor_joints(model, armature), model.whirl_names
        self.armature = bool(armature)
        self._state = JointStateEncoder(spin, len(spin), len(spin), len(spin), frame_id=frame_id)
        self._whirl = JointStateEncoder(whirl, len(whirl), len(whirl), 0, frame_id=frame_id)

    def encode(self, sample, stamp_ns: int) -> tuple[bytes, bytes]:
        """(``rotor/state`` payload, ``rotor/whirl`` payload)."""
        pos, vel, eff = sample.joint_state()
        wpos, wvel = sample.whirl_state()
        return self.encode_arrays(stamp_ns, pos, vel, eff, wpos, wvel, sample.armature_current)

    def encode_arrays(self, stamp_ns: int, pos, vel, eff, wpos, wvel, current: float = math.nan) -> tuple[bytes, bytes]:
        """The same from the sample's topic arrays (derived once by the caller) and its
        armature current (A, the armature joint's velocity; ignored without it)."""
        if self.armature:
            pos, vel, eff = pos + (0.0,), vel + (current,), eff + (0.0,)
        return self._state.encode(stamp_ns, pos, vel, eff), self._whirl.encode(stamp_ns, wpos, wvel)


def _on_grid(buf, period_ns: int):
    """``(k, stamp_ns, format, values)`` of a raw JointState on the exchange grid (see
    :func:`~sommer_twin.interface.cdr.unpack_joint_state`), or None if it is malformed or
    its stamp is off-grid."""
    try:
        f, v = unpack_joint_state(buf)
    except Exception:
        return None
    stamp_ns = v[0] * 1_000_000_000 + v[1]
    k, rem = divmod(stamp_ns, period_ns)
    return None if rem else (k, stamp_ns, f, v)


def stamp_and_identity(buf):
    """``(stamp_ns, identity)`` of a raw JointState (its publisher's ``frame_id``), or None if malformed."""
    try:
        f, v = unpack_joint_state(buf)
    except Exception:
        return None
    return v[0] * 1_000_000_000 + v[1], f.frame_id


def _decode_on_grid(buf, period_ns: int):
    """``(k, stamp_ns, position, velocity, effort, frame_id)`` of a raw JointState on the
    exchange grid, or None if it is malformed or its stamp is off-grid."""
    got = _on_grid(buf, period_ns)
    if got is None:
        return None
    k, stamp_ns, f, v = got
    (p, w, e), (np_, nv, ne) = f.starts, f.counts
    return k, stamp_ns, v[p:p + np_], v[w:w + nv], v[e:e + ne], f.frame_id


def _off_grid(buf, period_ns: int, record_ns: int | None):
    """:data:`RECORD_ONLY` if ``buf`` is a well-formed JointState stamped on the record grid
    (``record_ns``) between two exchange instants, else None (malformed or off every grid)."""
    if not record_ns or record_ns >= period_ns:
        return None
    got = stamp_and_identity(buf)
    return RECORD_ONLY if got is not None and got[0] % record_ns == 0 else None


def decode_motor_state(buf, period_ns: int, record_ns: int | None = None):
    """``(k, MotorSample, identity)`` from raw ``motor/state``; :data:`RECORD_ONLY` for a
    record instant between exchanges (``record_ns`` apart, ns), None if malformed or off-grid."""
    got = _on_grid(buf, period_ns)
    if got is None:
        return _off_grid(buf, period_ns, record_ns)
    k, stamp_ns, f, v = got
    if min(f.counts) < 2:
        return None
    p, w, e = f.starts
    return k, MotorSample(k, stamp_ns * 1e-9, v[p], v[p + 1], v[w], v[w + 1], v[e], v[e + 1]), f.frame_id


def decode_shaft_speed(buf, period_ns: int, record_ns: int | None = None):
    """``(k, ShaftSample, identity)`` from raw ``rotor/state`` (its first joint);
    :data:`RECORD_ONLY` for a record instant between exchanges (``record_ns`` apart, ns),
    None if malformed or off-grid."""
    got = _on_grid(buf, period_ns)
    if got is None:
        return _off_grid(buf, period_ns, record_ns)
    k, stamp_ns, f, v = got
    if not f.counts[1]:
        return None
    return k, ShaftSample(k, stamp_ns * 1e-9, v[f.starts[1]]), f.frame_id


class RotorMirror:
    """``rotor/last_state``: one rotor sample, the joints of ``rotor/state`` (spin joints, and
    the armature joint with ``armature``) then whirl coordinates.

    ``positions`` = joint angles + whirl coordinates, ``velocities`` = joint speeds (and the
    armature current, A) + whirl rates, ``efforts`` = joint efforts (the layout the motor
    offers a restarted rotor).
    """

    def __init__(self, model, frame_id: str = "", armature: bool = False):
        self.model = model
        joints = rotor_joints(model, armature)
        n_j, n_w = len(joints), len(model.whirl_names)
        self.n_joints = n_j
        self._encoder = JointStateEncoder(joints + tuple(model.whirl_names), n_j + n_w, n_j + n_w,
                                          n_j, frame_id=frame_id)

    def encode(self, stamp_ns: int, joint_pos, joint_vel, joint_eff, whirl_pos, whirl_vel) -> bytes:
        return self._encoder.encode(stamp_ns, tuple(joint_pos) + tuple(whirl_pos), tuple(joint_vel) + tuple(whirl_vel),
                                    tuple(joint_eff))


def decode_rotor_mirror(buf, period_ns: int, n_joints: int):
    """``(k, joint_pos, joint_vel, whirl_pos, whirl_vel)`` of raw ``rotor/last_state``
    (``n_joints`` the joints of ``rotor/state``: the armature joint's velocity, the
    armature current, is the last of ``joint_vel`` in the armature coupling), or None."""
    got = _decode_on_grid(buf, period_ns)
    if got is None:
        return None
    k, _, pos, vel, _, _ = got
    return k, pos[:n_joints], vel[:n_joints], pos[n_joints:], vel[n_joints:]


#: the joint name of a mirror-topic announcement -> joining?
ANNOUNCEMENTS = {"joining": True, "started": False}


def encode_announcement(joining: bool, identity: str) -> bytes:
    """A participant's word on its peer's mirror topic: it is joining and holds nothing of
    the peer (True), or it has started (False); ``header.frame_id`` is its ``identity``."""
    return JointStateEncoder(("joining" if joining else "started",), 0, 0, 0, frame_id=identity).encode(0, (), ())


def decode_announcement(buf):
    """``(joining, identity)`` of a raw announcement, or None for anything else (a mirror)."""
    try:
        layout = joint_state_layout(buf)
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    joining = ANNOUNCEMENTS.get(layout.names[0]) if len(layout.names) == 1 else None
    if joining is None or any(count for _, count in layout.arrays) or decode_stamp_ns(buf) != 0:
        return None
    return joining, read_frame_id(buf)


class RecentMessages:
    """The last ``n`` raw messages of a state topic, as received (a node keeps its peer's
    so that it can offer the peer's last state on the peer's mirror).  Nothing is
    decoded until :meth:`find` is asked."""

    def __init__(self, n: int = 8):
        self._raw = deque(maxlen=n)

    def add(self, raw) -> None:
        self._raw.append(raw)

    def find(self, stamp_ns: int, identity: str):
        """The newest message stamped ``stamp_ns`` from publisher ``identity``, or None."""
        for raw in reversed(self._raw):
            if stamp_and_identity(raw) == (stamp_ns, identity):
                return raw
        return None


class SamplesCodec:
    """``rotor/samples``: a control period's instants as rows [k, voltage, current, spin
    speeds..., whirl coordinates...] of a std_msgs/Float64MultiArray (row-major, the layout's
    two dimensions ``instants`` and ``columns`` naming them).  Plain lists here; the node
    wraps them in the message."""

    def __init__(self, n_joints: int, n_whirl: int, joints=(), whirl=()):
        self.n_joints, self.n_whirl = int(n_joints), int(n_whirl)
        self.width = 3 + self.n_joints + self.n_whirl
        names = ["k", "voltage", "current", *(f"speed:{j}" for j in joints), *(f"whirl:{w}" for w in whirl)]
        self.columns = ",".join(names) if len(names) == self.width else ""
        self._head = None  # a full block's CDR before its data, as last seen (its layout)
        self._size = 0     # ... and that block's length in bytes

    def read(self, raw):
        """:meth:`decode` of a raw ``rotor/samples`` message (ValueError if it is malformed).

        Every full block of a run has the same layout, so the CDR before its data
        repeats: once seen, a message that starts with it and has its length is read
        straight from its data; any other is parsed whole."""
        data = bytes(raw)
        head = self._head
        if head is not None and len(data) == self._size and data.startswith(head):
            return self.decode(np.frombuffer(data, dtype="<f8", offset=len(head)))
        _, values, at = float64_array_at(data)
        got = self.decode(values)
        if got is not None and len(got[0]) > 1 and at + values.nbytes == len(data):  # nothing after the data
            self._head, self._size = data[:at], len(data)
        return got

    def encode(self, ks, voltage, current, joint_speed, whirl) -> list:
        """Flat row-major data of one block (sequences of equal length, SI)."""
        out = []
        for k, v, i, w, x in zip(ks, voltage, current, joint_speed, whirl):
            out.append(float(k))
            out.append(float(v))
            out.append(float(i))
            out.extend(float(a) for a in w)
            out.extend(float(a) for a in x)
        return out

    def decode(self, data):
        """``(ks, voltage, current, joint_speed (n, n_joints), whirl (n, n_whirl))`` as numpy
        arrays (views of ``data``; the instants ``ks`` whole numbers as floats), or None when the data does not have this codec's width or its instants are
        not consecutive whole numbers."""
        a = np.asarray(data, dtype=np.float64)
        if a.size == 0 or a.size % self.width:
            return None
        a = a.reshape(-1, self.width)
        k0, k1 = a[0, 0].item(), a[-1, 0].item()
        # the rows are an encoder's: consecutive whole numbers (NaN and inf are not instants)
        if not (math.isfinite(k0) and k0 == int(k0) and k1 - k0 == a.shape[0] - 1):
            return None
        j = 3 + self.n_joints
        return a[:, 0], a[:, 1], a[:, 2], a[:, 3:j], a[:, j:]  # the instants: whole numbers, as floats

    def last(self, data):
        """``(k, voltage)`` of a block's last row (its control instant and the terminal
        voltage there), or None when the data does not have this codec's width -- what the
        supervisor reads of each block, without decoding the rest."""
        n = len(data)
        if n == 0 or n % self.width:
            return None
        k = float(data[n - self.width])
        if k != int(k):
            return None
        return int(k), float(data[n - self.width + 1])

    def dims(self, n: int) -> list:
        """The layout of a block of ``n`` instants: (label, size, stride) per dimension."""
        return [("instants", n, n * self.width), (self.columns, self.width, self.width)]


class PeriodRows:
    """The rows of ``rotor/samples`` as the rotor steps (flat, :class:`SamplesCodec`'s layout).

    Instant k's row joins the motor's sample k (terminal voltage; armature current) and the
    rotor's own sample k (spin speeds, whirl coordinates; in the armature coupling,
    ``own_current``, the armature current it integrated, which is the twin's: the motor's
    is its prediction), whichever comes second (the pair steps concurrently).  :meth:`motor`
    and :meth:`own` return the data of a block when a row ends a control period (k a
    multiple of ``n``; instant 0 alone first), else None.  After a gap in the own samples
    (a rejoin) the rows start again where they do: the first block is then the rest of a
    period.
    """

    def __init__(self, n: int, own_current: bool = False):
        self.n = int(n)
        self.own_current = bool(own_current)
        self._motor: dict = {}
        self._own: dict = {}
        self._rows: list = []
        self._next = 0  #: the instant whose row comes next

    def motor(self, k: int, voltage: float, current: float) -> list | None:
        """The motor's sample of exchange ``k`` (from the publisher the rotor follows)."""
        if k >= self._next:
            self._motor[k] = (voltage, current)
        return self._rows_done()

    def own(self, k: int, speeds, whirl, current: float = math.nan) -> list | None:
        """The rotor published its sample ``k`` (``current``: its armature current, A, the
        row's with ``own_current``)."""
        if k > self._next:
            # the rotor steps to k only with the motor's sample k - 1, so the rows before k
            # were complete unless samples were missed (a rejoin, a restarted motor followed
            # only from now on): start the rows again from here
            self._rows, self._next = [], k
            self._motor = {j: m for j, m in self._motor.items() if j >= k}
            self._own = {}
        if k >= self._next:
            self._own[k] = (speeds, whirl, current)
        return self._rows_done()

    def _rows_done(self):
        block = None
        while self._next in self._motor and self._next in self._own:
            k = self._next
            (v, i), (sp, wh, own_i) = self._motor.pop(k), self._own.pop(k)
            if self.own_current:
                i = own_i
            rows = self._rows
            rows.append(k)
            rows.append(v)
            rows.append(i)
            rows.extend(sp)
            rows.extend(wh)
            self._next = k + 1
            if k % self.n == 0:
                block, self._rows = rows, []
        return block
