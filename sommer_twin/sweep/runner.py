"""Run a sweep: serially, on an embedded Dask ``LocalCluster``, or on any Dask cluster.

Grid points are Dask tasks (:func:`~sommer_twin.sweep.tasks.evaluate_points`: one
point, or a few consecutive cheap ones so that a task takes ~0.25 s), keyed by the
sweep's digest and the points' indices.  Results are consumed with
``as_completed`` in batches and each batch is written before the next is awaited
(:mod:`~sommer_twin.sweep.store`).  Dask re-runs the tasks of a worker that dies; the
client receives every future's result once, so a point is stored once.  A task that
keeps killing workers ends as ``KilledWorker`` and is stored as ``failed`` with that
reason.
"""
from __future__ import annotations

import functools
import logging
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ..physics.parameter_set import ParameterError
from .report import plot_sweep, write_summary
from .spec import SweepSpec
from .store import ResultStore, TABLE_FILE
from .tasks import evaluate_point, evaluate_points, failed_row, is_grid

__all__ = ["run_sweep", "SweepRun", "Progress", "points_per_task", "task_chunks", "TARGET_TASK_S",
           "local_worker_environ"]

_BAD = ("failed", "diverged")


@dataclass
class SweepRun:
    """What one ``run_sweep`` call did (paths None when interrupted)."""

    out_dir: Path
    mode: str
    workers: int
    points_total: int
    stored_before: int
    computed: int
    failed: int  #: points of this run stored as failed or diverged
    elapsed_s: float  #: s, from the first task to the end (compaction, summary, figure included)
    compute_s: float = 0.0  #: s, from the first task until the last row was stored
    process_cpu_s: float = 0.0  #: CPU s of this process meanwhile (client; and scheduler, in a LocalCluster)
    points_per_task: int = 1
    interrupted: bool = False
    table: Path | None = None
    summary: Path | None = None
    figure: Path | None = None


class Progress:
    """``points done/total, failed, elapsed, ETA`` on a terminal line (or a line per 10 %)."""

    def __init__(self, total: int, done: int, stream=None, enabled: bool = True):
        self.total, self.done, self.start_done = total, done, done
        self.failed = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self._last_decile = -1

    @staticmethod
    def _clock(seconds: float) -> str:
        if not math.isfinite(seconds):
            return "--:--"
        m, s = divmod(int(round(seconds)), 60)
        h, m = divmod(m, 60)
        return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"

    def line(self) -> str:
        elapsed = time.perf_counter() - self.t0
        computed = self.done - self.start_done
        remaining = self.total - self.done
        eta = elapsed / computed * remaining if computed else math.inf
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(round(24 * frac))
        failed = f"  {self.failed} failed" if self.failed else ""
        return (f"sweep [{bar:<24}] {self.done}/{self.total} points {100 * frac:3.0f}%{failed}  "
                f"elapsed {self._clock(elapsed)}  ETA {self._clock(eta) if remaining else '0:00'}")

    def update(self, rows) -> None:
        self.done += len(rows)
        self.failed += sum(r["outcome"] in _BAD for r in rows)
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + self.line())
            self.stream.flush()
            return
        decile = int(10 * self.done / self.total) if self.total else 10
        if decile != self._last_decile:
            self._last_decile = decile
            print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def local_worker_environ() -> dict:
    """Dask's environment for the embedded cluster's worker processes, less
    ``MALLOC_TRIM_THRESHOLD_``.

    Dask sets it (65536) so that workers hand freed memory back to the OS; setting it
    at all also switches off glibc's adaptive mmap threshold, so every transient's
    multi-MB record arrays are mmapped, page-faulted and zeroed afresh, and every point
    is slower for it.  The thread limits (OMP/MKL/OPENBLAS = 1) stay.
    """
    import dask
    import distributed  # noqa: F401  (loads distributed's configuration defaults)

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    return env


class _DeferredSignals:
    """Hold SIGINT and SIGTERM while a cluster or client starts; deliver them after.

    An interrupt raised inside Dask's start-up leaves its threads and worker processes
    half made, and the interpreter then hangs at exit, so the signals are recorded
    and delivered once the executor exists (they then stop the sweep like any other
    Ctrl-C).  While the embedded cluster spawns its worker processes SIGINT is
    ignored instead: the workers inherit that, so a terminal's Ctrl-C, which reaches
    the whole process group, cannot kill them half-started (the cluster would wait
    for them forever) -- the client stops them.  A Ctrl-C in that second or two is
    lost; press it again.
    """

    def __init__(self, ignore_interrupt: bool = False):
        self.ignore_interrupt = ignore_interrupt

    def __enter__(self):
        self.caught, self.previous = [], {}
        if threading.current_thread() is threading.main_thread():
            record = lambda signum, frame: self.caught.append(signum)  # noqa: E731
            self.previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, record)
            self.previous[signal.SIGINT] = signal.signal(signal.SIGINT,
                                                         signal.SIG_IGN if self.ignore_interrupt else record)
        return self

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        if self.caught:
            signal.raise_signal(self.caught[0])
        return False


