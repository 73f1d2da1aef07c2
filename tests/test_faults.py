"""Faults a hostile but fair user causes (issue 10), each against the real processes.

One running graph (clock, motor, rotor as separate processes, 30 V on the second-kind
rotor at twice real time) takes, in order: a one-million-element voltage profile, a second
``sommer-twin up`` on its domain, a duplicate ``motor_node`` and, past 10 s of simulated
time, a ``kill -9`` and restart of its rotor node, then of its motor node.  It must come through all of them with
every exchange instant published once and in order, and with a trajectory identical to
the uninterrupted co-simulation (the defaults: the armature coupling at 250 Hz, whose rotor
resumes its armature current from the motor's mirror).  Then: ``up`` killed with SIGKILL leaves no process and
no file, a command lost right after discovery is re-sent until the motor's state shows
it, and every bad input is one ``error:`` line and exit status 2.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64MultiArray

from rosgraph import ROOT, Collector, isolate, node_process, spin_until, stop_graph
from sommer_twin.cosim.steppers import DEFAULT_EXCHANGE_RATE_HZ
from sommer_twin.interface import topics as itf
from sommer_twin.ros.topics import create_publisher
from sommer_twin.tools.launch import twin_params_file

DOMAIN = 121
VOLTS = 30.0
RTF = 2.0
#: ns between two exchange instants (the default rate: every state topic carries each one)
PERIOD_NS = round(1e9 / DEFAULT_EXCHANGE_RATE_HZ)


class Graph:
    """The three node processes and a collector in the test process."""

    def __init__(self, tmp: Path):
        self.env = isolate(DOMAIN)
        self.params = twin_params_file(tmp / "params.yaml", "second_kind", None,
                                       {"voltage_profile": [0.0, VOLTS], "real_time_factor": RTF,
                                        "peer_timeout": 0.5})
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.collector = Collector(self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.collector)
        self.procs = {n: node_process(f"sommer_twin.nodes.{n}", self.params, self.env)
                      for n in ("clock_node", "motor_node", "rotor_node")}

    def rotor_time(self) -> float:
        samples = self.collector.data[itf.ROTOR_STATE]
        return samples[-1][0] * 1e-9 if samples else -1.0

    def spin_until(self, predicate, timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def advance(self, seconds: float, timeout: float = 30.0) -> bool:
        """Spin until the rotor has published ``seconds`` more of simulated time."""
        start = self.rotor_time()
        return self.spin_until(lambda: self.rotor_time() >= start + seconds, timeout)

    def logs(self) -> str:
        """The nodes' logs without the periodic waiting warnings (for failure messages)."""
        return "\n".join(f"{name}: {line}" for name, p in self.procs.items()
                         for line in p.output()[1].splitlines() if "waiting for" not in line)

    def errors(self) -> list[str]:
        return [s.message for arr in self.collector.diagnostics for s in arr.status if s.level == b"\x02"]

    def close(self):
        stop_graph(self.procs, self.executor, self.collector, self.context)


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp("faults"))
    try:
        assert g.spin_until(lambda: g.rotor_time() > 0.5, 60), "the graph did not start"
        yield g
    finally:
        g.close()


def test_huge_voltage_profile_is_rejected_in_one_line_and_the_graph_keeps_stepping(graph):
    pub = create_publisher(graph.collector, itf.VOLTAGE_PROFILE)
    assert graph.spin_until(lambda: pub.get_subscription_count() > 0, 10)
    flood = Float64MultiArray(data=np.full(1_000_000, 6000.0).tolist())
    motor = graph.procs["motor_node"]

    def rejected():
        return "500000 points, more than the 10000 accepted" in motor.output()[1]

    for _ in range(5):  # reliable but volatile: confirm from the motor's log, re-send if lost
        pub.publish(flood)
        if graph.spin_until(rejected, 2.0):
            break
    assert rejected()
    sent_at = graph.rotor_time()
    assert graph.advance(1.0, timeout=5.0), "the lockstep stalled after the flood"
    err = motor.output()[1]
    assert len(err) < 20_000 and err.count("voltage profile") <= 5, err[-2000:]
    assert graph.collector.data[itf.MOTOR_STATE][-1][3][0] == VOLTS  # the command kept, unchanged
    assert graph.rotor_time() > sent_at
    graph.collector.destroy_publisher(pub)


