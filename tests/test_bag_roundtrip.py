"""Round trip: a lockstep run recorded by the recorder node reads back unchanged, and
a SIGKILLed recorder leaves a bag that recovers with at most 1 s missing."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sommer_twin.cosim.steppers import DEFAULT_EXCHANGE_RATE_HZ

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def ros_env(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return tmp_path


class Probe:
    """Deserialising subscriber: what the twin published, message by message."""

    TOPICS = {"/motor/state": "JointState", "/rotor/state": "JointState", "/rotor/whirl": "JointState",
              "/clock": "Clock"}

    def __init__(self, ctx):
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        from sommer_twin.recording.recorder import subscription_qos

        self.node = Node("probe", context=ctx)
        self.got = {t: [] for t in self.TOPICS}
        for topic, kind in self.TOPICS.items():
            self.node.create_subscription(JointState if kind == "JointState" else Clock, topic,
                                          lambda m, t=topic: self.got[t].append(m), subscription_qos(topic))


def _stamp(msg):
    s = msg.clock if hasattr(msg, "clock") else msg.header.stamp
    return s.sec * 1_000_000_000 + s.nanosec


def test_lockstep_run_round_trips(ros_env):
    from rosbags.rosbag2 import Reader

    from sommer_twin.recording.topics import qos_from_rclpy, typestore
    from sommer_twin.nodes.recorder_node import RecorderNode
    from sommer_twin.nodes.graph import InProcessTwin

    bag = ros_env / "run"
    made = {}

    def recorder(ctx):
        made["rec"] = RecorderNode(out=str(bag), scenario="second_kind", overrides=["input.command=70"], context=ctx)
        return made["rec"]

    def probe(ctx):
        made["probe"] = Probe(ctx)
        return made["probe"].node

    t_end = 1.0
    with InProcessTwin("second_kind", ["input.command=70"],
                       node_parameters={"voltage_profile": [0.0, 70.0], "stop_time": t_end},
                       extra_nodes=[recorder, probe], domain_id=60) as twin:
        twin.run_until(t_end, timeout=60)
        assert twin.wait_until_recorded(made["rec"].recorder, timeout=60)
        assert twin.spin_until(lambda: all(len(made["probe"].got[t]) >= n for t, n in twin.published().items()
                                           if t in Probe.TOPICS), timeout=60)
        twin.spin_for(0.2)  # /clock (not counted by the lockstep nodes)
        offered = {t: [qos_from_rclpy(i.qos_profile) for i in made["rec"].get_publishers_info_by_topic(t)]
                   for t in Probe.TOPICS}
        made["rec"].close()
    limit = int(t_end * 1e9)
    published = {t: [m for m in msgs if _stamp(m) <= limit] for t, msgs in made["probe"].got.items()}
    assert len(published["/motor/state"]) == round(t_end * DEFAULT_EXCHANGE_RATE_HZ) + 1  # k = 0 .. 250
    ts = typestore()
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(published) <= set(conns)
        for topic, msgs in published.items():
            back = [(t, ts.deserialize_cdr(d, conns[topic].msgtype))
                    for _, t, d in reader.messages([conns[topic]]) if t <= limit]
            assert len(back) == len(msgs), topic
            for (log_time, b), m in zip(back, msgs):
                assert log_time == _stamp(m)  # log time = simulated time of the message
                if topic == "/clock":
                    assert (b.clock.sec, b.clock.nanosec) == (m.clock.sec, m.clock.nanosec)
                else:
                    assert list(b.name) == list(m.name)
                    np.testing.assert_array_equal(b.position, np.asarray(m.position))
                    np.testing.assert_array_equal(b.velocity, np.asarray(m.velocity))
                    np.testing.assert_array_equal(b.effort, np.asarray(m.effort))
            qos = conns[topic].ext.offered_qos_profiles
            assert qos and qos[0].reliability.name == "RELIABLE"
    _assert_bag_qos_is_what_publishers_offer(bag, offered)


def _assert_bag_qos_is_what_publishers_offer(bag, offered):
    """metadata.yaml's offered_qos_profiles of every topic equal the live publishers' QoS
    and the interface's spec (one source: sommer_twin.interface.topics)."""
    import yaml
    from rosbags.rosbag2.metadata import parse_qos

    from sommer_twin.interface.topics import topic_spec
    from sommer_twin.recording.topics import bag_qos

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    stored = {t["topic_metadata"]["name"]: parse_qos(t["topic_metadata"]["offered_qos_profiles"])
              for t in info["topics_with_message_count"]}
    for topic, live in offered.items():
        assert live, f"no publisher seen on {topic}"
        assert stored[topic] == live, topic
        assert stored[topic] == [bag_qos(topic_spec(topic).qos)], topic


def test_kill_9_recorder_loses_at_most_one_second(ros_env):
    from rosbags.rosbag2 import Reader

    from sommer_twin.recording.recovery import recover
    from sommer_twin.nodes.graph import InProcessTwin

    bag = ros_env / "killed"
    env = dict(os.environ, ROS_DOMAIN_ID="61", PYTHONPATH=str(ROOT), HOME=str(ros_env))
    proc = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "record", "--out", str(bag),
                             "--scenario", "second_kind"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        assert "recording" in proc.stdout.readline()
        with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 60.0],
                                                           "real_time_factor": 2.0}, domain_id=61) as twin:
            twin.run_until(2.5, timeout=60)
            published = twin.latest_time
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (bag / "metadata.yaml").exists()
    rep = recover(bag)
    assert rep.recovered
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/rotor/state"]
        times = [t for _, t, _ in reader.messages(conns)]
    assert times[0] == 0 and np.all(np.diff(times) == round(1e9 / DEFAULT_EXCHANGE_RATE_HZ))  # nothing lost before the last chunk
    lost = published - times[-1] * 1e-9
    print(f"kill -9: published {published:.3f} s, bag ends {times[-1] * 1e-9:.3f} s, lost {lost:.3f} s")
    assert lost <= 1.0
