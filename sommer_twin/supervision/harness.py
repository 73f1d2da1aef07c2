"""Supervised and open-loop runs without ROS: plant, detector and supervisor in one loop.

The timing is the node graph's (README, "Supervised lockstep"): every control period P
(``control_period``) the detector takes the samples up to the control instant t_c, the
supervisor decides, and its command takes effect at t_c + P -- the instant at which the
motor node, in supervised mode, waits for the supervisor's status of t_c.  The plant is
the monolithic kernel (:class:`~.plant.MonolithicPlant`), the reference solution the
node set matches to <= 0.06 %; ``sommer-twin supervise`` runs the same logic as ROS
nodes.  Speeds rad/s, commands V (or N·m), energy J, times s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..cosim.voltage import SupplyLimits
from .detector import CaptureDetector, DetectorSettings
from .plant import MonolithicPlant
from .supervisor import Supervisor, SupervisorSettings

__all__ = ["SupervisedRun", "run_supervised", "run_open_loop", "outcome_of"]


@dataclass
class SupervisedRun:
    """The result of one run (supervised or open loop)."""

    scenario: str
    target: float | None
    outcome: str                 #: "reached", "refused", "failed" (or "not reached" for open loop)
    reason: str
    final_mean_speed: float      #: rad/s over the last 2 s
    time_to_target: float | None  #: s from the target's arrival to settling within tolerance
    peak_whirl: float            #: m or rad, after the target's arrival
    energy_j: float              #: J drawn from the supply
    plan: list = field(default_factory=list)        #: (time, mode, plan, reason)
    detections: list = field(default_factory=list)  #: CaptureStatus transitions
    diverged: bool = False
    time: np.ndarray = field(default=None, repr=False)
    speed: np.ndarray = field(default=None, repr=False)
    whirl: np.ndarray = field(default=None, repr=False)
    command: np.ndarray = field(default=None, repr=False)
    status_log: list = field(default_factory=list, repr=False)  #: (t, state, kind, zone, mode)

    def to_dict(self) -> dict:
        def clean(x):
            return None if isinstance(x, float) and not math.isfinite(x) else x

        return {
            "scenario": self.scenario, "target_rad_s": self.target, "outcome": self.outcome, "reason": self.reason,
            "final_mean_speed_rad_s": clean(self.final_mean_speed), "time_to_target_s": self.time_to_target,
            "peak_whirl": clean(self.peak_whirl), "energy_j": clean(self.energy_j),
            "plan": [{"time_s": t, "mode": m, "plan": p, "reason": r} for t, m, p, r in self.plan],
            "detections": [{"time_s": d.time, "state": d.state, "kind": d.kind, "zone": d.zone,
                            "zone_low_rad_s": clean(d.zone_low), "zone_high_rad_s": clean(d.zone_high),
                            "reason": d.reason} for d in self.detections],
            "diverged": self.diverged,
        }


def _settle_time(t, w, target, tol, start):
    """First time after ``start`` from which the speed stays within ``tol`` of ``target``."""
    sel = t >= start
    t, w = t[sel], w[sel]
    if not t.size:
        return None
    out = np.abs(w - target) > tol
    if out[-1]:
        return None
    bad = np.nonzero(out)[0]
    return float(t[bad[-1] + 1] if bad.size else t[0])


def outcome_of(t, w, target, tol_fraction=0.01, start=0.0, window=2.0):
    """(reached?, final mean speed, settle time) of a run's speed record against a target."""
    last = t >= t[-1] - window
    mean = float(np.mean(w[last]))
    tol = max(tol_fraction * target, 0.5)
    settle = _settle_time(t, w, target, tol, start)
    return abs(mean - target) <= tol and settle is not None, mean, settle


