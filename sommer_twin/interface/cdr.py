"""The one CDR codec of the twin's messages (XCDR1; no ROS, no per-message objects).

The lockstep pair exchanges a ``sensor_msgs/JointState`` per node per millisecond of
simulated time.  Building rclpy message objects costs ~100 us per exchange in Python;
this fixed-layout codec does the same in a few microseconds and lets nodes publish and
subscribe raw bytes, while every other subscriber still receives ordinary JointStates
(tests check the bytes against ``rclpy.serialization``).  The same layout parser serves

* :class:`JointStateEncoder` -- the nodes' publishers (fixed names and array lengths),
* :func:`decode_joint_state` -- one message (the nodes' subscriptions, status lines),
* :func:`decode_joint_states` -- a batch, column-wise in numpy (replay, live bridge),
* :func:`joint_state_payloads` -- a batch built from arrays (synthetic bags, benchmarks).

Layout (alignment relative to the byte after the 4-byte encapsulation header):
``header.stamp`` (int32 sec, uint32 nanosec), ``header.frame_id`` (string),
``name`` (sequence<string>), then ``position``, ``velocity``, ``effort``
(sequence<float64>, 8-aligned).
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = [
    "JointStateEncoder", "JointLayout", "JointFormat", "JointColumns", "joint_state_layout", "decode_joint_state",
    "unpack_joint_state", "read_frame_id",
    "decode_joint_states", "decode_stamp_ns", "encode_clock", "joint_state_payloads", "clock_payloads",
    "encode_diagnostic", "DiagnosticEncoder", "DiagnosticDecoder", "decode_diagnostic", "diagnostic_value", "diagnostic_values", "encode_float64_array", "decode_float64_array", "float64_array_at",
]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, no options
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


def _pad(offset: int, align: int) -> int:
    return (-offset) % align


def _string(text: str, offset: int) -> bytes:
    data = text.encode() + b"\x00"
    return b"\x00" * _pad(offset, 4) + _U32.pack(len(data)) + data


class JointStateEncoder:
    """Encoder for JointStates with fixed names and array lengths (one per publisher).

    The whole message is one precompiled ``struct.Struct``: encapsulation, stamp, the
    fixed frame id and names, then the three arrays with their (zero) padding.
    """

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
        fmt = f"<4siI{len(body)}s"
        self._lengths = (n_position, n_velocity, n_effort)
        for count in self._lengths:
            fmt += "x" * _pad(offset, 4) + "I"
            offset += _pad(offset, 4) + 4
            if count:
                fmt += "x" * _pad(offset, 8) + f"{count}d"
                offset += _pad(offset, 8) + 8 * count
        fmt += "x" * _pad(offset, 4)
        self._pack = struct.Struct(fmt).pack

    def encode(self, stamp_ns: int, position, velocity, effort=()) -> bytes:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        np_, nv, ne = self._lengths
        return self._pack(_ENCAPSULATION, sec, nsec, self._prefix, np_, *position, nv, *velocity, ne, *effort)

    def encode2(self, stamp_ns: int, p0, p1, v0, v1, e0, e1) -> bytes:
        """:meth:`encode` of an encoder made for 2, 2, 2 values, from the six values."""
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        return self._pack(_ENCAPSULATION, sec, nsec, self._prefix, 2, p0, p1, 2, v0, v1, 2, e0, e1)


@dataclass(frozen=True)
class JointLayout:
    """Where a JointState payload keeps its arrays.

    ``arrays`` holds ``(byte offset, count)`` of position, velocity and effort (offsets
    from the start of the payload, encapsulation header included); ``header_end`` is the
    offset of the first array's length field, so ``payload[12:header_end]`` (frame id and
    names) identifies payloads of one layout.
    """

    endian: str
    names: tuple
    arrays: tuple
    header_end: int
    end: int


def joint_state_layout(data) -> JointLayout:
    """Parse the variable-length header of one JointState payload."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError("not a CDR payload")
    e = "<" if data[1] & 1 else ">"
    u32 = struct.Struct(e + "I")

    def align(pos, n):  # CDR alignment is relative to the end of the 4-byte header
        return pos + ((-(pos - 4)) % n)

    pos = 12  # encapsulation (4) + stamp (8)
    (n,) = u32.unpack_from(data, pos)
    pos += 4 + n  # frame_id
    pos = align(pos, 4)
    (count,) = u32.unpack_from(data, pos)
    pos += 4
    names = []
    for _ in range(count):
        pos = align(pos, 4)
        (n,) = u32.unpack_from(data, pos)
        names.append(bytes(data[pos + 4:pos + 4 + n - 1]).decode())
        pos += 4 + n
    header_end = align(pos, 4)
    arrays = []
    for _ in range(3):
        pos = align(pos, 4)
        (count,) = u32.unpack_from(data, pos)
        pos += 4
        if count:
            pos = align(pos, 8)
        arrays.append((pos, count))
        pos += 8 * count
    if pos > len(data):
        raise ValueError("truncated JointState payload")
    return JointLayout(e, tuple(names), tuple(arrays), header_end, pos)


