"""Calibration benchmark: a 4-parameter fit of a 70 s bag at 500 Hz (issue 16: <= 30 s here).

The bag: a Section 5 plant (k_m 0.55 instead of Table 5's 0.5, everything else the
model's) stepped to 60 V from rest, recorded at 500 Hz with 1 % noise on every field
(:func:`sommer_twin.calibration.rig.record_rig_bag`).  The fit: ``drive.torque_constant``,
``drive.resistance``, ``drive.inductance``, ``structure.spin_inertia`` from the nominal
scenario.

Prints the fit's wall time and model evaluations against a baseline measured in the same
run: one monolithic simulation of the bag's length (the same kernel, the recorded input
as its schedule).  Every JIT is warmed (a short fit) before anything is timed.  Figures
only: nothing is asserted.

Run: ``.venv/bin/python bench/bench_fit.py [--duration 70] [--rate 500] [--repeat 1]``.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sommer_twin.calibration.conditioning import condition_input, noise_level  # noqa: E402
from sommer_twin.calibration.fit import fit  # noqa: E402
from sommer_twin.calibration.problem import SegmentedModel, free_parameters  # noqa: E402
from sommer_twin.calibration.recorded import read_run  # noqa: E402
from sommer_twin.calibration.rig import RigRecipe, record_rig_bag  # noqa: E402
from sommer_twin.physics.motor import drive_array  # noqa: E402
from sommer_twin.simulation.scenario import load_scenario  # noqa: E402

FREE = ["drive.torque_constant", "drive.resistance", "drive.inductance", "structure.spin_inertia"]
TRUE = {"drive.torque_constant": 0.55, "drive.resistance": 5.0, "drive.inductance": 0.01,
        "structure.spin_inertia": 0.02}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=70.0, help="s recorded (default 70)")
    ap.add_argument("--rate", type=float, default=500.0, help="sample rate, Hz (default 500)")
    ap.add_argument("--repeat", type=int, default=1, help="fits timed (the best is reported)")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        recipe = RigRecipe("second_kind", ("drive.torque_constant=0.55",), (60.0,), args.duration, args.rate, 0.01)
        t0 = time.perf_counter()
        bag = record_rig_bag(Path(tmp) / "bench_fit", recipe)
        print(f"bag: {args.duration:g} s at {args.rate:g} Hz, 1 % noise, written in {time.perf_counter() - t0:.1f} s")

        # warm every JIT (kernels, total variation) on a short window of the same bag
        fit(bag, "second_kind", FREE, window=(0.0, 2.0), input_draws=2)

        # baseline: one simulation of the bag's length on the recorded input, conditioned and
        # compressed exactly as the fit's model evaluations get it
        run = read_run(bag)
        inp = run.channel("terminal_voltage")
        sc = load_scenario("second_kind")
        model = SegmentedModel(sc, free_parameters(sc, FREE[:1]), run,
                               condition_input(inp.values, noise_level(inp.values)), ["shaft_speed"],
                               {"shaft_speed": 1.0})
        sched_t, sched_v, _ = model.schedule(model.input_values)
        dt = sc.settings.time_step
        n_steps = int(round(args.duration / dt))
        best_sim = best_sim_cpu = np.inf
        for _ in range(5):
            t0, c0 = time.perf_counter(), time.process_time()
            sc.model.kernels.run(sc.initial_state(), 0.0, dt, n_steps, model.stride, sched_t, sched_v,
                                 sc.structure.to_array(), drive_array(sc.drive))
            best_sim = min(best_sim, time.perf_counter() - t0)
            best_sim_cpu = min(best_sim_cpu, time.process_time() - c0)
        print(f"baseline: one {args.duration:g} s simulation (dt {dt:g} s, {n_steps} RK4 steps, best of 5) "
              f"{best_sim * 1e3:.1f} ms wall, {best_sim_cpu * 1e3:.1f} ms CPU")

        best, best_cpu = None, np.inf
        for _ in range(max(1, args.repeat)):
            cpu = time.process_time()
            res = fit(bag, "second_kind", FREE)
            cpu = time.process_time() - cpu
            if best is None or res.seconds < best.seconds:
                best, best_cpu = res, cpu
    res = best
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"fit of {len(FREE)} parameters: {res.seconds:.1f} s wall ({best_cpu:.1f} s of CPU in this process; "
          f"load average {load:.1f} on {os.cpu_count()} cores), {res.evaluations} model evaluations, "
          f"{res.iterations} iterations, {len(res.segments)} segments, converged {res.converged}")
    per_eval = best_cpu / res.evaluations
    print(f"  = {best_cpu / best_sim_cpu:.0f}x the baseline's CPU time ({res.seconds / best_sim:.0f}x its wall time); "
          f"{per_eval * 1e3:.1f} ms of CPU per model evaluation = {per_eval / best_sim_cpu:.2f}x the baseline "
          "(the rest: Jacobian algebra, starting states, input-noise draws)")
    for p in res.parameters:
        t = TRUE[p.key]
        print(f"  {p.key:<24} {p.value:.6g} ± {p.std:.2g} (true {t:g}: {100 * (p.value / t - 1):+.3f} %, "
              f"{(p.value - t) / p.std:+.2f} std)")
    print(f"  issue 16 asks <= 30 s on 2 cores: {'met' if res.seconds <= 30 else 'NOT met'} "
          f"({res.seconds:.1f} s wall, {best_cpu:.1f} s CPU)")


if __name__ == "__main__":
    main()
