"""`sommer-twin detect`: the capture detector over recorded runs -- the twin's sample bags and a rig's.

Every verdict about the machine comes from the plant's own record in the bag (its drive
torque and speed: :func:`sommer_twin.supervision.verdicts.held`), never from the
detector's status recorded beside it; the recorded status is used only to check that the
offline detector says what the live one said.
"""
import json

import numpy as np
import pytest

from rosgraph import ROOT
from sommer_twin.cli import main
from sommer_twin.cli.detect import detect_bag
from sommer_twin.interface.cdr import decode_diagnostic
from sommer_twin.recording.bag_reader import RecordedBag
from sommer_twin.simulation.scenario import load_scenario
from sommer_twin.supervision.detector import STATES
from sommer_twin.supervision.verdicts import false_alarms, held, intervals

BAGS = ROOT / "bags"
RIG = str(BAGS / "rig_second_kind")
RIG_REMAP = ["motor/state:=/rig/drive/joint_states", "rotor/state:=/rig/rotor/joint_states",
             "rotor/whirl:=/rig/rotor/proximity"]
#: the rig's plant, as bags/README.md says it was made (the model is second_kind as shipped)
RIG_PLANT = ("second_kind", ["drive.torque_constant=0.55", "drive.resistance=5.2"])
PERIOD = 0.02


def plant_record(bag, motor="/motor/state", rotor="/rotor/state", step=0.001):
    """(t, reported speed, drive torque) of the plant from the bag's own state topics, on a
    uniform grid (s from the first sample, rad/s, N·m)."""
    rb = RecordedBag.read(bag)
    m, r = rb.joint_states(motor), rb.joint_states(rotor)
    origin = min(int(m.stamp_ns[0]), int(r.stamp_ns[0]))
    tm, tr = (m.stamp_ns - origin) * 1e-9, (r.stamp_ns - origin) * 1e-9
    t = np.arange(0.0, min(tm[-1], tr[-1]), step)
    return t, np.interp(t, tr, r.velocity[:, 0]), np.interp(t, tm, m.effort[:, m.names.index("armature") + 1])


def captured_times(timeline):
    return timeline.time[timeline.state == STATES.index("captured")]


def recorded_transitions(bag):
    """(t, state, kind, zone) of every change of state of the bag's own capture/status."""
    topic = RecordedBag.read(bag).topics["/capture/status"]
    out, prev = [], None
    for i in range(len(topic)):
        stamp, _, _, message, values = decode_diagnostic(topic.payload(i))
        state = message.split(":")[0]
        if state != prev:
            kind = message.split(": ")[1].split(" kind")[0] if ": " in message else ""
            zone = message.split(", ")[1].split(" ")[0] if ", " in message else ""
            out.append((stamp * 1e-9, state, kind, zone))
            prev = state
    return out[1:]  # from the initial "none"


@pytest.mark.parametrize("bag, scenario, overrides, step", [
    ("second_kind", "second_kind", [], 0.004),  # the twin's default 250 Hz
    ("supervised_second_kind", "second_kind", [], 0.004),
    ("first_kind_torsional", "first_kind_torsional", ["drive.kind=motor"], 0.004),  # the twist's whirl
])
def test_detect_on_the_twins_bag_says_what_its_live_detector_said(bag, scenario, overrides, step):
    """The twin's own topics (on the exchange grid) through the front-end: the transitions
    of the bag's capture/status, each within one control period."""
    timeline = detect_bag(str(BAGS / bag), scenario, overrides)
    ours = [(d["t"], d["state"], d["kind"], d["zone"]) for d in timeline.transitions]
    theirs = recorded_transitions(str(BAGS / bag))
    assert [x[1:] for x in ours] == [x[1:] for x in theirs], (ours, theirs)
    assert all(abs(a[0] - b[0]) <= PERIOD + 1e-9 for a, b in zip(ours, theirs)), (ours, theirs)
    assert timeline.sample_step == step and not timeline.gaps


def test_the_rigs_capture_at_60_v_is_flagged_with_the_second_kind():
    """bags/rig_second_kind: 500 Hz, jittered wall-clock stamps, 1 % noise, a 0.3 s logging
    gap at 14 s, its own topic names -- a plant whose drive differs from the model."""
    timeline = detect_bag(RIG, "second_kind", remap=RIG_REMAP)
    assert timeline.sample_step == pytest.approx(0.002) and timeline.per_block == 10
    caps = [d for d in timeline.transitions if d["state"] == "captured"]
    assert caps and all((d["kind"], d["zone"]) == ("second", "parametric") for d in caps), timeline.transitions
    # the plant's own record: held from under a second on, to the end
    t, w, q = plant_record(RIG, "/rig/drive/joint_states", "/rig/rotor/joint_states", step=0.002)
    plant = load_scenario(*RIG_PLANT)
    hold = held(plant, t, w, q)
    (onset, end), = intervals(hold, t, gap=0.5)
    assert onset < 1.5 and end > t[-1] - 0.5
    # flagged at most 2 s after the hold began (the evaluation's latency bound), and held
    # captured for most of the hold: all of it but the detector's restart after the gap
    assert caps[0]["t"] <= onset + 2.0
    covered = sum(b - a for a, b in timeline.captured_intervals)
    assert covered >= 0.85 * (end - onset - 2.0)
    (gap,) = timeline.gaps
    assert gap.span == pytest.approx((14.0, 14.3), abs=0.005) and len(gap.streams) == 3
    # every captured status backed by the plant's hold
    assert false_alarms(plant, t, w, q, captured_times(timeline)) == []


