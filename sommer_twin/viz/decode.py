"""Columnar decoding of the twin's CDR messages (numpy, no per-message objects).

A topic's JointStates all share one layout (same names, frame id and array lengths),
so equal-length payloads stack into a 2-D byte array and each field is a strided
view: ~1 us per message where a full deserialisation costs ~20 us.  Payloads that do
not share the first message's layout are decoded one by one (same result).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

__all__ = ["JointColumns", "decode_joint_states", "joint_state_layout"]


@dataclass
class JointColumns:
    """Decoded JointStates of one topic: stamps (ns) and (n_msgs, n_joints) arrays."""

    stamp_ns: np.ndarray
    names: list
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def __len__(self):
        return self.stamp_ns.size

    def column(self, field: str, joint: str) -> np.ndarray:
        arr = getattr(self, field)
        return arr[:, self.names.index(joint)]


def _align(pos: int, n: int) -> int:
    # CDR alignment is relative to the end of the 4-byte encapsulation header
    return pos + ((-(pos - 4)) % n)


def joint_state_layout(data: bytes):
    """(endian, names, [(offset, count) of position, velocity, effort], end) of one payload."""
    e = "<" if data[1] & 1 else ">"
    u32 = struct.Struct(e + "I")
    pos = 12  # encapsulation (4) + stamp (8)
    (n,) = u32.unpack_from(data, pos)
    pos += 4 + n  # frame_id
    pos = _align(pos, 4)
    (count,) = u32.unpack_from(data, pos)
    pos += 4
    names = []
    for _ in range(count):
        pos = _align(pos, 4)
        (n,) = u32.unpack_from(data, pos)
        names.append(bytes(data[pos + 4:pos + 4 + n - 1]).decode())
        pos += 4 + n
    arrays = []
    for _ in range(3):
        pos = _align(pos, 4)
        (count,) = u32.unpack_from(data, pos)
        pos += 4
        if count:
            pos = _align(pos, 8)
        arrays.append((pos, count))
        pos += 8 * count
    return e, names, arrays, pos


def _one(data, e):
    _, names, arrays, _ = joint_state_layout(data)
    sec, nsec = struct.unpack_from(e + "iI", data, 4)
    vals = [np.frombuffer(data, dtype=e + "f8", count=c, offset=o) if c else np.zeros(0) for o, c in arrays]
    return sec * 1_000_000_000 + nsec, names, vals


def decode_joint_states(payloads) -> JointColumns:
    """Decode a list of raw sensor_msgs/JointState CDR payloads into columns.

    Missing fields (e.g. an empty ``effort``) come back as NaN columns.
    """
    if isinstance(payloads, np.ndarray):
        return _decode_block(payloads)
    if not payloads:
        empty = np.zeros((0, 0))
        return JointColumns(np.zeros(0, dtype=np.int64), [], empty, empty, empty)
    size = len(payloads[0])
    if all(len(p) == size for p in payloads):
        return _decode_block(np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(len(payloads), size))
    _, names, _, _ = joint_state_layout(payloads[0])
    return _decode_each(payloads, names)


def _decode_block(raw: np.ndarray) -> JointColumns:
    """Decode an (N, size) uint8 array of equal-size payloads."""
    if not raw.shape[0]:
        return decode_joint_states([])
    e, names, arrays, _ = joint_state_layout(raw[0].tobytes())
    n = len(names)
    head_end = arrays[0][0]
    if head_end > 12 and not np.all(raw[:, 12:head_end] == raw[0, 12:head_end]):
        return _decode_each([r.tobytes() for r in raw], names)
    sec = raw[:, 4:8].copy().view(e + "i4").ravel().astype(np.int64)
    nsec = raw[:, 8:12].copy().view(e + "u4").ravel().astype(np.int64)
    out = []
    for off, count in arrays:
        if count == n and n:
            out.append(raw[:, off:off + 8 * n].copy().view(e + "f8").astype(np.float64))
        else:
            out.append(np.full((raw.shape[0], n), np.nan))
    return JointColumns(sec * 1_000_000_000 + nsec, names, *out)


def _decode_each(payloads, names) -> JointColumns:
    n = len(names)
    # mixed layouts: message by message
    stamps = np.empty(len(payloads), dtype=np.int64)
    cols = [np.full((len(payloads), n), np.nan) for _ in range(3)]
    for i, p in enumerate(payloads):
        t, nm, vals = _one(p, "<" if p[1] & 1 else ">")
        stamps[i] = t
        for j, v in enumerate(vals):
            for name, x in zip(nm, v):
                if name in names:
                    cols[j][i, names.index(name)] = x
    return JointColumns(stamps, names, *cols)
