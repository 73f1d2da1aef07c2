"""The five-node graph (motor, rotor, clock, capture_detector, supervisor) on ROS: the
supervise command, readable statuses, a stale detector, bad targets, up --supervised.

ROS domains 70-74; localhost discovery; temp logs."""
import json
import math
import re
import subprocess
import sys
import time

import pytest

from rosgraph import ROOT, isolate
from sommer_twin.interface import topics as itf
from sommer_twin.nodes.graph import InProcessTwin


def test_supervise_frees_a_captured_rotor_like_the_rosfree_loop(tmp_path):
    from sommer_twin.cli import main
    from sommer_twin.simulation.scenario import load_scenario
    from sommer_twin.supervision.harness import run_supervised

    isolate(70)
    js = tmp_path / "run.json"
    assert main(["supervise", "--scenario", "second_kind", "--voltage", "60", "--at", "15", "--target", "130",
                 "--duration", "30", "--domain-id", "70", "--json", str(js)]) == 0
    run = json.loads(js.read_text())
    for key in ("outcome", "reason", "final_mean_speed_rad_s", "time_to_target_s", "peak_whirl", "energy_j",
                "plan", "detections"):
        assert key in run
    assert run["outcome"] == "reached" and run["final_mean_speed_rad_s"] == pytest.approx(130.0, abs=1.3)
    modes = [p["mode"] for p in run["plan"]]
    assert modes[:5] == ["dip", "boost", "dwell", "descend", "hold"]
    assert any(d["state"] == "captured" and d["kind"] == "second" and d["zone"] == "parametric"
               for d in run["detections"])
    # the node graph (co-simulated plant) acts at the instants of the ROS-free loop (monolithic plant)
    ref = run_supervised(load_scenario("second_kind"), 130.0, 30.0, target_time=15.0, initial_command=60.0)
    for a, b in zip(run["plan"][:5], ref.plan[:5]):
        assert a["mode"] == b[1] and a["time_s"] == pytest.approx(b[0], abs=0.1)
    assert run["energy_j"] == pytest.approx(ref.energy_j, rel=0.02)


def test_supervise_a_plant_that_is_not_the_model_like_the_rosfree_loop(tmp_path):
    """Section 5, the machine's k_m 10 % above the model's: the model's 65 V would hold the
    rotor at 118 rad/s, inside the zone.  Through the five nodes (motor and rotor on the
    plant's parameters, detector and supervisor on the model's, 250 Hz sensors 5 ms late)
    the target is reached on the plant's own record and the JSON records both parameter
    sets.  (The first boost, 87.26 V, sits at this plant's escape threshold: the ROS-free
    loop's monolithic plant is captured by it where the co-simulated one escapes, so the
    plans are not compared here; the nominal test above compares them.)"""
    from sommer_twin.cli import main

    isolate(75)
    js = tmp_path / "run.json"
    argv = ["supervise", "--scenario", "second_kind", "--plant-set", "drive.torque_constant=0.55", "--target", "130",
            "--duration", "20", "--sensor-rate-hz", "250", "--delay", "0.005", "--domain-id", "75", "--json", str(js)]
    assert main(argv) == 0
    run = json.loads(js.read_text())
    assert run["plant"]["set"] == ["drive.torque_constant=0.55"] and run["model"] == {"scenario": "second_kind",
                                                                                        "set": []}
    assert run["sensors"] == {"noise": 0.0, "rate_hz": 250.0, "delay_s": 0.005, "seed": 0}
    assert run["outcome"] == "reached" and run["at_target"]
    assert run["final_mean_speed_rad_s"] == pytest.approx(130.0, abs=1.3) and run["final_whirl"] < 1e-4
    modes = [p["mode"] for p in run["plan"]]
    assert modes[0] == "boost" and modes[-1] == "hold" and run["attempts"] <= 2
    # the statuses the supervisor acted on are stamped at the control instants, 5 ms delay or not
    assert all(round(p["time_s"] / 0.02, 6).is_integer() for p in run["plan"])