def read_frame_id(buf) -> str:
    """``header.frame_id`` of a little-endian stamped message (the twin's publisher identity)."""
    (n,) = _U32.unpack_from(buf, 12)
    return bytes(buf[16:16 + max(n - 1, 0)]).decode(errors="replace")


def decode_stamp_ns(buf) -> int:
    """Header stamp of any stamped little-endian message, in ns."""
    sec, nsec = _STAMP.unpack_from(buf, 4)
    return sec * 1_000_000_000 + nsec


class JointFormat(NamedTuple):
    """A JointState layout seen before, with everything the hot path needs precompiled."""

    header_end: int     #: offset of the first array's length field
    header: bytes       #: ``payload[12:header_end]``: frame id and names
    values: struct.Struct  #: from offset 4: sec, nsec, then each array's count and values
    counts: tuple       #: (position, velocity, effort) counts
    starts: tuple       #: index in the unpacked values of each array's first value
    n_names: int
    frame_id: str


#: formats seen before, by payload length (a few per length: same-length layouts differ)
_FORMATS: dict = {}
_FORMATS_PER_LENGTH = 8


def _format_of(buf) -> JointFormat:
    layout = joint_state_layout(buf)
    if layout.endian != "<":
        raise ValueError("not a little-endian CDR payload")
    fmt, pos = "<iI" + "x" * (layout.header_end - 12), layout.header_end
    starts, index = [], 2
    for off, count in layout.arrays:
        pad = _pad(pos - 4, 4)  # the 4-aligned length field
        fmt += "x" * pad + "I"
        pos += pad + 4
        index += 1
        starts.append(index)
        if count:  # then the 8-aligned doubles
            fmt += "x" * (off - pos) + f"{count}d"
            pos = off + 8 * count
            index += count
    counts = tuple(c for _, c in layout.arrays)
    return JointFormat(layout.header_end, bytes(buf[12:layout.header_end]), struct.Struct(fmt), counts,
                       tuple(starts), len(layout.names), read_frame_id(buf))


def unpack_joint_state(buf) -> tuple[JointFormat, tuple]:
    """``(format, values)`` of a little-endian CDR JointState: ``values`` are sec, nsec, then
    each array's count and values (``format.starts`` indexes each array's first value).

    A payload whose length and frame-id/name bytes equal an earlier one's has that one's
    layout, so it is unpacked by one precompiled Struct (~0.5 us); raises ValueError (or
    ``struct.error``) for a payload that is not a JointState.
    """
    if buf[:2] != b"\x00\x01":
        raise ValueError("not a little-endian CDR payload")
    known = _FORMATS.get(len(buf))
    if known is not None:
        for f in known:
            if buf[12:f.header_end] == f.header:
                v = f.values.unpack_from(buf, 4)
                p, w, e = f.starts
                if (v[p - 1], v[w - 1], v[e - 1]) == f.counts:
                    return f, v
                break  # the same header, other array lengths: parse it afresh
    f = _format_of(buf)
    known = _FORMATS.setdefault(len(buf), [])
    known[:] = [g for g in known if g.header != f.header][-(_FORMATS_PER_LENGTH - 1):] + [f]
    return f, f.values.unpack_from(buf, 4)


def decode_joint_state(buf):
    """``(stamp_ns, n_names, position, velocity, effort)`` of a little-endian CDR JointState.

    Names are skipped (their count is returned): the exchange only needs the arrays.
    """
    f, v = unpack_joint_state(buf)
    (p, w, e), (np_, nv, ne) = f.starts, f.counts
    return v[0] * 1_000_000_000 + v[1], f.n_names, v[p:p + np_], v[w:w + nv], v[e:e + ne]


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return _ENCAPSULATION + _STAMP.pack(sec, nsec)


