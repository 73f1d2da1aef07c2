"""The sensor front-end: JointState streams of any rate, jittered, gapped and disordered, onto the detector's grid.

ROS-free and fast (no scenario is loaded but in the last tests).  The streams are known
smooth functions of time, so every value on the grid can be checked against the truth.
"""
import math

import numpy as np
import pytest

from sommer_twin.interface.cdr import joint_state_payloads
from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.supervision.frontend import (FrontEndSettings, MeasuredDetection, SensorFrontEnd, StreamNames)

MOTOR, ROTOR, WHIRL = "motor/state", "rotor/state", "rotor/whirl"
EPOCH = 1_765_000_000_000_000_000  # a rig's wall clock, ns


def voltage(t):
    return 60.0 + 5.0 * np.sin(2 * np.pi * 0.7 * t)


def current(t):
    return 2.0 + 0.5 * np.cos(2 * np.pi * 0.3 * t)


def speed(t):
    return 80.0 + 10.0 * np.sin(2 * np.pi * 0.5 * t)


def whirl(t):
    return np.column_stack([1e-3 * np.cos(2 * np.pi * 3 * t), 1e-3 * np.sin(2 * np.pi * 3 * t)])


def messages(rate, duration, origin_ns=0, jitter=0.0, seed=0, offsets=(0.0, 0.0, 0.0)):
    """{stream: (stamps ns, names, position, velocity, effort)} of the three streams."""
    rng = np.random.default_rng(seed)
    out = {}
    for stream, offset in zip((MOTOR, ROTOR, WHIRL), offsets):
        t = np.arange(0.0, duration + 1e-12, 1.0 / rate) + offset
        if jitter:
            t = t + rng.uniform(-jitter, jitter, t.size) / rate
            t = np.sort(np.maximum(t, 0.0))
        stamps = origin_ns + np.round(t * 1e9).astype(np.int64)
        tt = (stamps - origin_ns) * 1e-9
        n = tt.size
        if stream == MOTOR:
            out[stream] = (stamps, ("armature", "shaft"), np.zeros((n, 2)),
                           np.column_stack([current(tt), speed(tt)]), np.column_stack([voltage(tt), np.ones(n)]))
        elif stream == ROTOR:
            out[stream] = (stamps, ("spin",), np.zeros((n, 1)), speed(tt)[:, None], np.full((n, 1), np.nan))
        else:
            out[stream] = (stamps, ("x", "y"), whirl(tt), np.zeros((n, 2)), np.zeros((n, 0)))
    return out


def frontend(**settings):
    names = settings.pop("names", None)
    return SensorFrontEnd(("spin",), ("x", "y"), names=names, settings=FrontEndSettings(**settings))


def feed_columns(fe, msgs):
    for stream, (stamps, names, p, v, e) in msgs.items():
        fe.add_columns(stream, stamps, names, p, v, e if e.shape[1] else None)
    return fe.flush()


def interleaved(msgs):
    """Every message of the three streams in stamp order (a live subscriber's order)."""
    rows = []
    for stream, (stamps, names, p, v, e) in msgs.items():
        for i in range(stamps.size):
            rows.append((int(stamps[i]), stream, names, tuple(p[i]), tuple(v[i]), tuple(e[i])))
    rows.sort(key=lambda r: (r[0], r[1]))
    return rows


def feed_live(fe, rows):
    out = []
    for stamp, stream, names, p, v, e in rows:
        fe.add(stream, stamp, names, p, v, e)
        out += fe.blocks()
    return out + fe.flush()


def concat(blocks):
    return (np.concatenate([b.time for b in blocks]), np.concatenate([b.command for b in blocks]),
            np.concatenate([b.current for b in blocks]), np.concatenate([b.joint_speed for b in blocks]),
            np.concatenate([b.whirl for b in blocks]))


