"""Faults of the supervised graph (issue 17), against the real processes.

One supervised twin (clock, motor, rotor, capture_detector, supervisor as processes,
Section 5 at wall-clock pace) is given 130 rad/s and takes, in order: a ``kill -9`` of
its supervisor in its 87 V boost (the motor steps on under the declared safe command
after ``supervisor_wait``; a restarted supervisor resumes the target), a ``kill -9`` of
its detector (the supervisor goes stale; a restarted detector publishes from the
present), a 10 s SIGSTOP of the supervisor (no false stale, ``reached`` kept), and a
second supervisor (it stands by with an ERROR).  Every verdict is the plant's record
(rotor speed, motor voltage), and no ``supervisor/status`` instant ever carries two
contents.  The wall times measured are printed (``pytest -s``).  Then ``up``
restarts a crashed node, and with ``--no-respawn`` stops.

A slow machine must not fail these tests.  The only wall-clock bounds asserted are the
product's own (the motor's 5 s lease, the supervisor's 2 s detector timeout), with a
slack scaled by how far the twin, paced at real time, fell behind it (:meth:`slowness`).
Every other wait serves only the test, and is counted in the twin's simulated time
(:meth:`wait_for`): it fails when the twin has run that much further without the event.
A hang shows up as a twin that makes no progress at all for :data:`STALL` s.
"""
from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64

from rosgraph import ROOT, Collector, isolate, node_process, spin_until, stop_graph
from sommer_twin.interface import topics as itf
from sommer_twin.interface.status import SupervisorKey
from sommer_twin.ros.diagnostics import read_status
from sommer_twin.ros.topics import create_publisher, create_subscription
from sommer_twin.tools.launch import twin_params_file

DOMAIN = 131
TARGET = 130.0
#: s of wall time without any progress of the twin (or, in a wait on a held twin, at all)
#: after which a wait fails: a hang, not a slow machine
STALL = 120.0
#: s of slack on a wall-clock bound of the product's (the lease, the detector timeout) on an
#: idle machine, scaled by :meth:`SupervisedGraph.slowness`
SLACK = 3.0
MODULES = {"clock_node": "clock_node", "motor_node": "motor_node", "rotor_node": "rotor_node",
           "capture_detector": "capture_detector_node", "supervisor": "supervisor_node"}


