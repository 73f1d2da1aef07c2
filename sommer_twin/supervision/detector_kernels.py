"""The capture detector's compiled kernels: one control period's evidence in one call.

:class:`~sommer_twin.supervision.detector.CaptureDetector` hands each block of measured
samples to :func:`period_evidence`, which steps the vibration-free reference
(:func:`~sommer_twin.supervision.reference.foh_steps`), estimates the drive torque from
what a rig measures (Eq. 3, 17, 25), reduces the block to one history row
(:func:`block_row`) and computes the window's rates (:func:`window_evidence`).  Every sum
is numpy's pairwise summation replayed bit for bit (:func:`pairwise_sum`), so the
compiled evidence equals the numpy expressions it replaces (``tests/test_supervision.py``
checks both).  Speeds rad/s, whirl m or rad, commands V (N·m), currents A, powers W,
times s.
"""
from __future__ import annotations

import math

import numpy as np

from ..physics.compile import kernel
from . import reference
from .reference import foh_steps

__all__ = ["pairwise_sum", "block_row", "window_evidence", "period_evidence", "TORQUE_SOURCE", "STATIC_MOTOR",
           "INDUCTIVE_MOTOR"]


@kernel
def pairwise_block(a, lo, n):
    """numpy's pairwise summation of ``a[lo:lo + n]`` for n <= 128 (one 8-way unrolled block)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@kernel
def pairwise_sum(a, lo, n):
    """numpy's pairwise summation of ``a[lo:lo + n]``, bit for bit: 8-way unrolled blocks of
    up to 128 values, halves (down to a multiple of 8) above -- the recursion unrolled on an
    explicit stack, each node's two halves added once both are known."""
    if n <= 128:
        return pairwise_block(a, lo, n)
    # post-order walk: (lo, n, state) with state 0 = expand, 1 = combine
    stack_lo = np.empty(128, np.int64)
    stack_n = np.empty(128, np.int64)
    stack_s = np.empty(128, np.int64)
    values = np.empty(128)
    top, nv = 0, 0
    stack_lo[0], stack_n[0], stack_s[0] = lo, n, 0
    top = 1
    while top:
        top -= 1
        l, m, state = stack_lo[top], stack_n[top], stack_s[top]
        if state == 1:  # both halves done: add them (left + right)
            right = values[nv - 1]
            left = values[nv - 2]
            nv -= 2
            values[nv] = left + right
            nv += 1
        elif m <= 128:
            values[nv] = pairwise_block(a, l, m)
            nv += 1
        else:
            m2 = m // 2
            m2 -= m2 % 8
            stack_lo[top], stack_n[top], stack_s[top] = l, m, 1
            top += 1
            stack_lo[top], stack_n[top], stack_s[top] = l + m2, m - m2, 0  # right, done second
            top += 1
            stack_lo[top], stack_n[top], stack_s[top] = l, m2, 0           # left, done first
            top += 1
    return values[0]


@kernel
def block_row(speed, free, drive, power_a, power_b, torque, mags, ang, has_last, last_xy, out):
    """One row of the detector's history from a block's samples (SI): mean speed, mean free
    speed, log of the largest whirl, mean drive speed, mean input power (power_a x power_b),
    mean electromagnetic power and torque into ``out[1:9]`` (``out[4]``, the accumulated
    precession angle, advanced by the steps of ``ang``, the whirl's polar angle: none when
    ``ang`` is empty).  The arithmetic of the numpy expressions it replaces, bit for bit."""
    n = speed.size
    tmp = np.empty(max(n, ang.size + 1))
    out[1] = (0.0 + pairwise_sum(speed, 0, n)) / n
    out[2] = (0.0 + pairwise_sum(free, 0, free.size)) / free.size
    big = mags[0]
    for i in range(1, mags.size):  # np.max: a NaN wins
        if big != big:
            break
        if mags[i] > big or mags[i] != mags[i]:
            big = mags[i]
    out[3] = math.log(1e-300 if 1e-300 > big else big)  # Python's max(big, 1e-300)
    if ang.size:
        m = 0
        if has_last:
            tmp[0] = ang[0] - last_xy
            m = 1
        for i in range(1, ang.size):
            tmp[m] = ang[i] - ang[i - 1]
            m += 1
        for i in range(m):
            tmp[i] = (tmp[i] + np.pi) % (2 * np.pi) - np.pi
        out[4] += 0.0 + pairwise_sum(tmp, 0, m)
    out[5] = (0.0 + pairwise_sum(drive, 0, n)) / n
    for i in range(n):
        tmp[i] = power_a[i] * power_b[i]
    out[6] = (0.0 + pairwise_sum(tmp, 0, n)) / n
    for i in range(n):
        tmp[i] = torque[i] * drive[i]
    out[7] = (0.0 + pairwise_sum(tmp, 0, n)) / n
    out[8] = (0.0 + pairwise_sum(torque, 0, n)) / n


