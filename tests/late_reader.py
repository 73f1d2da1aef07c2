"""A late-joining ``rotor/state`` reader in its own process, as ``ros2 topic echo`` or a
recorder is (used by test_state_qos.py; not a test itself).

    python tests/late_reader.py transient_local|volatile SECONDS

Subscribes reliable with the given durability and depth 10,000 (the publishers' depth),
spins ``SECONDS`` after the first match, and prints one JSON line: how many samples,
the first and last stamps (ns), the gaps in the 1 ms grid, duplicates and whether the
stamps came in order.
"""
import json
import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from sommer_twin.interface import topics as itf
from sommer_twin.interface.cdr import decode_stamp_ns
from sommer_twin.ros.topics import create_subscription


def main(durability: str, seconds: float) -> dict:
    rclpy.init()
    node = Node("late_reader")
    stamps = []
    qos = QoSProfile(depth=itf.ROTOR_STATE.qos.depth, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if durability == "transient_local"
                     else DurabilityPolicy.VOLATILE)
    create_subscription(node, itf.ROTOR_STATE, lambda raw: stamps.append(decode_stamp_ns(raw)), raw=True, qos=qos)
    executor = EventsExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 30
    while node.count_publishers(itf.ROTOR_STATE.name) == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    print(json.dumps({"matched": True}), flush=True)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    steps = sorted(set(stamps))
    gaps = [(a, b) for a, b in zip(steps, steps[1:]) if b - a != 1_000_000]
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    return {"count": len(stamps), "first": stamps[0] if stamps else None, "last": stamps[-1] if stamps else None,
            "gaps": gaps[:5], "gap_count": len(gaps), "last_gap_end": gaps[-1][1] if gaps else None,
            "duplicates": len(stamps) - len(steps), "ordered": stamps == sorted(stamps)}


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], float(sys.argv[2]))), flush=True)
