"""The evaluation suite of the detector and supervisor (``sommer-twin evaluate``).

Rows, each ``{"id", "scenario", "what", "expected", "measured", "pass"}``:

* **detection** -- every chapter capture flagged ``captured`` with the right kind and
  zone, within ``DETECTION_DELAY`` s of simulated time after the speed settles
  (:func:`settle_time`: it enters, for good, the band it ends in);
* **no false alarm** -- a slow approach below a critical speed, a fast ramp through a
  zone, the escape transient, 60 s at 80 rad/s in Section 5: never ``captured``;
* **control** -- the supervisor against two open-loop alternatives (one step to the hold
  command, and a slow ramp to it), with time to target, peak whirl and energy drawn;
* **recovery** -- from a rotor already captured in Section 5, the target is reached.

:func:`evaluate` runs it (optionally with measurement noise, at another exchange rate)
on the ROS-free loop of :mod:`.harness`.  Speeds rad/s, commands V (or N·m), energy J.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..simulation.scenario import load_scenario
from .harness import run_open_loop, run_supervised

__all__ = ["evaluate", "evaluate_all", "EvaluationRow", "DETECTION_DELAY", "CONFIGURATIONS", "table"]

#: s of simulated time a capture may take to be flagged after the speed settles
DETECTION_DELAY = 2.0


@dataclass
class EvaluationRow:
    id: str
    scenario: str
    what: str
    expected: str
    measured: str
    passed: bool
    figures: dict = None

    def to_dict(self) -> dict:
        return {"id": self.id, "scenario": self.scenario, "what": self.what, "expected": self.expected,
                "measured": self.measured, "pass": bool(self.passed), "figures": self.figures or {}}


def settle_time(t, w, band: float = 0.005, window: float = 5.0) -> float | None:
    """When the speed ``w`` enters, for good, the band it ends in: its final ``window`` s'
    mean +- the larger of ``band`` x the mean and 0.75 x the final peak-to-peak (a captured
    speed that keeps ringing, as in Zone B or at the third kind's threshold, has settled
    once it rings within its final range)."""
    last = t >= t[-1] - window
    mean = float(np.mean(w[last]))
    half = max(band * abs(mean), 0.75 * float(np.ptp(w[last])))
    out = np.abs(w - mean) > half
    if not out.any():
        return float(t[0])
    last = int(np.nonzero(out)[0][-1])
    return float(t[last + 1]) if last + 1 < t.size else None


#: (id, scenario, overrides, command, duration s, kind, zone, what)
DETECTIONS = [
    ("det_s3_1bw", "first_kind_lateral", [], 28.80, 80.0, "first", "1BW", "Section 3, 28.80 V step: captured below 1BW"),
    ("det_s3_1fw", "first_kind_lateral", [], 44.73, 100.0, "first", "1FW", "Section 3, 44.73 V step: captured below 1FW"),
    ("det_s4_zone_a", "first_kind_torsional", [], 474.0, 40.0, "first", "A", "Section 4, 474 N·m: captured in Zone A"),
    ("det_s4_zone_b", "first_kind_torsional", [], 540.0, 40.0, "first", "B", "Section 4, 540 N·m: captured in Zone B"),
    ("det_s5", "second_kind", [], 60.0, 20.0, "second", "parametric", "Section 5, 60 V: captured at the parametric bound"),
    ("det_s6_c60", "third_kind", [], 100.0, 20.0, "second", "parametric",
     "Section 6 c = 60, 100 V: captured at the parametric bound (never escapes)"),
    ("det_s6_c100", "third_kind_c100", [], 80.0, 40.0, "third", "permanent",
     "Section 6 c = 100, 80 V: permanently captured at the threshold"),
]

#: (id, scenario, overrides, profile [t0, v0, ...], duration, what)
FALSE_ALARMS = [
    ("fa_s3_slow_below_1bw", "first_kind_lateral", [], [0.0, 0.0, 120.0, 24.0], 180.0,
     "Section 3: slow ramp to 24 V, staying below 1BW"),
    ("fa_s5_fast_ramp", "second_kind", [], [0.0, 0.0, 0.5, 100.0], 10.0, "Section 5: ramp to 100 V in 0.5 s, through the zone"),
    ("fa_s5_escape", "second_kind", [], [0.0, 85.0], 12.0, "Section 5: the 85 V escape transient from rest"),
    ("fa_s5_80rad_s", "second_kind", [], [0.0, 40.0], 60.0, "Section 5: 60 s steady at 80 rad/s (40 V)"),
]

#: (id, scenario, overrides, target, duration, expected outcome, initial command, target time, what)
CONTROLS = [
    ("ctl_s5_130", "second_kind", [], 130.0, 40.0, "reached", None, 0.0, "Section 5: target 130 rad/s from rest"),
    ("ctl_s3_60", "first_kind_lateral", [], 60.0, 120.0, "reached", None, 0.0, "Section 3: target 60 rad/s (past 1BW)"),
    ("ctl_s3_80", "first_kind_lateral", [], 80.0, 150.0, "reached", None, 0.0, "Section 3: target 80 rad/s (past 1FW)"),
    ("ctl_s3_70", "first_kind_lateral", [], 70.0, 60.0, "refused", None, 0.0, "Section 3: target 70 rad/s, inside the 1FW band"),
    ("ctl_s6_c100_140", "third_kind_c100", [], 140.0, 40.0, "reached", None, 0.0,
     "Section 6 c = 100: target 140 rad/s (between the zone and the threshold)"),
    ("ctl_s6_c100_160", "third_kind_c100", [], 160.0, 30.0, "refused", None, 0.0,
     "Section 6 c = 100: target 160 rad/s, above the permanent threshold"),
    ("ctl_s6_c60_140", "third_kind", [], 140.0, 30.0, "refused", None, 0.0,
     "Section 6 c = 60: target 140 rad/s, above the permanent threshold"),
    ("ctl_s4_motor_230", "first_kind_torsional", ["drive.kind=motor"], 230.0, 80.0, "reached", None, 0.0,
     "Section 4, geared motor: target 230 rad/s, beyond Zone B"),
    ("rec_s5_captured_130", "second_kind", [], 130.0, 50.0, "reached", 60.0, 15.0,
     "Section 5: rotor captured at 60 V, then target 130 rad/s"),
]


def _fmt(x, unit="", digits=2):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}{unit}"


def _detection_rows(rate, noise):
    rows = []
    for id_, name, ov, cmd, dur, kind, zone, what in DETECTIONS:
        sc = load_scenario(name, ov)
        run = run_supervised(sc, None, dur, initial_command=cmd, exchange_rate_hz=rate, noise=noise)
        settle = settle_time(run.time, run.speed)
        flags = [d for d in run.detections if d.state == "captured"]
        final = run.detections[-1] if run.detections else None
        first = flags[0] if flags else None
        ok = (final is not None and final.state == "captured" and final.kind == kind and final.zone == zone
              and settle is not None and first is not None)
        delay = None
        if ok:
            # the capture that lasts: flagged within DETECTION_DELAY of the speed settling
            lasting = [d for d in flags if d.time >= (flags[-1].time if final.state == "captured" else 0)]
            delay = lasting[0].time - settle
            ok = delay <= DETECTION_DELAY
        measured = (f"{final.state if final else 'none'} {final.kind if final else ''} {final.zone if final else ''}"
                    f", flagged {_fmt(delay, ' s')} after settling at {_fmt(settle, ' s', 1)}").strip()
        rows.append(EvaluationRow(id_, name, what, f"captured {kind} {zone} within {DETECTION_DELAY:g} s", measured,
                                  ok, {"delay_s": delay, "settle_s": settle}))
    return rows


def _false_alarm_rows(rate, noise):
    rows = []
    for id_, name, ov, prof, dur, what in FALSE_ALARMS:
        sc = load_scenario(name, ov)
        run = run_open_loop(sc, prof, dur, target=1.0, exchange_rate_hz=rate, noise=noise)
        states = sorted({d.state for d in run.detections})
        ok = "captured" not in states
        rows.append(EvaluationRow(id_, name, what, "never captured",
                                  "states seen: " + (", ".join(states) if states else "none"), ok, {}))
    return rows


def _control_rows(rate, noise, compare=True):
    rows = []
    for id_, name, ov, target, dur, expect, u0, t0, what in CONTROLS:
        sc = load_scenario(name, ov)
        sup = run_supervised(sc, target, dur, target_time=t0, initial_command=u0, exchange_rate_hz=rate, noise=noise)
        from ..analyses.zones import predict_zones

        ok = sup.outcome == expect
        fig = {"supervised": _figures(sup)}
        measured = f"supervised {_verdict(sup)}"
        if compare:
            hold = predict_zones(sc).hold_command(target)
            ramp_time = max(20.0, 0.5 * dur)
            step = run_open_loop(sc, [t0, hold], dur, target, start=t0, exchange_rate_hz=rate,
                                 initial_command=u0 or 0.0)
            ramp = run_open_loop(sc, [t0, u0 or 0.0, t0 + ramp_time, hold], dur, target, start=t0,
                                 exchange_rate_hz=rate, initial_command=u0 or 0.0)
            fig.update({"step": _figures(step), "ramp": _figures(ramp), "hold_command": hold,
                        "ramp_time_s": ramp_time})
            measured += f"; step to {hold:.1f}: {_verdict(step)}; ramp over {ramp_time:g} s: {_verdict(ramp)}"
        rows.append(EvaluationRow(id_, name, what, f"{expect}", measured, ok, fig))
    return rows


def _verdict(run):
    return (f"{run.outcome} ({_fmt(run.final_mean_speed, ' rad/s')}, t {_fmt(run.time_to_target, ' s', 1)}, "
            f"whirl {run.peak_whirl:.3g}, {run.energy_j / 1e3:.1f} kJ)")


def _figures(run):
    return {"outcome": run.outcome, "final_mean_speed_rad_s": run.final_mean_speed,
            "time_to_target_s": run.time_to_target, "peak_whirl": run.peak_whirl, "energy_j": run.energy_j,
            "reason": run.reason}


def evaluate(exchange_rate_hz: float = 1000.0, noise: float = 0.0, groups=("detection", "false_alarm", "control"),
             suffix: str = "", compare: bool = True) -> list[EvaluationRow]:
    """Run the suite; returns its rows (ids get ``suffix``).  ``compare`` adds the
    open-loop alternatives to the control rows."""
    rows = []
    if "detection" in groups:
        rows += _detection_rows(exchange_rate_hz, noise)
    if "false_alarm" in groups:
        rows += _false_alarm_rows(exchange_rate_hz, noise)
    if "control" in groups:
        rows += _control_rows(exchange_rate_hz, noise, compare)
    for r in rows:
        r.id += suffix
    return rows


#: the configurations of the full suite: (suffix, exchange rate Hz, noise fraction, compare open loop)
CONFIGURATIONS = (("", 1000.0, 0.0, True), ("_noise", 1000.0, 0.01, False), ("_250hz", 250.0, 0.0, False))


def _run_configuration(args):
    suffix, rate, noise, compare = args
    return evaluate(rate, noise, suffix=suffix, compare=compare)


def evaluate_all(workers: int = 2) -> list[EvaluationRow]:
    """The suite at 1 kHz, with 1 % measurement noise, and at a 250 Hz exchange, the
    configurations in parallel processes (``workers``)."""
    if workers <= 1:
        return [r for c in CONFIGURATIONS for r in _run_configuration(c)]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        return [r for rows in pool.map(_run_configuration, CONFIGURATIONS) for r in rows]


def table(rows) -> str:
    """A plain-text table of the rows."""
    lines = [f"{'id':28s} {'pass':4s}  expected / measured"]
    for r in rows:
        lines.append(f"{r.id:28s} {'yes' if r.passed else 'NO':4s}  {r.expected} / {r.measured}")
    n = sum(r.passed for r in rows)
    lines.append(f"{n} of {len(rows)} rows pass")
    return "\n".join(lines)
