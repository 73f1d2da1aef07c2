"""Bad input at the node boundary: commands, missing peers, parameters, divergence.

ROS domain 34 (in-process) and 35 (processes); localhost discovery; temp logs.
"""
import math
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
from std_msgs.msg import Float64

from rosgraph import ROOT, Collector, isolate, node_process, spin_until
from sommer_twin.cosim.steppers import DEFAULT_EXCHANGE_RATE_HZ
from sommer_twin.interface import topics as itf
from sommer_twin.nodes.graph import InProcessTwin
from sommer_twin.tools.launch import twin_params_file

DOMAIN = 34


@pytest.fixture(autouse=True)
def _isolated():
    isolate(DOMAIN)


def _commander(context):
    from rclpy.node import Node

    node = Node("test_commander", context=context)
    # the QoS `ros2 topic pub` uses by default: reliable, volatile, depth 1
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    node.pub = node.create_publisher(Float64, itf.VOLTAGE_CMD.name, qos)
    return node


def _run_with_commands(commands, node_parameters, capfd, settle=3.0):
    holder = {}

    def collector(context):
        holder["c"] = Collector(context, topics=(itf.MOTOR_STATE,))
        return holder["c"]

    def commander(context):
        holder["cmd"] = _commander(context)
        return holder["cmd"]

    params = {"voltage_profile": [0.0, 30.0], "real_time_factor": 1.0, **node_parameters}
    with InProcessTwin("second_kind", node_parameters=params, extra_nodes=[collector, commander],
                       domain_id=DOMAIN) as twin:
        spin_until(twin.executor, lambda: holder["cmd"].pub.get_subscription_count() > 0, 10.0)
        twin.spin_for(0.3)
        for value in commands:
            holder["cmd"].pub.publish(Float64(data=value))
            twin.spin_for(0.2)
        twin.spin_for(settle)
        volts = [s[3][0] for s in holder["c"].data[itf.MOTOR_STATE]]
        supply = twin.motor.motor.supply
        target = supply.target(twin.motor.motor.clock.time(twin.motor.motor.k))
    err = capfd.readouterr().err
    return volts, target, err


def test_non_finite_commands_rejected_last_valid_kept(capfd):
    volts, target, err = _run_with_commands([45.0, float("nan"), float("inf"), -float("inf")], {}, capfd)
    assert target == 45.0
    assert volts[-1] == 45.0
    assert all(math.isfinite(v) for v in volts)
    assert err.count("rejected non-finite voltage command") == 3
    assert "from motor/voltage_cmd" in err


def test_commands_beyond_max_voltage_are_limited(capfd):
    volts, target, err = _run_with_commands([250.0], {"max_voltage": 100.0}, capfd)
    assert target == 100.0 and volts[-1] == 100.0
    assert "beyond max_voltage: limited to 100 V" in err


def test_commands_faster_than_slew_limit_are_slewed(capfd):
    volts, target, err = _run_with_commands([90.0], {"max_slew_v_per_s": 20.0}, capfd, settle=1.0)
    steps = [b - a for a, b in zip(volts, volts[1:])]
    assert max(steps) <= 20.0 / DEFAULT_EXCHANGE_RATE_HZ + 1e-12  # V per exchange at 20 V/s
    assert volts[-1] < 90.0 and target == 90.0
    assert "exceeds max_slew_v_per_s" in err


def test_divergence_stops_with_error_and_no_nan():
    holder = {}

    def collector(context):
        holder["c"] = Collector(context)
        return holder["c"]

    with InProcessTwin("second_kind", ["simulation.whirl_limit=0.005"], node_parameters={"voltage_profile": [0.0, 60.0]},
                       extra_nodes=[collector], domain_id=DOMAIN) as twin:
        reached = twin.run_until(30.0, timeout=60)
        assert twin.failed and reached < 30.0
        c = holder["c"]
        # the collector may match after the fast run has already stopped: the state topics'
        # transient-local history still brings every published sample
        expected = int(round(reached * DEFAULT_EXCHANGE_RATE_HZ)) + 1
        spin_until(twin.executor, lambda: c.diagnostics and all(len(c.data[t]) >= expected
                                                                for t in (itf.ROTOR_STATE, itf.ROTOR_WHIRL)), 10.0)
        assert c.diagnostics, "no diagnostics published"
        status = c.diagnostics[-1].status[0]
        assert status.level == b"\x02" and "whirl" in status.message and "whirl_limit" in status.message
        for samples in c.data.values():
            for _, pos, vel, eff in samples:
                assert all(math.isfinite(v) for v in (*pos, *vel, *eff))
        assert len(c.data[itf.ROTOR_STATE]) == expected
        last = max(s[0] for s in c.data[itf.ROTOR_STATE]) * 1e-9
        assert last == pytest.approx(reached)
        whirl = c.data[itf.ROTOR_WHIRL][-1][1]
        assert math.hypot(*whirl) <= 0.005


