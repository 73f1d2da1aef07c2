"""Sample bags under Rerun: `rerun mcap check/convert`, and `replay --save` read back."""
import collections
import subprocess
from pathlib import Path

import pytest

from sommer_twin.cli import main
from sommer_twin.tools.sample_bags import SAMPLE_BAGS
from sommer_twin.recording.mcap_scan import McapScan

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
from conftest import RERUN


def _mcap(name):
    return BAGS / name / f"{name}.mcap"


def _rows(rrd):
    import rerun as rr

    rows = collections.Counter()
    for chunk in rr.chunk.RrdReader(str(rrd)).store().stream():
        if not chunk.is_static:
            rows[str(chunk.entity_path)] += chunk.num_rows
    return rows


def _scalars(rrd, entity):
    """(times s, values) of a Scalars entity of an .rrd, in time order."""
    import numpy as np
    import rerun as rr

    t, v = [], []
    for chunk in rr.chunk.RrdReader(str(rrd)).stream():
        if str(chunk.entity_path) == entity and not chunk.is_static:
            rb = chunk.to_record_batch()
            t.append(rb.column("sim_time").cast("int64").to_numpy())
            v.append(np.array([x[0] for x in rb.column("Scalars:scalars").to_pylist()]))
    t, v = np.concatenate(t), np.concatenate(v)
    order = np.argsort(t, kind="stable")
    return t[order] * 1e-9, v[order]


def _static(rrd, component):
    """{entity path: value} of a static component (e.g. ``SeriesLines:names``) of an .rrd."""
    import rerun as rr

    out = {}
    for chunk in rr.chunk.RrdReader(str(rrd)).stream():
        if chunk.is_static:
            rb = chunk.to_record_batch()
            if component in rb.schema.names:
                value = rb.column(component).to_pylist()[-1]
                out[str(chunk.entity_path)] = value[0] if isinstance(value, list) and len(value) == 1 else value
    return out


def _texts(rrd, entity):
    """The text log lines of an entity of an .rrd, in time order."""
    import rerun as rr

    rows = []
    for chunk in rr.chunk.RrdReader(str(rrd)).stream():
        if str(chunk.entity_path) == entity and not chunk.is_static:
            rb = chunk.to_record_batch()
            rows += zip(rb.column("sim_time").cast("int64").to_pylist(),
                        [x[0] for x in rb.column("TextLog:text").to_pylist()])
    return [text for _, text in sorted(rows, key=lambda r: r[0])]


def _views(rrd):
    """The views of the blueprint stored in an .rrd: {view entity: {class, name, origin,
    contents, view_range, legend_visible, bounds, log_columns, y_range}} (the last value of each
    property); ``view_range`` is ((kind, ns), (kind, ns)) with kind ``"Absolute"``,
    ``"CursorRelative"`` or ``"Infinite"``."""
    import rerun as rr

    reader = rr.chunk.RrdReader(str(rrd))
    (store,) = reader.blueprints()[-1:]
    views = collections.defaultdict(dict)
    for chunk in reader.stream(store=store):
        path = str(chunk.entity_path)
        if not path.startswith("/view/"):
            continue
        view = "/".join(path.split("/")[:3])
        rb = chunk.to_record_batch()
        cols = {n: rb.column(n) for n in rb.schema.names if ":" in n}
        v = views[view]
        for key, col in (("class", "ViewBlueprint:class_identifier"), ("name", "ViewBlueprint:display_name"),
                         ("origin", "ViewBlueprint:space_origin"), ("contents", "ViewContents:query"),
                         ("legend_visible", "PlotLegend:visible"), ("bounds", "VisualBounds2D:range"),
                         ("log_columns", "TextLogColumns:text_log_columns"), ("y_range", "ScalarAxis:range")):
            if col in cols:
                value = cols[col].to_pylist()[-1]
                v[key] = value[0] if isinstance(value, list) and len(value) == 1 and key != "contents" else value
        if "TimeAxis:view_range" in cols:
            rng = cols["TimeAxis:view_range"].values[-1:]  # struct<start: union, end: union>
            ends = []
            for field in ("start", "end"):
                u = rng.field(field)
                kind = u.type[u.type_codes[0].as_py()].name
                ends.append((kind, u[0].as_py()))
            v["view_range"] = tuple(ends)
    return dict(views)


