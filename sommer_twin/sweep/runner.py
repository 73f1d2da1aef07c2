"""Run a sweep: serially, on an embedded Dask ``LocalCluster``, or on any Dask cluster.

Every grid point is one Dask task (:func:`~sommer_twin.sweep.tasks.evaluate_point`),
keyed by the sweep's digest and the point index.  Results are consumed with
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
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..physics.parameter_set import ParameterError
from .report import plot_sweep, write_summary
from .spec import SweepSpec
from .store import ResultStore, TABLE_FILE
from .tasks import evaluate_point, failed_row

__all__ = ["run_sweep", "SweepRun", "Progress"]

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
    elapsed_s: float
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
            except (OSError, TimeoutError) as exc:
                self.close()
                raise ParameterError(f"the Dask scheduler at {scheduler} has no workers "
                                     f"(waited {connect_timeout:g} s)") from None
            self.mode = f"scheduler {scheduler}"
        elif workers == 0:
            self.mode = "serial"
        else:
            from distributed import Client, LocalCluster

            n = workers or os.cpu_count() or 1
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                        dashboard_address=None, silence_logs=logging.ERROR)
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


def _warm_kernels(spec: SweepSpec) -> None:
    """Compile (or load) the stepping kernel once here, so that local workers load it
    from the disk cache instead of each compiling it."""
    if spec.quantity in ("outcome", "mean_speed", "escape_windows"):
        from ..simulation.transient import simulate

        sc = spec.base_scenario()
        simulate(sc, 0.0, duration=2 * sc.settings.time_step)


def run_sweep(spec: SweepSpec, out_dir, scheduler: str | None = None, workers: int | None = None,
              resume: bool = False, client=None, progress: bool = True, stream=None,
              connect_timeout: float = 10.0) -> SweepRun:
    """Compute every grid point of ``spec`` not yet stored in ``out_dir``.

    Parameters
    ----------
    spec : SweepSpec
        The validated sweep.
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

    Raises
    ------
    ParameterError
        Before anything is written: ``out_dir`` holds another sweep (or results and no
        ``resume``), or the scheduler is unreachable.
    """
    store = ResultStore(out_dir, spec)
    done = store.check(resume)
    pending = [p for p in spec.points() if p.index not in done]
    # nothing to compute (a finished sweep resumed): no cluster to start or reach
    executor = _Executor(scheduler, workers, client, connect_timeout) if pending else _Executor(None, 0, None, 0)
    n_workers = executor.n_workers
    bar = Progress(spec.n_points, len(done), stream=stream, enabled=progress)
    t0 = time.perf_counter()
    interrupted = False
    computed = failed = 0
    try:
        store.open()
        if pending:
            _warm_kernels(spec)
        if executor.client is None:
            for p in pending:
                row = evaluate_point(spec, p)
                store.write([row])
                computed += 1
                failed += row["outcome"] in _BAD
                bar.update([row])
        elif pending:
            from distributed import as_completed

            task = functools.partial(evaluate_point, spec)
            keys = [f"sommer-sweep-{spec.digest[:16]}-{p.index}" for p in pending]
            futures = executor.client.map(task, pending, key=keys)
            point_of = dict(zip(keys, pending))
            try:
                for batch in as_completed(futures, loop=executor.client.loop, with_results=True,
                                          raise_errors=False).batches():
                    rows = []
                    for fut, result in batch:
                        if fut.status == "finished" and isinstance(result, dict):
                            rows.append(result)
                        else:  # the task itself failed (e.g. KilledWorker): store the reason
                            exc = result if isinstance(result, BaseException) else fut.exception()
                            rows.append(failed_row(spec, point_of[fut.key], f"{type(exc).__name__}: {exc}"))
                        fut.release()
                    store.write(rows)
                    computed += len(rows)
                    failed += sum(r["outcome"] in _BAD for r in rows)
                    bar.update(rows)
            finally:
                executor.client.cancel([f for f in futures if not f.done()])
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        executor.close()
    elapsed = time.perf_counter() - t0
    run = SweepRun(out_dir=Path(out_dir), mode=executor.mode, workers=n_workers, points_total=spec.n_points,
                   stored_before=len(done), computed=computed, failed=failed, elapsed_s=elapsed,
                   interrupted=interrupted)
    if interrupted:
        return run
    table = store.compact()
    run.table = Path(out_dir) / TABLE_FILE
    info = {"mode": run.mode, "workers": n_workers, "computed_this_run": computed,
            "stored_before_this_run": len(done), "wall_time_this_run_s": elapsed}
    run.figure = plot_sweep(Path(out_dir) / f"{spec.quantity}.png", spec, table)
    info["figure"] = run.figure.name if run.figure else None
    run.summary = write_summary(Path(out_dir) / "summary.json", spec, table, info)
    return run