# -- diagnostic_msgs/DiagnosticArray (the statuses, 50 a second each) ---------------------------------
_KEYS: dict = {}  # key -> its CDR string (length, text, NUL): the keys repeat in every status


def _cdr_string(text: str, cache: dict | None = None) -> bytes:
    if cache is not None:
        got = cache.get(text)
        if got is None:
            data = text.encode() + b"\x00"
            got = cache[text] = _U32.pack(len(data)) + data
        return got
    data = text.encode() + b"\x00"
    return _U32.pack(len(data)) + data


_PADS = (b"", b"\x00", b"\x00\x00", b"\x00\x00\x00")
#: the CDR head of a DiagnosticArray after the stamp: frame_id "" (length 1, NUL, 3 bytes
#: padding), then a status count of 1
_DIAG_HEAD = b"\x01\x00\x00\x00\x00\x00\x00\x00\x01\x00\x00\x00"


def _padded_string(text: str, cache: dict | None = None) -> bytes:
    """A CDR string (length, text, NUL) padded to 4 bytes, as the next string or sequence
    length in a message needs it (cached for the keys, which repeat in every status)."""
    got = cache.get(text) if cache is not None else None
    if got is None:
        data = text.encode() + b"\x00"
        got = _U32.pack(len(data)) + data + _PADS[-len(data) % 4]
        if cache is not None:
            cache[text] = got
    return got


_PADDED: dict = {}  # key, node name or hardware id -> its padded CDR string


#: a value's CDR length and its NUL with the padding after it, by the text's byte count
_VALUE_HEAD = tuple(_U32.pack(n + 1) for n in range(256))
_VALUE_TAIL = tuple(b"\x00" + _PADS[-(n + 1) % 4] for n in range(256))


def _diagnostic_bytes(stamp_ns: int, level: int, name: str, message: str, hardware_id: str,
                      padded_keys, strings) -> bytes:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    parts = [_ENCAPSULATION, _STAMP.pack(sec, nsec), _DIAG_HEAD, bytes((int(level) & 0xFF, 0, 0, 0)),
             _padded_string(name, _PADDED), _padded_string(message), _padded_string(hardware_id, _PADDED),
             _U32.pack(len(strings))]
    append, head, tail = parts.append, _VALUE_HEAD, _VALUE_TAIL
    for key, value in zip(padded_keys, strings):
        append(key)
        data = value.encode()
        n = len(data)
        if n < 256:
            append(head[n])
            append(data)
            append(tail[n])
        else:
            append(_U32.pack(n + 1))
            append(data)
            append(b"\x00" + _PADS[-(n + 1) % 4])
    if strings:
        parts[-1] = b"\x00"  # nothing follows the last value: no padding after its NUL
    return b"".join(parts)


def encode_diagnostic(stamp_ns: int, level: int, name: str, message: str, values: dict,
                      hardware_id: str = "sommer_twin") -> bytes:
    """A DiagnosticArray with one status (header stamp ``stamp_ns``, empty frame id):
    ``level`` (0 OK, 1 WARN, 2 ERROR), ``name``, ``message``, ``hardware_id`` and the key
    values -- what :func:`sommer_twin.ros.diagnostics.diagnostic` builds as an rclpy
    message, in a fraction of the time.  (Alignment: relative to the byte after the
    4-byte encapsulation header; strings and sequence lengths 4-aligned: after the level
    byte at offset 21 come 3 bytes of padding, and every string is padded to 4 bytes
    except the message's last.)"""
    return _diagnostic_bytes(stamp_ns, level, name, message, hardware_id,
                             [_padded_string(key, _PADDED) for key in values], list(values.values()))


def _text(value) -> str:
    """A value that is its own text (the default format of a status field)."""
    return value


