"""The twin's ROS interface without ROS: topic and node tables, the CDR codec, samples on the wire.

``topics``   names, types, QoS, joint layouts and executables (the one place they are written)
``cdr``      the one JointState/Clock CDR codec: single messages and numpy batches
``samples``  co-simulation samples <-> state-topic payloads (what the lockstep nodes exchange)
"""
