"""The ROS 2 node set: step responses, determinism, fidelity, one vs three and five processes.

Graphs run at the nodes' default rates (the armature coupling at 250 Hz) unless a test
asks for others, on ROS domain 31 (in-process, EventsExecutor) and 32 (processes), with
localhost discovery and temporary log directories.
"""
import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.experimental import EventsExecutor

from rosgraph import Collector, isolate, node_process, spin_until
from sommer_twin.cosim.run import cosimulate
from sommer_twin.cosim.steppers import DEFAULT_EXCHANGE_RATE_HZ
from sommer_twin.interface import topics as itf
from sommer_twin.nodes.graph import InProcessTwin
from sommer_twin.ros.topics import create_subscription
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.simulation.transient import simulate
from sommer_twin.tools.launch import twin_params_file

DOMAIN = 31
#: Hz, the state topics' rate at the defaults (every exchange)
RATE = DEFAULT_EXCHANGE_RATE_HZ


@pytest.fixture(autouse=True)
def _isolated():
    isolate(DOMAIN)


def instants(duration, **node_parameters) -> int:
    """State messages per topic of a run of ``duration`` s (t = 0 included)."""
    rate = node_parameters.get("state_rate_hz") or node_parameters.get("exchange_rate_hz", RATE)
    return int(round(duration * rate)) + 1


def run_graph(scenario, volts, duration, overrides=None, **node_parameters):
    """Run the in-process graph with a collector; return the collector's data."""
    node_parameters.setdefault("voltage_profile", [0.0, float(volts)])
    node_parameters.setdefault("stop_time", float(duration))
    holder = {}

    def collector(context):
        holder["c"] = Collector(context)
        return holder["c"]

    with InProcessTwin(scenario, overrides, node_parameters=node_parameters, extra_nodes=[collector],
                       domain_id=DOMAIN) as twin:
        twin.run_until(duration, timeout=120)
        c = holder["c"]
        n = instants(duration, **node_parameters)
        spin_until(twin.executor, lambda: all(len(v) >= n for v in c.data.values()), 10.0)
        assert not twin.failed
        return {k: list(v) for k, v in c.data.items()}, twin.rotor.rotor.state.copy()


def mean_last(samples, seconds, index=0, field=2):
    t_end = samples[-1][0]
    return float(np.mean([s[field][index] for s in samples if s[0] >= t_end - seconds * 1e9]))


@pytest.mark.parametrize("volts, expect", [(40.0, "linear"), (60.0, "captured"), (85.0, "escaped")])
def test_second_kind_step_responses(volts, expect):
    data, _ = run_graph("second_kind", volts, 30.0)
    speed = mean_last(data[itf.ROTOR_STATE], 5.0)
    if expect == "linear":
        assert speed == pytest.approx(volts / 0.5, abs=1e-3)
    elif expect == "captured":
        assert speed == pytest.approx(89.66, abs=0.1)
    else:
        assert speed == pytest.approx(volts / 0.5, abs=1e-3)
        whirl = data[itf.ROTOR_WHIRL][-1][1]
        assert math.hypot(*whirl) < 1e-6
    # every exchange instant published once, in order, on every topic
    for topic, samples in data.items():
        stamps = [s[0] for s in samples]
        assert stamps == sorted(stamps) and len(stamps) == len(set(stamps)) == instants(30.0), topic


@pytest.mark.parametrize("scenario, command, low, high", [
    ("first_kind_lateral", 50.0, 72.7, 99.5),         # past 1BW and 1FW, still accelerating at 30 s
    ("first_kind_lateral", 28.0, 47.0, 48.8),         # held below 1BW
    ("first_kind_torsional", 480.0, 144.0, 153.0),    # Zone A escape near 20 s (chapter 148.5)
    ("third_kind_c100", 70.0, 139.9, 140.1),          # escapes the parametric zone
    ("third_kind", 60.0, 89.55, 89.75),               # captured
])
def test_other_scenarios_step_responses_match_monolithic(scenario, command, low, high):
    duration = 30.0
    data, state = run_graph(scenario, command, duration)
    sc = load_scenario(scenario)
    topic_speed = itf.ROTOR_STATE
    index = 1 if scenario == "first_kind_torsional" else 0  # output shaft for the Cardan line
    speed = mean_last(data[topic_speed], 5.0, index=index)
    mono = simulate(sc, command, duration=duration, window=5.0).summary().mean_speed
    assert low <= speed <= high
    assert speed == pytest.approx(mono, rel=5e-3)  # fidelity: within 0.5 % of the monolithic kernel
    # and value for value the plain co-simulation loop
    ref = cosimulate(sc, command, duration=duration)
    assert np.array_equal(state, ref.states[-1, :-1])


