"""``rerun_bridge``: live Rerun views of the running twin (same blueprint as ``replay``).

Parameters: ``save`` (.rrd path, default none), ``connect`` (gRPC URL of a viewer, e.g.
``rerun+http://127.0.0.1:9876/proxy``), ``spawn`` (bool, default false: headless),
``scenario`` and ``overrides`` (for the reference speeds), ``period`` (s wall clock
between sends, default 0.1).  With no sink given, ``spawn`` is the only way to see
anything, so the node logs a warning.

    ros2 run sommer_twin rerun_bridge --ros-args -p spawn:=true -p scenario:=second_kind
"""
from __future__ import annotations

import sys

from rclpy.node import Node

from ..ros.params import declare, freeze_other_parameters
from ..viz.bridge import RerunBridge

__all__ = ["RerunBridgeNode", "main"]


class RerunBridgeNode(Node):
    EXECUTABLE = "rerun_bridge_node"

    def __init__(self, save: str = "", connect: str = "", spawn: bool = False, scenario: str = "",
                 overrides=None, period: float = 0.1, node_name: str = "rerun_bridge_node", **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        save = declare(self, "save", save)
        connect = declare(self, "connect", connect)
        spawn = bool(declare(self, "spawn", bool(spawn)))
        scenario = declare(self, "scenario", scenario)
        overrides = [o for o in declare(self, "overrides", list(overrides or [""])) if o]
        period = float(declare(self, "period", float(period)))
        freeze_other_parameters(self)
        sc = None
        if scenario:
            from ..simulation.scenario import load_scenario

            sc = load_scenario(scenario, overrides)
        if not (save or connect or spawn):
            self.get_logger().warning("no sink: set save, connect or spawn:=true to see the data")
        self.bridge = RerunBridge(self, save=save or None, connect=connect or None, spawn=spawn, scenario=sc,
                                  period=period)
        self._closed = False

    def close(self):
        if not self._closed:
            self._closed = True
            self.bridge.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Spin until Ctrl-C / SIGTERM, then finalise (see :func:`~sommer_twin.ros.session.node_main`)."""
    from ..ros.session import node_main

    return node_main(RerunBridgeNode, args, errors=(Exception,), after=None)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