def test_a_second_up_on_the_domain_is_refused_and_the_first_undisturbed(graph):
    before = graph.rotor_time()
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "second_kind",
                           "--domain-id", str(DOMAIN), "--voltage", "50", "--duration", "5"],
                          env=graph.env, capture_output=True, text=True, timeout=60, cwd=str(ROOT))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: a twin is already running on ROS_DOMAIN_ID=121")
    assert "--domain-id" in lines[0] and any(n in lines[0] for n in ("motor_node", "rotor_node", "clock_node"))
    assert "sommer_twin up: clock_node pid" not in proc.stdout  # nothing was started
    assert graph.advance(0.5, timeout=10)
    assert graph.rotor_time() > before
    assert all(v == VOLTS for _, _, _, (v, *_) in graph.collector.data[itf.MOTOR_STATE][-500:])


def test_a_duplicate_motor_node_reports_an_error_and_publishes_nothing(graph):
    dup = node_process("sommer_twin.nodes.motor_node", graph.params, graph.env)
    try:
        assert graph.spin_until(lambda: any("already running on this graph" in e for e in graph.errors()), 30), \
            dup.output()[1][-2000:]
        assert graph.spin_until(lambda: any("another publisher on /motor/state" in e for e in graph.errors()), 10)
        assert graph.advance(0.5, timeout=10)
    finally:
        dup.send_signal(signal.SIGINT)
        dup.finish(20)
    stamps = [s[0] for s in graph.collector.data[itf.MOTOR_STATE]]
    assert stamps == list(range(0, stamps[-1] + 1, PERIOD_NS)), "the duplicate injected motor/state samples"