class SupervisedGraph:
    """The five node processes and a collector (state, statuses, /diagnostics, arrival times)."""

    def __init__(self, tmp: Path):
        self.env = isolate(DOMAIN)
        self.params = twin_params_file(tmp / "params.yaml", "second_kind", None,
                                       {"voltage_profile": [0.0, 0.0], "real_time_factor": 1.0, "join_wait": 0.0,
                                        "supervised": True, "peer_timeout": 0.5})
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.collector = Collector(self.context)
        self.statuses = []     # (wall, stamp ns, identity, values) of supervisor/status
        self.captures = []     # (wall, stamp ns) of capture/status
        self.arrivals = []     # (wall, stamp ns) of rotor/state
        create_subscription(self.collector, itf.SUPERVISOR_STATUS, self._status)
        create_subscription(self.collector, itf.CAPTURE_STATUS,
                            lambda m: self.captures.append((time.monotonic(), read_status(m)[0])))
        create_subscription(self.collector, itf.ROTOR_STATE,
                            lambda raw: self.arrivals.append((time.monotonic(), _stamp_of(raw))), raw=True)
        self.target_pub = create_publisher(self.collector, itf.SPEED_TARGET)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.collector)
        self.procs = {}
        for name in MODULES:
            self.start(name)

    def start(self, name: str, key: str | None = None):
        proc = node_process(f"sommer_twin.nodes.{MODULES[name]}", self.params, self.env)
        self.procs[key or name] = proc
        return proc

    def kill(self, name: str, sig=signal.SIGKILL):
        proc = self.procs.pop(name)
        proc.send_signal(sig)
        proc.wait()
        return proc

    def _status(self, msg):
        stamp, _, _, _, values = read_status(msg)
        self.statuses.append((time.monotonic(), stamp, values.get(SupervisorKey.IDENTITY, ""), values))

    def rotor_time(self) -> float:
        samples = self.collector.data[itf.ROTOR_STATE]
        return samples[-1][0] * 1e-9 if samples else -1.0

    def speed(self) -> float:
        samples = self.collector.data[itf.ROTOR_STATE]
        # the spin joint's speed (Section 5 has one; the armature joint's current follows it)
        return samples[-1][2][0] if samples else math.nan  # nothing yet (a loaded machine)

    def voltage(self) -> float:
        samples = self.collector.data[itf.MOTOR_STATE]
        return samples[-1][3][0] if samples else math.nan

    def status(self) -> dict:
        return self.statuses[-1][3] if self.statuses else {}

    def spin_until(self, predicate, timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def wait_for(self, predicate, sim_seconds: float, held: bool = False) -> bool:
        """Spin until ``predicate()``; False once the twin has run ``sim_seconds`` of simulated
        time past the start without it, or has made no progress for :data:`STALL` s of wall
        time.  ``held``: the twin is expected to stand still meanwhile (waiting for a process
        that starts): then only the stall bound applies."""
        start, last_t, last_wall = self.rotor_time(), self.rotor_time(), time.monotonic()
        while not predicate():
            self.executor.spin_once(timeout_sec=0.05)
            now_t, now = self.rotor_time(), time.monotonic()
            if now_t > last_t:
                last_t, last_wall = now_t, now
            if not held and now_t > start + sim_seconds:
                return bool(predicate())
            if now - last_wall > STALL:
                return bool(predicate())
        return True

    def slowness(self, window: float = 10.0) -> float:
        """How far the twin, paced at real time, fell behind it over the last ``window`` s of
        wall time (1: kept up; 2: ran at half speed): the factor by which this machine is
        slow right now, for the slack on a wall-clock bound."""
        arrivals = [(w, s) for w, s in self.arrivals if w >= self.arrivals[-1][0] - window] if self.arrivals else []
        if len(arrivals) < 2 or arrivals[-1][0] - arrivals[0][0] < 1.0:
            return 1.0
        rate = (arrivals[-1][1] - arrivals[0][1]) * 1e-9 / (arrivals[-1][0] - arrivals[0][0])
        return max(1.0, 1.0 / max(rate, 0.05))

    def mean_speed(self, seconds: float) -> float:
        data = self.collector.data[itf.ROTOR_STATE]
        end = data[-1][0]
        return float(np.mean([s[2][0] for s in data if s[0] >= end - seconds * 1e9]))

    def errors(self, since: float = 0.0) -> list[str]:
        return [f"{s.name}: {s.message}" for wall, arr in self.collector.diagnostics_at
                for s in arr.status if s.level == b"\x02" and wall >= since]

    def logs(self) -> str:
        return "\n".join(f"{name}: {line}" for name, p in self.procs.items()
                         for line in p.output()[1].splitlines() if "waiting for" not in line)[-6000:]

    def close(self):
        stop_graph(self.procs, self.executor, self.collector, self.context)


def _stamp_of(raw) -> int:
    from sommer_twin.interface.cdr import decode_joint_state

    return decode_joint_state(raw)[0]


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    g = SupervisedGraph(tmp_path_factory.mktemp("supervised_faults"))
    try:
        assert g.wait_for(lambda: g.rotor_time() > 0.05 and g.statuses, 10.0, held=True), g.logs()
        g.figures = {}
        yield g
    finally:
        print("\nsupervised faults, figures:", g.figures)
        g.close()


def _contradictions(statuses) -> list:
    """Instants published with two different contents (any identity)."""
    seen: dict = {}
    for _, stamp, identity, values in statuses:
        seen.setdefault(stamp, set()).add(tuple(sorted(values.items())))
    return [s for s, contents in seen.items() if len(contents) > 1]


def test_a_supervisor_killed_mid_boost_leaves_the_motor_safe_and_a_restarted_one_resumes(graph):
    g = graph
    # the target, confirmed from the supervisor's own status (a volatile message may be lost)
    start = g.rotor_time()
    while g.status().get(SupervisorKey.TARGET) != "130" and g.rotor_time() < start + 20.0:
        g.target_pub.publish(Float64(data=TARGET))
        g.wait_for(lambda: g.status().get(SupervisorKey.TARGET) == "130", 1.0)
    assert g.status().get(SupervisorKey.TARGET) == "130", g.logs()
    # the boost past the zone (87.4 V, then its 1 s dwell), on the motor's record
    assert g.wait_for(lambda: g.voltage() > 80.0 and g.speed() > 100.0
                      and g.status().get(SupervisorKey.MODE) in ("boost", "dwell"), 60.0), g.logs()
    slow = g.slowness()
    killed = g.kill("supervisor")
    old_identity = g.statuses[-1][2]
    safe = float(g.status()[SupervisorKey.SAFE_COMMAND])
    t_kill, w_kill = time.monotonic(), g.rotor_time()
    # the lease: a wall-clock bound of the product's (the twin is held meanwhile)
    assert g.wait_for(lambda: any("stepping on without it" in e for e in g.errors(t_kill)), 0.0, held=True), g.logs()
    wall_to_safe = time.monotonic() - t_kill
    assert g.wait_for(lambda: abs(g.voltage() - safe) < 1e-6, 1.0), (g.voltage(), safe)
    sim_at_safe = g.rotor_time()
    assert g.wait_for(lambda: g.rotor_time() > sim_at_safe + 2.0, 3.0), "the motor steps on without it"
    after = [s[2][0] for s in g.collector.data[itf.ROTOR_STATE] if s[0] >= w_kill * 1e9]
    # on the twin's own record (not when this process read it): the killed supervisor's last
    # instant, and the first instant the motor applied the safe command after it
    last_status = max(stamp for _, stamp, identity, _ in g.statuses if identity == old_identity) * 1e-9
    first_safe = min(m[0] for m in g.collector.data[itf.MOTOR_STATE]
                     if m[0] * 1e-9 > last_status and abs(m[3][0] - safe) < 1e-6) * 1e-9
    g.figures["supervisor kill -9 mid-boost"] = {
        "wall s to safe state": round(wall_to_safe, 2),
        "simulated s boosting after the last status": round(first_safe - last_status, 3),
        "safe command V": round(safe, 2), "rotor peak speed after the kill rad/s": round(max(after), 2)}
    assert first_safe - last_status < 0.1, "the lockstep waited: the boost did not go on in simulated time"
    # the lease runs from the motor's hold, which may begin a moment before the kill (a
    # supervisor that was late with its last status): at least 5 s after that status arrived
    # (here, to within this process's reading of it), at most 5 s after the kill plus the slack
    last_arrival = max(w for w, _, identity, _ in g.statuses if identity == old_identity)
    assert t_kill + wall_to_safe - last_arrival >= 5.0 - 0.25, (t_kill + wall_to_safe - last_arrival)
    assert wall_to_safe < 5.0 + SLACK * slow, (wall_to_safe, slow)
    # a restarted supervisor resumes the target from the motor's mirror and reaches it
    t_restart = time.monotonic()
    new = g.start("supervisor")
    assert g.wait_for(lambda: g.statuses[-1][2] not in ("", old_identity), 60.0), new.output()[1][-3000:]
    g.figures["supervisor rejoin wall s"] = round(time.monotonic() - t_restart, 2)
    assert g.wait_for(lambda: "resumed from" in new.output()[1], 10.0), new.output()[1][-3000:]
    # (the motor's latched mirror may reach it after its first, idle statuses: then the next ones)
    assert g.wait_for(lambda: g.status().get(SupervisorKey.TARGET) == "130", 1.0), new.output()[1][-3000:]
    assert g.wait_for(lambda: g.status().get(SupervisorKey.OUTCOME) == "reached"
                      and abs(g.mean_speed(1.0) - TARGET) < 0.01 * TARGET, 120.0), g.logs()
    assert not _contradictions(g.statuses)
    assert killed.returncode == -signal.SIGKILL


def test_a_detector_killed_makes_the_supervisor_stale_and_a_restarted_one_publishes_from_the_present(graph):
    g = graph
    slow = g.slowness()
    t_kill = time.monotonic()
    g.kill("capture_detector")
    # the detector timeout: a wall-clock bound of the product's (the twin is held meanwhile)
    assert g.wait_for(lambda: any(e.startswith("supervisor_node: stale") for e in g.errors(t_kill)), 0.0,
                      held=True), g.logs()
    stale_at = g.rotor_time()
    g.wait_for(lambda: False, 4.0)  # the graph goes on on the supervisor's own ticks
    assert g.rotor_time() >= stale_at + 4.0 - 1e-9, g.logs()
    gaps = [b[0] - a[0] for a, b in zip(g.arrivals, g.arrivals[1:]) if b[0] >= t_kill]
    g.figures["detector kill -9: longest stall wall s"] = round(max(gaps), 2)
    assert max(gaps) < 2.0 + SLACK * max(slow, g.slowness()), "the lockstep waits for a stale detector only its timeout"
    present = g.rotor_time()
    t_restart = time.monotonic()
    new = g.start("capture_detector")
    assert g.wait_for(lambda: g.captures and g.captures[-1][0] > t_restart + 0.1, 60.0), new.output()[1][-3000:]
    g.figures["detector rejoin wall s"] = round(time.monotonic() - t_restart, 2)
    first_new = next(s for w, s in g.captures if w > t_restart)
    assert first_new * 1e-9 >= present - 0.5, "it starts from the present, not from instant 0"
    assert g.wait_for(lambda: "joined the running twin" in new.output()[1], 10.0), new.output()[1][-3000:]
    assert g.wait_for(lambda: abs(g.mean_speed(1.0) - TARGET) < 0.01 * TARGET, 30.0)


def test_a_paused_supervisor_raises_no_false_stale_and_keeps_reached(graph):
    g = graph
    assert g.wait_for(lambda: g.status().get(SupervisorKey.OUTCOME) == "reached", 60.0), g.logs()
    sup = g.procs["supervisor"]
    sup.send_signal(signal.SIGSTOP)
    time.sleep(0.2)
    g.spin_until(lambda: False, 10.0)  # 10 s stopped (the fault itself); the motor steps on under the hold
    t_cont = time.monotonic()
    sup.send_signal(signal.SIGCONT)
    # 3 s of statuses after the pause, counted in the twin's time
    back = g.rotor_time()
    assert g.wait_for(lambda: g.statuses[-1][0] > t_cont and g.rotor_time() > back + 3.0, 30.0), g.logs()
    stale = [e for e in g.errors(t_cont) if e.startswith("supervisor") and "stale" in e]
    assert not stale, stale
    after = [v for w, _, _, v in g.statuses if w > t_cont]
    assert after and all(v[SupervisorKey.OUTCOME] == "reached" for v in after), g.logs()
    assert abs(g.mean_speed(1.0) - TARGET) < 0.01 * TARGET


def test_a_second_supervisor_stands_by_with_an_error(graph):
    g = graph
    t0 = time.monotonic()
    second = g.start("supervisor", key="second_supervisor")
    try:
        t_twin = g.rotor_time()
        assert g.wait_for(lambda: any("stands by" in e for e in g.errors(t0)), 60.0), (
            f"twin t = {t_twin:.2f} -> {g.rotor_time():.2f} s over {time.monotonic() - t0:.1f} s of wall time; second "
            f"supervisor returncode {second.poll()}, its log:\n{second.output()[1][-3000:]}\n{g.logs()}")
        line = next(e for e in g.errors(t0) if "stands by" in e)
        assert len(set(re.findall(r"supervisor\w*/\w+", line))) >= 2, line  # names both
        t1 = g.rotor_time()
        assert g.wait_for(lambda: g.rotor_time() > t1 + 3.0, 6.0)
        assert abs(g.mean_speed(3.0) - TARGET) < 0.01 * TARGET
        identities = {i for w, _, i, _ in g.statuses if w > t0}
        if len(identities) != 1:
            theirs = [(w - t0, stamp * 1e-9, i, v.get(SupervisorKey.MODE), v.get(SupervisorKey.TARGET))
                      for w, stamp, i, v in g.statuses if w > t0 and i != identities and i in identities]
            own = {i for w, _, i, _ in g.statuses if w <= t0}
            pytest.fail(f"statuses of {identities} after the second started (before: {own}):\n"
                        + "\n".join(str(x) for x in theirs if x[2] not in own)[:3000]
                        + f"\nsecond:\n{second.output()[1][-3000:]}\n{g.logs()}")
    finally:
        g.kill("second_supervisor", signal.SIGINT)
    assert not _contradictions(g.statuses)


def _up(tmp_path, *args, domain=133):
    env = isolate(domain)
    log = tmp_path / "up.log"
    out = open(log, "w")
    proc = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "up", "--scenario", "second_kind", "--voltage",
                             "30", "--real-time-factor", "2", "--domain-id", str(domain), *args], env=env,
                            stdout=out, stderr=subprocess.STDOUT, text=True, cwd=str(ROOT))
    return proc, log, out