def _bag_state_range_ns(name):
    """First and last stamp (ns) of the bag's motor, rotor and whirl states."""
    from sommer_twin.interface.cdr import decode_joint_states
    from sommer_twin.viz.replay import load_bag

    data = load_bag(BAGS / name)
    stamps = [decode_joint_states(data.topics[t][2]).stamp_ns for t in ("/motor/state", "/rotor/state", "/rotor/whirl")]
    return min(int(s.min()) for s in stamps), max(int(s.max()) for s in stamps)


@pytest.fixture(scope="module")
def replays(tmp_path_factory):
    """Every sample bag replayed once into an .rrd: {name: (rrd path, ReplayStats)}."""
    from sommer_twin.viz.replay import replay

    out = {}
    home = tmp_path_factory.mktemp("home")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(home))
        for name in sorted(SAMPLE_BAGS):
            rrd = tmp_path_factory.mktemp("rrd") / f"{name}.rrd"
            out[name] = (rrd, replay(BAGS / name, save=rrd))
    return out


def _counts(name):
    scan = McapScan.read(_mcap(name))
    counts = collections.Counter()
    for cid, _, _ in scan.messages():
        counts[scan.topic_of(cid)] += 1
    return counts


@pytest.mark.parametrize("name", sorted(SAMPLE_BAGS))
def test_sample_bag_passes_rerun_mcap_check_and_convert(name, tmp_path, rerun_env):
    mcap = _mcap(name)
    assert sum(f.stat().st_size for f in mcap.parent.iterdir()) <= 5_000_000
    check = subprocess.run([RERUN, "mcap", "check", str(mcap)], capture_output=True, text=True, env=rerun_env,
                           timeout=120)
    assert check.returncode == 0, check.stdout + check.stderr
    assert "ok" in check.stdout
    rrd = tmp_path / f"{name}.rrd"
    conv = subprocess.run([RERUN, "mcap", "convert", str(mcap), "-o", str(rrd)], capture_output=True, text=True,
                          env=rerun_env, timeout=120)
    assert conv.returncode == 0, conv.stderr
    assert "ERROR" not in conv.stderr
    # Rerun's own importer turns the JointStates into position/velocity/effort series
    rows = _rows(rrd)
    counts = _counts(name)
    for topic in ("/motor/state", "/rotor/state", "/rotor/whirl"):
        for field in ("position", "velocity"):
            assert rows[f"{topic}/{field}"] == counts[topic]


@pytest.mark.parametrize("name", sorted(SAMPLE_BAGS))
def test_sample_bag_reads_with_rosbags(name):
    from rosbags.rosbag2 import Reader

    with Reader(BAGS / name) as reader:
        n = sum(1 for _ in reader.messages())
        assert n == reader.message_count == sum(_counts(name).values())
        assert {"/motor/state", "/rotor/state", "/rotor/whirl", "/clock"} <= {c.topic for c in reader.connections}


@pytest.mark.parametrize("name, whirl", [("second_kind", "amplitude"), ("first_kind_torsional", "twist")])
def test_replay_save_writes_the_expected_entities(name, whirl, tmp_path, rerun_env, capsys):
    from sommer_twin.viz.replay import MAX_POINTS

    rrd = tmp_path / "out.rrd"
    assert main(["replay", str(BAGS / name), "--save", str(rrd)]) == 0
    assert "scenario" in capsys.readouterr().out
    rows = _rows(rrd)
    counts = _counts(name)
    n_motor, n_rotor, n_whirl = counts["/motor/state"], counts["/rotor/state"], counts["/rotor/whirl"]
    # every plotted series is a min/max envelope of at most MAX_POINTS points of its samples
    assert 0 < rows["/drive/voltage"] <= min(MAX_POINTS, n_motor)
    assert 0 < rows["/drive/current"] <= min(MAX_POINTS, n_motor)
    speeds = [p for p in rows if p.startswith("/rotor/speed/") and "/ref/" not in p]
    assert speeds and all(0 < rows[p] <= min(MAX_POINTS, n_rotor) for p in speeds)
    refs = [p for p in rows if p.startswith("/rotor/speed/ref/")]
    assert len(refs) == 2  # Jeffcott: two stability boundaries; Cardan: omega_n0 and its half
    if whirl == "amplitude":
        assert 0 < rows["/rotor/whirl/amplitude"] <= MAX_POINTS
        assert rows["/rotor/orbit"] == n_whirl  # the orbit trail keeps every sample
    else:
        assert 0 < rows["/rotor/whirl/twist"] <= MAX_POINTS and "/rotor/orbit" not in rows
    # the detector ran in every sample bag: its state is on the timeline, its changes in the log
    assert counts["/capture/status"] > 0 and 0 < rows["/capture/state"] <= min(MAX_POINTS, counts["/capture/status"])
    assert rows["/events/capture"] >= 2
    reader = __import__("rerun").chunk.RrdReader(str(rrd))
    assert reader.blueprints(), "the blueprint is stored with the recording"


