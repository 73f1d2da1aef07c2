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


@pytest.mark.parametrize("name, message, values", [
    ("capture_detector", "captured: second kind, parametric 89.6-126.2 rad/s",
     {"state": "captured", "speed_rad_s": "89.6523", "zone_high_rad_s": "inf", "reason": "ratio 0.799, ä"}),
    ("s", "", {}),
    ("supervisor", "hold: hold 130.0 rad/s", {"mode": "hold", "goal_rad_s": "", "commands_sent": "17"}),
])
@pytest.mark.parametrize("level", [0, 1, 2])
def test_diagnostic_codec_against_rclpy(name, message, values, level):
    """The statuses go out as raw CDR (a tenth of an rclpy message's cost): byte-compatible
    both ways with rclpy's DiagnosticArray, and the gate's one-key read agrees."""
    from diagnostic_msgs.msg import DiagnosticArray

    from sommer_twin.interface.cdr import decode_diagnostic, diagnostic_value, diagnostic_values, encode_diagnostic
    from sommer_twin.ros.diagnostics import diagnostic, read_status

    msg = diagnostic(name, level, message, values, stamp_ns=1_234_567_890_123)
    ours = encode_diagnostic(1_234_567_890_123, level, name, message, values)
    assert read_status(deserialize_message(ours, DiagnosticArray)) == read_status(msg)
    assert decode_diagnostic(serialize_message(msg)) == read_status(msg)
    assert len(ours) == len(serialize_message(msg))
    stamp, sent = diagnostic_value(ours, "commands_sent")
    assert stamp == 1_234_567_890_123 and sent == values.get("commands_sent")
    keys = ("identity", "commands_sent", "absent key", *values)
    stamp, found = diagnostic_values(ours, keys)
    assert stamp == 1_234_567_890_123 and found == [values.get(k) for k in keys]
    with pytest.raises(ValueError):
        decode_diagnostic(ours[:30])


def test_fixed_key_statuses_encode_as_the_dict_form_and_decode_back():
    """The detector and supervisor encode their statuses from value lists
    (DiagnosticEncoder): the same bytes as encode_diagnostic, rclpy reads them, and
    decode_diagnostic gives them back -- for short,
    empty, non-ASCII and >255-byte values; a torn or corrupted message is a ValueError."""
    import random

    from diagnostic_msgs.msg import DiagnosticArray

    from sommer_twin.interface.cdr import DiagnosticEncoder, decode_diagnostic, encode_diagnostic
    from sommer_twin.interface.status import CAPTURE_KEYS
    from sommer_twin.ros.diagnostics import read_status

    rng = random.Random(7)
    alphabet = "abc 0123456789.-e:%·ä"
    encoder = DiagnosticEncoder(CAPTURE_KEYS.values())
    for trial in range(300):
        strings = ["".join(rng.choice(alphabet) for _ in range(rng.choice((0, 1, 2, 3, 4, 5, 7, 12, 40, 300))))
                   for _ in CAPTURE_KEYS]
        values = dict(zip(CAPTURE_KEYS.values(), strings))
        message = "".join(rng.choice(alphabet) for _ in range(rng.randrange(0, 60)))
        stamp, level = rng.randrange(0, 10**12), rng.randrange(3)
        raw = encoder.encode(stamp, level, "capture_detector_node", message, strings)
        assert raw == encode_diagnostic(stamp, level, "capture_detector_node", message, values)
        assert decode_diagnostic(raw) == (stamp, level, "capture_detector_node", message, values)
        if trial % 30 == 0:
            assert read_status(deserialize_message(raw, DiagnosticArray)) == (stamp, level, "capture_detector_node",
                                                                               message, values)
        for cut in (rng.randrange(16, len(raw)), len(raw) - 1):
            with pytest.raises(ValueError):
                decode_diagnostic(raw[:cut])
        bad = bytearray(raw)
        at = rng.randrange(16, len(raw))
        bad[at] ^= 0xFF
        try:  # a flipped byte: a ValueError, or (inside a text) other text -- never another error
            decode_diagnostic(bytes(bad))
        except ValueError:
            pass
    with pytest.raises(ValueError):
        encoder.encode(0, 0, "capture_detector_node", "", ["only one"])