@pytest.mark.parametrize("node_parameters", [
    {}, {"state_rate_hz": 1000.0}, {"exchange_rate_hz": 1000.0, "coupling": "extrapolated"},
], ids=["defaults", "1kHz-record", "extrapolated-1kHz"])
def test_deterministic_and_equal_to_cosimulation(node_parameters):
    """Run after run the same record, value for value the plain loop's: at the defaults,
    with the 1 kHz record between the 250 Hz exchanges, and in the torque extrapolation at
    1 kHz (rotor/state without the armature joint, the current the motor's)."""
    a, sa = run_graph("second_kind", 60.0, 3.0, **node_parameters)
    b, sb = run_graph("second_kind", 60.0, 3.0, **node_parameters)
    assert a == b and np.array_equal(sa, sb)
    ref = cosimulate(load_scenario("second_kind"), 60.0, duration=3.0, **node_parameters)
    assert len(a[itf.ROTOR_STATE]) == ref.time.size == instants(3.0, **node_parameters)
    assert [s[0] for s in a[itf.ROTOR_STATE]] == np.round(ref.time * 1e9).astype(np.int64).tolist()
    speeds = [s[2][0] for s in a[itf.ROTOR_STATE]]
    assert speeds == list(ref.states[:, 5])
    whirl = [list(s[1]) for s in a[itf.ROTOR_WHIRL]]
    assert whirl == ref.states[:, :2].tolist()
    volts = [s[3][0] for s in a[itf.MOTOR_STATE]]
    assert volts == list(ref.command)
    if node_parameters.get("coupling") == "extrapolated":
        assert all(len(s[2]) == 1 for s in a[itf.ROTOR_STATE])
        current = [s[2][0] for s in a[itf.MOTOR_STATE]]
    else:  # the twin's current: the rotor's armature joint (motor/state's is the motor's prediction)
        current = [s[2][1] for s in a[itf.ROTOR_STATE]]
    assert current == list(ref.states[:, 6])


#: the supervised run of the process test: captured at 60 V, a 130 rad/s target at 1 s (the dip, the
#: boost through the zone, the descent); a detector slowed by a loaded machine must not look stale
#: (a wall-clock rule) and change what the supervisor decides
SUPERVISED = {"speed_target": 130.0, "speed_target_time": 1.0, "detector_timeout": 60.0}
#: what the supervisor decides, per status: its instant and these values (not its identity, a random token)
DECISION_KEYS = ("mode", "outcome", "plan", "command", "attempt", "commands_sent", "safe_command")


def _decisions(statuses) -> list:
    return [(stamp, tuple(values.get(k) for k in DECISION_KEYS)) for stamp, values in _by_instant(statuses)]


def _by_instant(records) -> list:
    """``records`` (stamp first) in the order of their instants, each instant once.  A
    reliable message the writer sent before the reader had matched it is repaired on the
    writer's next heartbeat (Fast DDS: up to 3 s later), after newer ones: CI saw the
    supervisor's status of t = 0 arrive after the rest.  A repeat must equal the first."""
    first: dict = {}
    for record in records:
        assert first.setdefault(record[0], record) == record, ("one instant, two contents", record)
    return [first[stamp] for stamp in sorted(first)]


def _instants_held(records) -> int:
    return len({record[0] for record in records})


def _status_probe(context, statuses):
    from rclpy.node import Node

    from sommer_twin.ros.diagnostics import read_status

    node = Node("status_probe", context=context)
    create_subscription(node, itf.SUPERVISOR_STATUS, lambda m: statuses.append(read_status(m)[::4]))
    return node


def _one_process(duration, supervised, node_parameters):
    """The state topics and the supervisor's decisions of the graph in one process."""
    holder, statuses = {}, []
    extra = [lambda ctx: holder.setdefault("c", Collector(ctx))]
    if supervised:
        extra.append(lambda ctx: _status_probe(ctx, statuses))
    with InProcessTwin("second_kind", node_parameters=node_parameters, extra_nodes=extra, domain_id=DOMAIN,
                       supervised=supervised) as twin:
        twin.run_until(duration, timeout=300)
        n, last = instants(duration, **node_parameters), int(round(duration / 0.02))
        assert spin_until(twin.executor, lambda: all(_instants_held(v) >= n for v in holder["c"].data.values())
                          and (not supervised or _instants_held(statuses) >= last + 1), 30.0)
        return {k: _by_instant(v) for k, v in holder["c"].data.items()}, _decisions(statuses)


