"""Signal conditioning of a recorded run: noise levels, the drive input, state estimates.

Three things the fit needs from raw samples, before any model is run:

* :func:`noise_level` -- a robust estimate of a channel's white measurement noise (the
  median absolute deviation of its finite differences), so each channel's residuals can
  be weighted by 1/sigma before the fit has any residuals of its own;
* :func:`condition_input` -- the terminal voltage (or torque) the model is driven with.
  A noisy input is an *error in the variables*: the model would answer every volt of
  sensor noise with armature current that the rig never drew (through 1/R_m up to the
  electrical corner 1/(2 pi L_m/R_m), ~80 Hz in Section 5) and the fit would buy that
  back by biasing R_m and L_m up (measured: L_m +43 % at 1 % voltage noise).  A run-up's
  input is piecewise constant or linear (steps, ramps, holds), so it is denoised by total
  variation (:func:`total_variation_denoise`, which keeps steps sharp, flattens noise on
  holds and turns ramps into fine staircases);
* :func:`local_estimate` -- value and rate of a channel at an instant from a local
  quadratic regression: the starting guess of each segment's initial state.

All functions take plain arrays (time in s, values in the channel's SI unit).
"""
from __future__ import annotations

import math

import numpy as np

from ..physics.compile import kernel

__all__ = ["total_variation_denoise", "noise_level", "condition_input", "local_estimate",
           "INPUT_SMOOTHING"]

#: total-variation weight of :func:`condition_input` in units of the input's noise sigma
INPUT_SMOOTHING = 30.0

_MAD = 1.482602218505602  # sigma / MAD of a Gaussian


@kernel
def total_variation_denoise(y, lam):
    """Exact 1-D total-variation denoising (Condat's direct algorithm, 2013).

    Minimises ``0.5 sum (x_k - y_k)^2 + lam sum |x_{k+1} - x_k|`` over ``x`` in linear
    time (typically).  The result is piecewise constant: steps of the input survive
    (shrunk by ~lam / piece length), noise on a hold is flattened.

    Parameters
    ----------
    y : ndarray of float64
        Samples, in their own unit.
    lam : float
        Weight of the total variation, in the unit of ``y`` (0 returns ``y``).

    Returns
    -------
    ndarray
        The denoised samples.
    """
    n = y.size
    x = np.empty(n)
    if n == 0:
        return x
    k = 0
    k0 = 0
    kminus = 0
    kplus = 0
    umin = lam
    umax = -lam
    vmin = y[0] - lam
    vmax = y[0] + lam
    while True:
        # the right end: close the open piece(s) with the boundary condition u_n = 0
        while k == n - 1:
            if umin < 0.0:
                while True:
                    x[k0] = vmin
                    k0 += 1
                    if k0 > kminus:
                        break
                k = k0
                kminus = k0
                vmin = y[k]
                umin = lam
                umax = vmin + umin - vmax
            elif umax > 0.0:
                while True:
                    x[k0] = vmax
                    k0 += 1
                    if k0 > kplus:
                        break
                k = k0
                kplus = k0
                vmax = y[k]
                umax = -lam
                umin = vmax + umax - vmin
            else:
                vmin += umin / (k - k0 + 1)
                while True:
                    x[k0] = vmin
                    k0 += 1
                    if k0 > k:
                        break
                return x
        umin += y[k + 1] - vmin
        if umin < -lam:  # the piece's value is too high: a downward jump
            while True:
                x[k0] = vmin
                k0 += 1
                if k0 > kminus:
                    break
            k = k0
            kminus = k0
            kplus = k0
            vmin = y[k]
            vmax = vmin + 2.0 * lam
            umin = lam
            umax = -lam
            continue
        umax += y[k + 1] - vmax
        if umax > lam:  # too low: an upward jump
            while True:
                x[k0] = vmax
                k0 += 1
                if k0 > kplus:
                    break
            k = k0
            kminus = k0
            kplus = k0
            vmax = y[k]
            vmin = vmax - 2.0 * lam
            umin = lam
            umax = -lam
            continue
        k += 1
        if umin >= lam:
            kminus = k
            vmin += (umin - lam) / (k - k0 + 1)
            umin = lam
        if umax <= -lam:
            kplus = k
            vmax += (umax + lam) / (k - k0 + 1)
            umax = -lam


