"""Recovery of a bag whose recorder died (SIGKILL, power loss): ``record --recover DIR``.

The recorder flushes every closed chunk, so an unterminated MCAP file holds every
message up to its last complete chunk, but lacks summary, footer and
``metadata.yaml``.  :func:`recover` scans the readable part and rewrites a finalised
bag in place (same file name, same channels, QoS, schemas and ``custom_data``), so
``ros2 bag``, rosbags' reader, Foxglove and Rerun open it like any other.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2.metadata import parse_qos

from .bag_writer import TWIN_METADATA, BagWriter
from .mcap_scan import McapScan
from .topics import msgdef

__all__ = ["recover", "RecoveryReport", "find_mcap", "needs_recovery"]


@dataclass(frozen=True)
class RecoveryReport:
    path: Path
    recovered: bool          # False: the bag was already complete
    messages: int
    chunks: int
    end_time_ns: int | None
    dropped_bytes: int       # unreadable tail (a partial chunk)


def find_mcap(bag) -> Path:
    """The bag's ``.mcap`` file (``bag`` is its directory or the file itself)."""
    bag = Path(bag)
    if bag.is_file():
        return bag
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        raise FileNotFoundError(f"{bag}: expected one .mcap file, found {len(files)}")
    return files[0]


def needs_recovery(bag) -> bool:
    path = Path(bag)
    mcap = find_mcap(path)
    if path.is_dir() and not (path / "metadata.yaml").exists():
        return True
    with mcap.open("rb") as f:
        f.seek(max(0, mcap.stat().st_size - 8))
        return f.read(8) != b"\x89MCAP0\r\n"


def recover(bag, force: bool = False) -> RecoveryReport:
    """Rewrite ``bag`` (a directory) as a finalised rosbag2/MCAP bag from its readable chunks."""
    bag = Path(bag)
    mcap = find_mcap(bag)
    if mcap.parent != bag:
        raise ValueError(f"{bag}: recover takes the bag directory")
    if not force and not needs_recovery(bag):
        scan = McapScan.read(mcap)
        return RecoveryReport(bag, False, -1, len(scan.chunks), None, 0)
    scan = McapScan.read(mcap)
    custom = dict(scan.metadata.get(TWIN_METADATA, {}))
    work = bag / ".recover"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    tmp = work / mcap.stem
    count, last = 0, None
    writer = BagWriter(tmp, custom, reorder_window=0.0)
    try:
        for i in range(len(scan.chunks)):
            for cid, t, data in scan.chunk_messages(i):
                ch = scan.channels[cid]
                topic = ch.topic
                if topic not in writer.connections:
                    schema = scan.schemas.get(ch.schema_id)
                    msgtype = schema.name if schema else "unknown/msg/Unknown"
                    try:
                        _, rihs01 = msgdef(msgtype)
                    except Exception:  # a type the typestore does not know: keep the schema
                        rihs01 = "RIHS01_" + "0" * 64
                    qos = parse_qos(ch.metadata.get("offered_qos_profiles", ""))
                    writer.add_topic(topic, msgtype, qos, schema.data.decode() if schema else "", rihs01)
                writer.write(topic, t, data)
                count += 1
                last = t if last is None else max(last, t)
        writer.close()
    except BaseException:
        writer.abort()
        shutil.rmtree(work, ignore_errors=True)
        raise
    size = mcap.stat().st_size
    dropped = 0 if scan.truncated_at is None else size - scan.truncated_at
    (tmp / mcap.name).replace(mcap)
    (tmp / "metadata.yaml").replace(bag / "metadata.yaml")
    shutil.rmtree(work, ignore_errors=True)
    return RecoveryReport(bag, True, count, len(scan.chunks), last, dropped)