@pytest.mark.parametrize("supervised", [False, True], ids=["three", "five"])
def test_node_processes_equal_one_process_bit_for_bit(tmp_path, supervised):
    """clock_node, motor_node and rotor_node -- and capture_detector_node and
    supervisor_node, the motor in supervised lockstep -- as separate processes publish the
    same record as the graph in one process, value for value (decoded, never as bytes), and
    the supervisor decides the same at the same instants; /clock follows at 50 Hz."""
    duration = 6.0 if supervised else 2.0
    params = {"voltage_profile": [0.0, 60.0], "stop_time": duration, **(SUPERVISED if supervised else {})}
    one, decided = _one_process(duration, supervised, dict(params))
    if supervised:  # the supervisor acted: captured, a plan, commands sent at control instants
        assert any(values[2] for _, values in decided) and int(decided[-1][1][5]) >= 2, decided[-1]
    env = isolate(32)
    if supervised:
        params["supervised"] = True
    params_file = twin_params_file(tmp_path / "p.yaml", "second_kind", None, params)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=32)
    procs, statuses = [], []
    modules = ["clock_node", "motor_node", "rotor_node"] + (["capture_detector_node", "supervisor_node"]
                                                             if supervised else [])
    try:
        collector = Collector(context, topics=(itf.MOTOR_STATE, itf.ROTOR_STATE, itf.ROTOR_WHIRL),
                              typed=(itf.ROTOR_STATE,))
        ex = EventsExecutor(context=context)
        ex.add_node(collector)
        if supervised:
            ex.add_node(_status_probe(context, statuses))
        clock_seen = []

        create_subscription(collector, itf.CLOCK, lambda m: clock_seen.append(m.clock.sec * 1_000_000_000
                                                                               + m.clock.nanosec))
        for mod in modules:
            procs.append(node_process(f"sommer_twin.nodes.{mod}", params_file, env))
        n, last = instants(duration), int(round(duration / 0.02))
        ok = spin_until(ex, lambda: all(_instants_held(v) >= n for v in collector.data.values())
                        and clock_seen and max(clock_seen) >= duration * 1e9 - 1
                        and (not supervised or _instants_held(statuses) >= last + 1), 180.0)
        assert ok, ({k: _instants_held(v) for k, v in collector.data.items()}, max(clock_seen, default=None),
                    _instants_held(statuses))
        for topic in one:
            assert _by_instant(collector.data[topic])[:n] == one[topic][:n], topic
        assert _decisions(statuses) == decided
        assert sorted(clock_seen) == list(range(0, int(duration * 1e9) + 1, 20_000_000))  # every 0.02 s, none between
        ex.shutdown()
        collector.destroy_node()
    finally:
        for p in procs:
            p.send_signal(2)
        outputs = [p.finish(timeout=30) for p in procs]
        rclpy.shutdown(context=context)
    for p, (_, err) in zip(procs, outputs):
        assert p.returncode == 0, err
    isolate(DOMAIN)


def test_real_time_factor_paces_simulated_time():
    ahead = []
    with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 60.0], "real_time_factor": 2.0},
                       domain_id=DOMAIN) as twin:
        lockstep = twin.rotor.lockstep

        def check(k, t):
            if t is not None and lockstep._wall_start is not None:
                ahead.append(t - 2.0 * (time.monotonic() - lockstep._wall_start))

        twin.rotor.on_step, on_step = (lambda k, t: (check(k, t), on_step(k, t))), twin.rotor.on_step
        twin.run_until(1.2, timeout=30)
    # pacing holds simulated time back to 2x the wall clock since the pace began: never
    # ahead of it (a twin that fell behind on a loaded machine may catch up, never overtake;
    # how close to 2x a machine gets is a benchmark figure, bench/bench_graph.py)
    assert len(ahead) > 250 and max(ahead) <= 1e-3 + 1e-9, max(ahead)