class _Executor:
    """A Dask client (own LocalCluster, a given client, or a scheduler address) or serial."""

    def __init__(self, scheduler, workers, client, connect_timeout):
        self.cluster = None
        self.client = client
        self.own_client = False
        if client is not None:
            self.mode = "given client"
        elif scheduler:
            from distributed import Client

            try:
                self.client = Client(scheduler, timeout=connect_timeout, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ParameterError(f"cannot reach the Dask scheduler at {scheduler}: {first}") from None
            self.own_client = True
            try:
                self.client.wait_for_workers(1, timeout=connect_timeout)
            except (OSError, TimeoutError):
                self.close()
                raise ParameterError(f"the Dask scheduler at {scheduler} has no workers "
                                     f"(waited {connect_timeout:g} s)") from None
            self.mode = f"scheduler {scheduler}"
        elif workers == 0:
            self.mode = "serial"
        else:
            import dask
            from distributed import Client, LocalCluster

            n = workers or os.cpu_count() or 1
            with dask.config.set({"distributed.nanny.pre-spawn-environ": local_worker_environ()}):
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster, set_as_default=False)
            self.own_client = True
            self.mode = f"local cluster ({n} workers)"

    @property
    def n_workers(self) -> int:
        if self.client is None:
            return 1
        return len(self.client.scheduler_info().get("workers", {}))

    def close(self) -> None:
        if self.own_client and self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _estimate_point_cost(spec: SweepSpec, point) -> float:
    """Seconds one point takes here, estimated cheaply; also compiles or loads the
    kernels, so that local workers then load them from the disk cache.

    Transients cost in proportion to their steps: a 1/20 slice of the first point's
    transient is timed and scaled.  An escape-window point is hundreds of transients
    (it gets a task of its own anyway); an analysis point is evaluated outright (ms).
    """
    if not is_grid(spec):  # a study estimates its own points (and warms what its workers load)
        return float(spec.point_cost_s(point))
    if spec.quantity in ("critical_speeds", "stability_boundaries"):
        return evaluate_point(spec, point)["wall_time_s"]
    from ..simulation.transient import simulate

    try:
        sc = spec.scenario_at(point)
    except ParameterError:
        sc = spec.base_scenario()
    dt = sc.settings.time_step
    simulate(sc, 0.0, duration=2 * dt)  # compile or load the kernel outside the timing
    slice_ = max(2 * dt, sc.settings.duration / 20)
    start = time.perf_counter()
    simulate(sc, sc.command, duration=slice_)
    cost = (time.perf_counter() - start) * sc.settings.duration / slice_
    return cost if spec.quantity != "escape_windows" else cost * (spec.scan_points + 10)


#: a task should take about this long (s): Dask's own cost per task is ~1-4 ms of
#: scheduler and client CPU (bench/bench_sweep.py), so cheaper points are grouped
TARGET_TASK_S = 0.25


def points_per_task(point_s: float, n_pending: int, n_workers: int) -> int:
    """Points per Dask task: enough for ~TARGET_TASK_S of work, yet at least four
    tasks per worker so that the load stays balanced."""
    if not point_s > 0:
        point_s = 1e-3
    want = math.ceil(TARGET_TASK_S / point_s)
    balance = max(1, math.ceil(n_pending / (4 * max(1, n_workers))))
    return max(1, min(want, balance))


