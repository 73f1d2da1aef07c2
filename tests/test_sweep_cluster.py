"""sommer-twin sweep on a separate Dask cluster: a real ``dask scheduler`` and two
``dask worker`` processes on 127.0.0.1 (free ports, no dashboard), started and always
stopped by a module fixture.  The worker-kill test runs last: it leaves one worker.
"""
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from sommer_twin.cli import main
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.transient import simulate
from sommer_twin.sweep import SweepSpec, read_results, run_sweep
from sommer_twin.sweep.spec import SweepPoint
from sommer_twin.sweep.tasks import evaluate_point

ROOT = Path(__file__).resolve().parents[1]
DASK = str(Path(sys.executable).parent / "dask")

QUICK = ["--grid", "input.command=70:90:3", "--grid", "structure.external_damping=60:100:2",
         "--set", "simulation.duration=20", "--set", "simulation.summary_window=5", "--quantity", "outcome"]
#: 8 points of ~1.5 s each (360 s at dt = 5e-5 s): long enough to interrupt or kill a worker mid-sweep
SLOW = ["input.command=60:90:8"], ["simulation.duration=360", "simulation.time_step=5e-5",
                                    "simulation.summary_window=5"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env():
    env = dict(os.environ)
    env.update(PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               DASK_LOGGING__DISTRIBUTED="error")
    return env


def _values(table):
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "worker")} for r in table.to_pylist()]