class _Statuses:
    def __init__(self, ctx):
        from rclpy.node import Node

        from sommer_twin.ros.diagnostics import read_status
        from sommer_twin.ros.topics import create_subscription

        self.node = Node("status_probe", context=ctx)
        self.read = read_status
        self.got = {"capture": [], "supervisor": [], "diagnostics": []}
        create_subscription(self.node, itf.CAPTURE_STATUS, lambda m: self.got["capture"].append(self.read(m)))
        create_subscription(self.node, itf.SUPERVISOR_STATUS, lambda m: self.got["supervisor"].append(self.read(m)))
        create_subscription(self.node, itf.DIAGNOSTICS, lambda m: self.got["diagnostics"].append(self.read(m)))


def test_statuses_are_stamped_readable_diagnostics():
    isolate(71)
    holder = {}

    def probe(ctx):
        holder["p"] = _Statuses(ctx)
        return holder["p"].node

    with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 60.0], "stop_time": 4.0},
                       extra_nodes=[probe], domain_id=71, supervised=True) as twin:
        twin.run_until(4.0, timeout=120)
        got = holder["p"].got
        assert twin.spin_until(lambda: len(got["capture"]) >= 201 and len(got["supervisor"]) >= 200, 30)
    stamps = [s for s, *_ in got["capture"]]
    assert stamps[:3] == [0, 20_000_000, 40_000_000] and all(s % 20_000_000 == 0 for s in stamps)
    stamp, level, name, message, values = got["capture"][-1]
    assert name == "capture_detector_node" and level == 2 and message.startswith("captured: second kind, parametric")
    assert float(values["speed_rad_s"]) == pytest.approx(89.65, abs=0.5) and float(values["speed_ratio"]) < 0.9
    assert all(v != "nan" for *_, vals in got["capture"] for v in vals.values())
    assert {n for _, _, n, _, _ in got["diagnostics"]} >= {"capture_detector_node", "supervisor_node"}
    assert got["supervisor"][-1][4]["mode"] == "idle"


def test_a_stale_detector_makes_the_supervisor_hold_with_an_error():
    isolate(72)
    params = {"speed_target": 130.0, "detector_timeout": 0.5, "stop_time": 30.0}
    with InProcessTwin("second_kind", node_parameters=params, domain_id=72, supervised=True) as twin:
        twin.run_until(0.3, timeout=120)   # boosting towards the zone
        sup = twin.supervisor.supervisor
        assert sup.status.mode == "boost"
        twin.executor.remove_node(twin.detector)  # the detector dies (it no longer runs or publishes)
        assert twin.spin_until(lambda: sup.status.mode == "stale", 10), sup.status
        held = sup.status.command
        t_stale = twin.latest_time
        twin.run_until(t_stale + 2.0, timeout=30)  # the graph goes on, on the supervisor's own ticks
        assert twin.latest_time >= t_stale + 2.0 - 1e-9
        assert sup.status.level == 2 and "detector" in sup.status.reason
        assert twin.motor.motor.supply.applied == pytest.approx(held)


def test_bad_targets_on_the_topic_are_rejected_and_the_last_valid_kept():
    from rclpy.node import Node
    from std_msgs.msg import Float64

    isolate(73)
    holder = {}

    def tool(ctx):
        holder["n"] = Node("target_tool", context=ctx)
        holder["pub"] = holder["n"].create_publisher(Float64, itf.SPEED_TARGET.name, 10)
        return holder["n"]

    with InProcessTwin("second_kind", node_parameters={"stop_time": 60.0}, extra_nodes=[tool], domain_id=73,
                       supervised=True) as twin:
        node = twin.supervisor
        pub = holder["pub"]
        assert twin.spin_until(lambda: pub.get_subscription_count() > 0, 20)
        # confirm delivery from the state it changes (a first message can be lost): re-send until taken
        deadline = time.monotonic() + 20
        while node.supervisor.target != 120.0 and time.monotonic() < deadline:
            pub.publish(Float64(data=120.0))
            twin.spin_for(0.1)
        assert node.supervisor.target == 120.0
        before = node.targets_received
        for bad in (float("nan"), -1.0, 1e9):
            pub.publish(Float64(data=bad))
        assert twin.spin_until(lambda: node.targets_received >= before + 3, 20)
        assert node.supervisor.target == 120.0
        # a flood of bad targets and of repeats of the valid one costs counters, not log lines
        before, start = node.targets_received, time.monotonic()
        for i in range(2000):
            pub.publish(Float64(data=-1.0))
            pub.publish(Float64(data=120.0))
            if i % 4 == 0:
                twin.session.spin_once(0.0)
        twin.spin_for(1.0)
        received = node.targets_received - before
        elapsed = time.monotonic() - start
        assert received >= 200 and node.supervisor.target == 120.0  # (a depth-10 publisher drops some)
        logged = received / 2 - node.log.suppressed.get("rejected targets", 0)
        assert logged <= 5 * (elapsed + 1), (received, logged, elapsed)  # at most 5 lines a second
        assert "new targets" not in node.log.suppressed  # the same target again is no new target: not logged


