"""The `recorder` executable and `sommer-twin record`: SIGINT and SIGTERM finalise a
complete, readable bag (domain 38)."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from rosgraph import ROOT, isolate
from sommer_twin.cosim.steppers import DEFAULT_EXCHANGE_RATE_HZ
from sommer_twin.interface.parameters import parameter_spec
from sommer_twin.nodes.graph import InProcessTwin

#: ns between two state instants and between two /clock instants at the defaults (250 Hz, 50 Hz)
STATE_NS = round(1e9 / DEFAULT_EXCHANGE_RATE_HZ)
CLOCK_NS = round(1e9 / parameter_spec("clock_node", "clock_rate_hz").default)


ENTRY_POINTS = {
    "recorder": lambda bag: ["-m", "sommer_twin.nodes.recorder_node", "--ros-args", "-p", f"out:={bag}",
                             "-p", "scenario:=second_kind"],
    "sommer-twin record": lambda bag: ["-m", "sommer_twin.cli", "record", "--out", str(bag),
                                       "--scenario", "second_kind"],
}


@pytest.mark.parametrize("entry, sig", [("recorder", signal.SIGINT), ("recorder", signal.SIGTERM),
                                        ("sommer-twin record", signal.SIGINT)])
def test_recorder_finalises_on_signal(entry, sig, tmp_path):
    from rosbags.rosbag2 import Reader

    env = isolate(38)
    bag = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, *ENTRY_POINTS[entry](bag)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
    try:
        with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 60.0], "stop_time": 2.0},
                           domain_id=38) as twin:
            twin.run_until(2.0, timeout=60)
            # the recorder matched on every state topic (beside the in-process peers); its
            # late-joiner history comes with transient-local durability, and leaving the
            # block waits until it has acknowledged every message
            pubs = {twin.motor.state_pub: 2, twin.rotor.state_pub: 2, twin.rotor.whirl_pub: 1}
            assert twin.spin_until(lambda: all(p.get_subscription_count() >= n for p, n in pubs.items()),
                                   timeout=60), "the recorder never matched"
            assert twin.motor.wait_for_subscribers(30.0) and twin.rotor.wait_for_subscribers(30.0)
        idle_cpu = _settled_cpu(proc.pid)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert idle_cpu < 0.3, f"recorder busy while idle: {idle_cpu:.0%} of a core"
    assert (bag / "metadata.yaml").exists()
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/rotor/state"]
        times = [t for _, t, _ in reader.messages(conns)]
    assert len(times) == 2 * 1_000_000_000 // STATE_NS + 1 and np.all(np.diff(times) == STATE_NS)


def _settled_cpu(pid: int, window: float = 1.0, timeout: float = 20.0) -> float:
    """The recorder's CPU share (of one core) over the first 1 s window, within
    ``timeout`` s, in which it uses less than 30 % -- or the last window's share.

    An idle recorder that waits on its executor settles within a window or two of the
    run's end (on a loaded machine it may still be writing the tail first); one that
    busy-waits never does (>= 60 % of a core even with both cores saturated).
    """
    end = time.monotonic() + timeout
    share = 1.0
    while time.monotonic() < end:
        cpu, t0 = _cpu_seconds(pid), time.monotonic()
        time.sleep(window)
        share = (_cpu_seconds(pid) - cpu) / (time.monotonic() - t0)
        if share < 0.3:
            break
    return share


def _cpu_seconds(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_a_recorder_started_first_gets_every_clock_instant_of_an_up_run(tmp_path):
    """A recorder waiting on the domain is no twin (``up`` starts beside it), and it keeps
    every state and /clock message of a run as fast as the machine goes: /clock every
    0.02 s (50 Hz), the last at the run's end."""
    from rosbags.rosbag2 import Reader

    env = isolate(39)
    bag = tmp_path / "bag"
    rec = subprocess.Popen([sys.executable, *ENTRY_POINTS["recorder"](bag)], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
    try:
        up = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "second_kind", "--voltage",
                             "60", "--real-time-factor", "0", "--duration", "8", "--domain-id", "39", "--quiet"],
                            env=env, capture_output=True, text=True, timeout=180, cwd=str(ROOT))
        assert up.returncode == 0, up.stdout + up.stderr
        time.sleep(1.0)
        rec.send_signal(signal.SIGINT)
        _, err = rec.communicate(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
    assert rec.returncode == 0, err
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        clock = [t for _, t, _ in reader.messages([c for c in reader.connections if c.topic == "/clock"])]
    assert counts["/motor/state"] == 8 * 1_000_000_000 // STATE_NS + 1, counts
    assert counts["/clock"] == 8 * 1_000_000_000 // CLOCK_NS + 1, counts
    assert np.all(np.diff(clock) == CLOCK_NS) and clock[-1] == 8_000_000_000
