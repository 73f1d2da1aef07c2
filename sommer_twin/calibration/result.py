"""What a fit found (:class:`FitResult`): estimates, uncertainty, residuals, the fitted model.

A result prints itself (:meth:`FitResult.text`), serialises to the JSON of
``sommer-twin fit --json`` (:meth:`FitResult.to_dict`), plots measured against fitted
per channel with the residuals (:meth:`FitResult.plot`) and writes the fitted scenario
as a ROS 2 parameter file (:meth:`FitResult.write_scenario`) that ``--scenario PATH``,
the nodes' ``--params-file`` and the supervision take as their model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..simulation.scenario import SECTIONS, Scenario

__all__ = ["ParameterEstimate", "ChannelFit", "FitResult", "write_scenario_file", "RELATIVE_STD_LIMIT",
           "CORRELATION_LIMIT", "BIAS_PREFIX", "STATUS_TEXT"]

#: a parameter whose standard error exceeds this fraction of its value is not constrained
RELATIVE_STD_LIMIT = 0.5
#: two parameters correlated beyond this are not separated by the data
CORRELATION_LIMIT = 0.98
#: key of a channel's fitted offset: ``bias.armature_current``
BIAS_PREFIX = "bias."
#: how each solver status (:data:`~.solver.CONVERGED`, ...) reads in the text
STATUS_TEXT = {"converged": "converged", "stalled": "STALLED", "max_iterations": "NOT converged"}


@dataclass(frozen=True)
class ParameterEstimate:
    """One estimated key (its unit in ``unit``).

    ``std`` is the standard error: ``std_measurement`` (from the Jacobian at the
    optimum, scaled by the residual) and ``std_input`` (the recorded input's own noise
    carried through the model) combined in quadrature; NaN where the data do not
    constrain it (:func:`~.solver.parameter_covariance`).  A channel's offset has the key
    ``bias.<channel>``, its unit and an initial value of 0.
    """

    key: str
    value: float
    std: float
    initial: float
    unit: str
    std_measurement: float
    std_input: float

    @property
    def relative_std(self) -> float:
        return self.std / abs(self.value) if self.value != 0 else math.inf

    @property
    def constrained(self) -> bool:
        """The data determine it (a finite standard error)."""
        return math.isfinite(self.std)


@dataclass
class ChannelFit:
    """One channel: samples, the fitted model at them, and the noise sigma used (SI)."""

    name: str
    unit: str
    time: np.ndarray
    measured: np.ndarray
    fitted: np.ndarray
    sigma: float

    @property
    def residual_rms(self) -> float:
        return float(np.sqrt(np.mean((self.fitted - self.measured) ** 2))) if self.time.size else math.nan


def _yaml_number(v):
    if isinstance(v, bool):
        return v
    if isinstance(v, int):
        return float(v)  # ROS parameters of scenario keys are doubles
    return v


def write_scenario_file(path, values: dict, header: str = "") -> Path:
    """A scenario file (``/**: ros__parameters:``, sections in the scenario order) from
    flat dotted values; ``header`` becomes ``#`` comment lines.  No ROS needed."""
    import yaml

    tree: dict = {s: {} for s in SECTIONS}
    for key, value in values.items():
        section, _, name = key.partition(".")
        node = tree.setdefault(section, {})
        parts = name.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = _yaml_number(value)
    tree = {k: v for k, v in tree.items() if v}
    text = yaml.safe_dump({"/**": {"ros__parameters": tree}}, sort_keys=False, allow_unicode=True)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    path = Path(path)
    if path.parent != Path(""):
        path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(comment + text)
    return path


@dataclass
class FitResult:
    """The outcome of :func:`~sommer_twin.calibration.fit.fit` (SI units throughout).

    Attributes
    ----------
    scenario : Scenario
        The fitted model: the scenario with the estimates in place.
    parameters : list of ParameterEstimate
    offsets : list of ParameterEstimate
        The fitted channel offsets (``bias.<channel>``, in the channel's unit).
    correlation : ndarray (p + b, p + b)
        Correlation of the estimates, parameters then offsets (total covariance; NaN
        beside an estimate the data do not constrain).
    channels : list of ChannelFit
    converged : bool
        A real convergence: the cost stopped decreasing at a minimum.
    status : str
        ``converged``, ``stalled`` (no damped step lowers the cost although its gradient
        says the iterate is not a minimum) or ``max_iterations``.
    evaluations : int
        Model evaluations (every segment simulated once each).
    seconds : float
        Wall time of the fit.
    """

    scenario: Scenario
    bag: str
    window: tuple
    parameters: list
    correlation: np.ndarray
    channels: list
    converged: bool
    evaluations: int
    seconds: float
    iterations: int = 0
    message: str = ""
    segments: list = field(default_factory=list)  #: (start, end) s of each shooting segment
    segment_length: float = 0.0
    input_noise: float = 0.0
    input_unit: str = "V"
    input_draws: int = 0
    cost: float = math.nan
    degrees_of_freedom: int = 0
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    model_name: str = ""  #: the scenario fitted (before ``_fitted``)
    offsets: list = field(default_factory=list)
    status: str = ""

    def __post_init__(self):
        if not self.status:
            self.status = "converged" if self.converged else "max_iterations"

    @property
    def stalled(self) -> bool:
        return self.status == "stalled"

    @property
    def estimates(self) -> list:
        """Parameters, then offsets (the order of :attr:`correlation`)."""
        return list(self.parameters) + list(self.offsets)

    # -- figures -------------------------------------------------------------------------------
    def estimate(self, key: str) -> ParameterEstimate:
        """The estimate of a free key, or of an offset by ``bias.<channel>``."""
        for p in self.estimates:
            if p.key == key:
                return p
        raise KeyError(key)

    @property
    def residual_rms(self) -> dict:
        """Channel -> RMS of (fitted - measured), in the channel's unit."""
        return {c.name: c.residual_rms for c in self.channels}

    def to_dict(self) -> dict:
        keys = [p.key for p in self.estimates]
        return {
            "scenario": self.model_name,
            "fitted_scenario": self.scenario.name,
            "bag": self.bag,
            "window_s": list(self.window),
            "parameters": {p.key: {"value": p.value, "std": p.std, "initial": p.initial, "unit": p.unit,
                                   "std_measurement": p.std_measurement, "std_input": p.std_input}
                           for p in self.parameters},
            "offsets": {p.key[len(BIAS_PREFIX):]: {"value": p.value, "std": p.std, "unit": p.unit,
                                                   "std_measurement": p.std_measurement, "std_input": p.std_input}
                        for p in self.offsets},
            "correlation": {a: {b: float(self.correlation[i, j]) for j, b in enumerate(keys)}
                            for i, a in enumerate(keys)},
            "residual_rms": self.residual_rms,
            "noise": {c.name: c.sigma for c in self.channels},
            "units": {c.name: c.unit for c in self.channels},
            "samples": {c.name: int(c.time.size) for c in self.channels},
            "segments": len(self.segments),
            "segment_length_s": self.segment_length,
            "input_noise": self.input_noise,
            "converged": bool(self.converged),
            "stalled": self.stalled,
            "status": self.status,
            "message": self.message,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "seconds": self.seconds,
            "warnings": list(self.warnings),
        }

    def text(self) -> str:
        lines = [f"fit of {self.model_name} to {self.bag} ({self.window[0]:g}-{self.window[1]:g} s, "
                 f"{len(self.segments)} segment{'s' if len(self.segments) != 1 else ''})"]
        width = max(len(p.key) for p in self.estimates)
        for p in self.parameters:
            if p.constrained:
                lines.append(f"  {p.key:<{width}}  {p.value:12.6g} ± {p.std:.3g} {p.unit}  "
                             f"({p.relative_std * 100:.2g} %; started at {p.initial:g})")
            else:
                lines.append(f"  {p.key:<{width}}  {p.value:12.6g} ± NaN {p.unit}  (not constrained; started at "
                             f"{p.initial:g})")
        if self.offsets:
            lines.append("  offsets (measured = model + offset):")
            for p in self.offsets:
                std = f"{p.std:.3g}" if p.constrained else "NaN (not constrained)"
                lines.append(f"    {p.key:<{width}}  {p.value:+12.6g} ± {std} {p.unit}")
        if len(self.estimates) > 1:
            keys = [p.key for p in self.estimates]
            lines.append("  correlation:")
            for i, k in enumerate(keys):
                row = " ".join(f"{c:+.3f}" if math.isfinite(c) else "   NaN"
                               for c in (float(self.correlation[i, j]) for j in range(len(keys))))
                lines.append(f"    {k:<{width}}  {row}")
        lines.append("  residual rms (noise sigma used):")
        for c in self.channels:
            lines.append(f"    {c.name:<22} {c.residual_rms:10.4g} {c.unit}  ({c.sigma:.4g})")
        if self.input_noise > 0:
            how = (f"carried into the standard errors by {self.input_draws} draws" if self.input_draws
                   else "not in the standard errors: no draws")
            lines.append(f"  input noise {self.input_noise:.3g} {self.input_unit} ({how})")
        state = STATUS_TEXT.get(self.status, self.status)
        lines.append(f"  {state} ({self.message}) after {self.iterations} iterations, {self.evaluations} model "
                     f"evaluations, {self.seconds:.1f} s")
        lines += [f"  note: {n}" for n in self.notes]
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    # -- the fitted model ----------------------------------------------------------------------------
    def scenario_values(self) -> dict:
        """Flat dotted values of the fitted scenario."""
        values = dict(self.scenario.values)
        values["scenario.name"] = self.scenario.name
        return values

    def write_scenario(self, path) -> Path:
        """The fitted scenario as a ROS 2 parameter file (a scenario file)."""
        lines = [f"Scenario {self.scenario.name}: {self.model_name} fitted by sommer-twin fit to {self.bag}",
                 f"window {self.window[0]:g}-{self.window[1]:g} s; estimates (± standard error):"]
        for p in self.parameters:
            std = f"{p.std:.3g}" if p.constrained else "NaN (not constrained by the data)"
            lines.append(f"  {p.key} = {p.value:.8g} ± {std} {p.unit} (was {p.initial:g})")
        for p in self.offsets:  # the sensor's, not the machine's: not part of the scenario
            lines.append(f"  offset of {p.key[len(BIAS_PREFIX):]} (the rig's sensor, not in the model) = "
                         f"{p.value:+.6g} ± {p.std:.3g} {p.unit}")
        lines.append(f"fit {STATUS_TEXT.get(self.status, self.status)}: {self.message}")
        if self.warnings:
            lines += [f"warning: {w}" for w in self.warnings]
        lines.append("SI units throughout; loads with --scenario PATH and --ros-args --params-file PATH.")
        return write_scenario_file(path, self.scenario_values(), "\n".join(lines))

    # -- figure --------------------------------------------------------------------------------------
    def plot(self, path, max_points: int = 6000):
        """Measured against fitted per channel (left) and the residuals (right), PNG."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = len(self.channels)
        fig, axes = plt.subplots(n, 2, figsize=(12, 2.1 * n + 0.8), sharex=True, squeeze=False,
                                 gridspec_kw={"width_ratios": [3, 2]})
        for row, c in enumerate(self.channels):
            step = max(1, c.time.size // max_points)
            t, y, f = c.time[::step], c.measured[::step], c.fitted[::step]
            ax = axes[row, 0]
            ax.plot(t, y, ".", ms=1.0, color="0.55", label="measured")
            # the model is not drawn across gaps of the record
            if t.size > 2:
                gaps = np.flatnonzero(np.diff(t) > 10 * np.median(np.diff(t))) + 1
                tf, ff = np.insert(t, gaps, np.nan), np.insert(f, gaps, np.nan)
            else:
                tf, ff = t, f
            ax.plot(tf, ff, "-", lw=0.7, color="tab:blue", label="fitted")
            ax.set_ylabel(f"{c.name}\n[{c.unit}]", fontsize=8)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.legend(loc="best", fontsize=7, markerscale=6)
            ax = axes[row, 1]
            ax.plot(t, f - y, ".", ms=1.0, color="tab:red")
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set_title(f"residual, rms {c.residual_rms:.3g} (sigma {c.sigma:.3g})", fontsize=7)
            ax.grid(alpha=0.3)
            for a, _ in self.segments[1:]:
                axes[row, 0].axvline(a, color="0.85", lw=0.4, zorder=0)
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        est = ", ".join(f"{p.key.split('.')[-1]} {p.value:.4g}±{p.std:.2g}" for p in self.parameters)
        fig.suptitle(f"{self.model_name or self.scenario.name} fitted to {Path(self.bag).name}: {est}", fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        return path