@kernel(depends=())
def window_evidence(h, rows, row, window, damping, inertia, out):
    """Push ``row`` onto the history ``h[:rows]`` (dropping the rows older than ``window``
    s before it) and compute the window's rates into ``out``: acceleration rad/s^2, free
    acceleration rad/s^2, whirl growth 1/s, whirl frequency ratio, vibration power W, mean
    speed rad/s (NaN for the rates below three rows).  Returns the new row count (``h``
    must have room for one more row before the drop).  Sums are numpy's pairwise ones bit
    for bit; the dot products are sequential (numpy's BLAS may differ in the last bit)."""
    start = 0  # drop the rows that left the window (time-based: blocks may differ in length)
    while start < rows and h[start, 0] < row[0] - window - 1e-9:
        start += 1
    if start:
        for i in range(rows - start):
            for c in range(h.shape[1]):
                h[i, c] = h[i + start, c]
        rows -= start
    for c in range(h.shape[1]):
        h[rows, c] = row[c]
    rows += 1
    m = rows
    w_sum = pairwise_sum(h[:rows, 1], 0, m)
    out[5] = (0.0 + w_sum) / m
    for i in range(5):
        out[i] = np.nan
    if m < 3:
        return rows
    t = h[:rows, 0]
    span = t[m - 1] - t[0]
    t_mean = (0.0 + pairwise_sum(t, 0, m)) / m
    den = 0.0
    for i in range(m):
        d = t[i] - t_mean
        den += d * d
    w_mean = (0.0 + w_sum) / m
    g_mean = (0.0 + pairwise_sum(h[:rows, 3], 0, m)) / m
    acc_num = 0.0
    growth_num = 0.0
    ww = np.empty(m)
    for i in range(m):
        d = t[i] - t_mean
        acc_num += d * (h[i, 1] - w_mean)
        growth_num += d * (h[i, 3] - g_mean)
        ww[i] = h[i, 1] * h[i, 1]
    acc = acc_num / den if den > 0 else np.nan
    growth = growth_num / den if den > 0 else np.nan
    rate = (h[m - 1, 4] - h[0, 4]) / span if span > 0 else np.nan
    drive = (0.0 + pairwise_sum(h[:rows, 5], 0, m)) / m
    freq_ratio = abs(rate) / drive if drive > 1e-6 else np.nan
    p_em = (0.0 + pairwise_sum(h[:rows, 7], 0, m)) / m
    p_vib = p_em - damping * ((0.0 + pairwise_sum(ww, 0, m)) / m) - inertia * w_mean * acc
    torque = p_em / drive if drive > 1e-6 else (0.0 + pairwise_sum(h[:rows, 8], 0, m)) / m
    out[0] = acc
    out[1] = (torque - damping * w_mean) / inertia
    out[2] = growth
    out[3] = freq_ratio
    out[4] = p_vib
    return rows


#: drive kinds of :func:`period_evidence` (how the torque is estimated)
TORQUE_SOURCE, STATIC_MOTOR, INDUCTIVE_MOTOR = 0, 1, 2


@kernel(depends=(reference,))
def period_evidence(time, command, current, joint_speed, whirl, reported, drive_kind, km, resistance,
                     x, phi, g0, g1, u_prev, first, planar, has_last, last_xy, twist_sign, angle,
                     hist, rows, window, damping, inertia, row, evidence):
    """One control period's evidence in one call: the vibration-free reference speeds
    (first-order hold from ``u_prev``; the first block starts at its own first sample),
    the whirl magnitudes, the estimated drive torque (Eq. 3, 17, 25), the precession angle
    (planar whirl: the polar angle's wrapped steps) or half-cycles of the twist, the
    history row (:func:`block_row`) and the window's rates (:func:`window_evidence`).
    The arithmetic of the numpy expressions it replaces.  Returns (rows, the last command,
    the last polar angle, the last twist sign, all reference speeds finite)."""
    n = time.size
    speed = joint_speed[:, reported]
    drive = joint_speed[:, 0]
    free = np.empty(n)
    if first:
        free[0] = speed[0]
        u_last = foh_steps(x, phi, g0, g1, command[0], command[1:], free[1:])
    else:
        u_last = foh_steps(x, phi, g0, g1, u_prev, command, free)
    finite = True
    for i in range(1 if first else 0, n):
        if not np.isfinite(free[i]):
            finite = False
    mags = np.empty(n)
    if whirl.shape[1] == 1:
        for i in range(n):
            mags[i] = abs(whirl[i, 0])
    else:
        for i in range(n):
            mags[i] = np.hypot(whirl[i, 0], whirl[i, 1])
    torque = np.empty(n)
    for i in range(n):
        if drive_kind == 0:
            torque[i] = command[i]
        elif drive_kind == 1:
            torque[i] = km * (command[i] - km * drive[i]) / resistance
        else:
            torque[i] = km * current[i]
    power_b = drive if drive_kind == 0 else current
    row[0] = time[n - 1]
    row[4] = angle
    if planar:
        ang = np.empty(n)
        for i in range(n):
            ang[i] = np.arctan2(whirl[i, 1], whirl[i, 0])
        block_row(speed, free, drive, command, power_b, torque, mags, ang, has_last, last_xy, row)
        last_xy = ang[n - 1]
    else:  # pi per zero crossing of the twist about its block mean
        mean = (0.0 + pairwise_sum(whirl[:, 0], 0, n)) / n
        crossings = 0
        for i in range(n):
            d = whirl[i, 0] - mean
            sign = 1 if d > 0 else (-1 if d < 0 else 0)
            if sign != 0:
                if twist_sign != 0 and sign != twist_sign:
                    crossings += 1
                twist_sign = sign
        row[4] = angle + np.pi * crossings
        block_row(speed, free, drive, command, power_b, torque, mags, np.empty(0), False, 0.0, row)
    rows = window_evidence(hist, rows, row, window, damping, inertia, evidence)
    return rows, u_last, last_xy, twist_sign, finite
