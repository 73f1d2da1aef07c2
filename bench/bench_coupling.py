"""Fidelity of the co-simulation couplings against the exchange rate (issue 25, items 1-2).

For each case -- the issue's table and the thresholds of ``tests/test_cosim.py`` (the same
scenarios, brackets and durations) -- the escape threshold (V, or N·m for the torque
drive) of

* the monolithic kernel (:func:`~sommer_twin.simulation.threshold.escape_threshold`,
  bisected to ``--tol`` of the threshold: the baseline, measured in this run), and
* the plain co-simulation loop (:func:`~sommer_twin.cosim.run.cosimulate`) at each
  exchange rate of ``--rates`` and in each coupling of
  :data:`~sommer_twin.cosim.steppers.COUPLINGS` (``extrapolated``: the drive torque
  extrapolated quadratically, today's default; ``armature``: the structure integrates
  the armature circuit under the extrapolated terminal voltage), bisected to the same
  relative tolerance between -3 % and +3 % of the monolithic value,

printed as the co-simulation's difference from the monolithic value, beside it; "lost"
when the co-simulation is captured at +3 % or escapes at -3 % (nothing to bisect).  A
co-simulation is first run at the two ends of the monolithic kernel's final bracket:
agreeing at both, its threshold is in the same bracket (marked ``*``: the difference is
below the tolerance) and needs no bisection of its own.

Then two figures of the same couplings:

* what ``motor/state``'s armature current is worth in the armature coupling, where the
  motor's own integration is a prediction from the extrapolated shaft speed: its RMS
  difference from the current the structure integrated (which is the monolithic
  kernel's under a constant voltage), per case and rate, over 20 s just above the
  threshold;
* the plain loop's speed (exchanges per wall second, simulated s per wall s; Section 5,
  60 V, 10,000 exchanges a measurement, warm: every kernel loaded and each coupling run
  once first), the couplings alternating (and which goes first), best of ``--repeat``,
  the ratio armature / extrapolated at each rate measured side by side.

Figures only: nothing is asserted.  The whole table takes 2-5 min on this machine (the
torque extrapolation's bisections, mostly); ``--quick`` bisects to 1e-3 at 1000 and 250 Hz
only (~1.5 min).

Run:  .venv/bin/python bench/bench_coupling.py [--quick] [--cases s5,zoneB] [--rates 1000,250]
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sommer_twin.cosim.run import cosimulate  # noqa: E402
from sommer_twin.cosim.steppers import COUPLINGS, ExchangeClock, MotorStepper, StructureStepper  # noqa: E402
from sommer_twin.simulation.scenario import load_scenario  # noqa: E402
from sommer_twin.simulation.threshold import escape_threshold  # noqa: E402

#: key -> (label, scenario, overrides, monolithic bracket, duration s): tests/test_cosim.py's THRESHOLDS
CASES = {
    "s5": ("Section 5", "second_kind", (), (82.0, 84.0), 40.0),
    "zoneA": ("Section 4 motor, Zone A", "first_kind_torsional", ("drive.kind=motor",), (1300.0, 1400.0), 60.0),
    "zoneB": ("Section 4 motor, Zone B", "first_kind_torsional", ("drive.kind=motor",), (2400.0, 2500.0), 60.0),
    "c100": ("Section 6, c = 100", "third_kind_c100", (), (68.5, 71.0), 40.0),
    "1fw": ("Section 3 1FW", "first_kind_lateral", (), (44.6, 44.9), 300.0),
    "torque": ("Section 4 torque, Zone B", "first_kind_torsional", (), (740.0, 790.0), 40.0),
}
#: the co-simulation's bisection bracket around the monolithic threshold (relative)
SPAN = 0.03


def monolithic(key: str, tol: float) -> tuple[float, float, float]:
    """(threshold, captured command, escaping command) of the monolithic kernel for case
    ``key``, bisected to ``tol`` relative (V, or N·m)."""
    _, name, overrides, (lo, hi), duration = CASES[key]
    sc = load_scenario(name, list(overrides))
    found = escape_threshold(sc, lo, hi, tol=lo * tol, duration=duration)
    return found.threshold, found.lower.command, found.upper.command


def cosimulated(key: str, reference: tuple, rate: float, coupling: str, tol: float):
    """``(threshold or None, same bracket, runs, wall s)``: the co-simulated escape
    threshold of case ``key`` within -SPAN..+SPAN of the monolithic ``reference``
    (threshold, captured, escaping command), bisected to ``tol`` relative; None when that
    bracket does not hold (lost); ``same bracket`` when the co-simulation agrees with the
    monolithic kernel at both ends of its final bracket (then the threshold returned is
    the monolithic one)."""
    _, name, overrides, _, duration = CASES[key]
    sc = load_scenario(name, list(overrides))
    start = time.perf_counter()
    seen = {}  # command -> captured: each transient runs once

    def captured(command: float) -> bool:
        if command not in seen:
            seen[command] = cosimulate(sc, command, duration=duration, exchange_rate_hz=rate,
                                       coupling=coupling).summary().captured
        return seen[command]

    threshold, below, above = reference
    at_below, at_above = captured(below), captured(above)
    if at_below and not at_above:
        return threshold, True, len(seen), time.perf_counter() - start
    lo, hi = threshold * (1 - SPAN), threshold * (1 + SPAN)
    if at_below and at_above:  # the co-simulation's threshold is above the monolithic bracket
        lo = above
    elif not at_below and not at_above:  # ... below it
        hi = below
    if not captured(lo) or captured(hi):
        return None, False, len(seen), time.perf_counter() - start
    while hi - lo > tol * lo:
        mid = 0.5 * (lo + hi)
        if captured(mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi), False, len(seen), time.perf_counter() - start


def _task(args):
    kind, payload = args
    if kind == "mono":
        key, tol = payload
        return ("mono", key), monolithic(key, tol)
    key, reference, rate, coupling, tol = payload
    return ("cosim", key, rate, coupling), cosimulated(key, reference, rate, coupling, tol)


def motor_current_error(key: str, command: float, rate: float, duration: float = 20.0) -> float:
    """RMS of motor/state's armature current (the motor's prediction) minus the
    structure's, relative to the RMS of the structure's, in the armature coupling."""
    _, name, overrides, _, _ = CASES[key]
    sc = load_scenario(name, list(overrides))
    clock = ExchangeClock.from_rate(rate)
    motor, rotor = MotorStepper(sc, clock), StructureStepper(sc, clock, coupling="armature")
    motor.supply.schedule([0.0], [command])
    m, r = motor.start(), rotor.start()
    predicted, integrated = [], []
    for k in range(int(round(duration * rate))):
        m, r = motor.step(k, r), rotor.step(k, m)
        predicted.append(m.current)
        integrated.append(r.armature_current)
    p, i = np.array(predicted), np.array(integrated)
    return float(np.sqrt(np.mean((p - i) ** 2)) / np.sqrt(np.mean(i ** 2)))


def loop_speed(rates, repeat: int, exchanges: int = 10_000) -> dict:
    """(rate, coupling) -> best exchanges per wall second of the plain loop, Section 5 at
    60 V, ``exchanges`` exchanges a measurement (10 s simulated at 1 kHz, 100 s at 100 Hz)."""
    sc = load_scenario("second_kind")
    for coupling in COUPLINGS:  # warm: kernels loaded, every path run once
        for rate in rates:
            cosimulate(sc, 60.0, duration=0.2, exchange_rate_hz=rate, coupling=coupling)
    best = {}
    for i in range(repeat):
        for rate in rates:
            # side by side, the couplings alternating, and which goes first too
            for coupling in (COUPLINGS if i % 2 == 0 else COUPLINGS[::-1]):
                t0 = time.perf_counter()
                cosimulate(sc, 60.0, duration=exchanges / rate, exchange_rate_hz=rate, coupling=coupling)
                wall = time.perf_counter() - t0
                best[rate, coupling] = max(best.get((rate, coupling), 0.0), exchanges / wall)
    return best


def _percent(found, reference) -> str:
    value, same = found[0], found[1]
    if value is None:
        return "lost (> ±3 %)"
    return "±0.000 % *" if same else f"{100.0 * (value / reference - 1.0):+.3f} %"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="bisect to 1e-3 at 1000 and 250 Hz only")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--rates", default=None, help="exchange rates in Hz (default 1000,500,250,100)")
    ap.add_argument("--tol", type=float, default=None, help="relative bisection tolerance (default 2e-5)")
    ap.add_argument("--repeat", type=int, default=None, help="speed measurements per figure (best of; default 5)")
    ap.add_argument("--workers", type=int, default=1, help="processes for the bisections (default 1: 2 shared cores)")
    args = ap.parse_args(argv)
    keys = [k for k in args.cases.split(",") if k]
    unknown = [k for k in keys if k not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {', '.join(unknown)}: known {', '.join(CASES)}")
    rates = [float(r) for r in (args.rates or ("1000,250" if args.quick else "1000,500,250,100")).split(",")]
    tol = args.tol if args.tol is not None else (1e-3 if args.quick else 2e-5)
    repeat = args.repeat if args.repeat is not None else (3 if args.quick else 5)
    start = time.perf_counter()

    pool = ProcessPoolExecutor(args.workers) if args.workers > 1 else None
    run_all = (lambda tasks: list(pool.map(_task, tasks))) if pool else (lambda tasks: [_task(t) for t in tasks])
    results = dict(run_all([("mono", (k, tol)) for k in keys]))
    mono = {k: results["mono", k] for k in keys}
    tasks = [("cosim", (k, mono[k], rate, c, tol)) for k in keys for c in COUPLINGS for rate in rates]
    mono_bracket, mono = mono, {k: v[0] for k, v in mono.items()}
    results.update(run_all(tasks))
    if pool:
        pool.shutdown()

    print(f"Escape threshold of the co-simulation against the monolithic kernel (bisected to {tol:g} relative; "
          f"the co-simulation between -{100 * SPAN:g} % and +{100 * SPAN:g} % of the monolithic value)\n")
    head = "| case | monolithic | coupling | " + " | ".join(f"{r:g} Hz" for r in rates) + " |"
    print(head)
    print("|" + "---|" * (3 + len(rates)))
    for k in keys:
        label, name, overrides, _, _ = CASES[k]
        unit = load_scenario(name, list(overrides)).command_unit
        for j, c in enumerate(COUPLINGS):
            cells = [_percent(results["cosim", k, r, c], mono[k]) for r in rates]
            first = f"| {label} | {mono[k]:.4f} {unit}" if j == 0 else "| | "
            print(f"{first} | {c} | " + " | ".join(cells) + " |")
    runs = sum(results["cosim", k, r, c][2] for k in keys for r in rates for c in COUPLINGS)
    wall = sum(results["cosim", k, r, c][3] for k in keys for r in rates for c in COUPLINGS)
    print(f"\n* in the monolithic kernel's own final bracket "
          + ", ".join(f"{CASES[k][0]} {mono_bracket[k][1]:.4f}-{mono_bracket[k][2]:.4f}" for k in keys)
          + f": the difference is below the tolerance\n({runs} co-simulated transients, {wall:.0f} s of their "
          f"wall time)\n")

    print("motor/state's armature current in the armature coupling (the motor's prediction from the extrapolated "
          "speed): RMS difference from the structure's current, 20 s at +0.5 % of the threshold\n")
    print("| case | " + " | ".join(f"{r:g} Hz" for r in rates) + " |")
    print("|" + "---|" * (1 + len(rates)))
    for k in keys:
        drive = load_scenario(CASES[k][1], list(CASES[k][2])).drive
        if drive is None or drive.inductance == 0.0:
            continue  # a torque source has no armature; the static circuit's current is algebraic
        cells = [f"{100.0 * motor_current_error(k, mono[k] * 1.005, r):.3g} %" for r in rates]
        print(f"| {CASES[k][0]} | " + " | ".join(cells) + " |")

    speed = loop_speed(rates, repeat)
    print(f"\nPlain co-simulation loop, Section 5 at 60 V, 10,000 exchanges, warm, best of {repeat} "
          f"(the couplings alternating):\n")
    print("| exchange rate | extrapolated | armature | armature / extrapolated |")
    print("|---|---:|---:|---:|")
    base = speed[rates[0], COUPLINGS[0]]
    for r in rates:
        e, a = speed[r, "extrapolated"], speed[r, "armature"]
        print(f"| {r:g} Hz | {e:,.0f} exchanges/s ({e / r:.0f}x real time) | {a:,.0f} exchanges/s "
              f"({a / r:.0f}x real time) | {a / e:.2f} |")
    if len(rates) > 1:
        print(f"\n(simulated s per wall s against extrapolated at {rates[0]:g} Hz: "
              + ", ".join(f"armature at {r:g} Hz {speed[r, 'armature'] / r / (base / rates[0]):.2f}x" for r in rates)
              + ")")
    print(f"\n{time.perf_counter() - start:.0f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
