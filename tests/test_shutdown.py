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