class DiagnosticEncoder:
    """:func:`encode_diagnostic` for statuses that always carry the same keys in the same
    order (a detector's, a supervisor's): the values come as a list, no dict, each turned
    into its text by its key's format (default: the value is its text), and the keys' CDR
    strings are built once.  The bytes are the same.

    A status repeats most of its values from one control period to the next (a
    supervisor's nearly all of them): a value equal to the one last encoded in its place
    (of the same type; values are immutable: text, numbers) is neither formatted nor
    encoded again, and while none changes the values' CDR is reused whole.
    """

    def __init__(self, keys, formats=None, hardware_id: str = "sommer_twin"):
        self.keys = tuple(keys)
        self.hardware_id = hardware_id
        self.formats = tuple(formats) if formats is not None else (_text,) * len(self.keys)
        if len(self.formats) != len(self.keys):
            raise ValueError(f"{len(self.formats)} formats for {len(self.keys)} keys")
        self._padded = tuple(_padded_string(key) for key in self.keys)
        n = len(self.keys)
        self._last = [_UNSET] * n     # the values last encoded, by place
        self._texts = [_UNSET] * n    # ... their texts
        # ... and their CDR, four parts a value: key, length, text, NUL and padding (none after the last)
        self._parts = [b""] * (4 * n)
        self._parts[0::4] = self._padded
        self._body = None             # the parts joined (None: to be joined again)
        self._head_of = None          # (level, name, message) of _head
        self._head = b""              # the CDR from the level byte to the value count

    def encode(self, stamp_ns: int, level: int, name: str, message: str, values) -> bytes:
        """``values``: one per key, in the keys' order.  A value that cannot be encoded
        (its format fails, a text that is not UTF-8) raises and changes nothing cached."""
        last, texts, parts, formats = self._last, self._texts, self._parts, self.formats
        if len(values) != len(last):
            raise ValueError(f"{len(values)} values for {len(last)} keys")
        head_of = (level, name, message)
        if head_of != self._head_of:
            head = b"".join((bytes((int(level) & 0xFF, 0, 0, 0)), _padded_string(name, _PADDED),
                             _padded_string(message), _padded_string(self.hardware_id, _PADDED),
                             _U32.pack(len(last))))
            self._head_of, self._head = head_of, head
        for i, value in enumerate(values):
            was = last[i]
            # the same value formats the same (a zero's sign aside: -0.0 == 0.0, "-0" != "0")
            if value is was or (type(value) is type(was) and value == was and value != 0):
                continue
            text = formats[i](value)
            if text != texts[i]:
                data = text.encode()
                n = len(data)
                if n < 256:
                    size, tail = _VALUE_HEAD[n], _VALUE_TAIL[n]
                else:
                    size, tail = _U32.pack(n + 1), b"\x00" + _PADS[-(n + 1) % 4]
                j = 4 * i
                self._body = None  # before the parts change: joined again even if a later value fails
                parts[j + 1], parts[j + 2], parts[j + 3] = size, data, tail
                texts[i] = text
            last[i] = value
        if self._body is None:
            if parts:
                parts[-1] = b"\x00"  # nothing follows the last value: no padding after its NUL
            self._body = b"".join(parts)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return b"".join((_ENCAPSULATION, _STAMP.pack(sec, nsec), _DIAG_HEAD, self._head, self._body))


_UNSET = object()  # no value encoded or decoded in this place yet


def decode_diagnostic(buf):
    """``(stamp_ns, level, name, message, values)`` of the first status of a raw
    little-endian DiagnosticArray (as :func:`sommer_twin.ros.diagnostics.read_status` gives
    them from a message); ValueError if it is malformed."""
    try:
        return _decode_diagnostic(bytes(buf))
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed DiagnosticArray: {exc}") from None


def _decode_diagnostic(data: bytes):
    if len(data) < 16 or data[0] != 0 or data[1] != 1:
        raise ValueError("not a little-endian CDR payload")
    sec, nsec = _STAMP.unpack_from(data, 4)
    stamp = sec * 1_000_000_000 + nsec
    unpack = _U32.unpack_from
    size = len(data)
    strings = []
    pos = 12
    (n,) = unpack(data, pos)          # frame_id
    pos += 4 + n
    pos += -(pos - 4) % 4
    (count,) = unpack(data, pos)
    pos += 4
    if count == 0:
        return stamp, 0, "", "", {}
    level = data[pos]
    pos += 1
    for _ in range(3):                # name, message, hardware_id
        pos += -(pos - 4) % 4
        (n,) = unpack(data, pos)
        if n < 1 or pos + 4 + n > size:
            raise ValueError("bad string")
        strings.append(data[pos + 4:pos + 3 + n].decode())
        pos += 4 + n
    pos += -(pos - 4) % 4
    (n_values,) = unpack(data, pos)
    pos += 4
    values = {}
    for _ in range(n_values):
        pos += -(pos - 4) % 4
        (n,) = unpack(data, pos)
        if n < 1 or pos + 4 + n > size:
            raise ValueError("bad string")
        key = data[pos + 4:pos + 3 + n].decode()
        pos += 4 + n
        pos += -(pos - 4) % 4
        (n,) = unpack(data, pos)
        if n < 1 or pos + 4 + n > size:
            raise ValueError("bad string")
        values[key] = data[pos + 4:pos + 3 + n].decode()
        pos += 4 + n
    return stamp, int(level), strings[0], strings[1], values