@pytest.mark.parametrize("bag, scenario", [("second_kind", "second_kind"), ("first_kind_lateral", "first_kind_lateral"),
                                           ("third_kind_c100", "third_kind_c100")])
def test_nothing_is_flagged_where_the_open_loop_plant_runs_free(bag, scenario):
    """bags/second_kind is held at 89.6 rad/s until the 30 V dip at 8 s frees it, then
    escapes to 180 rad/s; first_kind_lateral coasts up through 1BW and 1FW; third_kind_c100
    at 76 V: by the plant's own record, neither of the last two is ever held.  A captured
    status with no plant hold in the second before it (or half a second after) is a false alarm."""
    timeline = detect_bag(str(BAGS / bag), scenario)
    t, w, q = plant_record(str(BAGS / bag))
    plant = load_scenario(scenario)
    hold = held(plant, t, w, q)
    flags = captured_times(timeline)
    assert false_alarms(plant, t, w, q, flags) == []
    runs = intervals(hold, t, gap=0.5)
    if bag == "second_kind":
        (a, b), = runs
        assert 0.5 < a < 1.5 and 7.5 < b < 8.1  # held from the run-up to the dip
        assert timeline.captured_intervals and flags.min() > a and flags.max() < b + 1.0
        assert not np.any(flags > 9.0)  # free below the zone after the dip and at 180 rad/s after 11 s
    else:
        assert runs == [] and flags.size == 0


def test_the_command_line_prints_the_timeline_and_writes_json_and_a_plot(tmp_path, capsys):
    out_json, out_png = tmp_path / "timeline.json", tmp_path / "timeline.png"
    args = ["detect", RIG, "--scenario", "second_kind", "--json", str(out_json), "--plot", str(out_png)]
    for r in RIG_REMAP:
        args += ["--remap", r]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "captured: 1.78-13.98 s (second kind, parametric), 15.68-" in text
    assert "gap: 13.998-14.302 s" in text and "x real time" in text
    doc = json.loads(out_json.read_text())
    assert doc["captured_intervals"][0] == [1.78, 13.98]
    first = doc["transitions"][0]
    assert set(first) >= {"t", "state", "kind", "zone"} and first["state"] == "approaching"
    assert [d["state"] for d in doc["transitions"]][:2] == ["approaching", "captured"]
    assert doc["gaps"][0]["from"] == pytest.approx(13.998, abs=1e-3) and doc["sample_step_s"] == pytest.approx(0.002)
    assert out_png.stat().st_size > 20_000


@pytest.mark.parametrize("args, expected", [
    (["detect", RIG, "--scenario", "second_kind"],
     "error: " + RIG + ": no topic /motor/state for motor/state (its topics: /rig/drive/joint_states, "
     "/rig/motor/winding_temperature, /rig/rotor/joint_states, /rig/rotor/proximity); map the bag's with --remap "
     "motor/state:=TOPIC"),
    (["detect", RIG, "--scenario", "second_kind", "--remap", "motor/state:=/rig/motor/winding_temperature"],
     "error: topic /rig/motor/winding_temperature is sensor_msgs/msg/Temperature, not sensor_msgs/msg/JointState"),
    (["detect", RIG, "--scenario", "second_kind", "--remap", "motor:=/x"],
     "error: --remap: 'motor' is neither a state topic"),
    (["detect", str(BAGS / "no_such_bag"), "--scenario", "second_kind"],
     f"error: {BAGS / 'no_such_bag'}: no such bag (a rosbag2 directory or an .mcap file)"),
    (["detect", RIG, "--scenario", "second_kind", "--max-gap", "0"],
     "error: argument --max-gap: --max-gap must be > 0"),
    (["detect", RIG, "--scenario", "no_such_scenario"], "error: unknown scenario 'no_such_scenario'"),
])
def test_bad_input_is_one_error_line(args, expected, capsys):
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(expected), err


def test_a_joint_missing_from_the_rigs_topic_is_named():
    """A remap to a topic without the joint the detector needs: no block, one line saying why."""
    from sommer_twin.physics.parameter_set import ParameterError

    remap = RIG_REMAP[:2] + ["rotor/whirl:=/rig/rotor/joint_states"]
    with pytest.raises(ParameterError, match=r"no control period could be formed .*rotor/whirl "
                                             r"\(/rig/rotor/joint_states\): no joint 'x' \(its joints: spin"):
        detect_bag(RIG, "second_kind", remap=remap)


def test_message_by_message_the_rigs_bag_gives_the_offline_timeline():
    """What a node would do with the rig's topics (each raw message in the bag's log order,
    ``add_cdr`` then ``update``) gives the statuses of ``detect``, block for block."""
    from sommer_twin.supervision.frontend import MeasuredDetection, StreamNames

    offline = detect_bag(RIG, "second_kind", remap=RIG_REMAP)
    names = StreamNames({r.split(":=")[0]: r.split(":=")[1] for r in RIG_REMAP})
    run = MeasuredDetection(load_scenario("second_kind"), names)
    plan = RecordedBag.read(RIG)
    times, topics, which, index = plan.schedule()
    stream_of = [run.frontend.stream_of(t) for t in topics]
    pairs = []
    for w, i in zip(which, index):
        stream = stream_of[w]
        if stream is not None:
            run.add_cdr(stream, plan.topics[topics[w]].payload(int(i)))
            pairs += run.update()
    pairs += run.flush()
    assert [st.time for _, st in pairs] == list(offline.time)
    assert [st.state for _, st in pairs] == [STATES[s] for s in offline.state]
    assert run.runs == 2 and [b.stamp_ns for b, _ in pairs][:1] == [offline.origin_ns]