def _status_sequence(rng, n):
    """Capture statuses as a run makes them: most values repeat from one period to the
    next, some change; zeros of both signs, NaN, inf, ints where floats are usual."""
    import math

    from sommer_twin.supervision.detector import CaptureStatus

    specials = [0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, 123456.5, 999999.5, 1e16, 3, 0, None]
    status = CaptureStatus(0.0)
    out = []
    for i in range(n):
        status = CaptureStatus(**{k: v for k, v in status.__dict__.items()})
        status.time = i * 0.02
        for name in ("speed", "mean_speed", "acceleration", "whirl", "vibration_power"):
            setattr(status, name, rng.uniform(-200, 200) if rng.random() < 0.7 else getattr(status, name))
        for name in ("zone_low", "zone_high", "free_speed", "command", "closing", "since", "whirl_growth"):
            if rng.random() < 0.15:
                choices = specials[:-1] if name.startswith("zone") else specials  # the message formats the zone
                setattr(status, name, rng.choice(choices + [rng.uniform(-1, 1) * 10 ** rng.randrange(-8, 9)]))
        if rng.random() < 0.1:
            status.state = rng.choice(["none", "approaching", "captured", "escaping", "escaped"])
            status.kind, status.zone = rng.choice([("", ""), ("second", "parametric"), ("first", "1BW")])
            status.reason = rng.choice(["", "speed ratio 0.799, vibration takes 93% of 151 W", "ä" * 300])
        out.append(status)
    return out


def test_field_encoder_repeats_the_bytes_of_the_strings_it_formats():
    """The detector's and supervisor's encoders take field values and reuse the CDR of a
    value repeated from the previous status: over a run of repeating and changing
    values (signed zeros, NaN, inf, ints, None), every message is the bytes of the
    status's value_strings -- the key tables' formats, the same as before the reuse --
    and rclpy reads them."""
    import math

    from diagnostic_msgs.msg import DiagnosticArray

    from sommer_twin.interface.cdr import DiagnosticEncoder, encode_diagnostic
    from sommer_twin.interface.status import CAPTURE_FORMATS, CAPTURE_KEYS, SUPERVISOR_FORMATS, SUPERVISOR_KEYS
    from sommer_twin.ros.diagnostics import read_status
    from sommer_twin.supervision.detector import capture_fields
    from sommer_twin.supervision.supervisor import SupervisorStatus, supervisor_fields

    rng = random.Random(11)
    encoder = DiagnosticEncoder(CAPTURE_KEYS.values(), CAPTURE_FORMATS)
    for i, status in enumerate(_status_sequence(rng, 600)):
        level = status.level
        raw = encoder.encode(i * 20_000_000, level, "capture_detector_node", status.message, capture_fields(status))
        assert raw == encode_diagnostic(i * 20_000_000, level, "capture_detector_node", status.message, status.values())
        if i % 100 == 0:
            assert read_status(deserialize_message(raw, DiagnosticArray))[4] == status.values()
    assert encoder.encode(0, 0, "n", "", capture_fields(status)) == encode_diagnostic(0, 0, "n", "", status.values())
    sup = DiagnosticEncoder(SUPERVISOR_KEYS.values(), SUPERVISOR_FORMATS)
    st = SupervisorStatus(0.0, identity="supervisor_node/0a1b2c3d", started=1797554432.123456)
    for i in range(300):
        if rng.random() < 0.1:
            st.mode, st.plan = rng.choice([("idle", ""), ("boost", "boost to 72.4 past parametric"), ("hold", "")])
            st.commands_sent += 1
            st.command = rng.choice([60.0, 43.48, -0.0, 0.0, math.nan, 70])
            st.safe_command = rng.choice([math.nan, 43.48])
        raw = sup.encode(i * 20_000_000, st.level, "supervisor_node", st.mode, supervisor_fields(st))
        assert raw == encode_diagnostic(i * 20_000_000, st.level, "supervisor_node", st.mode, st.values())
    with pytest.raises(ValueError):
        sup.encode(0, 0, "supervisor_node", "", ["only one"])
    with pytest.raises(ValueError):
        DiagnosticEncoder(SUPERVISOR_KEYS.values(), CAPTURE_FORMATS)


