"""The documentation's generated blocks, from the interface tables (no ROS, standard library only).

Two blocks are written from :mod:`sommer_twin.interface.topics` and nothing else:

* ``node-graph`` in ``README.md``: a Mermaid flowchart of the node set -- which node
  publishes what, at what rate, who reads it and who waits for whom -- and the table of
  the waiting rules;
* ``topic-table`` in ``docs/interface.md``: every topic with its type, QoS, rate,
  publishers, readers and content.

Each block sits between ``<!-- BEGIN generated: NAME ... -->`` and
``<!-- END generated: NAME -->``; only the text between the markers is rewritten.
``tests/test_docs_generated.py`` fails when a committed block differs from what this
module gives now.  After an edit of ``topics.py``::

    python -m sommer_twin.interface.diagram --write     # rewrite the blocks in place
    python -m sommer_twin.interface.diagram --check     # exit 1 naming the stale blocks
    python -m sommer_twin.interface.diagram             # print the blocks
"""
from __future__ import annotations

import argparse
import re
import sys
import textwrap
from pathlib import Path

from .topics import BRIDGED_TOPICS, MACHINE, MACHINE_NODES, NODES, RECORDED_TOPICS, TOOLS, TOPICS, TWIN, TopicSpec

__all__ = ["mermaid", "waits_table", "topic_table", "node_graph_block", "machine_graph_block", "BLOCKS",
           "COMMAND", "render",
           "replace_block", "read_block", "stale_blocks", "write_blocks", "main"]

#: the command that regenerates every block
COMMAND = "python -m sommer_twin.interface.diagram --write"
#: where topics no node of the twin reads go: the recorder, the Rerun bridge, ROS tools
OBSERVERS = "observers"
#: the repository holding this module (README.md and docs/ beside sommer_twin/)
ROOT = Path(__file__).resolve().parents[2]

_THICK, _SOLID, _DOTTED = "waits", "reads", "at times"
_ARROWS = {_THICK: "==>", _SOLID: "-->", _DOTTED: "-.->"}


def _rate(topic: TopicSpec, timing: str = TWIN) -> str:
    return topic.rate if timing == TWIN else topic.machine_rate


def _short_rate(topic: TopicSpec, timing: str = TWIN) -> str:
    """``"1 kHz (every exchange)"`` -> ``"1 kHz"``."""
    return _rate(topic, timing).split(" (")[0]


def _label(topic: TopicSpec, timing: str = TWIN) -> str:
    return f"{topic.name} · {_short_rate(topic, timing)}" if _rate(topic, timing) else topic.name


def _topic_id(topic: TopicSpec) -> str:
    return "topic_" + re.sub(r"\W", "_", topic.name.strip("/"))


def _edges(timing: str = TWIN) -> list[tuple[str, str, str, list[str]]]:
    """(publisher, reader, style, labels) of every topic a node reads in ``timing``: one
    edge per publisher, reader and style, its topics in the order of :data:`TOPICS`."""
    edges: dict[tuple[str, str, str], list[str]] = {}
    for topic in TOPICS:
        for publisher in topic.publishers_in(timing):
            for r in topic.readers_in(timing):
                style = _THICK if r.waits else _DOTTED if r.when else _SOLID
                edges.setdefault((publisher, r.executable, style), []).append(_label(topic, timing))
    return [(p, r, s, labels) for (p, r, s), labels in edges.items()]


def _observers_label() -> str:
    watchers = [n.executable for n in NODES if not (n.in_graph or n.supervision or n.machine)]
    return " · ".join([*watchers, "ROS tools"])


