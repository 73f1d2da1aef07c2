"""Helpers for tests that run ROS graphs: isolation and topic collection."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.node import Node

from sommer_twin.interface import topics as itf
from sommer_twin.interface.cdr import decode_joint_state
from sommer_twin.ros.topics import create_subscription

ROOT = Path(__file__).resolve().parents[1]


def isolate(domain_id: int):
    """Environment for a test-local graph: own domain, localhost discovery, temp logs."""
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="sommer_twin_roslog_"))
    return dict(os.environ)


class Collector(Node):
    """Records decoded (stamp ns, position, velocity, effort) of the twin's topics (by spec).

    ``typed`` topics go through rclpy's own deserialisation (slow at 1 kHz, but proves
    ordinary subscribers read the twin's messages); the rest are decoded from raw CDR
    by the project's codec (checked against rclpy in test_cdr.py).
    """

    def __init__(self, context, topics=(itf.MOTOR_STATE, itf.ROTOR_STATE, itf.ROTOR_WHIRL), namespace=None,
                 typed=()):
        super().__init__("test_collector", context=context, namespace=namespace)
        self.data = {t: [] for t in topics}
        self.diagnostics = []
        self.diagnostics_at = []  # (monotonic wall s, message): when each arrived
        for t in topics:
            if t in typed:
                create_subscription(self, t, lambda m, t=t: self._on(t, m))
            else:
                create_subscription(self, t, lambda b, t=t: self._on_raw(t, b), raw=True)
        create_subscription(self, itf.DIAGNOSTICS, self._on_diagnostics)

    def _on_diagnostics(self, msg):
        self.diagnostics.append(msg)
        self.diagnostics_at.append((time.monotonic(), msg))

    def _on_raw(self, topic, raw):
        ns, _, pos, vel, eff = decode_joint_state(raw)
        self.data[topic].append((ns, tuple(pos), tuple(vel), tuple(eff)))

    def _on(self, topic, m):
        self.data[topic].append((m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                                 tuple(m.position), tuple(m.velocity), tuple(m.effort)))


def spin_until(executor, predicate, timeout: float):
    end = time.monotonic() + timeout
    while not predicate() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


class NodeProcess(subprocess.Popen):
    """A node process whose output goes to files (a full pipe would block the node)."""

    def output(self) -> tuple[str, str]:
        for f in (self.out_file, self.err_file):
            f.flush()
        return Path(self.out_file.name).read_text(), Path(self.err_file.name).read_text()

    def finish(self, timeout: float = 30.0) -> tuple[str, str]:
        """Wait (SIGKILL after ``timeout``) and return (stdout, stderr)."""
        try:
            self.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            self.wait()
        return self.output()


def node_process(module: str, params_file: Path, env: dict, *extra_args) -> NodeProcess:
    """Start a node module as its own process, output captured in temporary files."""
    cmd = [sys.executable, "-m", module, "--ros-args", "--params-file", str(params_file), *extra_args]
    out = tempfile.NamedTemporaryFile("w+", prefix="node_out_", suffix=".log", delete=False)
    err = tempfile.NamedTemporaryFile("w+", prefix="node_err_", suffix=".log", delete=False)
    proc = NodeProcess(cmd, env=env, stdout=out, stderr=err, text=True, cwd=str(ROOT))
    proc.out_file, proc.err_file = out, err
    return proc


def wait_until_alone(node: Node, timeout: float = 25.0, ours=()) -> bool:
    """Wait (at most ``timeout`` s) until ``node`` sees no node on its graph but itself and
    ``ours`` (this process's): the middleware has removed every participant that left (a
    killed one's at its lease's end).

    Destroying a publisher while Fast DDS (3.2, Kilted) is still removing a departed
    participant's endpoints deadlocked the test process once, with both cores busy: the
    removal held the discovery mutex and waited for the event thread, which waited for
    that mutex, while the publisher's destruction waited for the event thread."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            local = {(n.get_name(), n.get_namespace()) for n in (node, *ours)}
            others = [n for n, ns in node.get_node_names_and_namespaces() if (n, ns) not in local]
        except Exception:  # the context is gone already
            return True
        if not others:
            return True
        time.sleep(0.1)
    return False


def stop_graph(procs, executor, collector, context) -> None:
    """End a test graph: SIGINT to every node process still running, wait for each (SIGKILL
    after 20 s) and for the middleware to have removed them (:func:`wait_until_alone`),
    then the collector, its executor and its context."""
    import signal

    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs.values():
        p.finish(20)
    wait_until_alone(collector, ours=executor.get_nodes())
    executor.shutdown()
    collector.destroy_node()
    rclpy.shutdown(context=context)