def noise_level(values, order: int = 1) -> float:
    """Robust standard deviation of the white noise on ``values``.

    The ``order``-th finite difference of white noise of variance sigma^2 has variance
    ``binom(2 order, order) sigma^2``, while a smooth signal's differences are small;
    the median absolute deviation of the differences (about their median) ignores the
    few large ones at steps and fast transients.

    Parameters
    ----------
    values : array_like
        Samples of one channel (any unit; uniform or uneven stamps).
    order : int
        Difference order: 1 for a piecewise-constant input, 4 for a channel that
        oscillates (a whirl at 15-30 Hz sampled at 500 Hz).

    Returns
    -------
    float
        sigma in the unit of ``values`` (0 for fewer than ``order + 2`` samples).
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < order + 2:
        return 0.0
    d = np.diff(v, n=order)
    mad = float(np.median(np.abs(d - np.median(d))))
    return _MAD * mad / math.sqrt(math.comb(2 * order, order))


def condition_input(values, noise: float, strength: float = INPUT_SMOOTHING) -> np.ndarray:
    """The drive input the model is driven with: ``values`` without their sensor noise.

    Total-variation denoising with weight ``strength * noise``: holds come out flat
    (their noise averaged over the hold), steps stay where they were, and ramps come out
    as fine staircases.  Measured on 10,000 samples with 0.6 V of noise, residual input
    error (RMS) at the default strength: a 60 V hold 0.014 V, steps 60/30/90 V 0.034 V,
    a 50 V/s ramp 0.09 V, a 5 V/s ramp 0.14 V (refitting each flat piece by a line was
    worse everywhere: 0.04-0.31 V).  A noise-free input (``noise`` = 0) is returned
    unchanged.

    Parameters
    ----------
    values : array_like
        Recorded terminal voltage in V (or torque in N·m), in time order.
    noise : float
        Its noise sigma (:func:`noise_level`), same unit.
    strength : float
        Total-variation weight in units of ``noise``.

    Returns
    -------
    ndarray
        Conditioned samples at the same instants.
    """
    v = np.ascontiguousarray(values, dtype=np.float64)
    if not noise > 0.0 or v.size < 3:
        return v.copy()
    return total_variation_denoise(v, float(strength * noise))


def local_estimate(time, values, at: float, half_width: float, order: int = 2) -> tuple[float, float]:
    """Value and rate of a sampled signal at ``at`` from a local polynomial regression.

    Parameters
    ----------
    time, values : array_like
        Sorted sample times in s and the samples (finite).
    at : float
        Instant in s.
    half_width : float
        Samples within ``at +- half_width`` s are used (at least ``order + 2``, the
        nearest ones, if fewer lie inside).
    order : int
        Polynomial order (2: quadratic).

    Returns
    -------
    (value, rate) : (float, float)
        In the unit of ``values`` and that unit per s; NaN without samples.
    """
    t = np.asarray(time, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    if t.size == 0:
        return math.nan, math.nan
    lo = int(np.searchsorted(t, at - half_width, "left"))
    hi = int(np.searchsorted(t, at + half_width, "right"))
    need = order + 2
    if hi - lo < need:
        centre = int(np.clip(np.searchsorted(t, at), 0, t.size - 1))
        lo = max(0, centre - need // 2)
        hi = min(t.size, lo + need)
        lo = max(0, hi - need)
    tt = t[lo:hi] - at
    if tt.size == 1:
        return float(y[lo]), 0.0
    deg = min(order, tt.size - 1)
    scale = max(float(np.max(np.abs(tt))), 1e-12)
    coef = np.linalg.lstsq(np.vander(tt / scale, deg + 1, increasing=True), y[lo:hi], rcond=None)[0]
    rate = coef[1] / scale if deg >= 1 else 0.0
    return float(coef[0]), float(rate)
