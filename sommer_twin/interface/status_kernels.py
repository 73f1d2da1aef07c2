"""Compiled halves of the status codecs (:class:`~sommer_twin.interface.cdr.DiagnosticEncoder`,
:class:`~sommer_twin.interface.cdr.DiagnosticDecoder`): the CDR walk of a fixed-key
DiagnosticArray, byte by byte, which in Python costs a loop of a few operations per
string -- 22 strings a status, 50 statuses a simulated second, on each side.

Python keeps what it does exactly and fast: formatting the numbers (``%.6g``, one call
for all of them) and decoding UTF-8.  The kernels move bytes and check the layout; the
one number they make is the parse of a decimal text, and only where it is exact (see
:func:`decimal_value`), so every result is what Python's own code gives.  Imported by
the codecs' constructors (numba costs a third of a second to import; tools that only
publish a voltage never load it).
"""
from __future__ import annotations

import numpy as np

from ..physics.compile import kernel

__all__ = ["POWERS_OF_TEN", "decimal_value", "write_values", "read_status"]

#: 10**0 ... 10**22: every one an exact double
POWERS_OF_TEN = np.array([10.0 ** i for i in range(23)])

_NUL, _MINUS, _PLUS, _DOT, _ZERO, _NINE, _E, _BIG_E = 0, 45, 43, 46, 48, 57, 101, 69


@kernel
def _u32(buf, p):
    return np.int64(buf[p]) | (np.int64(buf[p + 1]) << 8) | (np.int64(buf[p + 2]) << 16) | (np.int64(buf[p + 3]) << 24)


@kernel
def _sign(buf, p, hi):
    """(negative, the position after it) of an optional sign at ``p``."""
    if p < hi and (buf[p] == _MINUS or buf[p] == _PLUS):
        return buf[p] == _MINUS, p + 1
    return False, p


@kernel
def decimal_value(buf, lo, hi, powers):
    """The double of the decimal text ``buf[lo:hi]`` (bytes) where it is exact: the text
    ``[-+]digits[.digits][(e|E)[-+]digits]`` with at most 15 significant digits (an exact
    integer mantissa M) and a net decimal exponent E within +-22 (10**|E| exact), so that
    M * 10**E or M / 10**-E is one correctly rounded operation on exact operands -- which is
    what Python's ``float(text)`` gives (correctly rounded).  ``%.6g`` texts are always of
    this kind.  Returns (True, value), or (False, 0.0) for any other text (Python parses it)."""
    negative, p = _sign(buf, lo, hi)
    mantissa = 0
    significant = 0
    digits = 0
    exponent = 0
    fraction = False
    while p < hi:
        c = buf[p]
        if _ZERO <= c <= _NINE:
            if mantissa != 0 or c != _ZERO:
                significant += 1
                if significant > 15:
                    return False, 0.0
            mantissa = mantissa * 10 + (c - _ZERO)
            digits += 1
            if fraction:
                exponent -= 1
        elif c == _DOT and not fraction:
            fraction = True
        else:
            break
        p += 1
    if digits == 0:
        return False, 0.0
    if p < hi and (buf[p] == _E or buf[p] == _BIG_E):
        negative_exponent, p = _sign(buf, p + 1, hi)
        e = 0
        e_digits = 0
        while p < hi and _ZERO <= buf[p] <= _NINE:
            e = e * 10 + (buf[p] - _ZERO)
            e_digits += 1
            if e_digits > 4:
                return False, 0.0
            p += 1
        if e_digits == 0:
            return False, 0.0
        exponent += -e if negative_exponent else e
    if p != hi:
        return False, 0.0
    x = float(mantissa)
    if mantissa == 0:
        x = 0.0
    elif exponent > 0:
        if exponent > 22:
            return False, 0.0
        x = x * powers[exponent]
    elif exponent < 0:
        if exponent < -22:
            return False, 0.0
        x = x / powers[-exponent]
    return True, -x if negative else x


