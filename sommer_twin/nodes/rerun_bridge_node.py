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

from ..viz.bridge import RerunBridge

__all__ = ["RerunBridgeNode", "main"]


class RerunBridgeNode(Node):
    def __init__(self, save: str = "", connect: str = "", spawn: bool = False, scenario: str = "",
                 overrides=None, period: float = 0.1, node_name: str = "rerun_bridge", **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        save = self._param("save", save)
        connect = self._param("connect", connect)
        spawn = bool(self._param("spawn", bool(spawn)))
        scenario = self._param("scenario", scenario)
        overrides = [o for o in self._param("overrides", list(overrides or [""])) if o]
        period = float(self._param("period", float(period)))
        sc = None
        if scenario:
            from ..simulation.scenario import load_scenario

            sc = load_scenario(scenario, overrides)
        if not (save or connect or spawn):
            self.get_logger().warning("no sink: set save, connect or spawn:=true to see the data")
        self.bridge = RerunBridge(self, save=save or None, connect=connect or None, spawn=spawn, scenario=sc,
                                  period=period)
        self._closed = False

    def _param(self, name, default):
        if not self.has_parameter(name):
            self.declare_parameter(name, default)
        return self.get_parameter(name).value

    def close(self):
        if not self._closed:
            self._closed = True
            self.bridge.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Spin until Ctrl-C / SIGTERM, then finalise (see :func:`~sommer_twin.nodes.common.node_main`)."""
    from .common import node_main

    return node_main(RerunBridgeNode, args, errors=(Exception,), after=None)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