def _wait_text(log, pattern, stall=STALL):
    """The log once ``pattern`` (a regex, or a test of the text) holds; None once the log has not grown for ``stall`` s
    (``up`` prints its status line several times a second: silence is a hang, slowness not)."""
    size, grown = -1, time.monotonic()
    while time.monotonic() - grown < stall:
        text = log.read_text()
        if (pattern(text) if callable(pattern) else re.search(pattern, text)):
            return text
        if len(text) != size:
            size, grown = len(text), time.monotonic()
        time.sleep(0.1)
    return None


def _events(log, last=80) -> str:
    """What ``up`` and its nodes said -- the log without its status lines (a node's log line
    may follow a status line on the same line) -- and the last status, for a failure's message."""
    said, status = [], "(none)"
    for piece in re.split(r"[\r\n]", log.read_text()):
        if re.match(r"t +\d+\.\d+ s \||waiting for the twin", piece):
            status = piece if piece.startswith("t") else status
            told = re.search(r"\[(?:DEBUG|INFO|WARN|ERROR|FATAL)\]|Traceback|sommer_twin up:|error:", piece)
            piece = piece[told.start():] if told else ""
        if piece.strip():
            said.append(piece)
    return "\n".join(said[-last:] + ["last status: " + status])


def _kill_child(text, name):
    pid = int(re.findall(rf"{name} pid (\d+)", text)[-1])
    subprocess.run(["kill", "-9", str(pid)], check=True)
    return pid


