"""Benchmark: the twin as a free-running machine (``sommer-twin up --machine``), as processes.

1. **The stand-in alone** (``machine_node``, exact sensors at 500 Hz, rtf 1) for
   ``--seconds`` of wall time, with a listener: the real-time factor it achieves (the
   stamps' span over the wall time: the baseline is the requested factor), how regular its
   sensors are (the spread of the stamp intervals and of the arrival intervals, against
   the nominal 2 ms period and the node's 1 ms step), and the command latency at the
   drive: ``motor/voltage_cmd`` steps sent by the listener, each timed from its send to the
   first published sample whose terminal voltage shows it (both on the system clock).
2. **Supervised in machine timing** on ``bags/rig_second_kind``'s plant (k_m 0.55, R 5.2;
   the model has 0.5, 5): 60 V from rest, captured at the parametric bound, then target
   130 rad/s from ``sommer-twin target``, with 500 Hz sensors, 1 % noise and a 5 ms delay,
   at real-time factors 1, 0.5 and 2 (a real, a slow and a fast machine).  Judged on the
   machine's own speed measurements: the mean over its last 2 s, the wall and machine
   time from the target to within 1 % for good; and the supervisor's own sensor age and
   command latency from its status.

Figures only, no assertions.  Domain 170, localhost discovery.

    .venv/bin/python bench/bench_machine.py [--seconds 10] [--factors 1 0.5 2]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DOMAIN = 170


def _env():
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_machine_log_"))
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")})
    return env


class Listener:
    """The machine's streams and the supervisor's status, with their arrival times."""

    def __init__(self, context):
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from sommer_twin.interface import topics as itf
        from sommer_twin.interface.cdr import decode_joint_state
        from sommer_twin.ros.diagnostics import read_status
        from sommer_twin.ros.topics import create_subscription, subscriber_qos

        self.node = Node("bench_machine_listener", context=context)
        self.rotor, self.motor, self.status = [], [], []
        qos = subscriber_qos(False)
        self.node.create_subscription(JointState, itf.ROTOR_STATE.name, lambda raw: self.rotor.append(
            (time.time_ns(), *decode_joint_state(raw)[::3])), qos, raw=True)
        self.node.create_subscription(JointState, itf.MOTOR_STATE.name, lambda raw: self.motor.append(
            (time.time_ns(), decode_joint_state(raw)[0], decode_joint_state(raw)[4][0])), qos, raw=True)
        create_subscription(self.node, itf.SUPERVISOR_STATUS, lambda m: self.status.append(read_status(m)[4]))
        self.cmd = self.node.create_publisher(Float64, itf.VOLTAGE_CMD.name, 10)


def _spin(ex, seconds, until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        ex.spin_once(timeout_sec=0.01)


def _stand_in(seconds: float) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64

    from sommer_twin.tools.launch import twin_params_file

    env = _env()
    params = twin_params_file(Path(tempfile.mkdtemp()) / "p.yaml", "second_kind", None,
                              {"measurement_noise": 0.0, "stamp_jitter": 0.0, "command_timeout": 0.0,
                               "voltage_profile": [0.0, 40.0]})
    proc = subprocess.Popen([sys.executable, "-m", "sommer_twin.nodes.machine_node", "--ros-args", "--params-file",
                             str(params)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    try:
        lis = Listener(ctx)
        ex = EventsExecutor(context=ctx)
        ex.add_node(lis.node)
        _spin(ex, 60, lambda: len(lis.rotor) > 500)
        lis.rotor.clear()
        lis.motor.clear()
        t0 = time.monotonic()
        latencies = []
        volts = 40.0
        while time.monotonic() - t0 < seconds:
            _spin(ex, 0.5)
            volts = 45.0 if volts == 40.0 else 40.0
            sent = time.time_ns()
            lis.cmd.publish(Float64(data=volts))
            _spin(ex, 0.5, lambda: lis.motor and abs(lis.motor[-1][2] - 40.0) > 0.1 and lis.motor[-1][1] >= sent
                  and abs(lis.motor[-1][2] - volts) < abs(volts - 40.0 if volts == 45.0 else volts - 45.0))
            shown = [s for s in lis.motor if s[1] >= sent and abs(s[2] - volts) < 2.5]
            if shown:
                latencies.append((shown[0][1] - sent) * 1e-9)
        wall = time.monotonic() - t0
        arrivals = np.array([r[0] for r in lis.rotor]) * 1e-9
        stamps = np.array([r[1] for r in lis.rotor]) * 1e-9
        ex.shutdown()
        lis.node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        proc.send_signal(2)
        proc.wait(30)
    achieved = (stamps[-1] - stamps[0]) / (arrivals[-1] - arrivals[0])
    print(f"stand-in alone, rtf 1 requested, {wall:.0f} s, {stamps.size} rotor/state samples "
          f"({stamps.size / (stamps[-1] - stamps[0]):.0f} Hz of its stamps; nominal 500)")
    print(f"  achieved real-time factor        {achieved:.4f}  ({achieved / 1.0:.4f}x the requested)")
    si, ai = np.diff(stamps), np.diff(arrivals)
    print(f"  stamp intervals                  {np.mean(si) * 1e3:.3f} ms mean, {np.std(si) * 1e6:.1f} us std "
          f"(nominal 2 ms, no jitter asked)")
    print(f"  arrival intervals                {np.mean(ai) * 1e3:.3f} ms mean, {np.std(ai) * 1e6:.0f} us std, "
          f"{np.percentile(ai, 99) * 1e3:.2f} ms p99  ({np.std(ai) / 1e-3:.2f}x the node's 1 ms step)")
    age = arrivals - stamps
    print(f"  delivery (arrival - stamp)       {np.median(age) * 1e3:.2f} ms median, {np.percentile(age, 99) * 1e3:.2f} ms p99")
    if latencies:
        lat = np.array(latencies)
        print(f"  command latency at the drive     {np.median(lat) * 1e3:.2f} ms median, {np.max(lat) * 1e3:.2f} ms max "
              f"over {lat.size} steps (send -> first sample showing it; {np.median(lat) / 2e-3:.2f}x a sample period)")


def _supervised(factor: float) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor

    env = _env()
    up = subprocess.Popen([sys.executable, "-m", "sommer_twin.cli", "up", "--machine", "--scenario", "second_kind",
                           "--plant-set", "drive.torque_constant=0.55", "--plant-set", "drive.resistance=5.2",
                           "--voltage", "60", "--delay", "0.005", "--real-time-factor", str(factor),
                           "--domain-id", str(DOMAIN), "--quiet"], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    try:
        lis = Listener(ctx)
        ex = EventsExecutor(context=ctx)
        ex.add_node(lis.node)
        _spin(ex, 120, lambda: lis.rotor and lis.rotor[-1][1] - lis.rotor[0][1] > 8e9)
        subprocess.run([sys.executable, "-m", "sommer_twin.cli", "target", "130", "--domain-id", str(DOMAIN),
                        "--timeout", "20"], env=env, capture_output=True, timeout=60)
        t_target, wall_target = lis.rotor[-1][1], time.monotonic()
        _spin(ex, 120 / factor + 30, lambda: lis.rotor[-1][1] - t_target > 25e9)
        ex.shutdown()
        lis.node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        up.send_signal(2)
        up.wait(60)
    t = np.array([r[1] for r in lis.rotor]) * 1e-9
    w = np.array([r[2][-1] for r in lis.rotor])
    t0 = t_target * 1e-9
    last = w[t >= t[-1] - 2.0]
    smooth = np.convolve(w, np.ones(100) / 100, mode="same")  # 0.2 s: the sensors' noise averaged out
    off = np.nonzero((np.abs(smooth - 130.0) > 1.3) & (t < t[-1] - 0.2))[0]
    settled = t[off[-1] + 1] - t0 if off.size and off[-1] + 1 < t.size else None
    ages = [float(s.get("sensor_age_s") or "nan") for s in lis.status[-50:]]
    lat = [float(s.get("command_latency_s") or "nan") for s in lis.status if s.get("command_latency_s")]
    outcome = lis.status[-1].get("outcome") if lis.status else "-"
    print(f"  rtf {factor:<4g} captured at {np.mean(w[(t > t0 - 2) & (t < t0)]):6.2f} rad/s; after the target: "
          f"mean of the last 2 s {np.mean(last):7.2f} rad/s ({'within' if abs(np.mean(last) - 130) < 1.3 else 'NOT within'} "
          f"1 %), settled {'-' if settled is None else f'{settled:.1f} s'} of machine time after it "
          f"({'-' if settled is None else f'{settled / factor:.1f} s wall'}); supervisor: {outcome}, sensor age "
          f"{np.nanmedian(ages) * 1e3:.1f} ms, command latency {lat[-1] * 1e3 if lat else float('nan'):.1f} ms")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="wall s of the stand-in alone")
    ap.add_argument("--factors", type=float, nargs="+", default=[1.0, 0.5, 2.0], help="real-time factors")
    args = ap.parse_args(argv)
    _stand_in(args.seconds)
    print("supervised in machine timing, rig plant, 500 Hz, 1 % noise, 5 ms delay, target 130 rad/s:")
    for factor in args.factors:
        _supervised(factor)
    return 0


if __name__ == "__main__":
    sys.exit(main())
