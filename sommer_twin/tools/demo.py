"""``sommer-twin demo`` (``make demo``): the twin up as three processes, a capture of
the second kind, and the voltage manoeuvre that escapes it.

1. step to 60 V from rest: the speed is captured at the lower instability bound
   (89.66 rad/s) while the whirl grows to a steady orbit;
2. a plain voltage increase does not escape (the whirl is already developed), so the
   demo dips to 40 V for 5 s (below the unstable band the whirl decays), then steps
   to 85 V: the rotor crosses the band before the whirl can grow and runs at
   V/k_m = 170 rad/s with the whirl gone.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from .launch import StatusMonitor, TwinProcesses, graph_environment, twin_params_file

__all__ = ["demo"]


def demo(domain_id: int | None = None, real_time_factor: float = 10.0, out=sys.stdout) -> int:
    from std_msgs.msg import Float64, Float64MultiArray

    from ..interface import topics as itf
    from ..ros.session import RosSession
    from ..ros.topics import create_publisher

    tmp = tempfile.TemporaryDirectory(prefix="sommer_twin_demo_")
    params = twin_params_file(Path(tmp.name) / "params.yaml", "second_kind", None,
                              {"real_time_factor": float(real_time_factor), "stop_time": 60.0})
    env = graph_environment(domain_id if domain_id is not None else 0, True, tmp.name)
    dom = int(env["ROS_DOMAIN_ID"])
    print(f"sommer_twin demo: second kind (Section 5), three node processes, ROS_DOMAIN_ID={dom}, "
          f"localhost discovery, real-time factor {real_time_factor:g}", file=out, flush=True)
    code = 0
    with TwinProcesses(params, env, stdout=None, stderr=None), RosSession(domain_id=dom) as ros:
        mon = StatusMonitor(ros.context, "")
        ros.add(mon.node)
        cmd = create_publisher(mon.node, itf.VOLTAGE_CMD)
        prof = create_publisher(mon.node, itf.VOLTAGE_PROFILE)

        def wait_until(sim_t, wall_limit=120.0):
            return ros.spin_until(lambda: mon.values["t"] >= sim_t, wall_limit)

        ros.spin_until(lambda: cmd.get_subscription_count() > 0, 60.0)
        cmd.publish(Float64(data=60.0))
        print("  t =  0 s: motor/voltage_cmd 60 V (step from rest)", file=out, flush=True)
        ok = wait_until(20.0)
        v = dict(mon.values)
        captured = abs(v["w"] - 89.66) < 0.3
        print(f"  t = {v['t']:4.1f} s: speed {v['w']:7.2f} rad/s (V/k_m would be 120), whirl "
              f"{v['whirl'] * 1e3:6.2f} mm -> {'CAPTURED at the lower instability bound' if captured else 'not captured'}",
              file=out, flush=True)
        prof.publish(Float64MultiArray(data=[0.0, 40.0, 5.0, 40.0, 5.0, 85.0]))
        print("  escape manoeuvre: motor/voltage_profile 40 V for 5 s, then a step to 85 V", file=out, flush=True)
        ok = wait_until(45.0) and ok
        v = dict(mon.values)
        escaped = abs(v["w"] - 170.0) < 0.5 and v["whirl"] < 1e-4
        print(f"  t = {v['t']:4.1f} s: speed {v['w']:7.2f} rad/s, whirl {v['whirl'] * 1e3:.2e} mm -> "
              f"{'ESCAPED, running at V/k_m' if escaped else 'still captured'}", file=out, flush=True)
        if not (ok and captured and escaped):
            code = 1
    tmp.cleanup()
    print(f"sommer_twin demo: {'done' if code == 0 else 'FAILED'}; all node processes stopped", file=out, flush=True)
    return code
