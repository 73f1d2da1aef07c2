"""Real-time factor of the lockstep node set at 1 kHz exchange (second kind, 60 V).

Prints, measured in the same run:
  * the monolithic compiled integration (baseline, no ROS),
  * the plain co-simulation loop (the node protocol without ROS),
  * the three-node set (clock, motor, rotor) in one process (EventsExecutor) and as
    three processes,
  * the five-node supervised set (+ capture_detector, supervisor; the motor in
    supervised lockstep) in one process and as five processes, as ratios against the
    three-node set of the same run,
  * CPU per node process in real-time mode (real_time_factor 1).
Rates are taken from 1 s of simulated time on (start-up and the supervisor's plan tables
excluded).  Figures only; nothing is asserted.  Run: .venv/bin/python bench/bench_graph.py
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_graph_"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
DOMAIN = 77

import rclpy  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

from sommer_twin.cosim.run import cosimulate  # noqa: E402
from sommer_twin.interface import topics as itf  # noqa: E402
from sommer_twin.interface.cdr import decode_stamp_ns  # noqa: E402
from sommer_twin.nodes.graph import InProcessTwin  # noqa: E402
from sommer_twin.ros.topics import create_subscription  # noqa: E402
from sommer_twin.simulation.scenario import load_scenario  # noqa: E402
from sommer_twin.simulation.transient import simulate  # noqa: E402
from sommer_twin.tools.launch import TwinProcesses, graph_environment, twin_params_file  # noqa: E402


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def processes(sim_seconds: float, rtf: float, supervised: bool = False, wall_limit: float = 300.0):
    """(simulated s per wall s from t = 1 s on, CPU share per node) of the node set as processes."""
    tmp = tempfile.mkdtemp(prefix="bench_graph_p_")
    params = twin_params_file(Path(tmp) / "p.yaml", "second_kind", None,
                               {"voltage_profile": [0.0, 60.0], "real_time_factor": rtf, "stop_time": sim_seconds,
                                "supervised": supervised})
    env = graph_environment(DOMAIN, True, tmp)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = Node("bench_probe", context=context)
    seen = {"first": None, "last": -1, "t_first": None, "t_last": None}

    def on_rotor(raw):
        ns = decode_stamp_ns(raw)
        now = time.perf_counter()
        if seen["first"] is None and ns >= 1_000_000_000:
            seen["first"], seen["t_first"] = ns, now
        if ns > seen["last"]:
            seen["last"], seen["t_last"] = ns, now

    create_subscription(node, itf.ROTOR_STATE, on_rotor, raw=True)
    ex = EventsExecutor(context=context)
    ex.add_node(node)
    target = int(round(sim_seconds * 1e9))
    with TwinProcesses(params, env, supervised=supervised) as procs:
        pids = {n: p.pid for n, p in procs.procs.items()}
        end = time.monotonic() + wall_limit
        cpu0 = None
        while seen["last"] < target and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
            if cpu0 is None and seen["first"] is not None:
                cpu0 = {n: cpu_seconds(pid) for n, pid in pids.items()}
        cpu1 = {n: cpu_seconds(pid) for n, pid in pids.items()}
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    wall = seen["t_last"] - seen["t_first"]
    sim = (seen["last"] - seen["first"]) * 1e-9
    cpu = {n: (cpu1[n] - cpu0[n]) / wall for n in pids} if cpu0 else {}
    return sim / wall, cpu


def main():
    sc = load_scenario("second_kind")
    simulate(sc, 60.0, duration=0.01)
    t0 = time.perf_counter()
    simulate(sc, 60.0, duration=60.0)
    rtf_mono = 60.0 / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    cosimulate(sc, 60.0, duration=20.0)
    rtf_loop = 20.0 / (time.perf_counter() - t0)
    rtf_one = one_process(False)
    rtf_one_sup = one_process(True)
    rtf_three, _ = processes(21.0, 0.0)
    rtf_five, _ = processes(21.0, 0.0, supervised=True)
    _, cpu_rt = processes(10.0, 1.0)
    _, cpu_rt_sup = processes(10.0, 1.0, supervised=True)
    print("Real-time factor, second kind at 60 V, 1 kHz exchange (simulated s per wall s)")
    print(f"  monolithic compiled RK4 (baseline)      : {rtf_mono:9.1f} x")
    print(f"  plain co-simulation loop (no ROS)       : {rtf_loop:9.1f} x   ({rtf_loop / rtf_mono:.3f} of baseline)")
    print(f"  three nodes, one process                : {rtf_one:9.1f} x   ({rtf_one / rtf_mono:.4f} of baseline)")
    print(f"  three nodes, three processes            : {rtf_three:9.1f} x   ({rtf_three / rtf_mono:.4f} of baseline)")
    print(f"  five nodes (supervised), one process    : {rtf_one_sup:9.1f} x   ({rtf_one_sup / rtf_one:.2f} of three nodes)")
    print(f"  five nodes (supervised), five processes : {rtf_five:9.1f} x   ({rtf_five / rtf_three:.2f} of three nodes)")
    for label, cpu in (("three nodes", cpu_rt), ("five nodes", cpu_rt_sup)):
        print(f"  real-time mode (factor 1), {label}, CPU per node process:")
        for name, frac in cpu.items():
            print(f"    {name:16s}: {100 * frac:5.1f} % of one core")


def one_process(supervised: bool) -> float:
    with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 60.0]}, domain_id=DOMAIN,
                       supervised=supervised) as twin:
        twin.run_until(1.0, timeout=120)
        t0 = time.perf_counter()
        twin.run_until(21.0, timeout=300)
        return 20.0 / (time.perf_counter() - t0)


if __name__ == "__main__":
    main()
