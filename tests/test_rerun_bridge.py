"""rerun_bridge: live views of a lockstep run into an .rrd file (headless)."""
import collections
import os

import pytest

#: this file's ROS domain (fixed, as every ROS test file's; override to run it beside others)
DOMAIN = int(os.environ.get("SOMMER_TWIN_BRIDGE_TEST_DOMAIN", "62"))


@pytest.fixture
def ros_env(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("HOME", str(tmp_path))
    return tmp_path


def test_bridge_writes_live_views_to_an_rrd(ros_env):
    import rerun as rr

    from sommer_twin.nodes.rerun_bridge_node import RerunBridgeNode
    from sommer_twin.nodes.graph import InProcessTwin

    rrd = ros_env / "live.rrd"
    made = {}

    def bridge(ctx):
        made["b"] = RerunBridgeNode(save=str(rrd), scenario="second_kind", context=ctx)
        return made["b"]

    with InProcessTwin("second_kind", node_parameters={"voltage_profile": [0.0, 60.0]}, extra_nodes=[bridge],
                       domain_id=DOMAIN) as twin:
        twin.run_until(0.5, timeout=60)
        twin.spin_for(0.3)
        made["b"].close()
        received = made["b"].bridge.received
    rows = collections.Counter()
    for chunk in rr.chunk.RrdReader(str(rrd)).store().stream():
        if not chunk.is_static:
            rows[str(chunk.entity_path)] += chunk.num_rows
    assert received > 3 * 500
    for path in ("/drive/voltage", "/drive/current", "/rotor/speed/spin", "/rotor/whirl/amplitude", "/rotor/orbit"):
        assert rows[path] >= 500, path
    assert rows["/drive/voltage"] == rows["/drive/current"]
    assert any(p.startswith("/rotor/speed/ref/") for p in rows)
    # a live view: every sample is sent, the plots show the last 30 s behind the newest data
    from test_rerun_replay import _views

    assert rows["/rotor/whirl/amplitude"] == rows["/rotor/orbit"]
    plots = [v for v in _views(rrd).values() if v["class"] == "TimeSeries"]
    assert len(plots) >= 4
    for v in plots:
        assert v["view_range"] == (("CursorRelative", -30_000_000_000), ("CursorRelative", 0)), v["name"]
