"""sommer-twin sweep on the embedded Dask LocalCluster; bad input; failing points.

No ROS here.  Transients are 10-20 s with a 5 s summary window to keep the file fast;
every comparison is against direct calls with the same settings.
"""
import json
import math
import socket

import pytest

from sommer_twin.cli import main
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.threshold import escape_threshold, escape_windows
from sommer_twin.simulation.transient import simulate
from sommer_twin.sweep import SweepSpec, read_results, run_sweep
from sommer_twin.sweep.runner import local_worker_environ, points_per_task, task_chunks

SHORT = {"simulation.duration": 20.0, "simulation.summary_window": 5.0}
SHORT_SET = [f"{k}={v}" for k, v in SHORT.items()]


def test_two_axis_escape_windows_on_the_embedded_cluster_match_direct_calls(tmp_path, capsys):
    out = tmp_path / "map"
    argv = ["sweep", "--scenario", "second_kind", "--grid", "structure.external_damping=60:80:2",
            "--grid", "drive.resistance=4.9:5.0:2", *sum((["--set", s] for s in SHORT_SET), []),
            "--quantity", "escape_windows", "--range", "72:86", "--scan", "15", "--tol", "0.05",
            "--out", str(out), "--workers", "2"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "4 points (0 already stored, 4 computed, 0 failed or diverged)" in captured.out
    assert "local cluster (2 workers)" in captured.out
    assert "4/4 points 100%" in captured.err and "ETA" in captured.err  # the progress line
    rows = read_results(out).to_pylist()
    assert [r["point"] for r in rows] == [0, 1, 2, 3]
    assert [(r["structure.external_damping"], r["drive.resistance"]) for r in rows] == [
        (60.0, 4.9), (60.0, 5.0), (80.0, 4.9), (80.0, 5.0)]
    n_edges = []
    for r in rows:
        assert r["worker"].startswith("tcp://127.0.0.1:") and r["error"] is None and r["wall_time_s"] > 0
        # the same point computed directly, in this process: equal value for value
        sc = load_scenario("second_kind", {"structure.external_damping": r["structure.external_damping"],
                                           "drive.resistance": r["drive.resistance"], **SHORT})
        w = escape_windows(sc, 72.0, 86.0, n_scan=15, tol=0.05)
        assert [(e["command"], e["escapes_above"], e["lower"], e["upper"]) for e in r["edges"]] == [
            (e.command, e.escapes_above, e.lower.command, e.upper.command) for e in w.edges]
        assert r["escape_windows"] == [x.to_dict() for x in w.windows]
        assert r["n_transients"] == len(w.trials) and r["outcome"] == "mixed"
        assert r["first_escape"] == w.thresholds[0]
        n_edges.append(len(w.edges))
        for e in w.edges:  # the single-bracket threshold puts each escape edge at the same place
            if e.escapes_above:
                th = escape_threshold(sc, e.lower.command - 0.3, e.upper.command, tol=0.05)
                assert abs(th.threshold - e.command) <= 0.05
    assert max(n_edges) >= 3  # c = 80 has two windows in this range
    summary = json.loads((out / "summary.json").read_text())
    assert summary["points_total"] == 4 and len(summary["points"]) == 4
    assert summary["points"][3]["parameters"] == {"structure.external_damping": 80.0, "drive.resistance": 5.0}
    assert summary["points"][3]["edges"] == rows[3]["edges"]
    assert (out / "escape_windows.png").stat().st_size > 10_000
    assert not (out / "parts").exists()  # compacted into results.parquet

    # resuming a finished sweep computes nothing and starts no cluster
    assert main(argv + ["--resume"]) == 0
    assert "4 already stored, 0 computed" in capsys.readouterr().out


def test_failing_and_diverging_points_are_stored_with_their_reason(tmp_path):
    """dt = 0.0502 s diverges (RK4 beyond its stability limit at 126 rad/s); dt > duration
    fails in simulate; neither stops the sweep."""
    spec = SweepSpec.create("second_kind", ["simulation.time_step=0.0002:0.0502:2", "simulation.duration=0.03:5:2"],
                            "outcome", overrides=["input.command=60"])
    run = run_sweep(spec, tmp_path / "bad", workers=0, progress=False)
    rows = {(r["simulation.time_step"], r["simulation.duration"]): r for r in read_results(tmp_path / "bad").to_pylist()}
    assert run.computed == 4 and run.failed == 2
    assert rows[(0.0002, 0.03)]["outcome"] in ("captured", "escaped")
    assert rows[(0.0002, 5.0)]["outcome"] == "captured" and rows[(0.0002, 5.0)]["error"] is None
    failed = rows[(0.0502, 0.03)]
    assert failed["outcome"] == "failed" and "time step must be in (0, duration]" in failed["error"]
    diverged = rows[(0.0502, 5.0)]
    assert diverged["outcome"] == "diverged" and diverged["error"]
    s = simulate(load_scenario("second_kind", {"simulation.time_step": 0.0502}), 60.0, duration=5.0).summary()
    assert s.diverged and diverged["error"] == s.message
    summary = json.loads((tmp_path / "bad" / "summary.json").read_text())
    outcomes = [r["outcome"] for r in rows.values()]
    assert summary["counts"] == {o: outcomes.count(o) for o in set(outcomes)}
    assert [p["error"] for p in summary["points"] if p["outcome"] == "diverged"] == [diverged["error"]]


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens there once the socket is closed


BASE = ["sweep", "--scenario", "second_kind", "--quantity", "outcome"]


@pytest.mark.parametrize("extra, message", [
    (["--grid", "structure.no_such_key=1:2:3"], "unknown key 'structure.no_such_key'"),
    (["--grid", "structure.external_damping=80:40:3"], "reversed"),
    (["--grid", "structure.external_damping=40:40:3"], "empty"),
    (["--grid", "structure.external_damping=40:80:0"], "N must be >= 1"),
    (["--grid", "structure.external_damping=-10:80:3"], "structure.external_damping must be >= 0"),
    (["--grid", "structure.external_damping=40:80"], "KEY=START:STOP:N"),
    (["--grid", "structure.model=1:2:2"], "not numeric"),
    (["--grid", "structure.external_damping=40:80:2", "--set", "drive.bogus=1"], "unknown key 'drive.bogus'"),
    (["--grid", "input.command=60:90:2", "--range", "50:60"], "takes no --range"),
    (["--grid", "structure.external_damping=40:80:2", "--quantity", "escape_windows"], "needs --range"),
    (["--grid", "structure.external_damping=40:80:2", "--quantity", "escape_windows", "--range", "90:50"],
     "--range is reversed"),
    (["--grid", "structure.external_damping=40:80:2", "--quantity", "escape_windows", "--range", "70:70"],
     "--range is empty"),
    (["--grid", "structure.external_damping=40:80:2", "--quantity", "critical_speeds"], "needs a lateral_rotor"),
    (["--grid", "structure.external_damping=40:80:2", "--quantity", "energy"], "unknown --quantity"),
    (["--grid", "structure.external_damping=40:80:2", "--workers", "-1"], "--workers must be >= 0"),
    (["--grid", "structure.external_damping=40:80:2", "--scheduler", "tcp://127.0.0.1:{port}",
      "--connect-timeout", "1"], "cannot reach the Dask scheduler at tcp://127.0.0.1:"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, extra, message):
    out = tmp_path / "never"
    argv = BASE + [a.format(port=_closed_port()) for a in extra] + ["--out", str(out)]  # last --quantity wins
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not out.exists()


def test_an_out_dir_of_another_sweep_or_with_results_is_refused(tmp_path, capsys):
    args = ["sweep", "--scenario", "second_kind", "--grid", "input.command=60:70:2", "--set", "simulation.duration=2",
            "--quantity", "mean_speed", "--workers", "0", "--quiet", "--out", str(tmp_path / "o")]
    assert main(args) == 0
    before = sorted(p.name for p in (tmp_path / "o").iterdir())
    capsys.readouterr()
    assert main(args) == 2  # results there and no --resume
    assert "pass --resume" in capsys.readouterr().err
    other = [a if a != "input.command=60:70:2" else "input.command=60:80:2" for a in args]
    assert main(other + ["--resume"]) == 2
    assert "holds a different sweep" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == before
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("mine")
    assert main(args[:-1] + [str(tmp_path / "x")]) == 2
    assert "not empty and holds no sweep" in capsys.readouterr().err
    speeds = [r["mean_speed_rad_s"] for r in read_results(tmp_path / "o").to_pylist()]
    assert all(math.isfinite(v) for v in speeds)


def test_cheap_points_are_grouped_into_tasks_but_every_worker_keeps_work():
    assert points_per_task(0.01, 1000, 2) == 25  # ~0.25 s per task
    assert points_per_task(0.01, 16, 2) == 2  # at least four tasks per worker
    assert points_per_task(2.0, 1000, 2) == 1
    assert points_per_task(0.0, 10, 2) == 2
    points = list(range(30))
    chunks = task_chunks(points, 4, 2)  # the last 2 workers x 2 x 4 points go one per task
    assert chunks == [(0, 1, 2, 3), (4, 5, 6, 7), (8, 9, 10, 11), (12, 13)] + [(p,) for p in range(14, 30)]
    assert [p for c in chunks for p in c] == points
    assert task_chunks(points, 1, 2) == [(p,) for p in points]
    env = local_worker_environ()
    assert "MALLOC_TRIM_THRESHOLD_" not in env and env.get("OPENBLAS_NUM_THREADS") == 1


@pytest.mark.parametrize("quantity, scenario, grid, extra", [
    ("mean_speed", "second_kind", ["input.command=40:90:3"], ["simulation.duration=4"]),
    ("outcome", "first_kind_torsional", ["input.command=300:500:2", "structure.load_damping=2.5:3:2"],
     ["simulation.duration=4"]),
    ("critical_speeds", "first_kind_lateral", ["structure.bearing_stiffness_x=15000:25000:2"], []),
    ("critical_speeds", "first_kind_lateral", ["structure.bearing_stiffness_x=15000:25000:2",
                                               "structure.disc_mass=14:16:2"], []),
    ("stability_boundaries", "second_kind", ["structure.external_damping=0:60:2"], []),
    ("stability_boundaries", "third_kind", ["structure.external_damping=60:100:2",
                                            "structure.material_damping=0.002:0.003:2"], []),
])
def test_every_quantity_maps_and_plots(tmp_path, quantity, scenario, grid, extra):
    spec = SweepSpec.create(scenario, grid, quantity, overrides=extra)
    run = run_sweep(spec, tmp_path / "q", workers=0, progress=False)
    assert run.computed == spec.n_points and run.failed == 0
    assert run.figure is not None and run.figure.stat().st_size > 10_000
    rows = read_results(tmp_path / "q").to_pylist()
    assert {r["outcome"] for r in rows} <= {"captured", "escaped", "ok"}
    for r in rows:
        sc = load_scenario(scenario, [*extra, *(f"{k}={r[k]!r}" for k in spec.keys)])
        if quantity == "critical_speeds":
            from sommer_twin.analyses import critical_speeds

            cs = critical_speeds(sc.structure)
            assert [c["speed_rad_s"] for c in r["critical_speeds"]] == [c.speed for c in cs]
            assert [c["mode"] for c in r["critical_speeds"]][:2] == ["1BW", "1FW"]
        elif quantity == "stability_boundaries":
            from sommer_twin.analyses import stability

            st = stability(sc.structure, method="rotating")
            assert r["boundaries_rad_s"] == st.boundaries_rad_s
            assert r["permanent_threshold_rad_s"] == st.permanent_threshold_rad_s
        else:
            assert r["mean_speed_rad_s"] == simulate(sc).summary().mean_speed