def test_namespaced_twin_keeps_to_its_namespace():
    """Two twins side by side: topics are relative, so a namespace separates them."""
    holder = {}

    def collectors(context):
        holder["in"] = Collector(context, topics=(itf.ROTOR_STATE,), namespace="/twin_a")
        return holder["in"]

    def outsider(context):
        holder["out"] = Collector(context, topics=(itf.ROTOR_STATE,))
        return holder["out"]

    with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 40.0], "stop_time": 0.5},
                       extra_nodes=[collectors, outsider], domain_id=DOMAIN, namespace="twin_a") as twin:
        twin.run_until(0.5, timeout=60)
        spin_until(twin.executor, lambda: len(holder["in"].data[itf.ROTOR_STATE]) >= instants(0.5), 10.0)
        assert twin.rotor.get_namespace() == "/twin_a"
        assert len(holder["in"].data[itf.ROTOR_STATE]) == instants(0.5)
        assert holder["out"].data[itf.ROTOR_STATE] == []


@pytest.mark.parametrize("fallback", [False, True])
def test_a_standby_reader_keeps_the_newest_messages_and_no_executor_takes_them(fallback, monkeypatch):
    """The motor's reader of rotor/whirl: the middleware keeps the newest ``depth``
    messages until the node takes them; an executor spinning the node never runs a callback
    for them (the fallback, where rclpy's implementation is not as expected, does)."""
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from sommer_twin.ros import topics
    from sommer_twin.ros.topics import StandbyReader, create_publisher

    if fallback:
        monkeypatch.setattr(topics, "_untaken_subscription", lambda *args: None)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        node = Node("standby_test", context=context)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        reader = StandbyReader(node, itf.ROTOR_WHIRL, depth=5)
        assert (reader._handle is None) == fallback
        assert len(list(node.subscriptions)) == (1 if fallback else 0)
        pub = create_publisher(node, itf.ROTOR_WHIRL)
        spin_until(executor, lambda: pub.get_subscription_count() == 1, 10.0)
        for k in range(12):
            msg = JointState()
            msg.header.stamp.nanosec = k
            pub.publish(msg)
        assert pub.wait_for_all_acked(Duration(seconds=10)), "the reader did not acknowledge"
        for _ in range(10):  # what an executor would take (the fallback's callbacks run here)
            executor.spin_once(timeout_sec=0.05)
        stamps = [deserialize_message(raw, JointState).header.stamp.nanosec
                  for raw in reader.take()]
        assert stamps == [7, 8, 9, 10, 11], "the newest five, oldest first"
        assert reader.take() == []
        reader.destroy()
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_an_on_demand_subscription_lives_while_needed_and_lingers_before_it_goes():
    from sommer_twin.interface import topics as itf
    from sommer_twin.ros.topics import OnDemandSubscription

    class Node:
        def __init__(self):
            self.created = self.destroyed = 0

        def create_subscription(self, *args, raw=False):
            self.created += 1
            return object()

        def destroy_subscription(self, sub):
            self.destroyed += 1

    node = Node()
    sub = OnDemandSubscription(node, itf.ROTOR_SAMPLES, lambda raw: None, linger=1.0)
    assert sub.active and node.created == 1
    sub.update(False, 10.0)
    sub.update(False, 10.9)
    assert sub.active, "unneeded for less than its linger"
    sub.update(True, 11.0)
    sub.update(False, 11.5)
    sub.update(False, 12.4)
    assert sub.active, "the linger starts again after a need"
    sub.update(False, 12.5)
    assert not sub.active and node.destroyed == 1
    sub.update(True, 13.0)
    assert sub.active and node.created == 2


def test_clock_follows_at_its_rate_and_at_the_stop_instant():
    """/clock every 0.02 s (50 Hz) of the rotor's instants, never between, and the pair's
    last instant when its stop time is off that grid (0.51 s: the lockstep stops at the
    exchange 0.512 s, so ``up --duration`` ends on it); 125 Hz gives every second exchange."""
    for clock_rate, stop, want in ((50.0, 0.51, [*range(0, 510_000_001, 20_000_000), 512_000_000]),
                                   (125.0, 0.1, list(range(0, 100_000_001, 8_000_000)))):
        seen = []

        def probe(context):
            from rclpy.node import Node

            node = Node("clock_probe", context=context)
            create_subscription(node, itf.CLOCK, lambda m: seen.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec))
            return node

        params = {"voltage_profile": [0.0, 60.0], "stop_time": stop, "clock_rate_hz": clock_rate}
        with InProcessTwin("second_kind", node_parameters=params, extra_nodes=[probe], domain_id=DOMAIN) as twin:
            twin.run_until(stop, timeout=60)
            assert twin.spin_until(lambda: seen and seen[-1] == want[-1], 10.0), seen[-3:]
        assert seen == want