def test_fixed_layout_decoder_reads_what_the_general_one_reads():
    """The supervisor reads capture/status by its layout (DiagnosticDecoder): the fields
    are the key table's parses of what decode_diagnostic reads, message after message
    (a repeated value's parse reused); a status of another layout (keys reordered or
    missing, a frame id, rclpy's own) is read by key; a torn, corrupted or mis-sized
    message is a ValueError, and the next good one decodes right."""
    from sommer_twin.interface.cdr import DiagnosticDecoder, DiagnosticEncoder, decode_diagnostic, encode_diagnostic
    from sommer_twin.interface.status import CAPTURE_FORMATS, CAPTURE_KEYS, CAPTURE_PARSES
    from sommer_twin.ros.diagnostics import diagnostic
    from sommer_twin.supervision.detector import CaptureStatus, capture_fields

    def same(a, b):
        return len(a) == len(b) and all(x == y or (x != x and y != y) for x, y in zip(a, b))

    rng = random.Random(5)
    encoder = DiagnosticEncoder(CAPTURE_KEYS.values(), CAPTURE_FORMATS)
    decoder = DiagnosticDecoder(CAPTURE_KEYS.values(), CAPTURE_PARSES)
    for i, status in enumerate(_status_sequence(rng, 400)):
        raw = encoder.encode(i, status.level, "capture_detector_node", status.message, capture_fields(status))
        stamp, level, name, message, values = decode_diagnostic(raw)
        expected = CaptureStatus.from_values(0.0, values)
        got = decoder.decode(raw)
        assert got[:4] == (stamp, level, name, message)
        assert same(got[4], capture_fields(expected))
        restamped = encoder.encode(i + 7, status.level, "capture_detector_node", status.message,
                                   capture_fields(status))  # the same status a period later
        again = decoder.decode(restamped)
        assert again[0] == i + 7 and again[1:4] == got[1:4] and same(again[4], got[4])
        if i % 40 == 0:  # other layouts: reordered, a key missing, a frame id (rclpy's message)
            shuffled = dict(rng.sample(list(values.items()), len(values)))
            missing = {k: v for k, v in values.items() if k != "speed_rad_s"}
            framed = diagnostic(name, level, message, values, stamp_ns=i)
            framed.header.frame_id = "f"
            for other in (encode_diagnostic(i, level, name, message, shuffled),
                          encode_diagnostic(i, level, name, message, missing), serialize_message(framed)):
                back = decoder.decode(other)
                want = CaptureStatus.from_values(0.0, decode_diagnostic(other)[4])
                assert same(back[4], capture_fields(want)) and back[0] == i
            assert same(decoder.decode(raw)[4], got[4])
        if i % 25 == 0:
            for cut in (rng.randrange(16, len(raw)), len(raw) - 1):
                with pytest.raises(ValueError):
                    decoder.decode(raw[:cut])
            bad = bytearray(raw)
            at = raw.index(b"speed_rad_s") + 12  # the value's length field
            bad[at] = (bad[at] + 1) % 256
            for wrong in (bytes(bad), raw[:40] + raw[41:], b"\x00\x00" + raw[2:]):  # a length, an alignment, CDR
                try:  # as decode_diagnostic reads it: the same fields, or both a ValueError
                    want = CaptureStatus.from_values(0.0, decode_diagnostic(wrong)[4])
                except ValueError:
                    with pytest.raises(ValueError):
                        decoder.decode(wrong)
                else:
                    assert same(decoder.decode(wrong)[4], capture_fields(want))
            assert same(decoder.decode(raw)[4], got[4])