def mermaid(timing: str = TWIN) -> str:
    """The node set of ``timing`` as a Mermaid flowchart (a fenced ```mermaid block): the
    twin (``sommer-twin up``, ``--supervised``) or a machine (``up --machine``, or a rig)."""
    if timing == TWIN:
        groups = (("twin", "sommer-twin up", [n.executable for n in NODES if n.in_graph]),
                  ("supervision", "up --supervised adds", [n.executable for n in NODES if n.supervision]))
    else:
        groups = (("machine", "the machine: a rig, or up --machine's stand-in",
                   [n.executable for n in NODES if n.machine]),
                  ("supervision", "timing: machine", [n.executable for n in NODES if n.supervision]))
    lines = ["```mermaid", "flowchart LR",
             f'    {TOOLS}(["{TOOLS}<br/>sommer-twin voltage, target<br/>ros2 topic pub"])']
    for key, title, names in groups:
        lines.append(f'    subgraph {key}["{title}"]')
        lines += [f'        {name}["{name}"]' for name in names]
        lines.append("    end")
    for publisher, reader, style, labels in _edges(timing):
        lines.append(f'    {publisher} {_ARROWS[style]}|"{"<br/>".join(labels)}"| {reader}')
    # what no node of this timing reads: for the recorder, the bridge and ROS tools
    unread = [t for t in TOPICS if t.publishers_in(timing) and not t.readers_in(timing)]
    if unread:
        lines.append(f'    {OBSERVERS}(["{_observers_label()}"])')
        for topic in unread:
            lines.append(f'    {_topic_id(topic)}[/"{_label(topic, timing)}"/]')
            lines += [f"    {publisher} --> {_topic_id(topic)}" for publisher in topic.publishers_in(timing)]
            lines.append(f"    {_topic_id(topic)} --> {OBSERVERS}")
    lines.append("```")
    return "\n".join(lines)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def waits_table(timing: str = TWIN) -> str:
    """Who waits for whom in ``timing``: every subscription with a waiting rule, as a Markdown table."""
    rows = ["| node | waits for | on | rule |", "|---|---|---|---|"]
    for topic in TOPICS:
        for r in topic.readers_in(timing):
            if r.waits:
                whom = ", ".join("any tool" if p == TOOLS else f"`{p}`" for p in topic.publishers_in(timing))
                when = f" ({r.when})" if r.when else ""
                rows.append(f"| `{r.executable}`{when} | {whom} | `{topic.name}` | {_cell(r.waits)} |")
    return "\n".join(rows)


def node_graph_block() -> str:
    """README.md's block: the diagram, its legend and the waiting rules."""
    unrecorded = [t.name for t in TOPICS if t.qualified not in RECORDED_TOPICS]
    bridged = [t.name for t in TOPICS if t.qualified in BRIDGED_TOPICS]
    legend = (f"Thick arrows: the reader waits for it; plain: it reads every message; dotted: it reads "
              f"the topic only at times.  Rates at the defaults `exchange_rate_hz` (250), `state_rate_hz` "
              f"(0: every exchange), `clock_rate_hz` (50) and `control_period` (0.02 s): "
              f"[docs/timing.md](docs/timing.md), \"Rates\".  Besides the arrows, `recorder_node` records every topic but "
              f"{', '.join(f'`{n}`' for n in unrecorded)}, and `rerun_bridge_node` draws "
              f"{', '.join(f'`{n}`' for n in bridged)}.")
    return "\n".join([mermaid(), "", textwrap.fill(legend, 90, break_on_hyphens=False, break_long_words=False),
                      "", waits_table()])


def _who(t: TopicSpec, timing: str) -> tuple[str, str]:
    readers = "; ".join(f"`{r.executable}`" + (f" ({r.when})" if r.when else "") for r in t.readers_in(timing))
    publishers = ", ".join("any tool" if p == TOOLS else f"`{p}`" for p in t.publishers_in(timing))
    return publishers or "-", readers or "-"


def topic_table() -> str:
    """docs/interface.md's block: every topic, its type, QoS, rate, publishers, readers, content
    (in twin timing; then who publishes and reads it in machine timing)."""
    rows = ["| topic | type | QoS | rate | published by | read by | machine timing: by, read by, rate | "
            "content (SI) |", "|---|---|---|---|---|---|---|---|"]
    for t in TOPICS:
        publishers, readers = _who(t, TWIN)
        m_publishers, m_readers = _who(t, MACHINE)
        machine = "-" if m_publishers == "-" else f"{m_publishers}; read by {m_readers}; {t.machine_rate or '-'}"
        rows.append(f"| `{t.name}` | {t.msgtype} | {t.qos.describe()} | {t.rate or '-'} | {publishers} | "
                    f"{_cell(readers)} | {_cell(machine)} | {_cell(t.content)} |")
    return "\n".join(rows)


