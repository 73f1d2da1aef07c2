"""What every twin node shares: scenario parameters, diagnostics and ``main()``."""
from __future__ import annotations

import os
import sys

from rclpy.parameter import Parameter

from ..physics.parameter_set import ParameterError
from ..simulation.scenario import Scenario, load_scenario

__all__ = ["scenario_from_parameters", "declare", "node_main", "diagnostic"]

_SECTIONS = ("scenario", "structure", "drive", "input", "initial", "simulation")


def declare(node, name: str, default):
    """Declare ``name`` unless a parameter file already did; return its value."""
    if not node.has_parameter(name):
        node.declare_parameter(name, default)
    return node.get_parameter(name).value


def scenario_from_parameters(node) -> Scenario:
    """The scenario the node runs: ``scenario_file`` (a name in config/ or a path,
    default ``second_kind``) overridden by every scenario-section parameter the node
    was given (as from ``--params-file config/<scenario>.yaml``)."""
    overrides = {}
    for name, param in node.get_parameters_by_prefix("").items():
        section = name.split(".", 1)[0]
        if section in _SECTIONS and "." in name and param.type_ != Parameter.Type.NOT_SET:
            overrides[name] = param.value
    base = declare(node, "scenario_file", "")
    if not base:
        base = "second_kind" if "structure.model" not in overrides else None
    if base is None:
        from ..simulation.scenario import _build

        return _build(overrides, "parameters")
    return load_scenario(base, overrides)


def diagnostic(node_name: str, level: int, message: str, values: dict | None = None):
    """A diagnostic_msgs/DiagnosticArray with one status (level: 0 OK, 1 WARN, 2 ERROR)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    st = DiagnosticStatus()
    st.level = bytes([level])
    st.name = node_name
    st.message = message
    st.hardware_id = "sommer_twin"
    st.values = [KeyValue(key=k, value=str(v)) for k, v in (values or {}).items()]
    arr.status = [st]
    return arr


def node_main(node_class, args=None, errors=(ParameterError,), after=None) -> int:
    """Init, build the node (one-line error and exit 2 on bad parameters), spin with the
    EventsExecutor, shut down cleanly on Ctrl-C or SIGTERM.

    SIGINT/SIGTERM only complete a future the spin loop waits on (no exception thrown
    into a running callback), so the node finishes its current exchange and exits 0.
    ``errors``: exception types at construction reported as one line with exit 2;
    ``after(node)`` runs once the node is destroyed (e.g. to report what it wrote); a
    node with a ``drain(executor)`` method gets to run it between the stop request and
    the executor's shutdown.
    """
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopped = Future()

    def request_stop(signum, frame):
        if not stopped.done():
            stopped.set_result(signum)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        try:
            node = node_class()
        except errors as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        # EventsExecutor.spin() busy-waits and ignores shutdown in these wheels (measured);
        # spinning on a future, waking at least once a second, does neither.
        try:
            while rclpy.ok() and not stopped.done():
                executor.spin_until_future_complete(stopped, timeout_sec=1.0)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        drain = getattr(node, "drain", None)
        if drain is not None and rclpy.ok():
            drain(executor)  # e.g. the recorder takes what DDS already delivered
        executor.shutdown(timeout_sec=1.0)
        code = getattr(node, "exit_code", 0)
    finally:
        if node is not None:
            node.destroy_node()
            if after is not None:
                after(node)
        if rclpy.ok():
            rclpy.shutdown()
        for s, h in previous.items():
            signal.signal(s, h)
    return code
