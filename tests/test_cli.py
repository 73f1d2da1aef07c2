"""The sommer-twin command: simulate, threshold, reproduce."""
import json
import subprocess
import sys

import pytest

from sommer_twin.cli import main


def test_simulate_step_json_and_plot(tmp_path, capsys):
    js, png = tmp_path / "run.json", tmp_path / "run.png"
    rc = main(["simulate", "--scenario", "second_kind", "--voltage", "60", "--duration", "20",
               "--json", str(js), "--plot", str(png)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "CAPTURED" in out
    summary = json.loads(js.read_text())["summary"]
    assert summary["captured"] is True
    assert summary["mean_speed"] == pytest.approx(89.66, abs=0.1)
    assert summary["escape_time"] is None
    assert png.stat().st_size > 10_000


def test_simulate_profile_file_coast_down(tmp_path):
    prof = tmp_path / "down.yaml"
    prof.write_text("points:\n  - [0.0, 100.0]\n  - [0.0, 70.0]\n")
    js = tmp_path / "down.json"
    rc = main(["simulate", "--scenario", "second_kind", "--set", "initial.spin_speed=200",
               "--profile", str(prof), "--duration", "20", "--json", str(js)])
    assert rc == 0
    s = json.loads(js.read_text())["summary"]
    assert s["captured"] is False and s["mean_speed"] == pytest.approx(140.0, abs=0.05)


def test_simulate_csv_ramp_and_torque(tmp_path):
    prof = tmp_path / "ramp.csv"
    prof.write_text("time,command\n0,0\n10,300\n")
    js = tmp_path / "t.json"
    assert main(["simulate", "--scenario", "first_kind_torsional", "--profile", str(prof),
                 "--duration", "30", "--json", str(js)]) == 0
    s = json.loads(js.read_text())["summary"]
    assert s["command_kind"] == "torque" and s["final_command"] == 300.0
    assert s["mean_speed"] == pytest.approx(78.5, rel=0.03)


def test_simulate_ramp_flags(tmp_path):
    js = tmp_path / "r.json"
    assert main(["simulate", "--scenario", "second_kind", "--ramp-rate", "10", "--ramp-from", "0",
                 "--ramp-to", "40", "--duration", "10", "--json", str(js), "--samples"]) == 0
    d = json.loads(js.read_text())
    assert d["summary"]["final_command"] == 40.0
    assert len(d["time_s"]) == len(d["reported_speed_rad_s"]) > 1000


def test_threshold_json(tmp_path):
    js = tmp_path / "th.json"
    assert main(["threshold", "--scenario", "second_kind", "--lo", "82", "--hi", "84", "--tol", "0.05",
                 "--duration", "30", "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert d["escape_voltage"] == pytest.approx(83.1, abs=0.3)
    assert d["captured_run"]["captured"] and not d["escaped_run"]["captured"]
    assert d["bracket"][1] - d["bracket"][0] <= 0.05


def test_threshold_torque_key(tmp_path):
    js = tmp_path / "th.json"
    assert main(["threshold", "--scenario", "first_kind_torsional", "--lo", "470", "--hi", "490", "--tol", "2",
                 "--duration", "40", "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert 474 <= d["escape_torque"] <= 480


def test_reproduce_quick(tmp_path):
    out = tmp_path / "rep"
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "reproduce", "--quick", "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((out / "report.json").read_text())
    checks = report["checks"]
    assert len(checks) >= 30
    for c in checks:
        assert {"id", "section", "quantity", "chapter", "twin", "tolerance", "pass"} <= set(c)
        assert c["pass"], c
    md = (out / "report.md").read_text()
    assert "| id | section | quantity | chapter | twin | error | tolerance | pass |" in md
    assert len(list(out.glob("*.png"))) >= 7
