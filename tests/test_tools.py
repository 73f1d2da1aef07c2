"""`sommer-twin up` and `sommer-twin voltage`: processes, signals, commands from tools.

ROS domains 36 and 37; localhost discovery; temp logs.
"""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rosgraph import ROOT, isolate
from sommer_twin.nodes.graph import InProcessTwin


def _leftover_nodes(out: str) -> list[str]:
    """Node processes `up` reported starting (its "pid" line) that still exist."""
    line = next(l for l in out.splitlines() if " pid " in l and l.startswith("sommer_twin up:"))
    pids = {name: int(pid) for name, pid in re.findall(r"(\w+) pid (\d+)", line)}
    assert set(pids) == {"clock_node", "motor_node", "rotor_node"}, line
    return [name for name, pid in pids.items() if Path(f"/proc/{pid}").exists()
            and "sommer_twin.nodes" in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")]


def test_up_runs_for_a_duration_and_leaves_nothing():
    env = isolate(36)
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "second_kind", "--voltage", "60",
                           "--real-time-factor", "0", "--duration", "3", "--domain-id", "36"],
                          env=env, capture_output=True, text=True, timeout=120, cwd=str(ROOT))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ROS_DOMAIN_ID=36" in proc.stdout and "LOCALHOST" in proc.stdout
    status = [l for l in proc.stdout.replace("\r", "\n").splitlines() if l.startswith("t ")]
    assert status and "omega" in status[-1]
    assert "duration reached" in proc.stdout and "all node processes ended" in proc.stdout
    assert not _leftover_nodes(proc.stdout)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_up_stops_cleanly_on_signals(sig):
    env = isolate(36)
    proc = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "third_kind_c100",
                             "--voltage", "70", "--domain-id", "36"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
    seen = _read_until(proc, lambda text: _status_time(text) > 1.0, timeout=120)  # nodes up, paced
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    out = seen + out
    assert proc.returncode == 0, out + err
    assert f"stopped ({sig.name})" in out
    status = [l for l in out.replace("\r", "\n").splitlines() if l.startswith("t ")]
    t_last = float(status[-1].split()[1])
    assert t_last > 1.0  # it really ran, paced at about real time
    assert not _leftover_nodes(out)


def _status_time(text: str) -> float:
    """Simulated time on the last complete status line of ``up`` (-1 before the first)."""
    lines = [l for l in text.replace("\r", "\n").splitlines()[:-1] if l.startswith("t ")]
    try:
        return float(lines[-1].split()[1]) if lines else -1.0
    except (IndexError, ValueError):
        return -1.0


def _read_until(proc, done, timeout: float) -> str:
    """Read ``proc.stdout`` a character at a time until ``done(text)`` or ``timeout`` s."""
    import selectors

    text, end = "", time.monotonic() + timeout
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    while not done(text) and time.monotonic() < end and proc.poll() is None:
        if sel.select(timeout=0.5):
            text += os.read(proc.stdout.fileno(), 4096).decode(errors="replace")
    sel.close()
    return text


def test_up_rejects_bad_overrides_before_starting():
    env = isolate(36)
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "second_kind",
                           "--set", "drive.resistance=-3"], env=env, capture_output=True, text=True, timeout=60,
                          cwd=str(ROOT))
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["error: drive.resistance must be > 0 ohm, got -3.0"]


@pytest.mark.parametrize("argv, check", [
    (["set", "42"], lambda supply, t: supply.target(t) == 42.0),
    (["ramp", "--rate", "10", "--to", "50", "--from", "20"], lambda supply, t: supply._values.tolist() == [20.0, 50.0]),
    (["profile", "PROFILE"], lambda supply, t: supply._values.tolist() == [10.0, 35.0]),
])
def test_voltage_tool_reaches_the_motor(argv, check, tmp_path):
    env = isolate(37)
    prof = tmp_path / "p.yaml"
    prof.write_text("points:\n  - [0.0, 10.0]\n  - [2.0, 35.0]\n")
    argv = [str(prof) if a == "PROFILE" else a for a in argv]
    with InProcessTwin("second_kind", node_parameters={"real_time_factor": 1.0}, domain_id=37) as twin:
        tool = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "voltage", *argv, "--domain-id", "37"],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
        end = time.monotonic() + 60
        while tool.poll() is None and time.monotonic() < end:
            twin.spin_for(0.1)
        twin.spin_for(0.3)
        out, err = tool.communicate(timeout=10)
        assert tool.returncode == 0, out + err
        motor = twin.motor.motor
        assert check(motor.supply, motor.clock.time(motor.k))
    isolate(31)


def test_voltage_tool_without_twin_fails_in_one_line():
    env = isolate(37)
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "voltage", "set", "30", "--timeout", "1",
                           "--domain-id", "37"], env=env, capture_output=True, text=True, timeout=60, cwd=str(ROOT))
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: no motor/state within 1 s (is the twin running?)"
