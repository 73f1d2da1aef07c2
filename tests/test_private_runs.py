"""Batch runs are private: `sommer-twin supervise` runs side by side, beside a running twin.

Before, each supervise graph ran on the environment's ROS domain: a Section 5 run beside a
Section 6 run ended 'unfinished' with hundreds of "ignoring motor/state from another
publisher" ERRORs.  Now a batch graph's DDS participant ignores every other process, so
two runs at once and one beside an `up` twin on the same domain give exactly the answer
each gives alone -- judged on the plant's record (the final mean speed of its rotor).

ROS domain 141; localhost discovery; temp logs.
"""
import json
import subprocess
import sys

from rosgraph import ROOT, isolate

DOMAIN = 141
#: a mismatched Section 5 plant that reaches its target, short enough for a test
RUN = ["supervise", "--scenario", "second_kind", "--plant-set", "drive.torque_constant=0.55", "--target", "135",
       "--duration", "16"]


def _start(out, env):
    return subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", *RUN, "--json", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))


def _result(proc, out):
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stdout + stderr[-3000:]
    assert "another publisher" not in stderr and "second twin" not in stderr, stderr[-3000:]
    return json.loads(out.read_text())


def test_supervise_runs_side_by_side_and_beside_an_up_twin_give_their_answers_alone(tmp_path):
    env = isolate(DOMAIN)
    alone = _result(_start(tmp_path / "alone.json", env), tmp_path / "alone.json")
    assert alone["outcome"] == "reached" and alone["at_target"], alone["reason"]

    up = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "third_kind_c100",
                           "--voltage", "70", "--real-time-factor", "0", "--domain-id", str(DOMAIN), "--quiet"],
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
    try:
        first, second = (_start(tmp_path / f"{n}.json", env) for n in ("first", "second"))
        results = [_result(first, tmp_path / "first.json"), _result(second, tmp_path / "second.json")]
        assert up.poll() is None, "the up twin kept running beside them"
    finally:
        up.terminate()
        up_out, up_err = up.communicate(timeout=60)
    assert "another publisher" not in up_err and "second twin" not in up_err, up_err[-3000:]
    for run in results:
        assert run["outcome"] == alone["outcome"]
        assert abs(run["final_mean_speed_rad_s"] - alone["final_mean_speed_rad_s"]) <= \
            1e-3 * alone["final_mean_speed_rad_s"], (run["final_mean_speed_rad_s"], alone["final_mean_speed_rad_s"])
        assert run["simulated_s"] == alone["simulated_s"]