def test_status_codecs_on_the_edges_a_review_found():
    """A message 255 bytes long (its CDR length 256: a NUL first, which the pattern's
    padding could take) decodes as decode_diagnostic reads it; a hardware id that is not
    UTF-8 and a status whose CDR header is wrong (repeating the last one otherwise) are
    ValueErrors; an encoder whose value fails to encode raises every time and keeps no
    part of it."""
    from sommer_twin.interface.cdr import DiagnosticDecoder, DiagnosticEncoder, decode_diagnostic, encode_diagnostic
    from sommer_twin.interface.status import SUPERVISOR_FORMATS, SUPERVISOR_KEYS
    from sommer_twin.supervision.supervisor import SupervisorStatus, supervisor_fields

    st = SupervisorStatus(0.0, mode="boost", plan="p" * 248, identity="supervisor_node/0a1b2c3d")
    for name in ("supervisor", "s", "supervisor_node"):
        encoder = DiagnosticEncoder(SUPERVISOR_KEYS.values(), SUPERVISOR_FORMATS)
        decoder = DiagnosticDecoder(SUPERVISOR_KEYS.values())
        message = f"{st.mode}: {st.plan}"
        assert len(message.encode()) + 1 == 256
        raw = encoder.encode(5, 1, name, message, supervisor_fields(st))
        assert raw == encode_diagnostic(5, 1, name, message, st.values())
        stamp, level, got_name, got_message, values = decode_diagnostic(raw)
        assert decoder.decode(raw) == (stamp, level, got_name, got_message, list(values.values()))
    bad_id = raw.replace(b"sommer_twin", b"\xffommer_twin")
    with pytest.raises(ValueError):
        decoder.decode(bad_id)
    decoder.decode(raw)
    with pytest.raises(ValueError):
        decoder.decode(b"\x00\x00\x00\x00" + raw[4:])  # the same status but for its CDR header
    encoder = DiagnosticEncoder(["a", "b"])
    first = encoder.encode(0, 0, "n", "", ["x", "y"])
    for _ in range(2):
        with pytest.raises(UnicodeEncodeError):
            encoder.encode(0, 0, "n", "", ["x", "\ud800"])
    assert encoder.encode(0, 0, "n", "", ["x", "y"]) == first
    assert encoder.encode(0, 0, "n", "", ["x", "z"]) == encode_diagnostic(0, 0, "n", "", {"a": "x", "b": "z"})


@pytest.mark.parametrize("rows", [1, 3, 20])
def test_samples_blocks_round_trip_through_rclpy(rows):
    """``rotor/samples``: the raw Float64MultiArray equals rclpy's, and the block decodes to
    its instants, voltage, current, speeds and whirl; a torn or inconsistent block is refused."""
    import numpy as np
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    from sommer_twin.interface.cdr import decode_float64_array, encode_float64_array
    from sommer_twin.interface.samples import SamplesCodec

    codec = SamplesCodec(1, 2, ("spin",), ("x", "y"))
    ks = np.arange(40, 40 + rows)
    rng = np.random.default_rng(rows)
    data = codec.encode(ks, rng.random(rows), rng.random(rows), rng.random((rows, 1)), rng.random((rows, 2)))
    dims = codec.dims(rows)
    raw = encode_float64_array(data, dims)
    msg = deserialize_message(raw, Float64MultiArray)
    assert list(msg.data) == data and [(d.label, d.size, d.stride) for d in msg.layout.dim] == dims
    ref = Float64MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label=a, size=b, stride=c)
                                                         for a, b, c in dims]), data=data)
    assert decode_float64_array(serialize_message(ref))[0] == dims
    k, v, i, w, x = codec.decode(decode_float64_array(raw)[1])
    assert k.tolist() == ks.tolist() and v.tolist() == data[1::6] and x[:, 1].tolist() == data[5::6]
    assert codec.decode(data[:-1]) is None                        # not a whole number of rows
    assert codec.last(decode_float64_array(raw)[1]) == (ks[-1], data[-5])  # what the supervisor reads
    assert codec.last(data[:-1]) is None
    bad = list(data)
    bad[0] = 39.5                                                 # not an instant
    assert codec.decode(bad) is None
    bad[-6] = 41.5
    assert codec.last(bad) is None


