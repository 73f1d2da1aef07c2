"""rosbag2 bag writer (metadata.yaml + one MCAP file) for raw CDR messages.

Built on ``rosbags.rosbag2.Writer`` with its MCAP storage, which writes what
``ros2 bag play`` and Foxglove expect: profile ``ros2``, ``ros2msg`` schemas with the
full dependency chain, ``cdr`` channels carrying ``offered_qos_profiles``, and the
``rosbag2`` metadata record at close.  Two things are added here:

* **crash safety** — a chunk is closed (zstd-compressed, with its message indexes)
  whenever it spans ``chunk_interval`` of log time (default 0.25 s of simulated
  time) or exceeds 1 MiB, and every closed chunk is flushed to the OS at once.  A
  SIGKILLed recorder therefore loses at most the open chunk plus the reorder window;
  :func:`~sommer_twin.recording.recovery.recover` turns the unterminated file back into
  a finalised bag.  :meth:`BagWriter.flush` closes the open chunk early (the recorder
  calls it on a wall-clock timer so a stalled or slow twin is flushed too);
* **ordering** — messages of different topics arrive slightly out of log-time order;
  a small reorder window (``reorder_window``, default 50 ms of log time) sorts them so
  chunks cover disjoint, increasing time ranges (what ``rerun mcap check`` wants).

A ``sommer_twin`` MCAP metadata record written at open carries the scenario name and
overrides (also in ``metadata.yaml`` ``custom_data``), so even a recovered or bare
``.mcap`` names the scenario it came from.
"""
from __future__ import annotations

import heapq
import itertools
import json
from io import BytesIO
from pathlib import Path
from typing import Sequence

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.storage_mcap import McapWriter, write_record, write_string, write_uint32

from ..interface.topics import qualified
from .topics import default_qos, msgdef

__all__ = ["BagWriter", "ROSBAG2_VERSION", "TWIN_METADATA", "CHUNK_BYTES", "custom_data_for"]

ROSBAG2_VERSION = 9
#: name of the MCAP metadata record holding the scenario of the run
TWIN_METADATA = "sommer_twin"
#: uncompressed bytes after which a chunk is closed regardless of its time span
CHUNK_BYTES = 1 << 20


def ros_distro() -> str:
    """The ROS 2 distribution the twin runs on: ``ROS_DISTRO`` when a ROS install set it,
    else read from the rclpy wheel's version (the PyPI wheels set no ``ROS_DISTRO``)."""
    import os
    from importlib import metadata

    if os.environ.get("ROS_DISTRO"):
        return os.environ["ROS_DISTRO"]
    try:
        major = int(metadata.version("ros-rclpy").split(".")[0])
    except (metadata.PackageNotFoundError, ValueError):
        return "unknown"
    return {3: "humble", 7: "jazzy", 9: "kilted"}.get(major, "unknown")


_ROSBAGS_DISTRO = "ros_distro: rosbags"


class _FlushingMcapWriter(McapWriter):
    """rosbags' MCAP storage that closes chunks by log-time span and flushes them."""

    chunk_interval_ns = 250_000_000

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self._chunk_t0: int | None = None
        self._own_metadata: list[tuple[int, int, str]] = []  # (offset, length, name) of write_metadata's
        self.bio.flush()

    def write(self, connection, timestamp: int, data) -> None:
        if self._chunk_t0 is None:
            self._chunk_t0 = timestamp
        elif timestamp - self._chunk_t0 >= self.chunk_interval_ns and self.chunk.msgs:
            self.flush_chunk()
            self._chunk_t0 = timestamp
        self.message_start_time = min(timestamp, self.message_start_time)
        self.message_end_time = max(timestamp, self.message_end_time)
        self.channel_stats[connection.id] += 1
        chunk = self.chunk
        chunk.message_start_time = min(timestamp, chunk.message_start_time)
        chunk.message_end_time = max(timestamp, chunk.message_end_time)
        bio = chunk.bio
        chunk.msgs[connection.id].append((timestamp, bio.tell()))
        # one Message record (op 0x05): channel id, sequence, log time, publish time, data
        bio.write(b"\x05" + (22 + len(data)).to_bytes(8, "little") + connection.id.to_bytes(2, "little")
                  + b"\0\0\0\0" + timestamp.to_bytes(8, "little") * 2)
        bio.write(data)
        if bio.tell() > CHUNK_BYTES:
            self.flush_chunk()
            self._chunk_t0 = None

    message_index = True

    def close_chunk(self) -> None:
        if not self.message_index:  # optional in MCAP: readers then decode the whole chunk
            self.chunk.msgs.clear()
        super().close_chunk()

    def flush_chunk(self) -> None:
        """Close the open chunk (if it holds messages or records) and hand it to the OS."""
        if self.chunk.bio.tell():
            self.close_chunk()
        self.bio.flush()

    def close(self, version: int, metadata: str) -> None:
        """rosbags writes ``ros_distro: rosbags`` into the bag's rosbag2 record: the distro.

        rosbags' summary indexes only its own ``rosbag2`` metadata record; the records of
        :meth:`write_metadata` get a MetadataIndex beside it (and the Statistics record
        counts them), so a reader going by the summary (``mcap``'s ``iter_metadata``) sees
        them too.  rosbags writes its summary through ``storage_mcap.write_record``: that
        one call is wrapped for the duration of the close.
        """
        import rosbags.rosbag2.storage_mcap as storage

        ours, original = list(self._own_metadata), storage.write_record
        extra = len(ours)

        def write_record(bio, op, rec):
            if op == 0x0B and extra:  # Statistics: the metadata count (after u64, u16, u32, u32)
                raw = bytearray(rec.getbuffer())
                raw[18:22] = (int.from_bytes(raw[18:22], "little") + extra).to_bytes(4, "little")
                rec = BytesIO(bytes(raw))
                rec.seek(0, 2)
            original(bio, op, rec)
            if op == 0x0D:  # after rosbags' MetadataIndex, in the same summary group
                for offset, length, name in ours:
                    index = BytesIO()
                    index.write(offset.to_bytes(8, "little") + length.to_bytes(8, "little"))
                    write_string(index, name)
                    original(bio, 0x0D, index)
                ours.clear()

        storage.write_record = write_record
        try:
            super().close(version, metadata.replace(_ROSBAGS_DISTRO, f"ros_distro: {ros_distro()}"))
        finally:
            storage.write_record = original

    def write_metadata(self, name: str, values: dict[str, str]) -> None:
        """A Metadata record (op 0x0C) in the data section, outside any chunk (indexed in
        the summary at :meth:`close`)."""
        start = self.bio.tell()
        rec = BytesIO()
        write_string(rec, name)
        sub = BytesIO()
        for key, value in values.items():
            write_string(sub, key)
            write_string(sub, value)
        write_uint32(rec, sub.tell())
        rec.write(sub.getbuffer())
        write_record(self.bio, 0x0C, rec)
        self._own_metadata.append((start, self.bio.tell() - start, name))
        self.bio.flush()


