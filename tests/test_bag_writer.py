"""Bag writer, recovery and format checks without ROS (synthetic raw CDR)."""
import subprocess

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from sommer_twin.recording.bag_writer import BagWriter, custom_data_for
from sommer_twin.recording.mcap_scan import McapScan
from sommer_twin.recording.recovery import needs_recovery, recover
from sommer_twin.recording.synthetic import synthetic_bag, synthetic_streams
from sommer_twin.recording.topics import msgdef, typestore
from sommer_twin.interface.cdr import decode_joint_states

from conftest import RERUN


def custom_data(bag):
    import yaml

    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]


def test_synthetic_bag_reads_back_with_rosbags(tmp_path):
    n = synthetic_bag(tmp_path / "b", 1500)
    streams = synthetic_streams(1500)
    ts = typestore()
    with Reader(tmp_path / "b") as reader:
        assert reader.message_count == n
        assert {c.topic for c in reader.connections} == set(streams)
        got = {}
        for conn, t, data in reader.messages():
            got.setdefault(conn.topic, []).append((t, data))
        for c in reader.connections:
            assert c.digest == msgdef(c.msgtype)[1]
            assert c.ext.offered_qos_profiles and c.ext.serialization_format == "cdr"
    assert custom_data(tmp_path / "b")["sommer_twin.scenario"] == "second_kind"
    with Reader(tmp_path / "b") as reader:  # the distro the wheels are from, not "rosbags"
        assert reader.ros_distro == "kilted"
    mcap = next((tmp_path / "b").glob("*.mcap")).read_bytes()
    assert b"ros_distro: kilted" in mcap and b"ros_distro: rosbags" not in mcap
    for topic, (ns, payloads) in streams.items():
        assert [t for t, _ in got[topic]] == list(ns)
        assert [d for _, d in got[topic]] == payloads
    msg = ts.deserialize_cdr(got["/motor/state"][700][1], "sensor_msgs/msg/JointState")
    cols = decode_joint_states(streams["/motor/state"][1])
    np.testing.assert_array_equal(cols.velocity[700], msg.velocity)
    np.testing.assert_array_equal(cols.effort[700], msg.effort)
    assert cols.names == ["armature", "shaft"]


def test_mcap_layout_is_what_ros2_bag_expects(tmp_path):
    synthetic_bag(tmp_path / "b", 600)
    scan = McapScan.read(tmp_path / "b" / "b.mcap")
    assert scan.complete and scan.profile == "ros2"
    assert {c[2] for c in scan.chunks} == {"zstd"}
    assert len(scan.chunks) >= 2  # 0.6 s of data in 0.25 s chunks
    list(scan.messages())  # registers the schemas/channels stored in the first chunk
    for ch in scan.channels.values():
        assert ch.message_encoding == "cdr"
        assert "offered_qos_profiles" in ch.metadata and "reliability: reliable" in ch.metadata["offered_qos_profiles"]
        schema = scan.schemas[ch.schema_id]
        assert schema.encoding == "ros2msg"
        assert b"MSG: builtin_interfaces/Time" in schema.data
    assert "serialized_metadata" in scan.metadata["rosbag2"]
    assert scan.metadata["sommer_twin"]["sommer_twin.scenario"] == "second_kind"


def test_the_twins_metadata_record_is_in_the_summary_index(tmp_path):
    """What a reader going by the summary sees (the reference ``mcap`` library): rosbag2's
    record and the project's, and statistics that count both."""
    from mcap.reader import make_reader

    synthetic_bag(tmp_path / "b", 300)
    with open(tmp_path / "b" / "b.mcap", "rb") as f:
        reader = make_reader(f)
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        summary = reader.get_summary()
    assert set(records) == {"rosbag2", "sommer_twin"}
    assert records["sommer_twin"]["sommer_twin.scenario"] == "second_kind"
    assert summary.statistics.metadata_count == 2 and len(summary.metadata_indexes) == 2
    assert sum(1 for _ in make_reader(open(tmp_path / "b" / "b.mcap", "rb")).iter_messages()) == \
        summary.statistics.message_count


def test_schema_hashes_match_the_installed_ros_types():
    import json
    import sys
    from pathlib import Path

    share = Path(sys.prefix) / "share"
    for t in ("sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock", "diagnostic_msgs/msg/DiagnosticArray",
              "std_msgs/msg/String"):
        desc = json.loads((share / f"{t}.json").read_text())
        want = [h["hash_string"] for h in desc["type_hashes"] if h["type_name"] == t][0]
        assert msgdef(t)[1] == want


def test_aborted_bag_recovers_everything_up_to_the_last_chunk(tmp_path, rerun_env):
    streams = synthetic_streams(2000)  # 2 s of simulated time
    w = BagWriter(tmp_path / "crash", custom_data_for("third_kind_c100", ["input.command=76"]))
    for topic in streams:
        w.add_topic(topic, "rosgraph_msgs/msg/Clock" if topic == "/clock" else "sensor_msgs/msg/JointState")
    for i in range(2000):
        for topic, (ns, payloads) in streams.items():
            w.write(topic, int(ns[i]), payloads[i])
    w._storage.bio.flush()
    mcap = w.mcap_path
    w.abort()  # as SIGKILL: no summary, footer or metadata.yaml
    with open(mcap, "ab") as f:
        f.write(b"\x06\xff\xff")  # plus a torn record at the end
    assert needs_recovery(tmp_path / "crash")
    check = subprocess.run([RERUN, "mcap", "check", "--recover", str(mcap)], capture_output=True, text=True,
                           env=rerun_env, timeout=60)
    assert check.returncode == 0, check.stderr
    rep = recover(tmp_path / "crash")
    assert rep.recovered and rep.dropped_bytes == 3
    assert 2.0 - rep.end_time_ns * 1e-9 <= 0.35  # open chunk (0.25 s) + reorder window (0.05 s)
    with Reader(tmp_path / "crash") as reader:
        assert reader.message_count == rep.messages
        per_topic = {c.topic: c.msgcount for c in reader.connections}
        got = [d for c, _, d in reader.messages([c for c in reader.connections if c.topic == "/rotor/whirl"])]
    assert custom_data(tmp_path / "crash")["sommer_twin.scenario"] == "third_kind_c100"
    assert got == streams["/rotor/whirl"][1][:per_topic["/rotor/whirl"]]
    assert not needs_recovery(tmp_path / "crash")
    ok = subprocess.run([RERUN, "mcap", "check", str(mcap)], capture_output=True, text=True, env=rerun_env,
                        timeout=60)
    assert ok.returncode == 0, ok.stderr
