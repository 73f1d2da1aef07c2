"""Run the twin's node set in one process (tests, benchmarks, bag making, supervised runs).

:class:`InProcessTwin` builds ``motor_node``, ``rotor_node`` and ``clock_node`` (plus any
extra nodes) in one :class:`~sommer_twin.ros.session.RosSession` (a private rclpy context
on one ``EventsExecutor``), with the scenario's parameters passed as parameter overrides
exactly as ``--params-file`` would.  Isolate it from other graphs with ``domain_id`` (and
localhost-only discovery, set in the environment of the process).
"""
from __future__ import annotations

import os
import time

from ..ros.params import rclpy_parameters, scenario_parameter_values
from ..ros.session import RosSession

__all__ = ["InProcessTwin"]

#: what the clock node takes of the node parameters (the grid, its rate, the pair's stop)
CLOCK_PARAMETERS = ("exchange_rate_hz", "clock_rate_hz", "stop_time")


def _joined(overrides, more) -> list:
    """Two override sets (lists of KEY=VALUE or dicts) as one list, ``more`` last."""
    def items(o):
        if not o:
            return []
        if isinstance(o, dict):
            return [f"{k}={v}" for k, v in o.items()]
        return list(o)

    return items(overrides) + items(more)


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
        ``state_rate_hz``, ``coupling``, ``real_time_factor``, ``voltage_profile``,
        ``max_voltage``, ...); the clock node takes ``exchange_rate_hz``,
        ``clock_rate_hz`` and ``stop_time`` of them.
    extra_nodes : list of callables, optional
        Factories ``f(context) -> Node`` for nodes to add to the same executor.
    domain_id : int, optional
        ROS domain of the private context (default: ``ROS_DOMAIN_ID`` or 0).
    supervised : bool
        Also run ``capture_detector_node`` and ``supervisor_node``, the motor in supervised
        lockstep (``supervised: true``); ``node_parameters`` reach them too
        (``control_period``, ``speed_target``, ``measurement_noise``, ...).
    plant_overrides : list of str or dict, optional
        How the machine differs from the model: applied on top of ``overrides`` for the
        motor and rotor nodes (the plant) only; the detector and supervisor get the
        scenario and ``overrides`` (the model).
    private : bool
        A graph no other process sees or disturbs (:class:`~sommer_twin.ros.session.RosSession`
        ``private``: discovery off for this context), for runs that compute their own answer;
        False (default) for a graph that tools and tests observe on ``domain_id``.
    """

    def __init__(self, scenario: str, overrides=None, node_parameters: dict | None = None,
                 extra_nodes=(), domain_id: int | None = None, namespace: str = "", supervised: bool = False,
                 plant_overrides=None, private: bool = False):
        self.scenario_name = scenario
        self.overrides = overrides
        self.plant_overrides = plant_overrides
        self.node_parameters = dict(node_parameters or {})
        self.extra_factories = list(extra_nodes)
        self.domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0")) if domain_id is None else int(domain_id)
        self.namespace = namespace
        self.supervised = bool(supervised)
        self.private = bool(private)
        self.node_parameters.setdefault("join_wait", 0.0)  # a new graph: no running twin to rejoin
        if self.supervised:
            self.node_parameters.setdefault("supervised", True)
        self.session = None
        self.nodes = []
        self.latest_time = 0.0
        self.failed = False

    @property
    def context(self):
        return self.session.context

    @property
    def executor(self):
        return self.session.executor

    def __enter__(self):
        from rclpy.task import Future

        from .clock_node import ClockNode
        from .motor_node import MotorNode
        from .rotor_node import RotorNode

        values = scenario_parameter_values(self.scenario_name, self.overrides, self.node_parameters)
        plant = values if not self.plant_overrides else scenario_parameter_values(
            self.scenario_name, _joined(self.overrides, self.plant_overrides), self.node_parameters)
        self.session = RosSession(domain_id=self.domain_id, handle_signals=False, private=self.private).__enter__()
        params = rclpy_parameters(values)
        rate = rclpy_parameters({k: v for k, v in values.items() if k in CLOCK_PARAMETERS})
        common = dict(context=self.context, parameter_overrides=params, namespace=self.namespace)
        machine = dict(common, parameter_overrides=rclpy_parameters(plant))
        try:
            self.motor = self.session.add(MotorNode(**machine))
            self.rotor = self.session.add(RotorNode(**machine))
            self.clock = self.session.add(ClockNode(context=self.context, parameter_overrides=rate,
                                                    namespace=self.namespace))
            self.detector = self.supervisor = None
            if self.supervised:
                from .capture_detector_node import CaptureDetectorNode
                from .supervisor_node import SupervisorNode

                self.detector = self.session.add(CaptureDetectorNode(**common))
                self.supervisor = self.session.add(SupervisorNode(**common))
            self.extra = [self.session.add(f(self.context)) for f in self.extra_factories]
        except BaseException:
            self.session.__exit__(None, None, None)
            raise
        self.nodes = [n for n in (self.motor, self.rotor, self.clock, self.detector, self.supervisor) if n is not None]
        self.nodes += self.extra
        self.rotor.on_step = self._on_step
        self._future_class = Future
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
        self._future = self._future_class()
        self._target = sim_time
        self.session.spin_until_future(self._future, timeout)
        return self.latest_time

    def spin_for(self, wall_seconds: float):
        """Spin for a wall-clock duration (to let tools' messages arrive)."""
        end = time.monotonic() + wall_seconds
        while time.monotonic() < end:
            self.session.spin_once(max(0.0, min(0.05, end - time.monotonic())))

    def spin_until(self, condition, timeout: float = 30.0) -> bool:
        """Spin until ``condition()`` is true (checked every 50 ms at most) or ``timeout`` s pass."""
        return self.session.spin_until(condition, timeout)

    def published(self) -> dict[str, int]:
        """Messages the twin's nodes have published, by fully qualified topic (the clock's
        excepted: it follows the rotor)."""
        total: dict[str, int] = {}
        for node in (self.motor, self.rotor, self.detector, self.supervisor):
            for topic, n in (getattr(node, "published", None) or {}).items():
                total[topic] = total.get(topic, 0) + n
        return total

    def wait_until_recorded(self, recorder, timeout: float = 30.0) -> bool:
        """Spin until an in-process :class:`~sommer_twin.recording.recorder.Recorder` has taken
        every message published on the state topics it records (the run's tail included)."""
        def caught_up():
            sent = self.published()
            return all(recorder.received[t] >= n for t, n in sent.items() if t in recorder.received)

        return self.spin_until(caught_up, timeout)

    def __exit__(self, *exc):
        self.session.__exit__(*exc)
        self.nodes = []
        return False
