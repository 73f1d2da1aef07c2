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
from sensor_msgs.msg import JointState

from sommer_twin.ros import interface as itf
from sommer_twin.ros.cdr import decode_joint_state

ROOT = Path(__file__).resolve().parents[1]


def isolate(domain_id: int):
    """Environment for a test-local graph: own domain, localhost discovery, temp logs."""
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="sommer_twin_roslog_"))
    return dict(os.environ)


class Collector(Node):
    """Records decoded (stamp ns, position, velocity, effort) of the twin's topics.

    ``typed`` topics go through rclpy's own deserialisation (slow at 1 kHz, but proves
    ordinary subscribers read the twin's messages); the rest are decoded from raw CDR
    by the project's codec (checked against rclpy in test_cdr.py).
    """

    def __init__(self, context, topics=(itf.MOTOR_STATE, itf.ROTOR_STATE, itf.ROTOR_WHIRL), namespace=None,
                 typed=()):
        super().__init__("test_collector", context=context, namespace=namespace)
        self.data = {t: [] for t in topics}
        self.diagnostics = []
        for t in topics:
            if t in typed:
                self.create_subscription(JointState, t, lambda m, t=t: self._on(t, m), itf.STATE_QOS)
            else:
                self.create_subscription(JointState, t, lambda b, t=t: self._on_raw(t, b), itf.STATE_QOS, raw=True)
        from diagnostic_msgs.msg import DiagnosticArray

        self.create_subscription(DiagnosticArray, itf.DIAGNOSTICS, self.diagnostics.append, 10)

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


def node_process(module: str, params_file: Path, env: dict, *extra_args):
    """Start a node module as its own process (stdout/stderr captured)."""
    cmd = [sys.executable, "-m", module, "--ros-args", "--params-file", str(params_file), *extra_args]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=str(ROOT))