#: a CDR string (its length, text, NUL) padded to 4 bytes, as a pattern: (length, text)
_STRING_PATTERN = rb"(.{4})([^\x00]*)\x00\x00{0,3}"


class DiagnosticDecoder:
    """:func:`decode_diagnostic` for statuses that carry ``keys`` in this order (what a
    :class:`DiagnosticEncoder` of the same keys writes), each value turned into a field by
    its key's parse (text in, default: the text itself).  Such a status is read by one
    pattern (the keys' CDR strings where they must be, every string's length checked
    against its text); a status of another layout (other keys, another order, a frame id)
    by :func:`decode_diagnostic`, its values taken by key (an absent key's parse gets
    None).  A value whose bytes repeat those last decoded in its place is not parsed
    again, and a status whose bytes after its stamp repeat the last one's (a supervisor's,
    period after period) is not read again.  ValueError if the message is malformed."""

    def __init__(self, keys, parses=None):
        self.keys = tuple(keys)
        self.parses = tuple(parses) if parses is not None else (_text,) * len(self.keys)
        if len(self.parses) != len(self.keys):
            raise ValueError(f"{len(self.parses)} parses for {len(self.keys)} keys")
        n = len(self.keys)
        values = b"".join(re.escape(_padded_string(key)) + _STRING_PATTERN for key in self.keys)
        if n:  # nothing follows the last value: no padding after its NUL
            values = values[:-len(rb"\x00{0,3}")]
        # stamp, level, name, message, hardware id, the values' (length, text) pairs
        self._pattern = re.compile(re.escape(_ENCAPSULATION) + rb"(.{8})" + re.escape(_DIAG_HEAD)
                                   + rb"(.)\x00\x00\x00" + _STRING_PATTERN * 3 + re.escape(_U32.pack(n)) + values,
                                   re.DOTALL)
        self._lengths = struct.Struct(f"<{3 + n}I")
        self._raw = [_UNSET] * n        # each place's value bytes last decoded
        self._fields = [None] * n       # ... and what its parse made of them
        self._tail = None               # the last status of this layout after its stamp
        self._head = None               # ... and its (level, name, message)

    def decode(self, buf):
        """``(stamp_ns, level, name, message, fields)``: ``fields`` a new list, one per key."""
        data = bytes(buf)
        if self._tail is not None and data[12:] == self._tail and data[:4] == _ENCAPSULATION:  # a repeated status
            sec, nsec = _STAMP.unpack_from(data, 4)
            return (sec * 1_000_000_000 + nsec, *self._head, list(self._fields))
        self._tail = None
        m = self._pattern.match(data)
        got = m.groups() if m is not None else None
        # every string where CDR puts it (4-aligned after the 4-byte header: a padding of NULs
        # may look like the start of the next length) and as long as its length says
        if (got is None or any(start & 3 for start, _ in m.regs[3::2])
                or self._lengths.unpack(b"".join(got[2::2])) != tuple(len(t) + 1 for t in got[3::2])):
            stamp, level, name, message, values = decode_diagnostic(data)  # another layout, or malformed
            return stamp, level, name, message, [parse(values.get(key)) for key, parse in zip(self.keys, self.parses)]
        texts = got[3::2]
        sec, nsec = _STAMP.unpack(got[0])
        raws, fields, parses = self._raw, self._fields, self.parses
        try:
            name, message, _ = (t.decode() for t in texts[:3])
            for i, raw in enumerate(texts[3:]):
                if raw != raws[i]:
                    fields[i] = parses[i](raw.decode())
                    raws[i] = raw
        except UnicodeDecodeError as exc:
            raise ValueError(f"malformed DiagnosticArray: {exc}") from None
        self._tail, self._head = data[12:], (got[1][0], name, message)
        return sec * 1_000_000_000 + nsec, got[1][0], name, message, list(fields)


