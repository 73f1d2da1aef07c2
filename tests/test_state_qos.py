"""The state topics' QoS as docs/interface.md states it (issue 11, item 4), both cases measured.

A reader in its own process (as ``ros2 topic echo`` or a recorder) that joins late with
the publishers' own QoS (reliable, transient-local, depth 10,000) receives the last
10,000 messages (10 s at the 1 kHz exchange these tests run, 40 s at the default 250 Hz): exactly the 10,000 exchange instants of the history when the twin has stopped,
and the last 10 s then everything while it runs at real time (under load the oldest of
that backlog can slide out of the writer's history before it is sent; nothing published
after the reader matched is lost).  A reader
that asks for volatile durability (``--qos-durability volatile``) receives none of that
history, only the present.
"""
from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading

import pytest
from rclpy.parameter import Parameter

from rosgraph import ROOT, isolate
from sommer_twin.nodes.graph import InProcessTwin

DOMAIN = 128
STOP = 11.0  # s of simulated time: past the 10 s history (reached as fast as it goes)
MS = 1_000_000
#: the history is 10,000 messages (40 s at the default 250 Hz): a 1 kHz exchange makes it 10 s here
RATE = {"exchange_rate_hz": 1000.0}


@pytest.fixture(scope="module")
def twin():
    isolate(DOMAIN)
    with InProcessTwin("second_kind", node_parameters={"real_time_factor": 0.0, "stop_time": STOP, **RATE},
                       domain_id=DOMAIN) as t:
        assert t.spin_until(lambda: t.motor.lockstep.finished and t.rotor.lockstep.finished, 120)
        yield t


def _now_ns(twin) -> int:
    return twin.rotor.rotor.clock.ns(twin.rotor.rotor.k)


def _late_reader(twin, durability: str, seconds: float, on_match=None) -> dict:
    """Run tests/late_reader.py while the twin spins; ``on_match()`` once it has matched."""
    proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "late_reader.py"), durability, str(seconds)],
                            stdout=subprocess.PIPE, text=True, cwd=str(ROOT))
    lines: queue.Queue = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(json.loads(x)) for x in proc.stdout], daemon=True)
    reader.start()
    try:
        assert twin.spin_until(lambda: not lines.empty(), 60), "the reader did not match"
        assert lines.get().get("matched")
        if on_match is not None:
            on_match()
        assert twin.spin_until(lambda: not lines.empty(), seconds + 60), "the reader did not finish"
        return lines.get()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def _run_on(twin, stop_time: float = 0.0) -> None:
    """Both lockstep nodes on at real time (run-time parameters) until ``stop_time`` (0: for ever)."""
    for node in (twin.motor, twin.rotor):
        results = node.set_parameters([Parameter("real_time_factor", value=1.0),
                                       Parameter("stop_time", value=stop_time)])
        assert all(r.successful for r in results)


def test_a_stopped_twins_late_joiner_gets_exactly_the_last_10_000_instants(twin):
    got = _late_reader(twin, "transient_local", 2.0)
    stop_ns = round(STOP * 1e9)
    assert (got["count"], got["first"], got["last"]) == (10_000, stop_ns - 9_999 * MS, stop_ns), got
    assert not got["gaps"] and not got["duplicates"] and got["ordered"], got


def test_a_volatile_reader_gets_only_the_present_and_a_transient_local_one_the_last_10_s_then_all(twin):
    joined = {}

    def resume():
        joined["ns"] = _now_ns(twin)
        _run_on(twin)

    live = _late_reader(twin, "volatile", 1.5, on_match=resume)
    assert live["count"] > 500 and live["first"] > joined["ns"], (live, joined)
    assert not live["gaps"] and not live["duplicates"], live

    history = _late_reader(twin, "transient_local", 1.5, on_match=lambda: joined.update(ns=_now_ns(twin)))
    started = joined["ns"]
    # the last 10 s as of when the writer matched it (up to a second or two after the
    # reader saw the writer, on a loaded machine), then the present.  While the backlog is
    # delivered the writer publishes on and its 10,000-deep history slides: under load the
    # oldest of it can leave before it is sent (CI with a busy loop beside it: 0.11 s
    # missing 0.2 s into the backlog).  Every sample from the match on arrives.
    assert history["count"] >= 9_000 and history["first"] <= started - 8_000 * MS, (history, started)
    assert history["last"] > started + 500 * MS, (history, started)
    assert history["last_gap_end"] is None or history["last_gap_end"] <= started, (history, started)
    assert not history["duplicates"] and history["ordered"], history
