"""Sweep benchmark: serial loop vs the embedded Dask cluster, per-task overhead, scaling.

    .venv/bin/python bench/bench_sweep.py [--duration 100] [--points 48] [--noop 2000]

1. A Section 5 outcome map (``input.command`` x ``structure.external_damping``, steps
   from rest of ``--duration`` s at the scenario's 2e-4 s step) run twice through
   :func:`~sommer_twin.sweep.run_sweep` -- serially in this process, then on a
   ``LocalCluster`` of one worker per core -- with the same store, progress and
   compaction.  Every JIT is warm before timing (this process and each worker have
   run a point); cluster start-up is reported apart.  Prints the ratio.
2. Per-task overhead of the cluster run: ``n_workers * T_cluster / M - T_serial / M``,
   in ms and as a share of a point's serial cost; and this process's CPU (client and,
   in a LocalCluster, the scheduler) per task.
3. Dask's own per-task overhead: ``--noop`` tasks that return at once, wall and
   client+scheduler CPU per task.
4. Scaling beyond this machine: the scheduler and the client handle tasks one at a
   time.  With Dask's own client+scheduler CPU per task (the no-op figure of item 3)
   plus the client's CPU per stored row, they sustain so many tasks per second; n
   workers with points of cost T ask for n / (k T) tasks per second (k points per
   task).  The modelled efficiency ``min(1, k T / (n (o_task + k o_row)))`` times the
   idle share of the last round gives the worker count at which a 10,000-point map
   drops below 80 %, for one point per task and for run_sweep's grouping, for this
   map's points and for escape-window points (measured too).  Worker-side overhead
   and network latency are left out (item 2 shows the former on this machine).

Figures only: nothing is asserted (benchmarks are not tests).
"""
from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sommer_twin.sweep import SweepSpec, read_results, run_sweep  # noqa: E402
from sommer_twin.sweep.runner import local_worker_environ, points_per_task  # noqa: E402
from sommer_twin.sweep.tasks import evaluate_point  # noqa: E402


def _noop(x):
    return x


def _values(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "worker")} for r in rows.to_pylist()]


