"""Run the twin's node set in one process (tests, benchmarks, bag making).

``InProcessTwin`` builds ``motor_node``, ``rotor_node`` and ``clock_node`` (plus any
extra nodes) in their own rclpy context on one ``EventsExecutor``, with the scenario's
parameters passed as parameter overrides exactly as ``--params-file`` would.  Isolate
it from other graphs with ``domain_id`` (and localhost-only discovery, set by default
in the environment of the process).
"""
from __future__ import annotations

import os
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from ..simulation.scenario import load_scenario

__all__ = ["InProcessTwin", "scenario_parameters"]


def scenario_parameters(name: str, overrides=None, extra: dict | None = None) -> list[Parameter]:
    """rclpy Parameters for a scenario (what ``--params-file config/<name>.yaml`` gives)."""
    sc = load_scenario(name, overrides)
    params = [Parameter("scenario_file", value=str(Path(sc.source)))]
    for key, value in sc.values.items():
        if isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        params.append(Parameter(key, value=value))
    for key, value in (extra or {}).items():
        params.append(Parameter(key, value=value))
    return params


class InProcessTwin:
    """Context manager: the lockstep node set in one process.

    Parameters
    ----------
    scenario : str
        Scenario name or path.
    overrides : list of str or dict, optional
        Dotted-key overrides of the scenario.
    node_parameters : dict, optional
        Extra parameters for the motor and rotor nodes (``exchange_rate_hz``,
        ``real_time_factor``, ``voltage_profile``, ``max_voltage``, ...).
    extra_nodes : list of callables, optional
        Factories ``f(context) -> Node`` for nodes to add to the same executor.
    domain_id : int, optional
        ROS domain of the private context (default: ``ROS_DOMAIN_ID`` or 0).
    """

    def __init__(self, scenario: str, overrides=None, node_parameters: dict | None = None,
                 extra_nodes=(), domain_id: int | None = None, namespace: str = ""):
        self.scenario_name = scenario
        self.overrides = overrides
        self.node_parameters = dict(node_parameters or {})
        self.extra_factories = list(extra_nodes)
        self.domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0")) if domain_id is None else int(domain_id)
        self.namespace = namespace
        self.context = None
        self.nodes = []
        self.latest_time = 0.0
        self.failed = False

    def __enter__(self):
        from ..nodes.clock_node import ClockNode
        from ..nodes.motor_node import MotorNode
        from ..nodes.rotor_node import RotorNode

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        params = scenario_parameters(self.scenario_name, self.overrides, self.node_parameters)
        rate = [p for p in params if p.name == "exchange_rate_hz"]
        common = dict(context=self.context, parameter_overrides=params, namespace=self.namespace)
        try:
            self.motor = MotorNode(**common)
            self.rotor = RotorNode(**common)
            self.clock = ClockNode(context=self.context, parameter_overrides=rate, namespace=self.namespace)
            self.extra = [f(self.context) for f in self.extra_factories]
        except Exception:
            self._shutdown()
            raise
        self.nodes = [self.motor, self.rotor, self.clock, *self.extra]
        self.executor = EventsExecutor(context=self.context)
        for n in self.nodes:
            self.executor.add_node(n)
        self.rotor.on_step = self._on_step
        self._future = None
        self._target = None
        return self

    def _on_step(self, k, t):
        if t is None:
            self.failed = True
        else:
            self.latest_time = t
        if self._future is not None and not self._future.done() and (
                t is None or t >= self._target - 1e-12):
            self._future.set_result(t)

    def run_until(self, sim_time: float, timeout: float | None = None) -> float:
        """Spin until the rotor has published simulated time ``sim_time`` (s)."""
        if self.latest_time >= sim_time - 1e-12 or self.failed:
            return self.latest_time
        self._future = rclpy.task.Future()
        self._target = sim_time
        try:
            self.executor.spin_until_future_complete(self._future, timeout_sec=timeout)
        except ExternalShutdownException:
            pass
        return self.latest_time

    def spin_for(self, wall_seconds: float):
        """Spin for a wall-clock duration (to let tools' messages arrive)."""
        import time

        end = time.monotonic() + wall_seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def spin_until(self, condition, timeout: float = 30.0) -> bool:
        """Spin until ``condition()`` is true (checked every 50 ms at most) or ``timeout`` s pass."""
        import time

        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() >= end:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def published(self) -> dict[str, int]:
        """Messages the motor and rotor nodes have published, by fully qualified topic."""
        return {**self.motor.published, **self.rotor.published}

    def wait_until_recorded(self, recorder, timeout: float = 30.0) -> bool:
        """Spin until an in-process :class:`~sommer_twin.logging.recorder.Recorder` has taken
        every message published on the state topics it records (the run's tail included)."""
        def caught_up():
            sent = self.published()
            return all(recorder.received[t] >= n for t, n in sent.items() if t in recorder.received)

        return self.spin_until(caught_up, timeout)

    def _shutdown(self):
        for n in self.nodes:
            try:
                n.destroy_node()
            except Exception:  # pragma: no cover - best effort at teardown
                pass
        self.nodes = []
        if self.context is not None and self.context.ok():
            rclpy.shutdown(context=self.context)

    def __exit__(self, *exc):
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # pragma: no cover
            pass
        self._shutdown()
        return False