@pytest.mark.parametrize("name", sorted(SAMPLE_BAGS))
def test_every_replay_opens_on_the_bags_whole_time_range(name, replays):
    rrd, stats = replays[name]
    first, last = _bag_state_range_ns(name)
    plots = [v for v in _views(rrd).values() if v["class"] == "TimeSeries"]
    assert len(plots) >= 4
    for v in plots:
        (k0, t0), (k1, t1) = v["view_range"]
        assert (k0, k1) == ("Absolute", "Absolute"), v["name"]
        assert abs(t0 - first) <= 1000 and abs(t1 - last) <= 1000, (v["name"], t0, t1, first, last)
    # ... and that range holds every plotted sample: nothing off-screen, nothing empty
    for entity in ("/drive/voltage", "/rotor/speed/" + ("input_shaft" if "torsional" in name else "spin")):
        t, _ = _scalars(rrd, entity)
        assert abs(t[0] - first * 1e-9) < 1e-6 and abs(t[-1] - last * 1e-9) < 1e-6
    assert stats.time_range == pytest.approx((first * 1e-9, last * 1e-9), abs=1e-6)


@pytest.mark.parametrize("name", sorted(SAMPLE_BAGS))
def test_reference_lines_say_what_and_how_much(name, replays):
    """Every reference line is labelled ``<what> <value> rad/s`` and drawn at that value:
    the lines and their values are the bag's scenario's analyses (zones, critical speeds)."""
    import re

    from sommer_twin.analyses.zones import reference_speeds
    from sommer_twin.viz.blueprint import scenario_from_custom_data
    from sommer_twin.viz.replay import load_bag

    rrd, stats = replays[name]
    scenario = scenario_from_custom_data(load_bag(BAGS / name).custom_data)
    assert scenario is not None and scenario.name == stats.scenario
    expected = dict(reference_speeds(scenario))
    names = _static(rrd, "SeriesLines:names")
    refs = {p: n for p, n in names.items() if p.startswith("/rotor/speed/ref/")}
    assert len(refs) >= 2 and sorted(refs.values()) == sorted(expected)
    for path, label in refs.items():
        m = re.fullmatch(r"(?P<what>.*[A-Za-z].*) (?P<value>\d+\.\d) rad/s", label)
        assert m, label
        assert float(m["value"]) == round(expected[label], 1), label
        _, v = _scalars(rrd, path)
        assert v.size >= 2 and v == pytest.approx(expected[label], rel=1e-12), label
    if name == "first_kind_lateral":
        assert "1BW 48.8 rad/s" in refs.values() and "1FW 68.9 rad/s" in refs.values()
    # every other series names its unit (the capture state its codes)
    for path, label in names.items():
        if path not in refs:
            assert re.search(r"\[.+\]", label), (path, label)


