"""The documentation's generated blocks are what the interface tables give now (no ROS).

README.md's node graph and docs/interface.md's topic table are written by
``python -m sommer_twin.interface.diagram --write`` from ``sommer_twin/interface/topics.py``;
a committed block that differs fails here, naming that command.  The tables are in turn
held to the nodes' code: every subscription and publisher a node module creates is a
reader or publisher of that topic in ``topics.py``, and no other, so the diagram cannot
show a graph the nodes do not build.
"""
import ast
from pathlib import Path

import pytest

from sommer_twin.interface import diagram
from sommer_twin.interface import topics as itf

ROOT = Path(__file__).resolve().parents[1]
NODES_DIR = ROOT / "sommer_twin" / "nodes"
SUBSCRIBING = {"create_subscription", "OnDemandSubscription", "StandbyReader"}
PUBLISHING = {"create_publisher"}


@pytest.mark.parametrize("name", sorted(diagram.BLOCKS))
def test_committed_block_is_current(name):
    rel, _ = diagram.BLOCKS[name]
    committed = diagram.read_block((ROOT / rel).read_text(encoding="utf-8"), name)
    assert committed is not None, f"{rel} lacks the markers of the generated block {name!r}"
    assert committed == diagram.render(name), (
        f"{rel}: the generated block {name!r} is stale (sommer_twin/interface/topics.py changed); "
        f"run: .venv/bin/{diagram.COMMAND} and commit the result")


def test_check_and_write_round_trip(tmp_path):
    for rel in {rel for rel, _ in diagram.BLOCKS.values()}:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        names = [n for n, (r, _) in diagram.BLOCKS.items() if r == rel]
        (tmp_path / rel).write_text("before\n" + "".join(
            f"<!-- BEGIN generated: {n} (run: {diagram.COMMAND}) -->\nSTALE-PLACEHOLDER\n<!-- END generated: {n} -->\n"
            for n in names) + "after\n", encoding="utf-8")
    assert len(diagram.stale_blocks(tmp_path)) == len(diagram.BLOCKS)
    assert diagram.main(["--check", "--root", str(tmp_path)]) == 1
    assert diagram.main(["--write", "--root", str(tmp_path)]) == 0
    assert diagram.stale_blocks(tmp_path) == []
    text = (tmp_path / "README.md").read_text(encoding="utf-8")
    assert text.startswith("before\n") and text.endswith("after\n") and "STALE-PLACEHOLDER" not in text
    assert diagram.write_blocks(tmp_path) == []  # nothing left to rewrite


def test_a_file_without_markers_is_an_error(tmp_path):
    (tmp_path / "docs").mkdir()
    for rel in ("README.md", "docs/interface.md"):
        (tmp_path / rel).write_text("no markers\n", encoding="utf-8")
    assert diagram.main(["--write", "--root", str(tmp_path)]) == 2


def test_the_diagram_shows_every_topic_and_the_waiting_rules():
    text = diagram.mermaid()
    for topic in itf.TOPICS:
        assert topic.name in text, topic.name
        assert topic.rate, f"{topic.name} has no rate in topics.py"
    for node in (*itf.GRAPH_NODES, *itf.SUPERVISION_NODES):
        assert f'{node.executable}["{node.executable}"]' in text
    # the lockstep pair and the supervised loop wait on each other (thick arrows)
    for publisher, reader, topic in (("motor_node", "rotor_node", "motor/state"),
                                     ("rotor_node", "motor_node", "rotor/state"),
                                     ("rotor_node", "capture_detector_node", "rotor/samples"),
                                     ("capture_detector_node", "supervisor_node", "capture/status"),
                                     ("supervisor_node", "motor_node", "supervisor/status"),
                                     ("rotor_node", "clock_node", "rotor/state")):
        assert any(line.strip().startswith(f"{publisher} ==>|") and topic in line and line.endswith(reader)
                   for line in text.splitlines()), (publisher, reader, topic)
    table = diagram.topic_table()
    for topic in itf.TOPICS:
        assert f"| `{topic.name}` | {topic.msgtype} | {topic.qos.describe()} |" in table


def _node_topics(executable: str) -> tuple[set, set]:
    """(subscribed, published) topic names of a node module and the base module it builds on."""
    modules = [NODES_DIR / f"{executable}.py"]
    if "LockstepNode" in modules[0].read_text():
        modules.append(NODES_DIR / "lockstep_node.py")
    subscribed, published = set(), set()
    for path in modules:
        for call in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(call, ast.Call):
                continue
            func = call.func.attr if isinstance(call.func, ast.Attribute) else getattr(call.func, "id", "")
            if func not in SUBSCRIBING | PUBLISHING:
                continue
            specs = [a.attr for a in call.args
                     if isinstance(a, ast.Attribute) and isinstance(a.value, ast.Name) and a.value.id == "itf"]
            names = {getattr(itf, spec).name for spec in specs}
            (subscribed if func in SUBSCRIBING else published).update(names)
    return subscribed, published


@pytest.mark.parametrize("executable", [n.executable for n in (*itf.GRAPH_NODES, *itf.MACHINE_NODES)])
def test_topics_py_readers_and_publishers_are_the_nodes_own(executable):
    subscribed, published = _node_topics(executable)
    readers = {t.name for t in itf.TOPICS if any(r.executable == executable for r in t.readers)}
    publishers = {t.name for t in itf.TOPICS if executable in t.publishers}
    assert subscribed == readers, (f"{executable} subscribes {sorted(subscribed)}, topics.py's readers say "
                                   f"{sorted(readers)}: update topics.py, then run {diagram.COMMAND}")
    assert published == publishers, (f"{executable} publishes {sorted(published)}, topics.py says "
                                     f"{sorted(publishers)}: update topics.py, then run {diagram.COMMAND}")


def test_help_texts_subscriptions_agree_with_topics_py():
    """``<node> --help`` lists subscriptions from interface/parameters.py: the same topics."""
    from sommer_twin.interface.parameters import SUBSCRIBES

    for node in (*itf.GRAPH_NODES, *itf.MACHINE_NODES):
        listed = {entry.split(" (")[0] for entry in SUBSCRIBES[node.executable]}
        readers = {t.name for t in itf.TOPICS if any(r.executable == node.executable for r in t.readers)}
        assert listed == readers, node.executable


def test_the_machine_diagram_shows_who_waits_in_machine_timing():
    """In machine timing nothing waits for the supervisor: the detector waits for the
    machine's three streams, the drive's watchdog for the supervisor's heartbeat."""
    text = diagram.mermaid(itf.MACHINE)
    for node in itf.MACHINE_NODES:
        assert f'{node.executable}["{node.executable}"]' in text
    for publisher, reader, topic in (("machine_node", "capture_detector_node", "motor/state"),
                                     ("supervisor_node", "machine_node", "motor/voltage_cmd")):
        assert any(line.strip().startswith(f"{publisher} ==>|") and topic in line and line.endswith(reader)
                   for line in text.splitlines()), (publisher, reader, topic)
    assert not any("==>" in line and line.endswith("supervisor_node") for line in text.splitlines()), text
    assert "rotor_node" not in text and "rotor/samples" not in text
