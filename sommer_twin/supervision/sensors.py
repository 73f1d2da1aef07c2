"""What the detector measures of the plant: the sensors of a rig, not the twin's own state.

A rig's detector sees its machine through sensors: a tachometer per shaft, proximity
probes for the whirl, the drive's current and voltage transducers.  They are slower
than the twin's exchange, late by the acquisition and filtering, and noisy.
:class:`Sensors` turns the plant's exact samples (one :class:`~.detector.SampleBlock`
per control period, every exchange instant) into what the detector gets:

* **rate**: only the instants on the sensor grid (every ``m``-th exchange, with
  ``m = exchange rate / rate_hz`` a whole number);
* **delay**: at a control instant t_c the detector has the samples up to
  t_c - ``delay``; the rest arrive with the next period;
* **noise**: Gaussian noise on every measured channel -- terminal voltage, armature
  current, spin speeds and whirl coordinates -- drawn from one seeded generator, so a run
  is reproducible and the ROS node (which feeds the same blocks in the same order)
  measures the same values.  By default *additive*, the rig bags' model
  (:mod:`sommer_twin.calibration.rig`, and the stand-in's
  :class:`~.standin.RigSensors`): 1-sigma = ``noise`` x the channel's running RMS
  (:class:`RunningRms`, over every sample measured so far), so a whirl that has died out
  still reads as the probe's noise floor; *multiplicative* (``noise_model``), 1-sigma =
  ``noise`` x the reading, as an option -- it vanishes with the signal.

There is no torque channel: a rig measures current, not electromagnetic torque; the
detector estimates the torque from the current with its own (model) drive constants.

Times s, rates Hz, voltage V (N·m for a torque drive), current A, speeds rad/s, whirl
m or rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.parameter_set import ParameterError
from .detector import SampleBlock

__all__ = ["SensorSettings", "Sensors", "RunningRms", "NOISE_MODELS"]

#: how the noise scales: with each channel's running RMS (default) or with the reading
NOISE_MODELS = ("additive", "multiplicative")


@dataclass(frozen=True)
class SensorSettings:
    """The sensors between the plant and the detector.

    Attributes
    ----------
    noise : float
        1-sigma noise on voltage, current, speeds and whirl as a fraction (0: exact): of
        each channel's running RMS (``noise_model`` "additive") or of the reading
        ("multiplicative").
    rate_hz : float
        Sample rate in Hz; 0 means every exchange instant (the exchange rate).
    delay : float
        Measurement delay in s: a sample of time t reaches the detector at t + delay.
    seed : int
        Seed of the noise generator.
    noise_model : str
        "additive" (default: a rig's sensors, the rig bags' model) or "multiplicative".
    """

    noise: float = 0.0
    rate_hz: float = 0.0
    delay: float = 0.0
    seed: int = 0
    noise_model: str = "additive"

    def __post_init__(self):
        if not (math.isfinite(self.noise) and 0.0 <= self.noise < 0.5):
            raise ParameterError(f"sensor noise must be a fraction in [0, 0.5), got {self.noise!r}")
        if self.noise_model not in NOISE_MODELS:
            raise ParameterError(f"sensor noise model must be one of {', '.join(NOISE_MODELS)}, got "
                                 f"{self.noise_model!r}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz >= 0.0):
            raise ParameterError(f"sensor rate must be >= 0 Hz (0: the exchange rate), got {self.rate_hz!r}")
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise ParameterError(f"measurement delay must be >= 0 s, got {self.delay!r}")

    @property
    def ideal(self) -> bool:
        return self.noise == 0.0 and self.rate_hz == 0.0 and self.delay == 0.0

    def describe(self) -> str:
        parts = [f"{self.noise:.3g} {self.noise_model} noise" if self.noise else "no noise",
                 f"{self.rate_hz:g} Hz" if self.rate_hz else "every exchange",
                 f"{self.delay * 1e3:g} ms delay" if self.delay else "no delay"]
        return ", ".join(parts)

    def to_dict(self) -> dict:
        out = {"noise": self.noise, "rate_hz": self.rate_hz, "delay_s": self.delay, "seed": self.seed}
        if self.noise:  # the model of no noise is no model
            out["noise_model"] = self.noise_model
        return out


class RunningRms:
    """The running RMS of one channel's columns, and additive noise scaled by it.

    The rig's model (the rig bags', :mod:`sommer_twin.calibration.rig`, and the stand-in's
    sensors, :class:`~.standin.RigSensors`): each call adds the samples ``values`` (one
    row per sample; a 1-D array is one column) to the column sums of squares, then returns
    them with Gaussian noise of 1-sigma ``fraction`` x each column's RMS over every sample
    so far -- except the ``absolute`` columns (angles), whose 1-sigma is ``fraction`` itself
    (rad).
    """

    def __init__(self):
        self._sumsq = None
        self._count = 0

    @property
    def rms(self):
        """Each column's RMS so far (None before any sample)."""
        return None if self._sumsq is None else np.sqrt(self._sumsq / self._count)

    def add_noise(self, values: np.ndarray, fraction: float, rng, absolute=()) -> np.ndarray:
        sq = np.sum(values * values, axis=0)
        self._sumsq = sq if self._sumsq is None else self._sumsq + sq
        self._count += values.shape[0]
        scale = fraction * self.rms
        for c in absolute:
            scale[c] = fraction
        return values + scale * rng.standard_normal(values.shape)