@pytest.mark.parametrize("name", sorted(SAMPLE_BAGS))
def test_plots_draw_min_max_envelopes_that_keep_every_peak(name, replays):
    """Fewer points than samples where the bag has more than MAX_POINTS (every bag but the
    12 s third_kind_c100 at 250 Hz, which is drawn sample for sample), but the largest and
    smallest whirl/twist and speed of the bag are drawn at their true values, and the
    viewer aggregates by min/max."""
    import numpy as np

    from sommer_twin.interface.cdr import decode_joint_states
    from sommer_twin.physics.structure import whirl_magnitude
    from sommer_twin.viz.replay import MAX_POINTS, load_bag

    rrd, stats = replays[name]
    data = load_bag(BAGS / name)
    whirl = decode_joint_states(data.topics["/rotor/whirl"][2])
    rotor = decode_joint_states(data.topics["/rotor/state"][2])
    if "twist" in whirl.names:
        entity, full = "/rotor/whirl/twist", whirl.column("position", "twist")
    else:
        entity = "/rotor/whirl/amplitude"
        full = whirl_magnitude(np.column_stack([whirl.column("position", "x"), whirl.column("position", "y")]))
    t, v = _scalars(rrd, entity)
    if full.size > MAX_POINTS:
        assert v.size <= MAX_POINTS
    else:
        np.testing.assert_array_equal(v, full)
    assert v.max() == full.max() and v.min() == full.min()
    joint = rotor.names[0]
    _, speed = _scalars(rrd, f"/rotor/speed/{joint}")
    assert speed.max() == rotor.column("velocity", joint).max()
    assert stats.samples[entity.lstrip("/")] == v.size
    policies = _static(rrd, "SeriesLines:aggregation_policy")
    assert policies[entity] == 5 and policies[f"/rotor/speed/{joint}"] == 5  # MinMax, never Average