class _Rosbag2Writer(Writer):
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _FlushingMcapWriter}


class BagWriter:
    """Write raw CDR messages of named topics into a new rosbag2/MCAP bag directory.

    ``custom_data`` (str -> str) goes to ``metadata.yaml`` and, with the same keys, to
    the ``sommer_twin`` metadata record of the MCAP file.  Use as a context manager or
    call :meth:`close`; :meth:`abort` leaves an unterminated file (as a crash would).
    """

    def __init__(self, path, custom_data: dict[str, str] | None = None, chunk_interval: float = 0.25,
                 reorder_window: float = 0.05, compression_level: int = 3, message_index: bool = True):
        self.path = Path(path)
        self._writer = _Rosbag2Writer(self.path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        for key, value in self.custom_data.items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        self._storage: _FlushingMcapWriter = self._writer.storage
        self._storage.chunk_interval_ns = int(round(chunk_interval * 1e9))
        self._storage.message_index = bool(message_index)
        if compression_level != 3:
            import zstandard

            self._storage.compressor = zstandard.ZstdCompressor(level=int(compression_level)).compress
        if self.custom_data:
            self._storage.write_metadata(TWIN_METADATA, self.custom_data)
        self._window = int(round(reorder_window * 1e9))
        self._heap: list = []
        self._seq = itertools.count()
        self._latest = -1
        self._released = -1
        self.connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    @property
    def mcap_path(self) -> Path:
        return self._storage.path

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence = (), definition: str | None = None,
                  rihs01: str | None = None):
        """Register ``topic`` (idempotent); returns its connection."""
        topic = qualified(topic)
        conn = self.connections.get(topic)
        if conn is None:
            if definition is None or rihs01 is None:
                definition, rihs01 = msgdef(msgtype)
            conn = self._writer.add_connection(
                topic, msgtype, msgdef=definition, rihs01=rihs01,
                offered_qos_profiles=list(offered_qos) or [default_qos(topic)],
            )
            self.connections[topic] = conn
            self.counts[topic] = 0
        return conn

    def write(self, topic: str, log_time_ns: int, data) -> None:
        """Queue one raw CDR message of a registered topic at ``log_time_ns``."""
        conn = self.connections[qualified(topic)]
        heapq.heappush(self._heap, (log_time_ns, next(self._seq), conn, bytes(data)))
        if log_time_ns > self._latest:
            self._latest = log_time_ns
            self._release(self._latest - self._window)

    def _release(self, upto: int) -> None:
        heap, write = self._heap, self._writer.write
        while heap and heap[0][0] <= upto:
            t, _, conn, data = heapq.heappop(heap)
            write(conn, t, data)
            self.counts[conn.topic] += 1
            self._released = max(self._released, t)

    def flush(self) -> None:
        """Write every queued message and close the open chunk (durable against SIGKILL)."""
        if self.closed:
            return
        self._release(2**63)
        self._storage.flush_chunk()

    @property
    def message_count(self) -> int:
        return sum(self.counts.values()) + len(self._heap)

    def close(self) -> None:
        """Write the remaining messages, the summary, footer and metadata.yaml."""
        if self.closed:
            return
        self._release(2**63)
        self._writer.close()
        self.closed = True
        meta = self.path / "metadata.yaml"
        text = meta.read_text()
        if _ROSBAGS_DISTRO in text:
            meta.write_text(text.replace(_ROSBAGS_DISTRO, f"ros_distro: {ros_distro()}"))

    def abort(self) -> None:
        """Stop without finalising (queued messages are dropped, as in a crash)."""
        if not self.closed:
            self.closed = True
            try:
                self._writer.abort()
            except OSError:  # the file cannot even be closed cleanly (a full disk): it is a crash
                pass

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()
        return False


def custom_data_for(scenario: str | None, overrides: Sequence[str] = (), **extra) -> dict[str, str]:
    """The ``custom_data`` a twin bag carries: scenario name and dotted-key overrides."""
    data = {}
    if scenario:
        data["sommer_twin.scenario"] = str(scenario)
        data["sommer_twin.overrides"] = json.dumps(list(overrides))
    for key, value in extra.items():
        data[f"sommer_twin.{key}"] = str(value)
    return data