def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _ctrl_c_as_in_a_terminal():
    """In the child: SIGINT at its default and unblocked, whatever the test process (a long
    suite, ROS contexts, Dask) left it at -- a terminal's sweep gets it so."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _stored(out):
    try:
        return read_results(out).to_pylist()
    except FileNotFoundError:
        return []


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    from distributed import Client

    tmp = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    try:
        with open(tmp / "scheduler.log", "w") as log:
            procs.append(subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                           "--no-dashboard", "--dashboard-address", "127.0.0.1:0"], cwd=ROOT, env=_env(), stdout=log,
                                          stderr=subprocess.STDOUT))
        workers = {}
        for name in ("w0", "w1"):
            with open(tmp / f"{name}.log", "w") as log:
                workers[name] = subprocess.Popen(
                    [DASK, "worker", address, "--name", name, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
                     "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--death-timeout", "60", "--local-directory", str(tmp / name)],
                    cwd=ROOT, env=_env(), stdout=log, stderr=subprocess.STDOUT)
                procs.append(workers[name])
        client = Client(address, timeout=60, set_as_default=False)
        try:
            client.wait_for_workers(2, timeout=60)
            addresses = {info["name"]: addr for addr, info in client.scheduler_info()["workers"].items()}
            # load the kernels on every worker now, not inside a timed-out wait later
            spec = SweepSpec.create("second_kind", SLOW[0], "outcome", overrides=SLOW[1])
            client.run(evaluate_point, spec, SweepPoint(0, (60.0,)))
        finally:
            client.close()
        yield SimpleNamespace(address=address, workers=workers, addresses=addresses, logs=tmp)
    finally:  # workers first: a worker whose scheduler is gone retries it before exiting
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory):
    """The SLOW sweep computed serially, in this process."""
    spec = SweepSpec.create("second_kind", SLOW[0], "outcome", overrides=SLOW[1])
    out = tmp_path_factory.mktemp("reference") / "serial"
    run_sweep(spec, out, workers=0, progress=False)
    return spec, read_results(out)


def test_the_same_table_through_a_separate_scheduler_as_serially(tmp_path, dask_cluster, capsys):
    assert main(["sweep", "--scenario", "second_kind", *QUICK, "--out", str(tmp_path / "remote"),
                 "--scheduler", dask_cluster.address]) == 0
    assert f"on scheduler {dask_cluster.address}" in capsys.readouterr().out
    assert main(["sweep", "--scenario", "second_kind", *QUICK, "--out", str(tmp_path / "serial"),
                 "--workers", "0"]) == 0
    remote, serial = read_results(tmp_path / "remote"), read_results(tmp_path / "serial")
    assert _values(remote) == _values(serial)
    rows = remote.to_pylist()
    assert {r["worker"] for r in rows} <= set(dask_cluster.addresses.values())
    assert {r["outcome"] for r in rows} == {"captured", "escaped"}
    for r in rows:  # and each row is what a direct simulate says
        sc = load_scenario("second_kind", {"input.command": r["input.command"], "simulation.duration": 20,
                                           "simulation.summary_window": 5,
                                           "structure.external_damping": r["structure.external_damping"]})
        s = simulate(sc).summary()
        assert (r["outcome"], r["mean_speed_rad_s"], r["whirl_amplitude"], r["escape_time_s"]) == (
            "captured" if s.captured else "escaped", s.mean_speed, s.whirl_amplitude, s.escape_time)


def test_resume_after_an_interrupted_sweep_computes_only_the_missing_points(tmp_path, dask_cluster, slow_reference):
    spec, reference = slow_reference
    out = tmp_path / "interrupted"
    argv = ["sweep", "--scenario", "second_kind", "--grid", SLOW[0][0], *sum((["--set", s] for s in SLOW[1]), []),
            "--quantity", "outcome", "--scheduler", dask_cluster.address, "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", *argv], cwd=ROOT, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_ctrl_c_as_in_a_terminal)
    try:
        _wait_for(lambda: len(_stored(out)) >= 2 or proc.poll() is not None, 60, "two stored points")
        # Ctrl-C; on a loaded machine (the whole suite) the first one has been seen to go
        # unanswered while points kept arriving: press it again, as a user would
        for _ in range(10):
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                pass
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "run the same command with --resume" in err
    first = _stored(out)
    assert 2 <= len(first) < 8 and not (out / "results.parquet").exists()

    assert main(argv + ["--resume", "--quiet"]) == 0
    final = read_results(out)
    assert final.column("point").to_pylist() == list(range(8))
    assert _values(final) == _values(reference)
    # the points stored before the interruption were kept as they were, not recomputed
    by_point = {r["point"]: r for r in final.to_pylist()}
    for r in first:
        assert (by_point[r["point"]]["wall_time_s"], by_point[r["point"]]["worker"]) == (r["wall_time_s"], r["worker"])


def test_a_worker_killed_mid_sweep_has_its_points_rerun_and_each_stored_once(tmp_path, dask_cluster, slow_reference):
    """Runs last in this module: it leaves the cluster with one worker."""
    spec, reference = slow_reference
    out = tmp_path / "killed"
    result = {}
    runner = threading.Thread(target=lambda: result.update(
        run=run_sweep(spec, out, scheduler=dask_cluster.address, progress=False, connect_timeout=30)))
    runner.start()
    try:
        victim, survivor = dask_cluster.addresses["w0"], dask_cluster.addresses["w1"]
        # kill w0 once it has delivered a point (so it was working), well before the end
        _wait_for(lambda: victim in {r["worker"] for r in _stored(out)} or not runner.is_alive(), 60,
                  "a point from w0")
        dask_cluster.workers["w0"].send_signal(signal.SIGKILL)
        dask_cluster.workers["w0"].wait(timeout=10)
        before = {r["point"] for r in _stored(out)}
    finally:
        runner.join(timeout=120)
    assert not runner.is_alive() and "run" in result
    assert len(before) < 8  # the kill came mid-sweep
    run = result["run"]
    assert run.computed == 8 and run.failed == 0  # 8 rows received and written: none twice
    table = read_results(out)
    assert table.column("point").to_pylist() == list(range(8))
    assert _values(table) == _values(reference)
    after = [r for r in table.to_pylist() if r["point"] not in before]
    # w0's tasks went to w1: at most one w0 row can arrive late (fetched just before the kill)
    assert sum(r["worker"] == survivor for r in after) >= len(after) - 1 >= 1
