"""Direct CDR (XCDR1, little endian) encoding and decoding of the exchange messages.

The lockstep pair exchanges a ``sensor_msgs/JointState`` per node per millisecond of
simulated time.  Building rclpy message objects and converting them costs ~100 us per
exchange in Python; these fixed-layout codecs do the same in a few microseconds and
let the nodes publish and subscribe raw bytes.  Every other subscriber still receives
ordinary JointState messages (tests check the bytes deserialise to the same values
with ``rclpy.serialization``).

Layout (alignment relative to the byte after the 4-byte encapsulation header):
``header.stamp`` (int32 sec, uint32 nanosec), ``header.frame_id`` (string),
``name`` (sequence<string>), then ``position``, ``velocity``, ``effort``
(sequence<float64>, 8-aligned).
"""
from __future__ import annotations

import struct

__all__ = ["JointStateEncoder", "decode_joint_state", "decode_stamp_ns", "encode_clock"]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, no options
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


def _pad(offset: int, align: int) -> int:
    return (-offset) % align


def _string(text: str, offset: int) -> bytes:
    data = text.encode() + b"\x00"
    out = b"\x00" * _pad(offset, 4) + _U32.pack(len(data)) + data
    return out


class JointStateEncoder:
    """Encoder for JointStates with fixed names and array lengths (one per publisher)."""

    def __init__(self, names, n_position: int, n_velocity: int, n_effort: int, frame_id: str = ""):
        offset = 8  # after the stamp
        body = b""
        chunk = _string(frame_id, offset)
        body += chunk
        offset += len(chunk)
        chunk = b"\x00" * _pad(offset, 4) + _U32.pack(len(names))
        body += chunk
        offset += len(chunk)
        for n in names:
            chunk = _string(n, offset)
            body += chunk
            offset += len(chunk)
        self._prefix = body
        fmt = "<"
        self._lengths = (n_position, n_velocity, n_effort)
        for count in self._lengths:
            fmt += "x" * _pad(offset, 4) + "I"
            offset += _pad(offset, 4) + 4
            if count:
                fmt += "x" * _pad(offset, 8) + f"{count}d"
                offset += _pad(offset, 8) + 8 * count
        fmt += "x" * _pad(offset, 4)
        self._arrays = struct.Struct(fmt)

    def encode(self, stamp_ns: int, position, velocity, effort=()) -> bytes:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        np_, nv, ne = self._lengths
        return b"".join((
            _ENCAPSULATION, _STAMP.pack(sec, nsec), self._prefix,
            self._arrays.pack(np_, *position, nv, *velocity, ne, *effort),
        ))


def decode_stamp_ns(buf: bytes) -> int:
    """Header stamp of any stamped message, in ns."""
    sec, nsec = _STAMP.unpack_from(buf, 4)
    return sec * 1_000_000_000 + nsec


#: layouts seen before, by message length: (array offset, header bytes, arrays Struct, counts)
_LAYOUTS: dict = {}


def decode_joint_state(buf: bytes):
    """``(stamp_ns, n_names, position, velocity, effort)`` of a CDR JointState.

    Names are skipped (their count is returned): the exchange only needs the arrays.
    A message whose length and frame_id/name bytes equal an earlier one's has the same
    layout, so its arrays are unpacked with that layout's precompiled Struct.
    """
    if buf[:2] != b"\x00\x01":
        raise ValueError("not a little-endian CDR payload")
    sec, nsec = _STAMP.unpack_from(buf, 4)
    stamp = sec * 1_000_000_000 + nsec
    known = _LAYOUTS.get(len(buf))
    if known is not None:
        start, header, arrays, counts, n_names = known
        if buf[12:start] == header:
            v = arrays.unpack_from(buf, start)
            np_, nv, ne = counts
            if (v[0], v[1 + np_], v[2 + np_ + nv]) == counts:
                return (stamp, n_names, v[1:1 + np_], v[2 + np_:2 + np_ + nv], v[3 + np_ + nv:3 + np_ + nv + ne])
    unpack = _U32.unpack_from
    off = 8  # offsets relative to the payload start (buf index = off + 4)
    (n,) = unpack(buf, off + 4)
    off += 4 + n
    off += (-off) % 4
    (count,) = unpack(buf, off + 4)
    off += 4
    for _ in range(count):
        off += (-off) % 4
        (n,) = unpack(buf, off + 4)
        off += 4 + n
    start = off + 4
    fmt = "<"
    arrays = []
    lengths = []
    for _ in range(3):
        pad = (-off) % 4
        off += pad
        fmt += "x" * pad + "I"
        (m,) = unpack(buf, off + 4)
        off += 4
        lengths.append(m)
        if m:
            pad = (-off) % 8
            off += pad
            fmt += "x" * pad + f"{m}d"
            arrays.append(struct.unpack_from(f"<{m}d", buf, off + 4))
            off += 8 * m
        else:
            arrays.append(())
    _LAYOUTS[len(buf)] = (start, bytes(buf[12:start]), struct.Struct(fmt), tuple(lengths), count)
    return stamp, count, arrays[0], arrays[1], arrays[2]


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return _ENCAPSULATION + _STAMP.pack(sec, nsec)