def machine_graph_block() -> str:
    """docs/machine.md's block: the node set in machine timing and its waiting rules."""
    legend = ("Thick arrows: the reader waits for it; plain: it reads every message; dotted: it reads the "
              "topic only at times.  Nothing waits for the supervisor: the drive's watchdog takes a "
              "silent one to its safe command.  On a rig, the rig's drivers take machine_node's place.")
    return "\n".join([mermaid(MACHINE), "", textwrap.fill(legend, 90, break_on_hyphens=False,
                                                          break_long_words=False), "", waits_table(MACHINE)])


#: block name -> (file relative to the repository, its generator)
BLOCKS = {
    "node-graph": ("README.md", node_graph_block),
    "topic-table": ("docs/interface.md", topic_table),
    "machine-graph": ("docs/machine.md", machine_graph_block),
}


def render(name: str) -> str:
    """The block ``name`` as it should stand between its markers."""
    return BLOCKS[name][1]()


def _pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- BEGIN generated: {re.escape(name)}\b[^\n]*-->\n)(.*?)(<!-- END generated: "
                      rf"{re.escape(name)} -->)", re.DOTALL)


def read_block(text: str, name: str) -> str | None:
    """The text between the markers of block ``name`` (without the final newline), None if absent."""
    match = _pattern(name).search(text)
    return None if match is None else match.group(2).rstrip("\n")


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the block ``name`` replaced by ``body`` (ValueError: no markers)."""
    pattern = _pattern(name)
    if not pattern.search(text):
        raise ValueError(f"no '<!-- BEGIN generated: {name} -->' ... '<!-- END generated: {name} -->' markers")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(3), text, count=1)


def stale_blocks(root: Path = ROOT) -> list[str]:
    """``"FILE: NAME"`` of every block that differs from what the generator gives now."""
    stale = []
    for name, (rel, _) in BLOCKS.items():
        if read_block((Path(root) / rel).read_text(encoding="utf-8"), name) != render(name):
            stale.append(f"{rel}: {name}")
    return stale


def write_blocks(root: Path = ROOT) -> list[str]:
    """Rewrite every stale block in place (no file is written unless every block's
    markers are found); returns what was rewritten."""
    texts: dict[str, tuple[str, str]] = {}  # file -> (as read, as it should be)
    written = []
    for name, (rel, _) in BLOCKS.items():
        if rel not in texts:
            text = (Path(root) / rel).read_text(encoding="utf-8")
            texts[rel] = (text, text)
        old, new = texts[rel]
        texts[rel] = (old, replace_block(new, name, render(name)))
        if replace_block(old, name, render(name)) != old:
            written.append(f"{rel}: {name}")
    for rel, (old, new) in texts.items():
        if new != old:
            (Path(root) / rel).write_text(new, encoding="utf-8")
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sommer_twin.interface.diagram",
                                description="The README's node graph and docs/interface.md's topic table, "
                                            "generated from sommer_twin/interface/topics.py.")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="rewrite the generated blocks in place")
    mode.add_argument("--check", action="store_true", help="exit 1 if a committed block is stale")
    p.add_argument("--root", type=Path, default=ROOT, help="the repository (default: the one of this module)")
    args = p.parse_args(argv)
    try:
        if args.write:
            for what in write_blocks(args.root):
                print(f"rewrote {what}")
            return 0
        if args.check:
            stale = stale_blocks(args.root)
            for what in stale:
                print(f"stale: {what} (run: {COMMAND})")
            return 1 if stale else 0
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name in BLOCKS:
        print(f"<!-- {name} -->\n{render(name)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
