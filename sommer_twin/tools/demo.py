"""``sommer-twin demo`` (``make demo``): the twin up as five processes, a capture of the
second kind, the voltage manoeuvre that escapes it, and the supervisor doing the same.

1. step to 60 V from rest: the speed is captured at the lower instability bound
   (89.66 rad/s) while the whirl grows to a steady orbit; the capture detector says so;
2. a plain voltage increase does not escape (the whirl is already developed), so the
   demo dips to 40 V for 5 s (below the unstable band the whirl decays), then steps to
   85 V: the rotor crosses the band before the whirl can grow and runs at V/k_m = 170
   rad/s with the whirl gone;
3. back to 60 V from above: the rotor drops into the band and is captured again;
4. the supervisor is given 130 rad/s: it plans the escape itself (dip, boost, dwell,
   descend to the 65 V hold) and frees the rotor.

Every command is confirmed from the state it changes (the motor's terminal voltage on
``motor/state``, the supervisor's target on ``supervisor/status``) and re-sent until it is.
"""
from __future__ import annotations

import sys
import time

from .launch import ParamsFile, StatusMonitor, TwinProcesses, check_domain_id, graph_environment, running_twin

__all__ = ["demo"]


def demo(domain_id: int | None = None, real_time_factor: float = 10.0, out=sys.stdout) -> int:
    from ..physics.parameter_set import ParameterError
    from ..ros.session import RosSession

    env = graph_environment(domain_id, True)
    dom = check_domain_id(env["ROS_DOMAIN_ID"])
    with ParamsFile("second_kind", None, {"real_time_factor": float(real_time_factor), "stop_time": 120.0,
                                          "supervised": True, "join_wait": 0.0}) as params, \
            RosSession(domain_id=dom) as ros:
        present = running_twin(ros, "", wait=2.0)
        if present:
            raise ParameterError(f"a twin is already running on ROS_DOMAIN_ID={dom} ({', '.join(present)}): "
                                 f"stop it or run the demo with another --domain-id (0-232)")
        try:
            return _run(ros, params, env, dom, real_time_factor, out)
        except _NotConfirmed as exc:
            print(f"sommer_twin demo: FAILED: {exc}; all node processes stopped", file=out, flush=True)
            return 1


class _NotConfirmed(Exception):
    """A command the twin did not take (the demo then fails with one line)."""


def _run(ros, params, env, dom, real_time_factor, out) -> int:
    from std_msgs.msg import Float64, Float64MultiArray

    from ..interface import topics as itf
    from ..ros.topics import create_publisher

    def say(text):
        print(text, file=out, flush=True)

    say(f"sommer_twin demo: second kind (Section 5), five node processes (motor, rotor, clock, capture detector, "
        f"supervisor), ROS_DOMAIN_ID={dom}, localhost discovery, real-time factor {real_time_factor:g}")
    code = 0
    launched = time.monotonic()
    with TwinProcesses(params, env, stdout=None, stderr=None, supervised=True):
        mon = StatusMonitor(ros.context, "", supervised=True)
        ros.add(mon.node)
        cmd = create_publisher(mon.node, itf.VOLTAGE_CMD)
        prof = create_publisher(mon.node, itf.VOLTAGE_PROFILE)
        target = create_publisher(mon.node, itf.SPEED_TARGET)
        v = mon.values

        def wait_until(sim_t, wall_limit=180.0):
            return ros.spin_until(lambda: v["t"] >= sim_t, wall_limit)

        def confirmed(publish, check, what, wall_limit=120.0):
            """Publish until ``check()`` holds (a first message after discovery can be lost)."""
            end = time.monotonic() + wall_limit
            while not check():
                if time.monotonic() > end:
                    raise _NotConfirmed(f"{what} not confirmed from the twin's state within {wall_limit:g} s")
                publish()
                ros.spin_until(check, 0.5)

        def report(label):
            say(f"  t = {v['t']:5.1f} s: speed {v['w']:7.2f} rad/s, whirl {v['whirl'] * 1e3:7.3f} mm, "
                f"detector: {v['capture']} -> {label}")

        if ros.spin_until(lambda: mon.started, 120.0):
            say(f"  first state from the twin {time.monotonic() - launched:.1f} s after the start")
        # stepping: well past the first control instant, which the motor passes once the supervisor has joined
        if ros.spin_until(lambda: v["t"] >= 0.1, 120.0):
            say(f"  the twin is stepping {time.monotonic() - launched:.1f} s after the start (the supervisor joined)")
        ros.spin_until(lambda: cmd.get_subscription_count() > 0, 30.0)
        confirmed(lambda: cmd.publish(Float64(data=60.0)), lambda: abs(v["V"] - 60.0) < 1e-9, "60 V")
        say("  motor/voltage_cmd 60 V (step from rest), confirmed from motor/state")
        ok = wait_until(v["t"] + 20.0)
        captured = abs(v["w"] - 89.66) < 0.3 and v["capture"].startswith("captured")
        report("CAPTURED at the lower instability bound" if captured else "not captured")
        start = v["t"]
        confirmed(lambda: prof.publish(Float64MultiArray(data=[0.0, 40.0, 5.0, 40.0, 5.0, 85.0])),
                  lambda: v["t"] > start and abs(v["V"] - 40.0) < 1.0, "the 40 V dip")
        say("  escape manoeuvre: motor/voltage_profile 40 V for 5 s, then a step to 85 V")
        ok = wait_until(v["t"] + 20.0) and ok
        escaped = abs(v["w"] - 170.0) < 0.5 and v["whirl"] < 1e-4
        report("ESCAPED, running at V/k_m" if escaped else "still captured")
        confirmed(lambda: cmd.publish(Float64(data=60.0)), lambda: abs(v["V"] - 60.0) < 1e-9, "back to 60 V")
        say("  back to 60 V from above: V/k_m = 120 rad/s lies in the unstable band")
        ok = wait_until(v["t"] + 15.0) and ok
        recaptured = v["capture"].startswith("captured")
        report("CAPTURED again" if recaptured else "not captured")
        confirmed(lambda: target.publish(Float64(data=130.0)), lambda: "-> 130 rad/s" in v["mode"],
                  "the 130 rad/s target")
        say("  supervisor/speed_target 130 rad/s, confirmed from supervisor/status: the supervisor takes over")
        ok = ros.spin_until(lambda: "(reached)" in v["mode"], 120.0) and ok
        freed = abs(v["w"] - 130.0) < 1.5 and "(reached)" in v["mode"]
        report(f"supervisor {v['mode']}" + (": FREED by the supervisor" if freed else ": not reached"))
        if not (ok and captured and escaped and recaptured and freed):
            code = 1
    say(f"sommer_twin demo: {'done' if code == 0 else 'FAILED'}; all node processes stopped")
    return code