def diagnostic_value(buf, key: str):
    """``(stamp_ns, value)`` of one key of a raw DiagnosticArray's status (value None if the
    key is absent): the motor's gate reads ``commands_sent`` of 50 statuses a second so.  A
    key is found by its CDR string (length, text, NUL), which no text value can contain;
    ValueError if the message is malformed."""
    stamp, (value,) = diagnostic_values(buf, (key,))
    return stamp, value


def diagnostic_values(buf, keys) -> tuple:
    """``(stamp_ns, [value, ...])`` of several keys of a raw DiagnosticArray's status, in
    the order of ``keys`` (None for an absent key): :func:`diagnostic_value` for each, on
    one copy of the message."""
    data = bytes(buf)
    if len(data) < 12:
        raise ValueError("malformed DiagnosticArray: too short")
    sec, nsec = _STAMP.unpack_from(data, 4)
    found = []
    for key in keys:
        pattern = _cdr_string(key, _KEYS)
        at = data.find(pattern, 12)
        if at < 0 or (at - 4) % 4:
            found.append(None)
            continue
        p = at + len(pattern)
        p += (-(p - 4)) % 4
        try:
            (n,) = _U32.unpack_from(data, p)
            found.append(data[p + 4:p + 3 + n].decode())
        except (struct.error, UnicodeDecodeError) as exc:
            raise ValueError(f"malformed DiagnosticArray: {exc}") from None
    return sec * 1_000_000_000 + nsec, found


# -- std_msgs/Float64MultiArray (rotor/samples) ---------------------------------------------------
def encode_float64_array(data, dims) -> bytes:
    """A Float64MultiArray of ``data`` (floats) with layout ``dims`` ((label, size, stride), ...)
    and data_offset 0."""
    parts = [_ENCAPSULATION, _U32.pack(len(dims))]
    pos = 4
    for label, size, stride in dims:
        chunk = _cdr_string(label, _KEYS)
        pad = -pos % 4
        parts.append(b"\x00" * pad)
        parts.append(chunk)
        pos += pad + len(chunk)
        pad = -pos % 4
        parts.append(b"\x00" * pad)
        parts.append(struct.pack("<II", size, stride))
        pos += pad + 8
    pad = -pos % 4
    parts.append(b"\x00" * pad + _U32.pack(0) + _U32.pack(len(data)))  # data_offset, data length
    pos += pad + 8
    pad = -pos % 8
    parts.append(b"\x00" * pad)
    parts.append(struct.pack(f"<{len(data)}d", *data))
    return b"".join(parts)


def decode_float64_array(buf):
    """``(dims, data)`` of a raw little-endian Float64MultiArray: ``dims`` the layout's
    (label, size, stride), ``data`` a read-only float64 numpy array on the payload (no
    copy); ValueError if it is malformed."""
    dims, data, _ = float64_array_at(buf)
    return dims, data


def float64_array_at(buf):
    """:func:`decode_float64_array` and where in the message its data start (bytes)."""
    try:
        return _decode_float64_array(bytes(buf))
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed Float64MultiArray: {exc}") from None


def _decode_float64_array(data: bytes):
    if len(data) < 12 or data[0] != 0 or data[1] != 1:
        raise ValueError("not a little-endian CDR payload")
    unpack = _U32.unpack_from
    pos = 4
    (n_dims,) = unpack(data, pos)
    pos += 4
    dims = []
    for _ in range(n_dims):
        pos += -(pos - 4) % 4
        (n,) = unpack(data, pos)
        label = data[pos + 4:pos + 3 + n].decode()
        pos += 4 + n
        pos += -(pos - 4) % 4
        size, stride = struct.unpack_from("<II", data, pos)
        pos += 8
        dims.append((label, size, stride))
    pos += -(pos - 4) % 4
    _, count = struct.unpack_from("<II", data, pos)  # data_offset, length
    pos += 8
    pos += -(pos - 4) % 8
    if pos + 8 * count > len(data):
        raise ValueError("truncated data")
    return dims, np.frombuffer(data, dtype="<f8", count=count, offset=pos), pos


