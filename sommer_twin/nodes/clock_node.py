"""``clock_node``: the clock authority of the twin graph.

Publishes ``/clock`` (rosgraph_msgs/Clock) with the simulated time that tools and the
other nodes run on (``use_sim_time``).  It follows the rotor: ``rotor/state`` at t_k
means the pair has exchanged everything up to t_k (the motor's t_k sample follows
deterministically from data already published), so /clock = t_k is published when
it arrives -- at every ``clock_rate_hz`` period (50 Hz: one per control period; its
period a whole number of exchange intervals) and at the pair's stop instant
(``stop_time``: the last t_k the pair steps to), not at every exchange: no reader of
``/clock`` needs more (the lockstep pair, the detector and the supervisor do not read it;
a tool on ``use_sim_time`` sees simulated time in 20 ms steps, the recorder keeps 50
instants a simulated second).  Parameters ``exchange_rate_hz`` (250, must match the
pair's), ``clock_rate_hz`` (Hz, 50), ``stop_time`` (s, 0 = never: the pair's).
"""
from __future__ import annotations

import sys
import time

from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.node import Node

from ..cosim.steppers import ExchangeClock
from ..interface import topics as itf
from ..interface.cdr import encode_clock
from ..interface.samples import exchange_index_ns, stamp_and_identity
from ..ros.params import declare, freeze_other_parameters, watch_parameters
from ..ros.session import node_main
from ..ros.topics import create_publisher, create_subscription

__all__ = ["ClockNode", "main"]


class ClockNode(Node):
    EXECUTABLE = "clock_node"

    def __init__(self, name: str = "clock_node", **kwargs):
        kwargs.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(name, **kwargs)
        self.exit_code = 0
        self.grid = ExchangeClock.from_rate(float(declare(self, "exchange_rate_hz")))
        #: exchanges per /clock period
        self.every = self.grid.clock_exchanges(float(declare(self, "clock_rate_hz")))
        self._set_stop_time(declare(self, "stop_time"))
        watch_parameters(self, {"stop_time": self._set_stop_time})
        freeze_other_parameters(self)
        self.pub = create_publisher(self, itf.CLOCK)
        self.published = -1
        self._rotor = None  # the identity of the rotor_node followed (one twin's time only)
        self._rotor_wall = time.monotonic()
        create_subscription(self, itf.ROTOR_STATE, self._on_rotor, raw=True)

    def _on_rotor(self, raw: bytes):
        got = stamp_and_identity(raw)
        if got is None:
            return
        stamp_ns, identity = got
        now = time.monotonic()
        if self._rotor is None or (identity != self._rotor and now - self._rotor_wall > 2.0):
            self._rotor = identity  # the first rotor, or its restarted successor
        if identity != self._rotor:
            return  # another twin's rotor on this domain: not our time
        self._rotor_wall = now
        k = exchange_index_ns(stamp_ns, self.grid.period_ns)  # None: a record instant between exchanges
        if k is not None and k > self.published and (k % self.every == 0 or k == self.stop_k):
            self.published = k
            try:
                self.pub.publish(encode_clock(self.grid.ns(k)))
            except RCLError as exc:  # a last message may race the context at shutdown
                if self.context.ok() and "context is invalid" not in str(exc):
                    raise

    def _set_stop_time(self, value) -> None:
        """The pair's ``stop_time`` (s, 0: never): its last exchange index, as
        :class:`~sommer_twin.cosim.lockstep.Lockstep` stops, gets a /clock of its own."""
        stop, p = float(value), self.grid.step
        k = None
        if stop > 0:
            k = int((stop + 0.5 * p) // p)
            while (k + 1) * p <= stop + 0.5 * p:
                k += 1
            while k > 0 and k * p > stop + 0.5 * p:
                k -= 1
        #: exchange index of the pair's stop instant (None: it never stops)
        self.stop_k = k

    def destroy_node(self):
        """Wait (at most 2 s) until every reliable subscriber -- a recorder -- has
        acknowledged every /clock message: the tail of a fast run is not dropped."""
        try:
            self.pub.wait_for_all_acked(Duration(seconds=2))
        except Exception:  # the context is gone already: nothing more can be delivered
            pass
        return super().destroy_node()


def main(args=None):
    sys.exit(node_main(ClockNode, args))


if __name__ == "__main__":
    main()
