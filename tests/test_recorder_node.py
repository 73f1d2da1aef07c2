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
from sommer_twin.nodes.graph import InProcessTwin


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
        cpu = _cpu_seconds(proc.pid)
        time.sleep(2.0)
        idle_cpu = (_cpu_seconds(proc.pid) - cpu) / 2.0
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
    assert len(times) == 2001 and np.all(np.diff(times) == 1_000_000)


def _cpu_seconds(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