def test_a_target_publisher_of_the_wrong_type_is_named(monkeypatch):
    """DDS never matches a std_msgs/String publisher (here from a participant of its own, as
    another process is) with the Float64 subscription; the supervisor names it with an ERROR,
    once, instead of ignoring it without a word."""
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    isolate(76)
    with InProcessTwin("second_kind", node_parameters={"stop_time": 60.0}, domain_id=76, supervised=True) as twin:
        node = twin.supervisor
        errors = []
        monkeypatch.setattr(node.get_logger(), "error", lambda text, *a, **k: errors.append(text))
        other = rclpy.Context()
        rclpy.init(context=other, domain_id=76)
        try:
            tool = Node("wrong_tool", context=other)
            tool.create_publisher(String, itf.SPEED_TARGET.name, 10)
            assert twin.spin_until(lambda: errors, 20), "no error about the wrong type"
            twin.spin_for(2.5)
            tool.destroy_node()
        finally:
            rclpy.shutdown(context=other)
    assert len(errors) == 1 and "wrong_tool" in errors[0] and "std_msgs/msg/String" in errors[0], errors


def test_up_supervised_follows_a_target_from_a_tool(tmp_path):
    env = isolate(74)
    log = tmp_path / "up.log"
    with open(log, "w") as out_file:
        up = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "second_kind",
                               "--supervised", "--voltage", "60", "--real-time-factor", "4", "--duration", "30",
                               "--domain-id", "74"], env=env, stdout=out_file, stderr=subprocess.STDOUT, text=True,
                              cwd=str(ROOT))
    try:
        end = time.monotonic() + 90  # the target is given once the detector has seen the capture
        while "captured: second kind" not in log.read_text() and up.poll() is None and time.monotonic() < end:
            time.sleep(0.1)
        target = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "target", "130", "--domain-id", "74",
                                 "--timeout", "90"], env=env, capture_output=True, text=True, timeout=120,
                                cwd=str(ROOT))
        up.wait(timeout=180)
    finally:
        if up.poll() is None:
            up.kill()
    out = log.read_text()
    assert target.returncode == 0 and "confirmed by the supervisor" in target.stdout, target.stdout + target.stderr
    assert up.returncode == 0, out[-3000:]
    lines = [l for l in out.replace("\r", "\n").splitlines() if l.startswith("t ")]
    assert any("captured: second kind" in l for l in lines)
    assert any("supervisor " in l and "-> 130 rad/s" in l for l in lines)
    names = re.findall(r"(\w+) pid \d+", next(l for l in out.splitlines() if " pid " in l))
    assert set(names) == {"clock_node", "motor_node", "rotor_node", "capture_detector_node", "supervisor_node"}


def test_a_sample_bag_recipe_records_the_supervised_graph(tmp_path):
    """``sommer-twin bags make`` in short: the recipe of the supervised sample bag runs the
    five-node graph with a recorder to its stop time and waits for the supervisor's last
    control instant (1.5 s here instead of 20)."""
    from collections import Counter

    from sommer_twin.recording.mcap_scan import McapScan
    from sommer_twin.tools.sample_bags import make_sample_bag

    isolate(78)
    out = make_sample_bag("supervised_second_kind", tmp_path, domain_id=78, duration=1.5)
    scan = McapScan.read(next(out.glob("*.mcap")))
    counts = Counter(scan.topic_of(channel) for channel, _, _ in scan.messages())
    assert counts["/motor/state"] == counts["/rotor/state"] == 376  # 250 Hz: the defaults
    assert counts["/capture/status"] == counts["/supervisor/status"] == counts["/clock"] == 76  # 0, then every 0.02 s
