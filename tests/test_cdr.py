"""The raw-CDR codecs of the exchange messages against rclpy's own serialisation
(values compared after decoding, never bytes: rclpy leaves padding uninitialised)."""
import random

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from sommer_twin.interface.cdr import JointStateEncoder, decode_joint_state, decode_stamp_ns, encode_clock

LAYOUTS = [(["x", "yy", "phi_x"], "ab"), (["spin"], ""), (["armature", "shaft"], "frame"),
           (["input_shaft", "output_shaft"], ""), (["ab", "c"], ""), (["a", "bc"], ""), ([], "")]
COUNTS = [(3, 3, 3), (2, 2, 0), (0, 0, 0), (1, 2, 0), (2, 1, 0), (0, 1, 2)]


@pytest.mark.parametrize("names, frame", LAYOUTS)
@pytest.mark.parametrize("counts", COUNTS)
def test_encoder_output_deserialises_with_rclpy(names, frame, counts):
    rng = random.Random(hash((tuple(names), counts)))
    p, v, f = ([rng.uniform(-1e3, 1e3) for _ in range(c)] for c in counts)
    raw = JointStateEncoder(names, *counts, frame_id=frame).encode(123_456_789_012_345, p, v, f)
    m = deserialize_message(raw, JointState)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (123456, 789012345, frame)
    assert list(m.name) == names
    assert (list(m.position), list(m.velocity), list(m.effort)) == (p, v, f)


@pytest.mark.parametrize("names, frame", LAYOUTS)
@pytest.mark.parametrize("counts", COUNTS)
def test_decoder_reads_rclpy_messages_twice(names, frame, counts):
    """Second decode of the same layout takes the cached path; both must be exact."""
    rng = random.Random(7)
    for _ in range(2):
        p, v, f = ([rng.random() for _ in range(c)] for c in counts)
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = 5, 42
        m.header.frame_id, m.name = frame, names
        m.position, m.velocity, m.effort = p, v, f
        assert decode_joint_state(serialize_message(m)) == (5_000_000_042, len(names), tuple(p), tuple(v), tuple(f))


def test_same_length_different_layout_is_not_confused():
    a = JointStateEncoder(["ab", "c"], 1, 2, 0).encode(1, [1.0], [2.0, 3.0])
    b = JointStateEncoder(["a", "bc"], 2, 1, 0).encode(2, [4.0, 5.0], [6.0])
    assert len(a) == len(b)
    assert decode_joint_state(a)[2:] == ((1.0,), (2.0, 3.0), ())
    assert decode_joint_state(b)[2:] == ((4.0, 5.0), (6.0,), ())


def test_clock_and_stamp():
    c = deserialize_message(encode_clock(3_000_000_007), Clock)
    assert (c.clock.sec, c.clock.nanosec) == (3, 7)
    assert decode_stamp_ns(JointStateEncoder(["spin"], 1, 1, 1).encode(9_000_000_001, [0.0], [0.0], [0.0])) == 9_000_000_001
    with pytest.raises(ValueError):
        decode_joint_state(b"\x00\x00\x00\x00" + bytes(40))
