"""Recording the twin: rosbag2 bags (metadata.yaml + MCAP) written from raw CDR.

``bag_writer``  :class:`BagWriter` — rosbags' rosbag2/MCAP writer with zstd chunks closed
                every ``chunk_interval`` of log (simulated) time and flushed to the OS, so
                a killed recorder leaves a file readable up to its last chunk
``topics``      the twin's recorded topics: message types, schemas, QoS, log-time stamps
``recorder``    :class:`Recorder` — raw-CDR subscriptions on a node, feeding a BagWriter
``recovery``    :func:`recover` — rebuild a finalised bag from an unterminated one
``cli``         ``sommer-twin record`` and ``sommer-twin bags make``

No ROS import at package level: the writer, recovery and readers run without rclpy.
"""