# -- batches ------------------------------------------------------------------------------------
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


def decode_joint_states(payloads) -> JointColumns:
    """Decode raw sensor_msgs/JointState payloads (a list, or an (N, size) uint8 array)
    into columns.  Missing fields (e.g. an empty ``effort``) come back as NaN columns.

    Payloads of one layout stack into a 2-D byte array and each field is a strided view
    (~1 us per message where a full deserialisation costs ~20 us); payloads that do not
    share the first one's layout are decoded one by one (same result).
    """
    if isinstance(payloads, np.ndarray):
        return _decode_block(payloads)
    if not payloads:
        empty = np.zeros((0, 0))
        return JointColumns(np.zeros(0, dtype=np.int64), [], empty, empty, empty)
    size = len(payloads[0])
    if all(len(p) == size for p in payloads):
        return _decode_block(np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(len(payloads), size))
    return _decode_each(payloads, list(joint_state_layout(payloads[0]).names))


def _decode_block(raw: np.ndarray) -> JointColumns:
    """Decode an (N, size) uint8 array of equal-size payloads."""
    if not raw.shape[0]:
        return decode_joint_states([])
    layout = joint_state_layout(raw[0].tobytes())
    e, names = layout.endian, list(layout.names)
    n = len(names)
    head_end = layout.header_end
    if head_end > 12 and not np.all(raw[:, 12:head_end] == raw[0, 12:head_end]):
        return _decode_each([r.tobytes() for r in raw], names)
    sec = raw[:, 4:8].copy().view(e + "i4").ravel().astype(np.int64)
    nsec = raw[:, 8:12].copy().view(e + "u4").ravel().astype(np.int64)
    out = []
    for off, count in layout.arrays:
        if count == n and n:
            out.append(raw[:, off:off + 8 * n].copy().view(e + "f8").astype(np.float64))
        else:
            out.append(np.full((raw.shape[0], n), np.nan))
    return JointColumns(sec * 1_000_000_000 + nsec, names, *out)


def _decode_each(payloads, names) -> JointColumns:
    n = len(names)
    stamps = np.empty(len(payloads), dtype=np.int64)
    cols = [np.full((len(payloads), n), np.nan) for _ in range(3)]
    for i, p in enumerate(payloads):
        layout = joint_state_layout(p)
        e = layout.endian
        sec, nsec = struct.unpack_from(e + "iI", p, 4)
        stamps[i] = sec * 1_000_000_000 + nsec
        for j, (off, count) in enumerate(layout.arrays):
            values = np.frombuffer(p, dtype=e + "f8", count=count, offset=off) if count else ()
            for name, x in zip(layout.names, values):
                if name in names:
                    cols[j][i, names.index(name)] = x
    return JointColumns(stamps, names, *cols)


def joint_state_payloads(stamp_ns, names, position, velocity, effort=None) -> list[bytes]:
    """Raw little-endian CDR JointStates, one per row of the (N, n_joints) arrays.

    One payload is encoded by :class:`JointStateEncoder`; the rest are copies with the
    stamps and values patched in numpy.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    n = len(names)
    n_eff = n if effort is not None else 0
    template = JointStateEncoder(names, n, n, n_eff).encode(0, [0.0] * n, [0.0] * n, [0.0] * n_eff)
    layout = joint_state_layout(template)
    raw = np.tile(np.frombuffer(template, dtype=np.uint8), (stamp_ns.size, 1))
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    raw[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    raw[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)
    for (off, count), values in zip(layout.arrays, (position, velocity, effort)):
        if count:
            v = np.ascontiguousarray(np.asarray(values, dtype="<f8").reshape(stamp_ns.size, count))
            raw[:, off:off + 8 * count] = v.view(np.uint8).reshape(stamp_ns.size, 8 * count)
    return [r.tobytes() for r in raw]


def clock_payloads(stamp_ns) -> list[bytes]:
    """Raw rosgraph_msgs/Clock payloads for an array of stamps (ns)."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    raw = np.zeros((stamp_ns.size, 12), dtype=np.uint8)
    raw[:, 1] = 1  # CDR_LE
    raw[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    raw[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)
    return [r.tobytes() for r in raw]