def test_samples_read_straight_from_a_repeated_layout():
    """SamplesCodec.read (the detector's read of each block): once a full block's layout has
    been seen, a message with the same CDR before its data is read from its data -- the
    same arrays as the general parse, block after block; another layout (fewer rows,
    rclpy's own bytes), a torn message or trailing bytes never take that path wrongly."""
    import numpy as np
    from std_msgs.msg import Float64MultiArray

    from sommer_twin.interface.cdr import decode_float64_array, encode_float64_array
    from sommer_twin.interface.samples import SamplesCodec

    writer = SamplesCodec(1, 2, ("spin",), ("x", "y"))
    reader = SamplesCodec(1, 2)
    rng = np.random.default_rng(3)

    def block(k0, rows):
        data = writer.encode(np.arange(k0, k0 + rows), rng.random(rows), rng.random(rows), rng.random((rows, 1)),
                             rng.random((rows, 2)))
        return encode_float64_array(data, writer.dims(rows))

    def same(raw):
        want = reader.decode(decode_float64_array(raw)[1])
        got = reader.read(raw)
        return (got is None and want is None) or all(np.array_equal(a, b) for a, b in zip(got, want))

    assert same(block(0, 1))                       # instant 0 alone: not a layout to keep
    assert reader._head is None
    for k0 in range(1, 200, 20):
        assert same(block(k0, 20))
    assert reader._head is not None
    assert same(block(300, 7))                     # a rest of a period (a rejoin)
    raw = block(400, 20)
    assert same(serialize_message(deserialize_message(raw, Float64MultiArray)))
    with pytest.raises(ValueError):
        reader.read(raw[:-8])
    assert reader.read(raw + b"\x00" * 8)[0].tolist() == list(range(400, 420))  # trailing bytes: parsed whole


def test_period_rows_join_motor_and_rotor_samples_in_either_order():
    from sommer_twin.interface.samples import PeriodRows

    rows, blocks = PeriodRows(2), []

    def got(b):
        if b is not None:
            blocks.append(b)

    got(rows.own(0, (1.0,), (0.1, 0.2)))
    got(rows.motor(0, 60.0, 1.0))                                 # instant 0 alone first
    got(rows.motor(1, 60.0, 1.1))
    got(rows.own(1, (2.0,), (0.3, 0.4)))
    got(rows.own(2, (3.0,), (0.5, 0.6)))
    got(rows.motor(2, 60.0, 1.2))
    assert blocks == [[0, 60.0, 1.0, 1.0, 0.1, 0.2], [1, 60.0, 1.1, 2.0, 0.3, 0.4, 2, 60.0, 1.2, 3.0, 0.5, 0.6]]
    got(rows.motor(9, 61.0, 1.0))                                 # a rejoin: the rows start again
    got(rows.own(9, (9.0,), (0.0, 0.0)))
    got(rows.own(10, (10.0,), (0.0, 0.0)))
    got(rows.motor(10, 61.0, 1.0))
    assert blocks[-1] == [9, 61.0, 1.0, 9.0, 0.0, 0.0, 10, 61.0, 1.0, 10.0, 0.0, 0.0]


