"""`sommer-twin play`: a bag's messages published at their recorded pace, stamps as recorded.

ROS domain 143 (in-process: play in the main thread, a subscriber on its own context in
a thread) and 144 (a play process stopped with Ctrl-C); localhost discovery; temp logs.
"""
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from rosgraph import ROOT, isolate
from sommer_twin.interface.cdr import decode_stamp_ns
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.recording.playback import plan_playback

RIG = str(ROOT / "bags" / "rig_second_kind")
STATE_TOPICS = ("/rig/drive/joint_states", "/rig/rotor/joint_states", "/rig/rotor/proximity")


class Listener:
    """Raw subscriptions on a context of its own, spun in a thread: (arrival monotonic s, stamp ns) per topic."""

    def __init__(self, domain: int, topics):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node("play_listener", context=self.context)
        self.got = {t: [] for t in topics}
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        for t in topics:
            cls = Clock if t == "/clock" else JointState
            self.node.create_subscription(cls, t, lambda raw, t=t: self.got[t].append(
                (time.monotonic(), decode_stamp_ns(raw))), qos, raw=True)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        import rclpy

        self._stop.set()
        self.thread.join(timeout=10)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def test_play_publishes_a_piece_of_the_rig_bag_at_its_pace_with_its_stamps():
    """1 s of bags/rig_second_kind (1,500 JointStates, 3 x 500 Hz, jittered stamps) at rate
    2 with /clock: every message arrives, in order, with its recorded stamp, spread over
    0.5 s of wall time as the log times say."""
    from sommer_twin.tools.play import play

    isolate(143)
    plan = plan_playback(RIG, rate=2.0, window=(5.0, 6.0), clock=True)
    expected = {t: [] for t in STATE_TOPICS}
    for i in range(len(plan)):
        topic = plan.topics[int(plan.which[i])]
        if topic in expected:
            expected[topic].append(decode_stamp_ns(plan.payload(i)))
    listener = Listener(143, STATE_TOPICS + ("/clock",))
    lines = []
    try:
        t0 = time.monotonic()
        code = play(RIG, rate=2.0, clock_hz=100.0, window=(5.0, 6.0), delay=1.5, domain_id=143, out=lines.append)
        wall = time.monotonic() - t0
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(len(listener.got[t]) < len(v) for t, v in expected.items()):
            time.sleep(0.05)
    finally:
        listener.close()
    assert code == 0, lines
    assert any(l.startswith("playing 1513 messages over 0.50 s (rate 2, /clock at 100 Hz)") for l in lines), lines
    first_log = min(arrivals[0][0] for arrivals in listener.got.values() if arrivals)
    for topic, stamps in expected.items():
        got = listener.got[topic]
        assert [s for _, s in got] == stamps, topic  # every message, in order, stamped as recorded
        arrival = np.array([a for a, _ in got]) - first_log
        due = (np.array(stamps) - plan.start_ns) * 1e-9 / 2.0  # the stamps trail the log times by 1 ms
        lag = arrival - due
        assert np.ptp(lag) < 0.1, (topic, lag.min(), lag.max())  # paced, not in a burst nor stretched
    span = max(a[-1][0] for a in listener.got.values()) - first_log
    assert 0.45 < span < 0.65 and wall >= 1.5 + 0.5
    clock = np.array([s for _, s in listener.got["/clock"]])
    assert 40 <= clock.size <= 52 and np.all(np.diff(clock) > 0)
    assert clock[0] >= plan.start_ns and clock[-1] <= plan.end_ns and clock[-1] - clock[0] > 0.9e9


def test_play_stops_on_ctrl_c_with_status_130():
    env = isolate(144)
    proc = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "play", RIG, "--window", "0:0.2", "--loop",
                             "--delay", "0", "--domain-id", "144"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
    out = ""
    deadline = time.monotonic() + 60
    while "playing" not in out and time.monotonic() < deadline and proc.poll() is None:
        out += proc.stdout.readline()
    time.sleep(1.0)  # five passes of the 0.2 s window
    proc.send_signal(signal.SIGINT)
    rest, err = proc.communicate(timeout=30)
    out += rest
    assert proc.returncode == 130, out + err
    played = int(out.split("played ")[1].split()[0])
    one_pass = len(plan_playback(RIG, window=(0.0, 0.2)))
    assert "(stopped)" in out and played > 2 * one_pass, out  # looped: more than two passes of the window


@pytest.mark.parametrize("kwargs, message", [
    ({"topics": ["/nope"]}, "--topics: the bag has no topic /nope"),
    ({"remap": ["motor/state:=/rig/nope"]}, "--remap motor/state:=/rig/nope: the bag has no topic /rig/nope"),
    ({"remap": ["a:=/rig/drive/joint_states", "a:=/rig/rotor/joint_states"]},
     "--remap: two bag topics published as /a"),
    ({"rate": 0.0}, "--rate must be > 0"),
    ({"window": (100.0, 200.0)}, "no message to play in the window"),
])
def test_bad_input_is_refused_before_anything_is_published(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        plan_playback(RIG, **kwargs)


def test_the_plan_keeps_the_recorded_qos_order_and_names():
    plan = plan_playback(RIG, remap=["motor/state:=/rig/drive/joint_states"], topics=list(STATE_TOPICS))
    assert plan.published[plan.topics.index("/rig/drive/joint_states")] == "/motor/state"
    assert all(q.reliable and not q.transient_local and q.depth == 10 for q in plan.qos)  # as recorded: volatile
    assert np.all(np.diff(plan.times) >= 0) and len(plan) == 11852 + 11850 + 11852
    twin = plan_playback(str(ROOT / "bags" / "second_kind"), clock=True)
    assert "/clock" not in twin.topics and twin.notes  # --clock replaces the bag's own
    state = twin.qos[twin.topics.index("/motor/state")]
    assert state.reliable and state.transient_local  # the twin's state topics were offered transient-local