def same_blocks(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.index == y.index and x.restart == y.restart and x.stamp_ns == y.stamp_ns
        for f in ("time", "command", "current", "joint_speed", "whirl"):
            np.testing.assert_array_equal(getattr(x, f), getattr(y, f))


def test_the_twins_grid_passes_through_exactly():
    """1 kHz stamps on the exchange grid from 0: the lockstep's blocks, values untouched."""
    msgs = messages(1000.0, 1.0)
    fe = frontend()
    blocks = feed_columns(fe, msgs)
    assert fe.sample_step == 0.001 and fe.per_block == 20 and fe.origin_ns == 0
    # instant 0 alone, as the detector's first block
    assert len(blocks[0]) == 1 and blocks[0].restart and blocks[0].index == 0
    assert all(len(b) == 20 and not b.restart for b in blocks[1:])
    assert [b.index for b in blocks] == list(range(0, 1001, 20))
    t, u, i, w, x = concat(blocks)
    k = np.arange(1001)
    np.testing.assert_array_equal(t, k * 0.001)
    stamps = msgs[MOTOR][0]
    np.testing.assert_array_equal(u, msgs[MOTOR][4][:, 0])
    np.testing.assert_array_equal(i, msgs[MOTOR][3][:, 0])
    np.testing.assert_array_equal(w[:, 0], msgs[ROTOR][3][:, 0])
    np.testing.assert_array_equal(x, msgs[WHIRL][2])
    assert blocks[-1].stamp_ns == stamps[-1] and sum(b.bridged for b in blocks) == 0
    assert fe.take_warnings() == []


@pytest.mark.parametrize("rate", [100.0, 500.0, 1000.0, 10000.0])
def test_any_rate_with_jitter_and_a_wall_clock(rate):
    """The grid follows the rate (h = P / round(P rate)); times are s from the first stamp,
    ``stamp_ns`` absolute; every value is the interpolation of the truth."""
    duration = 2.0
    msgs = messages(rate, duration, origin_ns=EPOCH, jitter=0.3, seed=int(rate), offsets=(0.0, 0.2e-3, 0.4e-3))
    fe = frontend()
    blocks = feed_columns(fe, msgs)
    n = round(0.02 * rate)
    assert fe.per_block == n and fe.sample_step == pytest.approx(0.02 / n, rel=1e-12)
    assert fe.origin_ns == min(m[0][0] for m in msgs.values())
    assert len(blocks[0]) == 1 and all(len(b) == n for b in blocks[1:])
    t, u, i, w, x = concat(blocks)
    np.testing.assert_allclose(np.diff(t), fe.sample_step, rtol=1e-9)
    assert t[0] >= max(m[0][0] - fe.origin_ns for m in msgs.values()) * 1e-9  # no instant before every stream has data
    assert t[-1] > duration - 0.03
    for b in blocks:
        assert b.stamp_ns == fe.origin_ns + round(b.time[-1] * 1e9)
    dt = 1.6 / rate  # the longest interval with 30 % jitter, and a margin
    def bound(amp, f):  # linear interpolation's error on amp sin(2 pi f t)
        return amp * (2 * np.pi * f) ** 2 * dt ** 2 / 8 + 1e-12
    s = t + (fe.origin_ns - EPOCH) * 1e-9  # the truth's time (its t = 0 is EPOCH, the front-end's the first stamp)
    assert np.max(np.abs(u - voltage(s))) <= bound(5.0, 0.7)
    assert np.max(np.abs(i - current(s))) <= bound(0.5, 0.3)
    assert np.max(np.abs(w[:, 0] - speed(s))) <= bound(10.0, 0.5)
    assert np.max(np.abs(x - whirl(s))) <= bound(1e-3, 3.0)
    assert all(np.isfinite(a).all() for a in (t, u, i, w, x))


def test_message_by_message_gives_the_blocks_of_the_offline_path():
    msgs = messages(500.0, 1.5, origin_ns=EPOCH, jitter=0.2, seed=3)
    offline = feed_columns(frontend(), msgs)
    fe = frontend()
    live = feed_live(fe, interleaved(msgs))
    same_blocks(offline, live)
    # and blocks come out while the data arrive, each once the streams are past its end
    fe = frontend()
    emitted = []
    for stamp, stream, names, p, v, e in interleaved(msgs):
        fe.add(stream, stamp, names, p, v, e)
        for b in fe.blocks():
            newest = min(s.newest for s in fe._list)
            assert newest >= b.stamp_ns + fe._reorder_ns
            emitted.append(b)
    assert len(emitted) >= len(offline) - 2  # the last ones wait for data past the end (flush)


def test_cdr_messages_as_a_raw_subscription_takes_them():
    msgs = messages(1000.0, 0.3)
    ref = feed_columns(frontend(), msgs)
    fe = frontend()
    for stream, (stamps, names, p, v, e) in msgs.items():
        for raw in joint_state_payloads(stamps, names, p, v, e if e.shape[1] else None):
            assert fe.add_cdr(stream, raw)
    same_blocks(ref, fe.flush())


def test_out_of_order_within_the_window_is_put_in_place_and_beyond_it_dropped():
    msgs = messages(1000.0, 1.0, origin_ns=EPOCH)
    ref = feed_live(frontend(), interleaved(msgs))
    rows = interleaved(msgs)
    swapped = list(rows)
    for j in range(30, len(swapped) - 10, 37):  # a message overtaken by the next few (within 10 ms)
        swapped[j], swapped[j + 6] = swapped[j + 6], swapped[j]
    fe = frontend()
    same_blocks(ref, feed_live(fe, swapped))
    assert fe.take_warnings() == []
    # one whirl message 30 ms late (beyond the 10 ms window): dropped, said, and bridged over
    late = list(rows)
    j = next(n for n, r in enumerate(late) if r[1] == WHIRL and r[0] >= EPOCH + 500_000_000)
    row = late.pop(j)
    late.insert(j + 3 * 30, row)
    fe = frontend()
    blocks = feed_live(fe, late)
    warnings = fe.take_warnings()
    assert any(w.startswith("/rotor/whirl: ") and "beyond the reorder window" in w for w in warnings), warnings
    assert fe.stats[WHIRL]["late"] == 1
    assert sum(b.bridged for b in blocks) == 1 and len(blocks) == len(ref)


def test_repeated_messages_are_dropped():
    msgs = messages(1000.0, 0.5)
    rows = interleaved(msgs)
    doubled = [r for row in rows for r in ((row, row) if row[0] % 7_000_000 == 0 else (row,))]
    fe = frontend()
    same_blocks(feed_live(frontend(), rows), feed_live(fe, doubled))
    assert sum(s["repeated"] for s in fe.stats.values()) == len(doubled) - len(rows)
    # in bulk too, and an out-of-order repeat
    fe = frontend()
    stamps, names, p, v, e = msgs[ROTOR]
    order = np.r_[0:100, 95, 100:200, 199, 199]  # 95 again 5 ms later (within the window), 199 twice more
    fe.add_columns(ROTOR, stamps[order], names, p[order], v[order], e[order])
    feed_columns(fe, {stream: msgs[stream] for stream in (MOTOR, WHIRL)})
    assert fe.stats[ROTOR]["repeated"] == 3 and fe.stats[ROTOR]["accepted"] == 200


def test_a_short_gap_is_bridged_and_counted():
    msgs = messages(1000.0, 1.0)
    stamps, names, p, v, e = msgs[ROTOR]
    keep = np.ones(stamps.size, dtype=bool)
    keep[400:405] = False  # 5 messages dropped: 6 ms between two samples
    msgs[ROTOR] = (stamps[keep], names, p[keep], v[keep], e[keep])
    fe = frontend()
    blocks = feed_columns(fe, msgs)
    t, u, i, w, x = concat(blocks)
    gap = (t > 0.3995) & (t < 0.4045)
    truth_a, truth_b = speed(0.399), speed(0.405)
    np.testing.assert_allclose(w[gap, 0], truth_a + (truth_b - truth_a) * (t[gap] - 0.399) / 0.006, rtol=1e-12)
    assert sum(b.bridged for b in blocks) == 5 and max(b.longest_gap for b in blocks) == pytest.approx(0.006)
    assert fe.stats[ROTOR]["bridged_gaps"] == 1
    warnings = fe.take_warnings()
    assert any(w.startswith("/rotor/state: 1 short gaps (up to 6.0 ms) bridged") for w in warnings), warnings


def test_a_long_gap_breaks_the_blocks_and_nothing_is_made_up():
    msgs = messages(500.0, 2.0, origin_ns=EPOCH, jitter=0.2, seed=5)
    stamps, names, p, v, e = msgs[WHIRL]
    rel = (stamps - EPOCH) * 1e-9
    keep = (rel < 0.8) | (rel > 1.1)  # a 0.3 s logging gap in the whirl
    msgs[WHIRL] = (stamps[keep], names, p[keep], v[keep], e[keep])
    last_before, first_after = rel[keep][rel[keep] < 0.8][-1], rel[keep][rel[keep] > 1.1][0]
    names_ = StreamNames({WHIRL: "/rig/rotor/proximity"})
    msgs_rig = dict(msgs)
    fe = frontend(names=names_)
    blocks = feed_columns(fe, msgs_rig)
    t = np.concatenate([b.time for b in blocks])
    assert not np.any((t > last_before) & (t < first_after))  # no instant inside the gap
    restarts = [b for b in blocks if b.restart]
    assert len(restarts) == 2 and len(restarts[1]) == 1  # the start and after the gap: one instant alone
    assert restarts[1].time[0] >= first_after and restarts[1].index % fe.per_block == 0
    before = [b for b in blocks if b.time[-1] < 0.8]
    assert before[-1].time[-1] <= last_before and len(before[-1]) == fe.per_block
    (brk,) = fe.breaks
    assert brk.streams == ("rotor/whirl (/rig/rotor/proximity)",)
    assert brk.span == pytest.approx((last_before, first_after), abs=1e-9)
    assert brk.last == pytest.approx(before[-1].time[-1]) and brk.resumed == pytest.approx(restarts[1].time[0])
    warnings = fe.take_warnings()
    assert any(w.startswith("rotor/whirl (/rig/rotor/proximity): no sample 0.79") and "longer than max_gap" in w
               for w in warnings), warnings
    # a longer max_gap bridges it instead (said in the blocks)
    bridged = feed_columns(frontend(max_gap=0.5, latency=0.6), msgs)
    assert sum(b.restart for b in bridged) == 1 and max(b.longest_gap for b in bridged) > 0.3


def test_a_stalled_stream_stops_the_blocks_after_the_latency():
    msgs = messages(1000.0, 3.0, origin_ns=EPOCH)
    rows = interleaved(msgs)
    silent = [r for r in rows if not (r[1] == WHIRL and EPOCH + 1.0e9 < r[0] < EPOCH + 2.0e9)]
    fe = frontend()
    live = []
    for stamp, stream, names, p, v, e in silent:
        fe.add(stream, stamp, names, p, v, e)
        for b in fe.blocks():
            live.append((stamp, b))
    warnings = fe.take_warnings()
    assert any(w.startswith("/rotor/whirl: nothing since t = 1.000 s") for w in warnings), warnings
    # while the whirl is silent no block past its last sample; later ones only after it is back
    assert not any(1.0 < b.time[-1] < 2.0 for _, b in live)
    resumed = [(s, b) for s, b in live if b.restart and b.time[0] > 1.5]
    assert resumed and resumed[0][1].time[0] == pytest.approx(2.0, abs=0.021)
    # the blocks before the stall did not wait for the whirl any longer than the latency
    last_before = max(b.time[-1] for _, b in live if b.time[-1] <= 1.0)
    assert last_before == pytest.approx(1.0, abs=0.021)


@pytest.mark.parametrize("case, expected", [
    ("missing joint", "/rotor/whirl: no joint 'y' (its joints: x, z"),
    ("nan", "/motor/state: non-finite effort[armature] = nan"),
    ("layout", "/rotor/state: velocity has 0 values for 1 joints"),
    ("cdr", "/rotor/state: not a readable JointState"),
])
def test_bad_input_is_dropped_with_a_warning_naming_the_topic(case, expected):
    msgs = messages(1000.0, 0.5)
    fe = frontend()
    ok = feed_columns(frontend(), msgs)
    rows = interleaved(msgs)
    bad_at = 200_000_000
    for stamp, stream, names, p, v, e in rows:
        if stamp == bad_at and case == "missing joint" and stream == WHIRL:
            assert not fe.add(stream, stamp, ("x", "z"), p, v, e)
        elif stamp == bad_at and case == "nan" and stream == MOTOR:
            assert not fe.add(stream, stamp, names, p, v, (math.nan, 1.0))
        elif stamp == bad_at and case == "layout" and stream == ROTOR:
            assert not fe.add(stream, stamp, names, p, (), e)
        elif stamp == bad_at and case == "cdr" and stream == ROTOR:
            assert not fe.add_cdr(stream, b"\x00\x01\x00\x00garbage")
        else:
            fe.add(stream, stamp, names, p, v, e)
    blocks = fe.flush()
    warnings = fe.take_warnings()
    assert any(w.startswith(expected) for w in warnings), warnings
    assert len(blocks) == len(ok) and sum(b.bridged for b in blocks) == 1  # the one message bridged over
    for b in blocks:
        assert all(np.isfinite(a).all() for a in (b.command, b.current, b.joint_speed, b.whirl))
    # a NaN in a field the detector does not take (the rotor's effort here) is no reason to drop
    assert fe.stats[ROTOR]["bad"] == (1 if case in ("layout", "cdr") else 0)


def test_repeated_bad_messages_are_summed_up_not_repeated():
    msgs = messages(1000.0, 15.0)
    stamps, names, p, v, e = msgs[MOTOR]
    e = e.copy()
    e[1000:13000:2, 0] = np.nan  # half the voltage readings NaN for 12 s
    fe = frontend()
    fe.add_columns(MOTOR, stamps, names, p, v, e)
    (line,) = fe.take_warnings()
    assert line.startswith("/motor/state: 6000 messages with a non-finite or missing value (first at stamp 1.000 s)")
    fe = frontend()
    for j in range(stamps.size):
        fe.add(MOTOR, int(stamps[j]), names, p[j], v[j], e[j])
    lines = fe.take_warnings()
    assert len(lines) == 2 and "more since the last report" in lines[1], lines  # once per 10 s of stamps


def test_remapped_topics_and_joints():
    msgs = messages(500.0, 0.5)
    stamps, names, p, v, e = msgs[ROTOR]
    msgs[ROTOR] = (stamps, ("rotor_shaft",), p, v, e)
    names_ = StreamNames({ROTOR: "/rig/rotor/joint_states"}, {"spin": "rotor_shaft"})
    fe = frontend(names=names_)
    assert fe.topic(ROTOR) == "/rig/rotor/joint_states" and fe.stream_of("rig/rotor/joint_states") == ROTOR
    assert fe.stream_of("/motor/state") == MOTOR and fe.stream_of("/other") is None
    blocks = feed_columns(fe, msgs)
    same_blocks(blocks, feed_columns(frontend(), messages(500.0, 0.5)))
    with pytest.raises(ParameterError, match="not a stream of the front-end: motor/voltage_cmd"):
        StreamNames({"motor/voltage_cmd": "/x"})
    with pytest.raises(ValueError, match="not a stream of the front-end: 'rotor/samples'"):
        fe.add("rotor/samples", 1, ("spin",), (0.0,), (1.0,), ())


def test_a_given_sample_rate_and_a_stream_missing_at_the_end():
    msgs = messages(1000.0, 1.0)
    fe = frontend(sample_rate_hz=250.0)
    blocks = feed_columns(fe, msgs)
    assert fe.per_block == 5 and fe.sample_step == 0.004 and all(len(b) == 5 for b in blocks[1:])
    fe = frontend()
    del msgs[WHIRL]
    assert feed_columns(fe, msgs) == []
    assert any(w.startswith("/rotor/whirl: no messages") for w in fe.take_warnings())


@pytest.mark.parametrize("settings, message", [
    ({"control_period": 0.0}, "control_period must be > 0 s"),
    ({"max_gap": math.nan}, "max_gap must be > 0 s"),
    ({"reorder_window": -1e-3}, "reorder_window must be >= 0 s"),
    ({"sample_rate_hz": -5.0}, "sample_rate_hz must be >= 0 Hz"),
    ({"latency": 0.05}, r"latency \(0.05 s\) must be at least max_gap \+ reorder_window \(0.06 s\)"),
])
def test_settings_are_checked(settings, message):
    with pytest.raises(ParameterError, match=message):
        FrontEndSettings(**settings)


def test_measured_detection_builds_its_detector_with_the_grid_and_starts_afresh_after_a_gap():
    from sommer_twin.simulation.scenario import load_scenario

    sc = load_scenario("second_kind")
    msgs = messages(500.0, 3.0, origin_ns=EPOCH, jitter=0.2)
    for stream in (MOTOR, ROTOR, WHIRL):
        stamps, names, p, v, e = msgs[stream]
        keep = ((stamps - EPOCH) < 1.4e9) | ((stamps - EPOCH) > 1.6e9)
        msgs[stream] = (stamps[keep], names, p[keep], v[keep], e[keep])
    run = MeasuredDetection(sc)
    for stream, (stamps, names, p, v, e) in msgs.items():
        run.add_columns(stream, stamps, names, p, v, e if e.shape[1] else None)
    pairs = run.flush()
    assert run.runs == 2 and run.detector.reference.step == run.frontend.sample_step == 0.002
    assert all(st.time == b.time[-1] for b, st in pairs)
    first = [st for b, st in pairs if b.restart]
    assert len(first) == 2 and first[0].time <= 0.02 + 1e-9  # the first control instant every stream has reached
    assert 1.6 <= first[1].time + 1e-9 and first[1].time <= 1.62 + 1e-9  # ... and the first after the gap


def test_the_twins_armature_coupling_current_is_read_from_the_rotor_stream():
    """The twin's bags in the armature coupling carry the twin's current on rotor/state's
    armature joint (motor/state's is the motor's prediction): with ``current`` rotor/state
    the blocks take it from there, and the spin speeds stay the spin joints'."""
    msgs = messages(250.0, 1.0)
    stamps, _, p, v, e = msgs[ROTOR]
    twin_current = current(stamps * 1e-9) + 0.25  # the rotor's, apart from the motor's prediction
    msgs[ROTOR] = (stamps, ("spin", "armature"), np.column_stack([p, np.zeros(stamps.size)]),
                   np.column_stack([v, twin_current]), np.column_stack([e, np.zeros(stamps.size)]))
    rotor = concat(feed_columns(frontend(names=StreamNames(current=ROTOR)), msgs))
    motor = concat(feed_columns(frontend(), msgs))
    k = np.rint(rotor[0] * 250.0).astype(int)
    np.testing.assert_array_equal(rotor[2], twin_current[k])
    np.testing.assert_array_equal(motor[2], current(msgs[MOTOR][0] * 1e-9)[k])
    np.testing.assert_array_equal(rotor[3], motor[3])
    assert rotor[3].shape[1] == 1
    with pytest.raises(ParameterError, match="armature current is read from"):
        StreamNames(current=WHIRL)
