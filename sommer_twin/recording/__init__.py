"""Recording the twin: rosbag2 bags (metadata.yaml + MCAP) written from raw CDR.

``bag_writer``  :class:`BagWriter` — rosbags' rosbag2/MCAP writer with zstd chunks closed
                every ``chunk_interval`` of log (simulated) time and flushed to the OS, so
                a killed recorder leaves a file readable up to its last chunk
``topics``      the bags' view of the interface: schemas, offered QoS, log-time stamps
``recorder``    :class:`Recorder` — raw-CDR subscriptions on a node, feeding a BagWriter
``recovery``    :func:`recover` — rebuild a finalised bag from an unterminated one
``synthetic``   made-up bags of the twin's layout (tests and benchmarks)

``sommer-twin record`` is :mod:`sommer_twin.cli.record`; the recorder node is
:mod:`sommer_twin.nodes.recorder_node`.

No ROS import at package level: the writer, recovery and readers run without rclpy.
"""