def test_a_rotor_then_a_motor_killed_after_10_s_rejoin_and_the_run_stays_exact(graph):
    from sommer_twin.cosim.steppers import ExchangeClock, MotorStepper, StructureStepper
    from sommer_twin.simulation.scenario import load_scenario

    assert graph.spin_until(lambda: graph.rotor_time() > 10.5, 60)  # a twin long under way
    kills = {}
    for name in ("rotor_node", "motor_node"):
        old = graph.procs.pop(name)
        old.send_signal(signal.SIGKILL)
        old.wait()
        killed_at = kills[name] = graph.rotor_time()
        started = time.monotonic()
        new = graph.procs[name] = node_process(f"sommer_twin.nodes.{name}", graph.params, graph.env)
        # the collector may still hold a backlog from before the kill (a loaded machine): wait
        # for the new node's own word that it rejoined, then for the run to go on past that
        assert graph.spin_until(lambda: "rejoined the running twin" in new.output()[1], 60), graph.logs()
        print(f"\n{name} restarted after kill -9: rejoined {time.monotonic() - started:.2f} s (wall) after its start")
        rejoined_seen = graph.rotor_time()
        assert graph.spin_until(lambda: graph.rotor_time() > max(killed_at, rejoined_seen) + 1.0, 40), graph.logs()
    data = graph.collector.data
    end = min(data[t][-1][0] for t in itf.STATE_TOPICS)
    scenario = load_scenario("second_kind")
    # the uninterrupted run: the plain loop's protocol, keeping every sample of both sides
    clock = ExchangeClock.from_rate(DEFAULT_EXCHANGE_RATE_HZ)
    motor_ref, rotor_ref = MotorStepper(scenario, clock), StructureStepper(scenario, clock)
    motor_ref.supply.schedule([0.0], [VOLTS])
    m, r = motor_ref.start(), rotor_ref.start()
    motors, rotors = {0: m}, {0: r}
    for k in range(end // PERIOD_NS):
        m, r = motor_ref.step(k, r), rotor_ref.step(k, m)
        motors[k + 1], rotors[k + 1] = m, r
    model = scenario.model
    owner = {itf.MOTOR_STATE: "motor_node", itf.ROTOR_STATE: "rotor_node", itf.ROTOR_WHIRL: "rotor_node"}
    for topic in itf.STATE_TOPICS:  # every exchange instant, in order, before and after the restarts
        stamps = [s[0] for s in data[topic]]
        missing = sorted(set(range(0, max(stamps) + 1, PERIOD_NS)) - set(stamps))
        # kill -9 can take the killed node's last sample with it for a third reader: the peer
        # had it (and offers it on its mirror, which a recorder keeps), the collector not yet
        assert len(missing) <= 1 and all(k >= kills[owner[topic]] * 1e9 - PERIOD_NS for k in missing), (topic, missing)
        if missing:
            print(f"{topic.name}: the killed node's last instant {missing[0] * 1e-9:.3f} s never reached the collector")
        seen, again = set(), []
        for k in stamps:
            (again.append(k) if k in seen else seen.add(k))
        # kill -9 can also cut a delivery the other way round: the collector got the killed
        # node's last instant, the peer not (the peer's mirror then offers the one before); the
        # restarted node resumes from that mirror and sends the instant again -- the same
        # values, checked against the uninterrupted run below (with a rotor killed between an
        # instant's rotor/whirl and rotor/state, only the whirl repeats)
        if not (again == [] or (len(again) == 1 and again[0] >= kills[owner[topic]] * 1e9 - PERIOD_NS)):
            pytest.fail(f"{topic.name}: {len(again)} instants published twice ({again[:3]} ... {again[-1:]})\n"
                        f"{graph.logs()}")
        if again:
            print(f"{topic.name}: the killed node's last instant {again[0] * 1e-9:.3f} s sent again")
    # the rotor's speed and armature current (the twin's, on its armature joint), every whirl
    # coordinate, and the motor's state (charge, angle; current, speed; voltage, torque)
    rotor = [(s[0], s[2]) for s in data[itf.ROTOR_STATE] if s[0] <= end]
    mismatched = [(k, v, rotors[k // PERIOD_NS].shaft_speed) for k, v in rotor
                  if v != (rotors[k // PERIOD_NS].shaft_speed, rotors[k // PERIOD_NS].armature_current)]
    assert not mismatched, f"{len(mismatched)} rotor states differ from the uninterrupted run, first {mismatched[:3]}"
    whirl = [(s[0], s[1]) for s in data[itf.ROTOR_WHIRL] if s[0] <= end]
    assert all(tuple(pos) == rotors[k // PERIOD_NS].whirl_position for k, pos in whirl)
    expect = {k: ((m.charge, m.shaft_angle), (m.current, m.shaft_speed), (m.voltage, m.torque))
              for k, m in motors.items()}
    motor = [(s[0], s[1:]) for s in data[itf.MOTOR_STATE] if s[0] <= end]
    assert all(fields == expect[k // PERIOD_NS] for k, fields in motor)
    assert not [e for e in graph.errors() if "simulation stopped" in e]


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:200]
    except OSError:
        return "?"


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_sigkill_of_up_leaves_no_process_and_no_file(tmp_path):
    env = isolate(122)
    env["TMPDIR"] = str(tmp_path)
    log = open(tmp_path / "up.log", "w")
    up = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "second_kind",
                           "--domain-id", "122", "--voltage", "30"], env=env, stdout=log, stderr=subprocess.STDOUT,
                          cwd=str(ROOT))
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and "omega" not in (tmp_path / "up.log").read_text():
            time.sleep(0.1)
        nodes = _children(up.pid)
        assert len(nodes) == 3, (tmp_path / "up.log").read_text()
    finally:
        up.send_signal(signal.SIGKILL)
        up.wait()
        log.close()
    end = time.monotonic() + 30  # SIGTERM on the launcher's death; each node shuts down cleanly (a loaded machine)
    while time.monotonic() < end and any(_alive(p) for p in nodes):
        time.sleep(0.1)
    left = {p: _cmdline(p) for p in nodes if _alive(p)}
    assert not left, f"node processes outlived their launcher: {left}"
    assert [p.name for p in tmp_path.iterdir()] == ["up.log"]


def test_a_lost_first_command_is_sent_again_until_the_motor_state_shows_it():
    from sommer_twin.nodes.graph import InProcessTwin

    env = isolate(123)
    code = ("from sommer_twin.tools.voltage import send_voltage; import sys; "
            "sys.exit(send_voltage('set', 42.0, domain_id=123, wait_for_match=False, timeout=20))")
    with InProcessTwin("second_kind", node_parameters={"real_time_factor": 1.0}, domain_id=123) as twin:
        tool = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
        end = time.monotonic() + 60
        while tool.poll() is None and time.monotonic() < end:
            twin.spin_for(0.1)
        out, err = tool.communicate(timeout=10)
        assert tool.returncode == 0, out + err
        assert twin.motor.motor.supply.target(twin.motor.motor.clock.time(twin.motor.motor.k)) == 42.0
    sends = int(out.split("(terminal voltage 42 V, ")[1].split(" send")[0])
    assert sends >= 2, out  # the first, published before any reader matched, was lost


EXECUTABLES = {n.executable: n.module for n in itf.NODES}
BAD_INPUTS = [
    (["record", "--out", "/etc/hostname/bag", "--duration", "1"], "cannot create the bag"),
    (["record", "--recover", "/nonexistent/bag"], "no such bag directory"),
    (["up", "--domain-id", "-3"], "--domain-id must be in 0-232"),
    (["up", "--domain-id", "300"], "--domain-id must be in 0-232"),
    (["up", "--real-time-factor", "nan"], "--real-time-factor"),
    (["simulate", "--scenario", "second_kind", "--voltage", "1e300"], "beyond simulation.max_command"),
    (["simulate", "--scenario", "second_kind", "--bogus"], "unrecognized arguments: --bogus"),
    (["motor_node", "-p", "exchange_rate_hz:=abc"], "exchange_rate_hz must be a number"),
    (["motor_node", "--params-file", "/nonexistent.yaml"], "No such file or directory"),
    (["motor_node", "--params-file", "NOT_A_MAPPING"], "expected a mapping of node names"),
    (["motor_node", "ROS_DOMAIN_ID=400"], "ROS_DOMAIN_ID must be an integer in 0-232"),
    (["recorder_node", "-p", "out:=/etc/hostname/bag"], "cannot create the bag"),
    (["rotor_node", "-p", "peer_timeout:=-1.0"], "peer_timeout must be > 0 s"),
]


def test_every_bad_input_is_one_error_line_and_exit_2(tmp_path):
    env = isolate(124)
    not_mapping = tmp_path / "list.yaml"
    not_mapping.write_text("- 1\n- 2\n")
    procs = []
    for argv, expect in BAD_INPUTS:  # concurrently: each is a Python start-up
        e = dict(env)
        if argv[0] in EXECUTABLES:
            args = [a for a in argv[1:] if not a.startswith("ROS_DOMAIN_ID=")]
            e.update(a.split("=", 1) for a in argv[1:] if a.startswith("ROS_DOMAIN_ID="))
            cmd = [sys.executable, "-m", EXECUTABLES[argv[0]], "--ros-args",
                   *[str(not_mapping) if a == "NOT_A_MAPPING" else a for a in args]]
        else:
            cmd = [sys.executable, "-m", "sommer_twin.cli", *argv]
        procs.append((argv, expect, subprocess.Popen(cmd, env=e, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                     text=True, cwd=str(ROOT))))
    for argv, expect, p in procs:
        out, err = p.communicate(timeout=120)
        lines = err.strip().splitlines()
        assert p.returncode == 2, (argv, out, err)
        assert len(lines) == 1 and lines[0].startswith("error: ") and expect in lines[0], (argv, err)


def test_a_full_disk_stops_the_recorder_with_one_line_and_the_bag_recovers(tmp_path):
    """The file-size limit (RLIMIT_FSIZE; Python ignores SIGXFSZ) fails a write exactly as
    a full disk does, without needing one."""
    import resource

    from sommer_twin.nodes.graph import InProcessTwin

    env = isolate(125)
    bag = tmp_path / "bag"

    with InProcessTwin("second_kind", node_parameters={"real_time_factor": 4.0}, domain_id=125) as twin:
        rec = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "record", "--out", str(bag)], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
        end = time.monotonic() + 60
        while not bag.exists() and time.monotonic() < end:  # DDS is up (its shared memory is made): now limit
            twin.spin_for(0.1)
        resource.prlimit(rec.pid, resource.RLIMIT_FSIZE, (300_000, 300_000))
        end = time.monotonic() + 90
        while rec.poll() is None and time.monotonic() < end:
            twin.spin_for(0.1)
        out, err = rec.communicate(timeout=30)
    assert rec.returncode == 2, out + err
    lines = [line for line in err.strip().splitlines() if not line.startswith("[INFO]")]
    assert len(lines) == 1 and lines[0].startswith("error: writing ") and "File too large" in lines[0], err
    assert "--recover" in lines[0]
    fixed = subprocess.run([sys.executable, "-m", "sommer_twin.cli", "record", "--recover", str(bag)], env=env,
                           capture_output=True, text=True, timeout=60, cwd=str(ROOT))
    assert fixed.returncode == 0 and fixed.stdout.startswith("recovered "), fixed.stdout + fixed.stderr
    assert int(fixed.stdout.split()[1]) > 100  # the flushed part is readable