class Sensors:
    """Measure the plant's sample blocks (see the module docstring).

    Parameters
    ----------
    settings : SensorSettings
    exchange_step : float
        The plant's exchange interval h in s (the spacing of the blocks' rows).
    """

    def __init__(self, settings: SensorSettings | None, exchange_step: float):
        self.settings = settings or SensorSettings()
        self.h = float(exchange_step)
        rate = self.settings.rate_hz or 1.0 / self.h
        m = round(1.0 / (rate * self.h))
        if m < 1 or abs(m * rate * self.h - 1.0) > 1e-9:
            raise ParameterError(f"sensor rate {rate:g} Hz must divide the exchange rate {1.0 / self.h:g} Hz "
                                 f"(a whole number of exchanges per sample)")
        self.every = int(m)
        #: s between the detector's samples
        self.step = self.every * self.h
        self._rng = np.random.default_rng(self.settings.seed)
        self._pending: SampleBlock | None = None
        #: the running RMS of each channel (additive noise): voltage, current, speeds, whirl
        self._rms = tuple(RunningRms() for _ in range(4))

    def measure(self, block: SampleBlock) -> SampleBlock:
        """The samples of ``block`` (and earlier ones held back) that reach the detector by
        the block's last instant, on the sensor grid, with noise."""
        s = self.settings
        if s.ideal:
            return block
        k = np.rint(block.time / self.h).astype(np.int64)
        keep = (k % self.every) == 0
        on_grid = _rows(block, keep)
        pending = on_grid if self._pending is None else _concat(self._pending, on_grid)
        if not len(block):
            return _rows(pending, np.zeros(len(pending), dtype=bool))
        ready = pending.time <= block.time[-1] - s.delay + 1e-9 * self.h
        out, self._pending = _rows(pending, ready), _rows(pending, ~ready)
        if s.noise > 0 and len(out):
            out = self._noisy(out)
        return out

    def _noisy(self, b: SampleBlock) -> SampleBlock:
        f, rng = self.settings.noise, self._rng
        channels = (b.command, b.current, b.joint_speed, b.whirl)
        if self.settings.noise_model == "multiplicative":
            out = [x * (1.0 + f * rng.standard_normal(x.shape)) for x in channels]
        else:
            out = [rms.add_noise(x, f, rng) for rms, x in zip(self._rms, channels)]
        return SampleBlock(b.time, *out)


def _rows(b: SampleBlock, mask) -> SampleBlock:
    return SampleBlock(b.time[mask], b.command[mask], b.current[mask], b.joint_speed[mask], b.whirl[mask])


def _concat(a: SampleBlock, b: SampleBlock) -> SampleBlock:
    cat = np.concatenate
    return SampleBlock(cat([a.time, b.time]), cat([a.command, b.command]), cat([a.current, b.current]),
                       cat([a.joint_speed, b.joint_speed]), cat([a.whirl, b.whirl]))