@kernel
def _string_at(buf, p, last):
    """(text start, text end, next position) of the CDR string whose length is at ``p``
    (4-aligned after the 4-byte encapsulation header): its NUL where the length says, no
    NUL in the text, NULs as padding up to the next 4-aligned position (none after the
    ``last``).  End -1 where there is no such string."""
    size = buf.size
    if (p - 4) & 3 or p + 4 > size:
        return 0, -1, 0
    n = _u32(buf, p)
    start = p + 4
    if n < 1 or start + n > size or buf[start + n - 1] != _NUL:
        return 0, -1, 0
    end = start + n - 1
    for i in range(start, end):
        if buf[i] == _NUL:
            return 0, -1, 0
    q = start + n
    if not last:
        pad = (-(q - 4)) & 3
        if q + pad > size:
            return 0, -1, 0
        for i in range(q, q + pad):
            if buf[i] != _NUL:
                return 0, -1, 0
        q += pad
    return start, end, q


@kernel
def read_status(buf, head, keys, key_starts, numeric, powers, spans, numbers, parsed):
    """Read a DiagnosticArray of one status whose key values are the keys ``keys`` (padded
    CDR strings, ``keys[key_starts[i]:key_starts[i + 1]]`` the i-th) in this order.

    ``head``: the encapsulation header, then the bytes after the 8-byte stamp up to the
    level (empty frame id, one status).  Fills ``spans`` ((3 + n, 2): text start and end
    of name, message, hardware id and each value) and, for the places ``numeric`` marks,
    ``numbers`` (NaN for an empty text) with ``parsed`` True where :func:`decimal_value`
    read the text.  Returns -1 for any other layout (other keys or order, a frame id,
    padding that is not NUL, a torn message), else how many numeric texts it left to Python."""
    size = buf.size
    n = key_starts.size - 1
    if size < head.size + 12:
        return -1
    for i in range(4):
        if buf[i] != head[i]:
            return -1
    for i in range(4, head.size):
        if buf[8 + i] != head[i]:
            return -1
    p = 8 + head.size  # the level, then 3 bytes of padding
    if buf[p + 1] != _NUL or buf[p + 2] != _NUL or buf[p + 3] != _NUL:
        return -1
    p += 4
    for s in range(3):
        a, b, p = _string_at(buf, p, False)
        if b < 0:
            return -1
        spans[s, 0], spans[s, 1] = a, b
    if p + 4 > size or _u32(buf, p) != n:
        return -1
    p += 4
    left = 0
    for i in range(n):
        k0, k1 = key_starts[i], key_starts[i + 1]
        if p + (k1 - k0) > size:
            return -1
        for j in range(k1 - k0):
            if buf[p + j] != keys[k0 + j]:
                return -1
        p += k1 - k0
        a, b, p = _string_at(buf, p, i == n - 1)
        if b < 0:
            return -1
        spans[3 + i, 0], spans[3 + i, 1] = a, b
        if numeric[i]:
            if a == b:
                ok, x = True, np.nan
            else:
                ok, x = decimal_value(buf, a, b, powers)
            parsed[i] = ok
            numbers[i] = x if ok else np.nan
            if not ok:
                left += 1
    return left


@kernel
def write_values(texts, keys, key_starts, numeric, out):
    """The CDR of a status's key values (what follows the value count) into ``out``: for
    each place its key (``keys[key_starts[i]:key_starts[i + 1]]``, a padded CDR string)
    and its text, the i-th NUL-separated piece of ``texts`` (UTF-8), as a CDR string
    padded to 4 bytes but for the last; a ``numeric`` place's "nan" is written empty (a
    value not known is empty).  ``out`` must hold len(keys) + len(texts) + 8 per key.
    Returns the bytes written, or -1 if ``texts`` is not one piece per key."""
    n = key_starts.size - 1
    size = texts.size
    p = 0
    lo = 0
    for i in range(n):
        hi = lo
        while hi < size and texts[hi] != _NUL:
            hi += 1
        if (hi == size) != (i == n - 1):
            return -1  # fewer pieces, or more (a NUL inside a text)
        for j in range(key_starts[i], key_starts[i + 1]):
            out[p] = keys[j]
            p += 1
        m = hi - lo
        if numeric[i] and m == 3 and texts[lo] == 110 and texts[lo + 1] == 97 and texts[lo + 2] == 110:  # "nan"
            m = 0
        length = m + 1
        out[p] = length & 255
        out[p + 1] = (length >> 8) & 255
        out[p + 2] = (length >> 16) & 255
        out[p + 3] = (length >> 24) & 255
        p += 4
        for j in range(m):
            out[p + j] = texts[lo + j]
        p += m
        out[p] = _NUL
        p += 1
        if i != n - 1:
            while p & 3:
                out[p] = _NUL
                p += 1
        lo = hi + 1
    return p