def run_sweep(spec, out_dir, scheduler: str | None = None, workers: int | None = None,
              resume: bool = False, client=None, progress: bool = True, stream=None,
              connect_timeout: float = 10.0, chunk: int | None = None) -> SweepRun:
    """Compute every grid point of ``spec`` not yet stored in ``out_dir``.

    Parameters
    ----------
    spec : SweepSpec or a study
        The validated sweep: a grid, or a study whose points are not one (see
        :mod:`~sommer_twin.sweep.tasks`), run, stored and resumed the same way.
    out_dir : path
        Result directory (see :mod:`~sommer_twin.sweep.store`).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``).
    workers : int, optional
        Embedded ``LocalCluster`` size (default: one worker per core); ``0`` runs the
        points serially in this process, without Dask.
    resume : bool
        Skip the points already stored in ``out_dir``.
    client : distributed.Client, optional
        Use this client (it is not closed).
    connect_timeout : float
        Seconds to wait for a scheduler and its first worker.
    chunk : int, optional
        Points per Dask task.  Default: escape-window points one each (each is hundreds
        of transients); other quantities from the estimated cost of a point, see
        :func:`points_per_task`.

    Raises
    ------
    ParameterError
        Before anything is written: ``out_dir`` holds another sweep (or results and no
        ``resume``), or the scheduler is unreachable.
    """
    if chunk is not None and (int(chunk) != chunk or chunk < 1):
        raise ParameterError(f"--chunk must be an integer >= 1, got {chunk!r}")
    store = ResultStore(out_dir, spec)
    done = store.check(resume)
    pending = [p for p in spec.points() if p.index not in done]
    bar = Progress(spec.n_points, len(done), stream=stream, enabled=progress)
    t0, cpu0 = time.perf_counter(), time.process_time()
    interrupted = False
    counts = {"computed": 0, "failed": 0}
    per_task = n_workers = 0
    executor = None

    def store_rows(rows):
        store.write(rows)
        counts["computed"] += len(rows)
        counts["failed"] += sum(r["outcome"] in _BAD for r in rows)
        bar.update(rows)

    previous_interrupt = None
    try:
        local_cluster = bool(pending) and client is None and not scheduler and workers != 0
        with _DeferredSignals(ignore_interrupt=local_cluster):
            # nothing to compute (a finished sweep resumed): no cluster to start or reach
            executor = _Executor(scheduler, workers, client, connect_timeout) if pending else \
                _Executor(None, 0, None, 0)
        n_workers, per_task = executor.n_workers, 1
        store.open()
        if pending:
            point_s = _estimate_point_cost(spec, pending[0])
        if executor.client is None:
            for p in pending:
                store_rows([evaluate_point(spec, p)])
        elif pending:
            if chunk is not None:
                per_task = int(chunk)
            elif spec.quantity != "escape_windows":
                per_task = points_per_task(point_s, len(pending), n_workers)
            _run_on_dask(executor.client, spec, pending, per_task, store_rows, n_workers)
    except KeyboardInterrupt:
        interrupted = True
        # the stop is under way: a second Ctrl-C (a user pressing again) must not break off
        # closing the client and the store (nor turn the caller's exit status into a signal's)
        if threading.current_thread() is threading.main_thread():
            previous_interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
        # a terminal's Ctrl-C also reaches the local workers: results still in flight then
        # fail inside Dask's background gathers, which is expected now, not news
        for name in ("tornado.application", "distributed"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    finally:
        bar.close()
        compute, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        if executor is not None:
            executor.close()
        if previous_interrupt is not None:
            signal.signal(signal.SIGINT, previous_interrupt)
    mode = executor.mode if executor is not None else "interrupted while starting"
    run = SweepRun(out_dir=Path(out_dir), mode=mode, workers=n_workers, points_total=spec.n_points,
                   stored_before=len(done), computed=counts["computed"], failed=counts["failed"],
                   elapsed_s=compute, compute_s=compute, process_cpu_s=cpu, points_per_task=per_task,
                   interrupted=interrupted)
    if interrupted:
        return run
    table = store.compact()
    run.table = Path(out_dir) / TABLE_FILE
    info = {"mode": run.mode, "workers": n_workers, "points_per_task": per_task,
            "computed_this_run": run.computed, "stored_before_this_run": len(done),
            "compute_time_this_run_s": compute}
    run.figure = plot_sweep(Path(out_dir) / f"{spec.quantity}.png", spec, table)
    info["figure"] = run.figure.name if run.figure else None
    run.summary = write_summary(Path(out_dir) / "summary.json", spec, table, info)
    run.elapsed_s = time.perf_counter() - t0
    return run


def task_chunks(pending, per_task: int, n_workers: int) -> list[tuple]:
    """Consecutive points in tasks of ``per_task``, except the last ``2 n_workers``
    tasks' worth, which go one point per task: Dask runs the tasks of a map roughly in
    order, so the last round, where workers fall idle one by one, is made of short
    tasks (the idle tail is most of a map's time outside tasks)."""
    if per_task <= 1:
        return [(p,) for p in pending]
    tail = min(len(pending), 2 * max(1, n_workers) * per_task)
    head = pending[:len(pending) - tail]
    chunks = [tuple(head[i:i + per_task]) for i in range(0, len(head), per_task)]
    return chunks + [(p,) for p in pending[len(head):]]


def _run_on_dask(client, spec: SweepSpec, pending, per_task: int, store_rows, n_workers: int = 1) -> None:
    """Submit ``pending`` in tasks of ``per_task`` points; store each batch as it completes."""
    from distributed import as_completed

    chunks = task_chunks(pending, per_task, n_workers)
    if not chunks:
        return
    task = functools.partial(evaluate_points, spec)
    keys = [f"sommer-sweep-{spec.digest[:16]}-{c[0].index}+{len(c)}" for c in chunks]
    futures = client.map(task, chunks, key=keys)
    chunk_of = dict(zip(keys, chunks))
    try:
        for batch in as_completed(futures, loop=client.loop, with_results=True, raise_errors=False).batches():
            rows = []
            for fut, result in batch:
                if fut.status == "finished" and isinstance(result, list):
                    rows.extend(result)
                else:  # the task itself failed (e.g. KilledWorker): store the reason for each point
                    exc = result if isinstance(result, BaseException) else fut.exception()
                    rows.extend(failed_row(spec, p, f"{type(exc).__name__}: {exc}") for p in chunk_of[fut.key])
                fut.release()
            store_rows(rows)
    finally:
        client.cancel([f for f in futures if not f.done()])