def test_envelope_keeps_each_buckets_smallest_and_largest_sample():
    import numpy as np

    from sommer_twin.viz.replay import envelope_indices

    rng = np.random.default_rng(1)
    v = np.sin(np.linspace(0, 300, 20_001)) + 0.1 * rng.standard_normal(20_001)
    v[12_345] = 7.0  # a lone peak
    idx = envelope_indices(v, 1000)
    assert idx.size <= 1000 and idx[0] == 0 and idx[-1] == v.size - 1
    assert np.all(np.diff(idx) > 0) and 12_345 in idx
    k = -(-v.size // 499)
    for b in range(0, v.size, k):
        seg = v[b:b + k]
        assert b + int(np.argmax(seg)) in idx and b + int(np.argmin(seg)) in idx
    assert np.array_equal(envelope_indices(v[:800], 1000), np.arange(800))
    assert np.array_equal(envelope_indices(v, None), np.arange(v.size))
    with pytest.raises(ValueError, match="max_points"):
        envelope_indices(v, 3)


def test_supervised_bag_shows_the_capture_and_the_supervisors_plan(replays):
    """The supervised bag: the capture state is plotted, and the "Capture state and events"
    log holds the detector's state changes and every step of the supervisor's plan."""
    from sommer_twin.recording.topics import typestore
    from sommer_twin.viz.replay import load_bag, status_records

    rrd, _ = replays["supervised_second_kind"]
    data = load_bag(BAGS / "supervised_second_kind")
    capture = status_records(data.topics["/capture/status"][2])
    supervisor = status_records(data.topics["/supervisor/status"][2])
    states = [v["state"] for *_, v in capture]
    assert "captured" in states and states[-1] in ("none", "escaped")
    modes = [v["mode"] for *_, v in supervisor]
    for mode in ("idle", "dip", "boost", "dwell", "descend", "hold"):
        assert mode in modes
    assert typestore()  # (the bag's types resolve with the Kilted store)

    views = list(_views(rrd).values())
    (log,) = [v for v in views if v["class"] == "TextLog"]
    assert log["name"] == "Capture state and events" and log["origin"] == "/events"
    assert log["log_columns"] == [{"kind": 2, "visible": True}, {"kind": 3, "visible": True}]  # level, message
    (state,) = [v for v in views if v.get("origin") == "/capture"]
    assert state["class"] == "TimeSeries" and "captured" in state["name"]
    rows = _rows(rrd)
    assert rows["/capture/state"] > 0 and rows["/rotor/speed/goal"] > 0
    _, codes = _scalars(rrd, "/capture/state")
    assert 2.0 in codes  # captured
    events = _texts(rrd, "/events/capture")
    assert any(t.startswith("captured: second kind, parametric") for t in events)
    plan = _texts(rrd, "/events/supervisor")
    assert len(plan) >= 6
    for mode in ("dip", "boost", "dwell", "descend", "hold"):
        assert any(t.startswith(f"supervisor {mode}, ") and "target 130 rad/s" in t for t in plan), mode
    assert plan[1].startswith("supervisor dip, new target 130 rad/s pending: ")  # the target arrives
    # one-series plots hide their legend (their title says it); the speed plot keeps it
    speed = [v for v in views if v.get("origin") == "/rotor/speed"]
    assert speed and speed[0].get("legend_visible") in (None, True)
    assert all(v.get("legend_visible") is False for v in views if v["class"] == "TimeSeries" and v not in speed)


def test_a_target_change_while_holding_is_an_event_in_the_log(tmp_path):
    """Mode, target or outcome: each change is an event (a new target while holding changes
    neither the mode nor, at once, the plan)."""
    import rerun as rr

    from sommer_twin.viz.replay import TwinLogger

    def status(t, mode, target, outcome, plan="hold 130.0 rad/s"):
        return (int(t * 1e9), 0, mode, {"mode": mode, "target_rad_s": target, "outcome": outcome, "plan": plan,
                                        "goal_rad_s": target, "reason": ""})

    rec = rr.RecordingStream("sommer_twin_test")
    path = tmp_path / "events.rrd"
    rec.save(str(path))
    logger = TwinLogger(rec)
    logger.supervisor_statuses([status(0.0, "hold", "130", "reached"), status(0.02, "hold", "130", "reached"),
                                status(0.04, "hold", "140", "pending"), status(0.06, "hold", "140", "pending")])
    logger.supervisor_statuses([status(0.08, "hold", "140", "reached")])  # a next batch (the live bridge)
    rec.flush()
    rec.disconnect()
    # a line longer than the log panel goes on, indented, at word boundaries (never cut)
    assert _texts(path, "/events/supervisor") == [
        "supervisor hold, target 130 rad/s reached: hold 130.0 rad/s",
        "supervisor hold, new target 140 rad/s pending: hold 130.0", "    rad/s",
        "supervisor hold, target 140 rad/s reached: hold 130.0 rad/s"]


@pytest.mark.parametrize("name", ["second_kind", "first_kind_lateral"])
def test_orbit_view_is_fixed_to_the_largest_whirl(name, replays):
    """The orbit view's frame is +-1.05 x the bag's largest whirl amplitude, and a grey
    circle of that amplitude, labelled with it, is drawn in it (at the end of second_kind
    the whirl has decayed and the trail alone is a dot)."""
    import numpy as np
    import rerun as rr

    from sommer_twin.interface.cdr import decode_joint_states
    from sommer_twin.viz.replay import load_bag

    rrd, _ = replays[name]
    whirl = decode_joint_states(load_bag(BAGS / name).topics["/rotor/whirl"][2])
    largest = float(np.hypot(whirl.column("position", "x"), whirl.column("position", "y")).max())
    r = 1.05 * largest
    (orbit,) = [v for v in _views(rrd).values() if v["class"] == "2D"]
    assert orbit["bounds"] == {"x_range": pytest.approx([-r, r]), "y_range": pytest.approx([-r, r])}
    assert "0.5 s" in orbit["name"]
    (circle,) = [c.to_record_batch() for c in rr.chunk.RrdReader(str(rrd)).stream()
                 if str(c.entity_path) == "/rotor/orbit/largest" and c.is_static]
    assert circle.column("LineStrips2D:labels").to_pylist()[-1] == [f"largest whirl {largest:.3g} m"]
    (strip,) = circle.column("LineStrips2D:strips").to_pylist()[-1]
    assert np.hypot(*np.array(strip).T) == pytest.approx(largest, rel=1e-6)


def _labels_fit(lo, hi, steps=4):
    """Whether the viewer, labelling at multiples of a power of ten s, finds >= 2 of them
    in ``lo..hi`` with at most ``steps`` steps of s across the axis."""
    import math

    for k in range(-6, 7):
        s = 10.0 ** k
        n = math.floor(hi / s + 1e-9) - math.ceil(lo / s - 1e-9) + 1
        if n >= 2 and (hi - lo) / s <= steps * 1.05:
            return True
    return False


@pytest.mark.parametrize("name", sorted(SAMPLE_BAGS))
def test_drive_plots_axes_hold_the_data_and_get_labels(name, replays):
    """The voltage and current axes hold every sample and end near multiples of a power
    of ten at most 4 steps apart, so the viewer labels them (a 30-90 V plot's auto-fitted
    axis had no label at all); a constant voltage is left to the viewer."""
    from sommer_twin.interface.cdr import decode_joint_states
    from sommer_twin.viz.replay import load_bag

    rrd, _ = replays[name]
    motor = decode_joint_states(load_bag(BAGS / name).topics["/motor/state"][2])
    plots = {v["contents"][0]: v for v in _views(rrd).values() if v.get("origin") == "/drive"}
    for entity, data in (("/drive/voltage", motor.column("effort", "armature")),
                         ("/drive/current", motor.column("velocity", "armature"))):
        dlo, dhi = float(data.min()), float(data.max())
        if dlo == dhi:
            assert plots[entity].get("y_range") is None, entity
            continue
        lo, hi = plots[entity]["y_range"]
        assert lo <= dlo <= dhi <= hi, (entity, lo, hi, dlo, dhi)
        assert _labels_fit(lo, hi), (entity, lo, hi)


def test_labelled_axis_ends_on_a_power_of_ten():
    from sommer_twin.viz.blueprint import labelled_axis

    for (lo, hi), (a, b) in {(30, 90): (0, 100), (40, 87.3): (0, 100), (1.8, 10): (0, 10),
                             (-2.9, 11.9): (-10, 20), (0, 4000): (0, 4000), (0.3, 0.79): (0, 1), (0.31, 0.62): (0.3, 0.7)}.items():
        r = labelled_axis(lo, hi)
        pad = 0.02 * (b - a)
        assert r == pytest.approx((a - pad, b + pad)), (lo, hi, r)
        assert _labels_fit(*r)
    assert labelled_axis(50, 50) is None and labelled_axis(0, float("nan")) is None


def test_replay_reads_a_crashed_bag_and_diagnostics(tmp_path, rerun_env):
    from sommer_twin.recording.bag_writer import BagWriter
    from sommer_twin.recording.synthetic import synthetic_streams
    from sommer_twin.recording.topics import TOPIC_TYPES, typestore
    from sommer_twin.viz.replay import replay

    ts = typestore()
    T = ts.types
    streams = synthetic_streams(1200)
    w = BagWriter(tmp_path / "b")
    for topic in streams:
        w.add_topic(topic, TOPIC_TYPES[topic])
    w.add_topic("/diagnostics", TOPIC_TYPES["/diagnostics"])
    for i in range(1200):
        for topic, (ns, payloads) in streams.items():
            w.write(topic, int(ns[i]), payloads[i])
        if i in (300, 900):
            stamp = T["builtin_interfaces/msg/Time"](sec=0, nanosec=int(streams["/clock"][0][i]))
            status = T["diagnostic_msgs/msg/DiagnosticStatus"](level=2, name="rotor_node", message=f"step {i}",
                                                              hardware_id="", values=[])
            msg = T["diagnostic_msgs/msg/DiagnosticArray"](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""),
                                                           status=[status])
            w.write("/diagnostics", int(streams["/clock"][0][i]),
                    ts.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray"))
    w.flush()
    w.abort()  # unterminated: no summary, no metadata.yaml
    stats = replay(tmp_path / "b", save=tmp_path / "b.rrd", scenario="second_kind")
    rows = _rows(tmp_path / "b.rrd")
    assert rows["/events/diagnostics"] == 2
    assert rows["/drive/voltage"] == 1200  # under MAX_POINTS: every sample
    assert stats.scenario == "second_kind"
    # no detector in this bag: no capture plot, and the event log says so in its title
    views = list(_views(tmp_path / "b.rrd").values())
    assert not [v for v in views if v.get("origin") == "/capture"]
    (log,) = [v for v in views if v["class"] == "TextLog"]
    assert "no capture detector" in log["name"]