def test_up_restarts_a_crashed_node_and_says_so(tmp_path):
    proc, log, out = _up(tmp_path, domain=133)
    try:
        text = _wait_text(log, r"omega +\d")
        assert text, log.read_text()
        _kill_child(text, "rotor_node")
        text = _wait_text(log, r"restarted rotor_node, pid \d+ \(restart 1 of at most 5\)")
        assert text and "rotor_node killed by SIGKILL: restarting it in 0.5 s" in text, _events(log)
        mark = len(text)
        # the twin goes on past the restart: two status times after it (silence for STALL s: a hang)
        pattern = r"t +(\d+\.\d+) s \|[^\r\n]*restarted [^\r\n]*rotor_node x1"
        _wait_text(log, lambda text: len(set(re.findall(pattern, text[mark:]))) >= 2)
        times = sorted({float(t) for t in re.findall(pattern, log.read_text()[mark:])})
        assert len(times) >= 2 and times[-1] > times[0], _events(log)
        assert proc.poll() is None
        # CI once saw clock_node restarted beside the rotor (its cause cut from the message):
        # another node's crash is up's business too, but not this test's -- said, with its cause
        others = sorted(set(re.findall(r"restarted (\w+), pid", log.read_text())) - {"rotor_node"})
        if others:
            warnings.warn(f"up also restarted {', '.join(others)}:\n{_events(log)}")
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        out.close()
    assert proc.returncode == 0, _events(log)


def test_up_without_respawn_stops_on_a_crash(tmp_path):
    proc, log, out = _up(tmp_path, "--no-respawn", domain=134)
    try:
        text = _wait_text(log, r"omega +\d")
        assert text, log.read_text()
        _kill_child(text, "motor_node")
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
        out.close()
    text = log.read_text()
    assert proc.returncode == 1 and "stopped (child exit motor_node=-9)" in text, text[-3000:]
    assert "restarting" not in text
