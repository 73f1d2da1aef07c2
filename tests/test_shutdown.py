"""Every node ends within ``ros2 launch``'s 5 s SIGINT window: while it is still being built
(compiling kernels, computing plan tables on a cold cache) and when the middleware's
teardown hangs.  Real node processes of stand-in node classes, through ``node_main``.

ROS domain 142; localhost discovery; temp logs.
"""
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from rosgraph import ROOT, isolate

DOMAIN = 142

SCRIPT = textwrap.dedent("""
    import sys, time
    from rclpy.node import Node
    from sommer_twin.ros.session import node_main

    class Slow(Node):
        EXECUTABLE = "clock_node"   # any executable's spec: only --help would read it
        def __init__(self, **kw):
            super().__init__("slow_node", **kw)
            print("building", flush=True)
            if "{mode}" == "build":
                for _ in range(600):      # 60 s of work in Python (a cold compile, a plan scan)
                    time.sleep(0.1)
            print("built", flush=True)
        def destroy_node(self):
            if "{mode}" == "teardown":
                time.sleep(60)            # a teardown that never returns in time
            return super().destroy_node()

    sys.exit(node_main(Slow, ["slow_node"]))
""")


@pytest.mark.parametrize("mode", ["build", "teardown"])
def test_a_node_ends_within_launchs_sigint_window(mode):
    env = isolate(DOMAIN)
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT.replace("{mode}", mode)], env=env, cwd=str(ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        want = "building" if mode == "build" else "built"
        lines = []
        end = time.monotonic() + 60
        while time.monotonic() < end:
            line = proc.stdout.readline()
            lines.append(line)
            if want in line:
                break
        assert any(want in line for line in lines), lines
        time.sleep(0.5 if mode == "build" else 1.0)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert took < 5.0, (took, err)
    assert proc.returncode == 0, (proc.returncode, err)
    if mode == "teardown":
        assert "shutdown took longer than 4 s" in err, err
    else:
        assert "Traceback" not in err, err


TOOL = textwrap.dedent("""
    import sys, time
    import rclpy
    from sommer_twin.physics.parameter_set import ParameterError
    from sommer_twin.ros.session import RosSession

    rclpy.shutdown = lambda *a, **k: time.sleep(60)   # the middleware's teardown hangs
    with RosSession(deadline=time.monotonic() + 3.0) as ros:
        if "{mode}" == "refused":
            raise ParameterError("the supervisor rejected target 1000 rad/s: above the rated speed")
    print("not reached", flush=True)
""")


@pytest.mark.parametrize("mode, code", [("done", 0), ("refused", 2)])
def test_a_short_lived_tool_exits_by_its_deadline_with_its_result_whatever_the_teardown(mode, code):
    env = isolate(DOMAIN)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", TOOL.replace("{mode}", mode)], env=env, cwd=str(ROOT),
                          capture_output=True, text=True, timeout=30)
    took = time.monotonic() - t0
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert took < 3.0 + 2.5, took  # the deadline, plus the interpreter's start
    assert "shutdown took longer than" in proc.stderr and "not reached" not in proc.stdout
    if mode == "refused":
        assert "error: the supervisor rejected target 1000 rad/s" in proc.stderr, proc.stderr


def test_a_node_that_stops_at_once_survives_launchs_forwarded_second_sigint(tmp_path):
    """``ros2 launch`` forwards the terminal's Ctrl-C a moment after the terminal sent it to
    the whole group: a node that is already past its session when the second SIGINT comes
    must still exit 0 ("finished cleanly"), not die by the signal."""
    from rosgraph import node_process
    from sommer_twin.tools.launch import twin_params_file

    env = isolate(DOMAIN)
    params = twin_params_file(tmp_path / "p.yaml", "second_kind", None, {})
    for gap in (0.02, 0.06, 0.15):
        proc = node_process("sommer_twin.nodes.clock_node", params, env)
        time.sleep(3.0)  # built and spinning (clock_node says nothing when it is)
        assert proc.poll() is None, proc.output()
        proc.send_signal(signal.SIGINT)
        time.sleep(gap)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        out, err = proc.finish(timeout=30)
        assert proc.returncode == 0, (gap, proc.returncode, err[-2000:])


def test_the_pace_makes_up_a_hold_only_in_part():
    """A paced twin held 40 s (waiting for its supervisor to join, a stalled peer) makes up at
    most MAX_CATCH_UP s of it, then runs at its real-time factor -- not flat out for 40 s."""
    from sommer_twin.cosim.lockstep import MAX_CATCH_UP, Lockstep

    wall = [0.0]
    lock = Lockstep(1e-3, real_time_factor=1.0, wall_clock=lambda: wall[0])

    def run_for(seconds):
        end = wall[0] + seconds
        while wall[0] < end:
            while True:
                lock.peer[lock.k] = object()
                if lock.next_step() is None:
                    break
                lock.advanced()
            wall[0] += 1e-3

    run_for(1.0)
    assert abs(lock.k * 1e-3 - 1.0) < 0.01
    wall[0] += 40.0  # held
    k0 = lock.k
    run_for(1.0)
    made = (lock.k - k0) * 1e-3
    assert 1.0 <= made <= 1.0 + MAX_CATCH_UP + 0.01, made
