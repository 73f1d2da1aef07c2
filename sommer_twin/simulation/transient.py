"""Monolithic transient simulation of a scenario and its summary.

:func:`simulate` integrates structure + drive with the compiled RK4 kernel of
:mod:`sommer_twin.physics.integrator` and returns a :class:`TransientResult`, which
knows its summary (mean speed, whirl amplitude, captured or escaped, escape time) and
how to plot itself.

Captured or escaped is decided by the one capture rule of
:mod:`sommer_twin.simulation.capture`.  The escape time is the first time the smoothed
speed reaches ``capture_ratio`` times its final mean.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..physics.integrator import STATUS_NONFINITE
from ..physics.motor import drive_array
from ..physics.parameter_set import ParameterError
from .capture import CaptureRule
from .profiles import InputProfile
from .scenario import Scenario

__all__ = ["simulate", "TransientResult", "TransientSummary"]


@dataclass(frozen=True)
class TransientSummary:
    """Headline numbers of one transient (SI units)."""

    scenario: str
    command_kind: str
    final_command: float
    duration: float
    mean_speed: float  #: rad/s, reported speed averaged over the final window
    speed_ripple: float  #: rad/s, peak-to-peak of the smoothed speed in the window
    whirl_amplitude: float  #: m (or rad for twist), max over the final window
    peak_whirl: float  #: m (or rad), max over the whole run
    vibration_free_speed: float  #: rad/s
    speed_ratio: float
    captured: bool
    escape_time: float | None  #: s, None when captured
    diverged: bool = False
    message: str = ""

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d

    def text(self) -> str:
        unit = "V" if self.command_kind == "voltage" else "N·m"
        state = "CAPTURED" if self.captured else "escaped"
        lines = [
            f"scenario {self.scenario}: {self.command_kind} {self.final_command:g} {unit}, {self.duration:g} s",
            f"  mean speed        {self.mean_speed:10.3f} rad/s  (vibration-free {self.vibration_free_speed:.3f}, ratio {self.speed_ratio:.3f})",
            f"  whirl amplitude   {self.whirl_amplitude:10.4g}  (peak over run {self.peak_whirl:.4g})",
            f"  state             {state}"
            + ("" if self.escape_time is None else f", escape at {self.escape_time:.2f} s"),
        ]
        if self.diverged:
            lines.append(f"  DIVERGED: {self.message}")
        return "\n".join(lines)


@dataclass
class TransientResult:
    """Recorded trajectory of one monolithic transient.

    ``states`` has one column per name in ``scenario.state_names`` (structure states,
    then armature current in A); ``command`` is V (or N·m), torques in N·m.
    """

    scenario: Scenario
    profile: InputProfile
    time: np.ndarray
    states: np.ndarray
    command: np.ndarray
    drive_torque: np.ndarray
    load_torque: np.ndarray
    status: int = 0
    window: float | None = None
    _summary: TransientSummary | None = field(default=None, repr=False)

    def state(self, name: str) -> np.ndarray:
        return self.states[:, self.scenario.state_names.index(name)]

    @property
    def spin_speed(self) -> np.ndarray:
        """Drive-shaft speed in rad/s."""
        return self.states[:, self.scenario.model.spin_index]

    @property
    def reported_speed(self) -> np.ndarray:
        """The speed the chapter reports (output shaft for the Cardan line), rad/s."""
        return self.states[:, self.scenario.model.reported_speed_index]

    @property
    def armature_current(self) -> np.ndarray:
        return self.states[:, -1]

    @property
    def whirl_amplitude(self) -> np.ndarray:
        """Whirl radius sqrt(x^2 + y^2) in m, or |twist| in rad for the Cardan line."""
        return self.scenario.model.whirl_magnitude(self.states[:, :self.scenario.model.n_states])

    def smoothed_speed(self, span: float = 0.5) -> np.ndarray:
        """Reported speed under a centred moving average of ``span`` s."""
        dt = self.time[1] - self.time[0] if self.time.size > 1 else 1.0
        n = max(1, int(round(span / dt)))
        w = self.reported_speed
        if n == 1 or w.size < n:
            return w.copy()
        kernel = np.ones(n) / n
        pad = np.pad(w, (n // 2, n - 1 - n // 2), mode="edge")
        return np.convolve(pad, kernel, mode="valid")

    def summary(self) -> TransientSummary:
        if self._summary is None:
            self._summary = self._summarise()
        return self._summary

    def _summarise(self) -> TransientSummary:
        sc = self.scenario
        settings = sc.settings
        window = self.window if self.window is not None else min(settings.summary_window, 0.5 * self.time[-1])
        rule = CaptureRule(settings.capture_ratio, window)
        last = self.time >= self.time[-1] - window
        smooth = self.smoothed_speed()
        ripple = float(np.ptp(smooth[last]))
        amp = self.whirl_amplitude
        final_command = float(self.command[-1])
        verdict = rule.verdict(float(np.mean(self.reported_speed[last])), sc.vibration_free_speed(final_command))
        mean_speed, free, ratio, captured = (verdict.mean_speed, verdict.vibration_free_speed, verdict.speed_ratio,
                                             verdict.captured)
        diverged = self.status == STATUS_NONFINITE or float(np.max(amp)) > settings.whirl_limit
        escape_time = None
        if not captured and mean_speed > 0:
            above = np.nonzero(smooth >= settings.capture_ratio * mean_speed)[0]
            if above.size:
                escape_time = float(self.time[above[0]])
        message = ""
        if diverged:
            message = (
                "non-finite state" if self.status == STATUS_NONFINITE
                else f"whirl {float(np.max(amp)):.3g} beyond simulation.whirl_limit {settings.whirl_limit:g}"
            )
        return TransientSummary(
            scenario=sc.name,
            command_kind=sc.command_kind,
            final_command=final_command,
            duration=float(self.time[-1]),
            mean_speed=mean_speed,
            speed_ripple=ripple,
            whirl_amplitude=float(np.max(amp[last])),
            peak_whirl=float(np.max(amp)),
            vibration_free_speed=free,
            speed_ratio=ratio,
            captured=captured,
            escape_time=escape_time,
            diverged=bool(diverged),
            message=message,
        )

    def to_dict(self, samples: bool = False) -> dict:
        d = {"summary": self.summary().to_dict(), "profile": self.profile.to_dict()}
        if samples:
            d["time_s"] = self.time.tolist()
            d["reported_speed_rad_s"] = self.reported_speed.tolist()
            d["whirl_amplitude"] = self.whirl_amplitude.tolist()
            d["command"] = self.command.tolist()
        return d

    def plot(self, path, title: str | None = None):
        """Speed, whirl (or twist) and command versus time, saved to ``path`` (PNG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        sc = self.scenario
        fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
        ax = axes[0]
        ax.plot(self.time, self.spin_speed, lw=0.6, label="drive shaft")
        if sc.model.reported_speed_index != sc.model.spin_index:
            ax.plot(self.time, self.reported_speed, lw=0.8, label="output shaft")
        ax.set_ylabel("speed [rad/s]")
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
        ax = axes[1]
        idx = sc.model.whirl_index
        names = sc.model.whirl_names
        if len(idx) == 1:
            ax.plot(self.time, self.states[:, idx[0]], lw=0.5)
            ax.set_ylabel(f"{names[0]} [rad]")
        else:
            for j, name in zip(idx[:2], names[:2]):
                ax.plot(self.time, self.states[:, j], lw=0.4, label=name)
            ax.set_ylabel("whirl [m]")
            ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
        ax = axes[2]
        ax.plot(self.time, self.command, color="k", lw=0.8)
        ax.set_ylabel(f"{sc.command_kind} [{sc.command_unit}]")
        if sc.drive is not None:
            ax2 = ax.twinx()
            ax2.plot(self.time, self.armature_current, color="tab:red", lw=0.4)
            ax2.set_ylabel("current [A]", color="tab:red")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        s = self.summary()
        fig.suptitle(title or f"{sc.name}: {s.final_command:g} {sc.command_unit} -> "
                     f"{s.mean_speed:.2f} rad/s ({'captured' if s.captured else 'escaped'})")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path


def simulate(scenario: Scenario, profile: InputProfile | float | None = None,
             duration: float | None = None, time_step: float | None = None,
             window: float | None = None) -> TransientResult:
    """Integrate a scenario from its initial state under an input profile.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario (structure, drive, initial state, settings).
    profile : InputProfile or float, optional
        Command schedule (V, or N·m for a torque drive); a number is a step from rest
        at t = 0; default the scenario's ``input.command``.
    duration : float, optional
        Simulated time in s (default ``simulation.duration``).
    time_step : float, optional
        RK4 step in s (default ``simulation.time_step``).
    window : float, optional
        Summary window in s (default ``simulation.summary_window``).
    """
    if profile is None:
        profile = InputProfile.constant(scenario.command)
    elif not isinstance(profile, InputProfile):
        value = float(profile)
        if not math.isfinite(value):
            raise ParameterError(f"{scenario.command_kind} must be finite, got {profile!r}")
        profile = InputProfile.constant(value)
    peak = float(np.max(np.abs(profile.values)))
    if peak > scenario.settings.max_command:
        unit = "N·m" if scenario.drive is None else "V"
        raise ParameterError(f"{scenario.command_kind} {peak:g} {unit} is beyond simulation.max_command "
                             f"{scenario.settings.max_command:g} {unit} (not a physical input for this twin; "
                             f"--set simulation.max_command=... to allow it)")
    duration = scenario.settings.duration if duration is None else float(duration)
    dt = scenario.settings.time_step if time_step is None else float(time_step)
    if not (duration > 0 and math.isfinite(duration)):
        raise ParameterError(f"duration must be > 0 s, got {duration!r}")
    if not (dt > 0 and math.isfinite(dt)) or dt > duration:
        raise ParameterError(f"time step must be in (0, duration], got {dt!r}")
    n_steps = int(round(duration / dt))
    record_every = max(1, int(round(1.0 / (scenario.settings.record_rate_hz * dt))))
    run = scenario.model.kernels.run
    t, s, u, tq, ld, n, status = run(
        scenario.initial_state(), 0.0, dt, n_steps, record_every,
        profile.times, profile.values, scenario.structure.to_array(), drive_array(scenario.drive),
    )
    return TransientResult(
        scenario=scenario, profile=profile, time=t[:n], states=s[:n], command=u[:n],
        drive_torque=tq[:n], load_torque=ld[:n], status=int(status), window=window,
    )


def step_response_path(scenario: Scenario, commands, duration: float | None = None,
                       initial: dict | None = None) -> np.ndarray:
    """``(command, mean speed)`` rows of step transients from the scenario's initial state.

    The voltage-speed path of a coast-up (or, with ``initial`` overrides such as
    ``{"initial.spin_speed": 200}``, a coast-down) as the chapter draws it over the
    stability map (Figs. 25-26): one transient per command, mean reported speed in rad/s.
    """
    sc = scenario.replace(initial) if initial else scenario
    rows = [(float(c), simulate(sc, float(c), duration=duration).summary().mean_speed) for c in commands]
    return np.array(rows)