def test_status_codecs_agree_with_the_formats_and_float_on_mixed_values():
    """The encoder writes each value as its format does over mixed types (bools, ints past
    1e6, numpy floats, None, a text "nan" then a NaN number: the same joined texts, other
    bytes), and the decoder reads numbers a %.6g never writes (17 digits, exponents past
    1e22, 'inf', '1_0', ' 5', hex) as ``number`` does."""
    import math

    import numpy as np

    from sommer_twin.interface.cdr import DiagnosticDecoder, DiagnosticEncoder, encode_diagnostic
    from sommer_twin.interface.status import CAPTURE_KEYS, CAPTURE_PARSES, number, value_text

    encoder = DiagnosticEncoder(["a", "b", "c"], (value_text,) * 3)
    rng = random.Random(3)
    pool = ["nan", "", "text", math.nan, 1.0, -0.0, 0.0, 0, 1234567, True, False, None, np.float64(2.5),
            1e300, -math.inf, 12345678901234567890]
    for i in range(400):
        values = [rng.choice(pool) for _ in range(3)]
        want = encode_diagnostic(i, 0, "n", "m", {k: value_text(v) for k, v in zip("abc", values)})
        assert encoder.encode(i, 0, "n", "m", values) == want, values
    assert encoder.encode(0, 0, "n", "m", ["nan", 1.0, 1.0]) == encode_diagnostic(
        0, 0, "n", "m", {"a": "nan", "b": "1", "c": "1"})
    assert encoder.encode(0, 0, "n", "m", [math.nan, 1.0, 1.0]) == encode_diagnostic(
        0, 0, "n", "m", {"a": "", "b": "1", "c": "1"}), "the same texts under another template"
    keys = list(CAPTURE_KEYS.values())
    decoder = DiagnosticDecoder(keys, CAPTURE_PARSES)
    odd = ["1e-30", "123456789012345678", "1.00000000000000000001", "1e23", "9.999999999999999e22", "inf", "-inf",
           "nan", "1_0", " 5", "0x10", "5.", ".5", "-0", "+7", "1e+22", "1E5", "", "e5", "1e", "--1", "1e-22", "4.9e-324"]
    for text in odd:
        values = {k: (text if k.endswith("rad_s") or k == "closing" else "x") for k in keys}
        raw = encode_diagnostic(1, 0, "n", "m", values)
        fields = decoder.decode(raw)[4]
        for key, parse, got in zip(keys, CAPTURE_PARSES, fields):
            if parse is number and values[key] == text:
                want = number(text)
                assert (got == want and math.copysign(1, got) == math.copysign(1, want)) or (
                    math.isnan(got) and math.isnan(want)), (text, got, want)


def test_samples_block_with_an_instant_that_is_not_a_number_is_refused():
    from sommer_twin.interface.samples import SamplesCodec

    codec = SamplesCodec(1, 2)
    for first in (float("inf"), float("nan"), 0.5):
        assert codec.decode([first, 1.0, 2.0, 3.0, 4.0, 5.0]) is None


def test_a_join_announcement_is_a_joint_state_and_no_mirror_is_taken_for_one():
    from sommer_twin.interface.samples import (MotorStateCodec, RotorMirror, decode_announcement,
                                               decode_motor_state, decode_rotor_mirror, encode_announcement)
    from sommer_twin.cosim.steppers import MotorSample
    from sommer_twin.simulation.scenario import load_scenario

    for joining in (True, False):
        raw = encode_announcement(joining, "rotor_node/1a2b3c4d")
        msg = deserialize_message(raw, JointState)  # what any ROS tool reads
        assert list(msg.name) == ["joining" if joining else "started"] and msg.header.frame_id == "rotor_node/1a2b3c4d"
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0) and not len(msg.position)
        assert decode_announcement(raw) == (joining, "rotor_node/1a2b3c4d")
        assert decode_motor_state(raw, 1_000_000) is None  # the motor's mirror decoder refuses it
    model = load_scenario("second_kind").model
    n = len(model.spin_joints)
    mirror = RotorMirror(model, "motor_node/1").encode(5_000_000, [0.1] * n, [1.0] * n, [0.0] * n,
                                                        [0.0] * len(model.whirl_names), [0.0] * len(model.whirl_names))
    motor = MotorStateCodec("rotor_node/2").encode(MotorSample(5, 0.005, 0.0, 0.0, 1.0, 2.0, 30.0, 0.1), 5_000_000)
    assert decode_announcement(mirror) is None and decode_announcement(motor) is None
    assert decode_rotor_mirror(mirror, 1_000_000, n)[0] == 5
    # a JointState named "joining" that carries values, or is stamped, is no announcement
    other = JointStateEncoder(("joining",), 1, 0, 0, frame_id="x").encode(0, (1.0,), ())
    stamped = JointStateEncoder(("joining",), 0, 0, 0, frame_id="x").encode(1_000_000, (), ())
    assert decode_announcement(other) is None and decode_announcement(stamped) is None
    assert decode_announcement(b"\x00\x01\x00\x00") is None


