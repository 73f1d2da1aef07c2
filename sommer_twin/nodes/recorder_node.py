"""``recorder``: write the twin's topics into a rosbag2/MCAP bag (raw CDR, simulated time).

Parameters: ``out`` (bag directory, must not exist), ``topics`` (string array, default:
every interface topic), ``scenario`` and ``overrides`` (stored in the bag's
custom_data so the replay finds the scenario's reference lines), ``chunk_interval``
(s of simulated time per MCAP chunk, default 0.25), ``flush_period`` (s wall clock,
default 0.25), ``compression_level`` (zstd, default 3), ``message_index`` (default true).  SIGINT/SIGTERM take what
DDS already delivered (up to 1 s) and finalise the bag; after SIGKILL run
``sommer-twin record --recover DIR``.

    ros2 run sommer_twin recorder --ros-args -p out:=runs/bag1 -p scenario:=second_kind
"""
from __future__ import annotations

import sys
import time

from rclpy.node import Node

from pathlib import Path

from ..interface.topics import RECORDED_TOPICS
from ..physics.parameter_set import ParameterError
from ..recording.bag_writer import BagWriter, custom_data_for
from ..recording.recorder import Recorder
from ..ros.params import declare, freeze_other_parameters

__all__ = ["RecorderNode", "main"]


class RecorderNode(Node):
    EXECUTABLE = "recorder_node"

    """Thin node around :class:`~sommer_twin.recording.recorder.Recorder`.

    Keyword arguments ``out``, ``topics``, ``scenario``, ``overrides`` give defaults for
    the parameters of the same names (used by in-process runners); the rest goes to Node.
    """

    def __init__(self, out: str = "", topics=None, scenario: str = "", overrides=None,
                 chunk_interval: float = 0.25, flush_period: float = 0.25, compression_level: int = 3,
                 message_index: bool = True, node_name: str = "recorder_node",
                 **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        out = declare(self, "out", out)
        topics = list(declare(self, "topics", list(topics or RECORDED_TOPICS)))
        scenario = declare(self, "scenario", scenario)
        overrides = [o for o in declare(self, "overrides", list(overrides or [""])) if o]
        chunk_interval = float(declare(self, "chunk_interval", float(chunk_interval)))
        flush_period = float(declare(self, "flush_period", float(flush_period)))
        level = int(declare(self, "compression_level", int(compression_level)))
        message_index = bool(declare(self, "message_index", bool(message_index)))
        freeze_other_parameters(self)
        if not out:
            out = time.strftime("sommer_twin_%Y%m%d_%H%M%S")
        extra = {"recorded_by": "sommer_twin recorder"}
        self.recorder = None
        if Path(out).exists():
            raise ParameterError(f"out: {out} exists already, not overwriting")
        try:
            self.writer = BagWriter(out, custom_data_for(scenario, overrides, **extra), chunk_interval=chunk_interval,
                                    compression_level=level, message_index=message_index)
        except OSError as exc:
            raise ParameterError(f"out: cannot create the bag {out}: {exc.strerror or exc}") from None
        self.recorder = Recorder(self, self.writer, topics, flush_period=flush_period)
        self.get_logger().info(f"recording {len(topics)} topics to {self.writer.path}")

    def drain(self, session, quiet: float = 0.1, timeout: float = 1.0) -> int:
        """Write what DDS has already delivered before the bag is closed.

        Spins the :class:`~sommer_twin.ros.session.RosSession` until no message has
        arrived for ``quiet`` s (at most ``timeout`` s) and returns the number of messages
        taken meanwhile, so a recorder stopped while behind a fast run still writes the
        run's tail.
        """
        start = self.recorder.message_count
        end = time.monotonic() + timeout
        last_count, last_change = start, time.monotonic()
        while time.monotonic() < end and time.monotonic() - last_change < quiet:
            session.spin_once(quiet / 2)
            if self.recorder.message_count != last_count:
                last_count, last_change = self.recorder.message_count, time.monotonic()
        return self.recorder.message_count - start

    @property
    def finished(self) -> bool:
        """Recording stopped by itself (a write failed): the executable ends."""
        return self.recorder is not None and self.recorder.error is not None

    def close(self):
        """Finalise the bag (idempotent)."""
        if self.recorder is not None:
            self.recorder.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Spin until Ctrl-C / SIGTERM, then finalise (see :func:`~sommer_twin.ros.session.node_main`)."""
    from ..ros.session import node_main

    def report(node):
        if node.recorder is not None and node.recorder.error:
            print(f"error: {node.recorder.error}", file=sys.stderr)
            return 2
        print(f"recorded {node.recorder.message_count} messages to {node.writer.path}", file=sys.stderr)

    return node_main(RecorderNode, args, after=report)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