def efficiency(n: int, point_s: float, task_s: float, row_s: float, k: int | None, m: int = 10_000) -> float:
    """Modelled efficiency of an m-point map on n workers.

    ``task_s``: client+scheduler CPU per Dask task; ``row_s``: client CPU per stored
    row; ``k``: points per task (None: the runner's rule for n workers; 0: the largest
    grouping leaving four tasks per worker, as ``--chunk`` can set).  The scheduler
    and client handle tasks one at a time, so they sustain 1 / (task_s + k row_s) tasks/s
    against the n / (k point_s) the workers ask for; the last round leaves workers idle.
    """
    if k is None:
        k = points_per_task(point_s, m, n)
    elif k == 0:  # the largest grouping that still leaves four tasks per worker (--chunk)
        k = max(1, m // (4 * n))
    tasks = math.ceil(m / k)
    handling = task_s + k * row_s
    scheduler = min(1.0, k * point_s / (n * handling)) if handling > 0 else 1.0
    tail = tasks / (n * math.ceil(tasks / n))
    return scheduler * tail


def workers_at(limit: float, point_s: float, task_s: float, row_s: float, k: int | None,
               m: int = 10_000) -> int:
    """Smallest worker count whose modelled efficiency is below ``limit``."""
    n = 1
    while efficiency(n, point_s, task_s, row_s, k, m) >= limit and n < 10 * m:
        n += 1
    return n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=100.0, help="simulated s per point (default 100)")
    ap.add_argument("--points", type=int, default=48, help="points of the map (8 x N/8, default 48)")
    ap.add_argument("--noop", type=int, default=2000, help="no-op tasks for Dask's own overhead")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="LocalCluster size (default: cores)")
    ap.add_argument("--repeat", type=int, default=3, help="serial/cluster pairs; the best of each is compared")
    args = ap.parse_args(argv)
    import dask
    from distributed import Client, LocalCluster

    n_v = 8
    n_c = max(1, args.points // n_v)
    spec = SweepSpec.create("second_kind", [f"input.command=60:95:{n_v}", f"structure.external_damping=40:120:{n_c}"],
                            "outcome", overrides=[f"simulation.duration={args.duration}"])
    m = spec.n_points
    first = spec.points()[0]
    evaluate_point(spec, first)  # warm this process
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    run_sweep(spec, tmp / "warm", workers=0, progress=False)  # and matplotlib, pyarrow

    t0 = time.perf_counter()
    with dask.config.set({"distributed.nanny.pre-spawn-environ": local_worker_environ()}):  # as run_sweep's own
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    client = Client(cluster, set_as_default=False)
    t_up = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        client.run(evaluate_point, spec, first)  # every worker loads the kernels from the disk cache
        t_warm = time.perf_counter() - t0
        serial_runs, cluster_runs = [], []
        for k in range(args.repeat):  # alternate, so that a busy spell on the machine hits both
            serial_runs.append(run_sweep(spec, tmp / f"serial{k}", workers=0, progress=False))
            cluster_runs.append(run_sweep(spec, tmp / f"cluster{k}", client=client, progress=False))
        serial = min(serial_runs, key=lambda r: r.compute_s)
        par = min(cluster_runs, key=lambda r: r.compute_s)
        t_serial, t_cluster, cpu_cluster = serial.compute_s, par.compute_s, par.process_cpu_s
        point_s = t_serial / m
        n_workers = len(client.scheduler_info()["workers"])
        tables = [_values(read_results(r.out_dir)) for r in serial_runs + cluster_runs]
        same = all(t == tables[0] for t in tables)
        in_task = sum(r["wall_time_s"] for r in read_results(par.out_dir).to_pylist())

        client.map(_noop, range(10), pure=False)  # warm the no-op path
        cpu0, t0 = time.process_time(), time.perf_counter()
        client.gather(client.map(_noop, range(args.noop), pure=False))
        t_noop = (time.perf_counter() - t0) / args.noop
        cpu_noop = (time.process_time() - cpu0) / args.noop

        # the client's cost of storing rows: a part file per as_completed batch, ~fixed cost
        # per file (c0) plus a marginal cost per row (c1); with many workers the batches
        # grow, so c1 is what the client must keep up with per point
        from sommer_twin.sweep.store import ResultStore

        rows = read_results(par.out_dir).to_pylist()
        store = ResultStore(tmp / "rows", spec)
        store.open()
        cost = {}
        for b in (1, 48):
            cpu0 = time.process_time()
            for _ in range(40):
                store.write(rows[:b])
            cost[b] = (time.process_time() - cpu0) / 40
        part_s = cost[1]
        row_s = max(0.0, (cost[48] - cost[1]) / 47)

        # an escape-window point (the reproduce map's c = 80 point, quick settings)
        ew = SweepSpec.create("second_kind", ["structure.external_damping=80:80:1"], "escape_windows",
                              overrides=["simulation.duration=20", "simulation.summary_window=5"],
                              command_range="55:120", scan_points=131, tolerance=0.05)
        row = evaluate_point(ew, ew.points()[0])
        ew_point_s = row["wall_time_s"]
    finally:
        client.close()
        cluster.close()

    overhead = n_workers * t_cluster / m - point_s
    per_task = cpu_cluster / m
    print(f"Section 5 outcome map: {m} points of {args.duration:g} s simulated "
          f"(point cost {1e3 * point_s:.1f} ms serial), {n_workers} workers on {os.cpu_count()} cores, "
          f"{par.points_per_task} points per task; best of {args.repeat}")
    print(f"  serial loop (run_sweep, workers=0)    : {t_serial:7.2f} s   (runs: "
          + ", ".join(f"{r.compute_s:.2f}" for r in serial_runs) + "; compaction, summary.json and PNG apart)")
    print(f"  LocalCluster ({n_workers} workers)              : {t_cluster:7.2f} s   (runs: "
          + ", ".join(f"{r.compute_s:.2f}" for r in cluster_runs)
          + f"; start-up {t_up:.2f} s and kernel load {t_warm:.2f} s apart)")
    print(f"  ratio serial / cluster                : {t_serial / t_cluster:7.2f} x  "
          f"(efficiency {100 * t_serial / t_cluster / n_workers:.0f} %; tables identical in all runs: {same})")
    print(f"  overhead per point on the cluster     : {1e3 * overhead:7.2f} ms = {100 * overhead / point_s:.1f} % "
          f"of a point: {1e3 * (in_task / m - point_s):.2f} ms slower points (CPU shared with client and "
          f"scheduler), {1e3 * (n_workers * t_cluster - in_task) / m:.2f} ms outside tasks")
    print(f"  client+scheduler CPU per point        : {1e3 * per_task:7.2f} ms  (Dask, store, progress)")
    print(f"Dask no-op tasks ({args.noop})")
    print(f"  wall per task                         : {1e3 * t_noop:7.2f} ms  ({1 / t_noop:.0f} tasks/s on "
          f"{n_workers} workers)")
    print(f"  client+scheduler CPU per task         : {1e3 * cpu_noop:7.2f} ms  "
          f"= {100 * cpu_noop / point_s:.1f} % of a point, {100 * cpu_noop / (par.points_per_task * point_s):.1f} % "
          f"of a {par.points_per_task}-point task")
    print(f"Scaling estimate, 10,000-point map: Dask's client+scheduler CPU per task {1e3 * cpu_noop:.2f} ms "
          f"(no-op tasks) + client CPU per stored row {1e3 * row_s:.3f} ms (a part file costs "
          f"{1e3 * part_s:.2f} ms, once per batch of results)")
    for label, cost in ((f"{args.duration:g} s outcome point", point_s), ("escape-window point", ew_point_s)):
        for k, policy in ((1, "1 point per task"), (None, "grouped as run_sweep does (~0.25 s tasks)"),
                          (0, "--chunk: 4 tasks per worker")):
            n80 = workers_at(0.8, cost, cpu_noop, row_s, k)
            e = ", ".join(f"E({n}) = {100 * efficiency(n, cost, cpu_noop, row_s, k):.0f} %" for n in (100, 1000))
            print(f"  {label:24s} T = {cost:6.3f} s, {policy:42s}: below 80 % from {n80:5d} workers ({e})")
    print(f"results in {tmp}")
    return serial, par


if __name__ == "__main__":
    main()