def test_missing_peer_warns_and_never_steps(tmp_path):
    env = isolate(35)
    params = twin_params_file(tmp_path / "p.yaml", "second_kind", None, {"peer_timeout": 0.5})
    proc = node_process("sommer_twin.nodes.motor_node", params, env)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=35)
    try:
        c = Collector(context, topics=(itf.MOTOR_STATE,))
        ex = EventsExecutor(context=context)
        ex.add_node(c)
        spin_until(ex, lambda: c.data[itf.MOTOR_STATE], 30.0)
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        assert [s[0] for s in c.data[itf.MOTOR_STATE]] == [0]  # only t = 0: no step without rotor/state
        ex.shutdown()
        c.destroy_node()
    finally:
        proc.send_signal(2)
        out, err = proc.finish(timeout=30)
        rclpy.shutdown(context=context)
    assert proc.returncode == 0
    warnings = [l for l in err.splitlines() if "waiting for rotor/state" in l]
    assert len(warnings) >= 2, err  # periodic
    isolate(DOMAIN)


@pytest.mark.parametrize("module, args, words", [
    ("sommer_twin.nodes.motor_node", ["-p", "structure.disc_mass:=-1.0"], ["structure.disc_mass", "> 0"]),
    ("sommer_twin.nodes.motor_node", ["-p", "exchange_rate_hz:=0.0"], ["exchange_rate_hz"]),
    ("sommer_twin.nodes.rotor_node", ["-p", "model:=steam_engine"], ["structure.model", "steam_engine"]),
    ("sommer_twin.nodes.rotor_node", ["-p", "drive.resistance:=0.0"], ["drive.resistance"]),
    ("sommer_twin.nodes.motor_node", ["-p", "real_time_factor:=-1.0"], ["real_time_factor"]),
    ("sommer_twin.nodes.rotor_node", ["-p", "shutdown_ack_timeout:=-1.0"], ["shutdown_ack_timeout", ">= 0"]),
    ("sommer_twin.nodes.motor_node", ["-p", "peer_timeout:=.nan"], ["peer_timeout"]),
    ("sommer_twin.nodes.rotor_node", ["-p", "coupling:=gauss_seidel"], ["coupling must be one of", "armature"]),
    ("sommer_twin.nodes.motor_node", ["-p", "state_rate_hz:=300.0"], ["state_rate_hz", "whole multiple"]),
    ("sommer_twin.nodes.rotor_node", ["-p", "state_rate_hz:=2000.0"], ["state_rate_hz", "RK4 steps"]),
    ("sommer_twin.nodes.clock_node", ["-p", "clock_rate_hz:=100.0"], ["clock_rate_hz must divide", "250 Hz"]),
])
def test_invalid_parameters_exit_nonzero_with_one_line(tmp_path, module, args, words):
    env = isolate(35)
    params = twin_params_file(tmp_path / "p.yaml", "second_kind")
    proc = node_process(module, params, env, *args)
    out, err = proc.finish(timeout=60)
    isolate(DOMAIN)
    assert proc.returncode == 2
    lines = [l for l in err.splitlines() if l.strip() and "RTPS_TRANSPORT_SHM" not in l]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for w in words:
        assert w in lines[0]


def test_unknown_key_in_params_file(tmp_path):
    env = isolate(35)
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "config" / "second_kind.yaml").read_text().replace("disc_mass:", "disc_masss:"))
    proc = subprocess.run([sys.executable, "-m", "sommer_twin.nodes.rotor_node", "--ros-args", "--params-file",
                           str(bad), "-p", f"scenario_file:={bad}"], env=env, capture_output=True, text=True,
                          timeout=60, cwd=str(ROOT))
    isolate(DOMAIN)
    assert proc.returncode == 2
    assert "unknown key 'structure.disc_masss'" in proc.stderr