def run_supervised(scenario, target: float | None, duration: float, target_time: float = 0.0,
                   initial_command: float | None = None, exchange_rate_hz: float = 1000.0,
                   control_period: float = 0.02, noise: float = 0.0, seed: int = 0,
                   limits: SupplyLimits | None = None, detector: DetectorSettings | None = None,
                   supervisor: SupervisorSettings | None = None, events=(),
                   plan_windows: dict | None = None) -> SupervisedRun:
    """Run plant + detector + supervisor for ``duration`` s.

    Parameters
    ----------
    target : float or None
        Speed target (rad/s) published at ``target_time`` (None: detection only).
    initial_command : float, optional
        Command applied from t = 0 (default: the scenario's ``input.command``, or 0 V
        when a target is given).
    noise : float
        1-sigma multiplicative noise on the speeds and whirl fed to the detector.
    events : sequence of (time, command)
        Commands from "someone else" (a tool) at given times, e.g. a voltage dip.
    plan_windows : dict, optional
        Escape windows by zone name to plan with instead of the scanned ones (to test
        the supervisor's retries on a wrong plan).
    """
    limits = limits or SupplyLimits()
    plant = MonolithicPlant(scenario, exchange_rate_hz, limits)
    n = int(round(control_period / plant.clock.step))
    if n < 1 or abs(n * plant.clock.step - control_period) > 1e-9:
        raise ValueError(f"control_period {control_period} s must be a whole number of exchanges")
    u0 = initial_command if initial_command is not None else (0.0 if target is not None else scenario.command)
    plant.supply.schedule([0.0], [u0])
    plant._applied = plant.supply.start(0.0)
    plant.first_block.command[:] = plant._applied
    det = CaptureDetector(scenario, plant.clock.step, detector)
    sup_settings = supervisor or SupervisorSettings(max_voltage=limits.max_voltage,
                                                    max_slew_v_per_s=limits.max_slew_v_per_s)
    sup = Supervisor(scenario, sup_settings, det.zones)
    if plan_windows:
        sup._windows.update(plan_windows)
    rng = np.random.default_rng(seed)
    status = det.update(plant.first_block.noisy(noise, rng))
    pending = None
    target_sent = target is None
    events = sorted(events)
    log = []
    while plant.time < duration - 1e-9 and not plant.diverged:
        now = plant.time
        if not target_sent and now >= target_time - 1e-9:
            sup.set_target(target)
            target_sent = True
        cmd = sup.tick(now, status, plant._applied) if target_sent and target is not None else None
        log.append((now, status.state, status.kind, status.zone, sup.status.mode))
        block = plant.advance(n)
        if pending is not None:  # the command decided at t_c takes effect at t_c + P
            plant.supply.profile(list(pending.points), "supervisor", plant.time)
        while events and events[0][0] <= plant.time + 1e-9:
            plant.supply.command(events.pop(0)[1], "tool", plant.time)
        pending = cmd
        status = det.update(block.noisy(noise, rng))
    t, w, a, u, p = plant.record.arrays()
    st = sup.status
    if target is None:
        outcome, reason, settle = "", "", None
        mean = float(np.mean(w[t >= t[-1] - 2.0]))
    else:
        reached, mean, settle = outcome_of(t, w, st.goal if math.isfinite(st.goal) else target,
                                           sup.settings.speed_tolerance, target_time)
        if st.outcome == "refused":
            outcome = "refused"
        elif st.outcome == "failed":
            outcome = "failed"
        elif reached and abs(mean - target) <= max(sup.settings.speed_tolerance * target, 0.5):
            outcome = "reached"
        else:
            outcome = "failed"
        reason = st.reason
    after = t >= target_time
    return SupervisedRun(scenario.name, target, outcome, reason, mean,
                         None if settle is None else settle - target_time,
                         float(np.max(a[after])) if np.any(after) else math.nan, plant.energy,
                         list(sup.history), list(det.transitions), plant.diverged, t, w, a, u, log)


def run_open_loop(scenario, profile_points, duration: float, target: float, start: float = 0.0,
                  exchange_rate_hz: float = 1000.0, limits: SupplyLimits | None = None,
                  initial_command: float = 0.0, noise: float = 0.0, control_period: float = 0.02) -> SupervisedRun:
    """An open-loop alternative: the profile ``[t0, v0, ...]`` (absolute s) applied as is,
    judged against ``target`` (rad/s) with the detector watching."""
    limits = limits or SupplyLimits()
    plant = MonolithicPlant(scenario, exchange_rate_hz, limits)
    plant.supply.schedule([0.0], [initial_command])
    plant._applied = plant.supply.start(0.0)
    plant.first_block.command[:] = plant._applied
    det = CaptureDetector(scenario, plant.clock.step)
    det.update(plant.first_block)
    n = int(round(control_period / plant.clock.step))
    applied = False
    rng = np.random.default_rng(0)
    while plant.time < duration - 1e-9 and not plant.diverged:
        if not applied and plant.time >= start - 1e-9:
            pts = list(profile_points)
            plant.supply.schedule(pts[0::2], pts[1::2])
            applied = True
        det.update(plant.advance(n).noisy(noise, rng))
    t, w, a, u, p = plant.record.arrays()
    reached, mean, settle = outcome_of(t, w, target, 0.01, start)
    after = t >= start
    return SupervisedRun(scenario.name, target, "reached" if reached else "not reached", "", mean,
                         None if settle is None else settle - start,
                         float(np.max(a[after])) if np.any(after) else math.nan, plant.energy,
                         [], list(det.transitions), plant.diverged, t, w, a, u)