def test_the_armature_joint_and_the_record_instants_on_the_wire():
    """In the armature coupling rotor/state carries the structure's armature current as the
    velocity of a joint after the spin joints (what ROS tools read), the motor's mirror of it
    carries it too, the rows of rotor/samples take it instead of the motor's prediction, and
    a state message of a record instant between two exchanges is the record's alone (no
    warning, nothing to step on); one off every grid is still refused."""
    from sommer_twin.cosim.steppers import ExchangeClock, MotorSample, MotorStepper, StructureStepper
    from sommer_twin.interface.samples import (RECORD_ONLY, MotorStateCodec, PeriodRows, RotorMirror, RotorStateCodec,
                                               decode_motor_state, decode_rotor_mirror, decode_shaft_speed,
                                               rotor_joints)
    from sommer_twin.simulation.scenario import load_scenario

    sc = load_scenario("first_kind_torsional", ["drive.kind=motor"])
    model, clock = sc.model, ExchangeClock.from_rate(250.0)
    motor, rotor = MotorStepper(sc, clock), StructureStepper(sc, clock)
    motor.supply.schedule([0.0], [1330.0])
    m, r = motor.start(), rotor.start()
    for k in range(10):
        m, r = motor.step(k, r), rotor.step(k, m)
    assert rotor_joints(model, True) == ("input_shaft", "output_shaft", "armature")
    state, whirl = RotorStateCodec(model, "rotor_node/1", armature=True).encode(r, clock.ns(r.k))
    msg = deserialize_message(state, JointState)
    assert list(msg.name) == ["input_shaft", "output_shaft", "armature"]
    assert list(msg.velocity) == [*r.joint_velocity, r.armature_current] and r.armature_current != m.current
    assert list(msg.position)[-1] == 0.0 and list(msg.effort)[-1] == 0.0
    assert decode_shaft_speed(state, clock.period_ns)[1].shaft_speed == r.shaft_speed  # the first joint still
    plain, _ = RotorStateCodec(model, "rotor_node/1").encode(r, clock.ns(r.k))
    assert list(deserialize_message(plain, JointState).name) == ["input_shaft", "output_shaft"]
    # the motor mirrors every joint it got; the rotor reads its state and current back
    n = len(rotor_joints(model, True))
    pos, vel, eff = tuple(msg.position), tuple(msg.velocity), tuple(msg.effort)
    mirror = RotorMirror(model, "motor_node/1", armature=True).encode(clock.ns(r.k), pos, vel, eff, *r.whirl_state())
    k, jp, jv, wp, wv = decode_rotor_mirror(mirror, clock.period_ns, n)
    own = list(model.state_from_topics(jp[:-1], jv[:-1], wp, wv)) + [jv[-1]]
    assert k == r.k and own == list(r.state) + [r.armature_current]
    # the rows of rotor/samples: the rotor's own current
    rows = PeriodRows(1, own_current=True)
    assert rows.motor(0, 1330.0, 99.0) is None
    assert rows.own(0, (1.0, 2.0), (0.1,), 7.5) == [0, 1330.0, 7.5, 1.0, 2.0, 0.1]
    # a record instant between exchanges, on the 1 kHz grid, and one off every grid
    record_ns = clock.period_ns // 4
    for offset, want in ((record_ns, RECORD_ONLY), (2 * record_ns, RECORD_ONLY), (123, None)):
        between, _ = RotorStateCodec(model, "rotor_node/1", armature=True).encode(r, clock.ns(r.k) + offset)
        assert decode_shaft_speed(between, clock.period_ns, record_ns) is want
        assert decode_shaft_speed(between, clock.period_ns) is None  # no record asked for: off-grid
        raw = MotorStateCodec("motor_node/1").encode(MotorSample(0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0),
                                                     clock.ns(r.k) + offset)
        assert decode_motor_state(raw, clock.period_ns, record_ns) is want
    assert decode_shaft_speed(b"\x00\x01garbage", clock.period_ns, record_ns) is None
