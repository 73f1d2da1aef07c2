"""``sommer-twin target RAD_S``: give a running supervised twin a speed target, confirmed.

Publishes ``supervisor/speed_target`` (std_msgs/Float64, like ``ros2 topic pub``) and
waits until ``supervisor/status`` reports it as its target -- a message published right
after discovery can be lost (the writer may see the reader before the reader matched
it), so it is re-sent until the supervisor confirms, within ``timeout`` s.  A target the
supervisor refuses (above the machine's rated speed, say) ends the command at once with
the supervisor's own reason.  The command exits within ``timeout`` s whatever the
middleware does at teardown.
"""
from __future__ import annotations

import math
import time

from ..interface.status import SupervisorKey
from ..physics.parameter_set import ParameterError

__all__ = ["send_target"]


def send_target(value: float, namespace: str = "", domain_id: int | None = None, timeout: float = 10.0,
                out=print) -> int:
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from ..interface import topics as itf
    from ..ros.session import RosSession
    from ..ros.topics import create_publisher, create_subscription

    if not (math.isfinite(value) and value >= 0):
        raise ParameterError(f"target must be a finite speed >= 0 rad/s, got {value!r}")
    seen = {}

    def on_status(msg):
        if msg.status:
            kv = {k.key: k.value for k in msg.status[0].values}
            seen.update(kv)

    # one deadline for everything, the middleware's teardown included: exits within --timeout
    exit_by = time.monotonic() + timeout
    deadline = exit_by - min(1.0, 0.2 * timeout)  # the waits leave the teardown its share
    with RosSession(domain_id=domain_id, deadline=exit_by) as ros:
        node = ros.add(Node("sommer_twin_target", context=ros.context, namespace=namespace or None))
        pub = create_publisher(node, itf.SPEED_TARGET)
        create_subscription(node, itf.SUPERVISOR_STATUS, on_status)
        if not ros.spin_until(lambda: pub.get_subscription_count() > 0, max(0.0, deadline - time.monotonic())):
            raise ParameterError(f"no supervisor subscribed to {pub.topic_name} within {timeout:g} s "
                                 "(is the twin up with --supervised?)")

        def confirmed():
            try:
                return abs(float(seen.get(SupervisorKey.TARGET) or "nan") - value) <= 1e-5 * max(1.0, value)  # status values carry 6 digits
            except ValueError:
                return False

        def rejected():
            """The supervisor's own reason for refusing this target, if it said one."""
            text = seen.get(SupervisorKey.REJECTED) or ""
            return text if text.startswith(f"rejected target {value:g} rad/s") else ""

        while not confirmed():
            if rejected():
                raise ParameterError(f"the supervisor {rejected()}")
            if time.monotonic() > deadline:
                raise ParameterError(f"the supervisor did not confirm the target {value:g} rad/s within {timeout:g} s")
            pub.publish(Float64(data=float(value)))
            ros.spin_until(lambda: confirmed() or bool(rejected()), min(0.5, max(0.0, deadline - time.monotonic())))
        out(f"target {value:g} rad/s confirmed by the supervisor on {pub.topic_name}: mode {seen.get('mode')}")
        return 0
