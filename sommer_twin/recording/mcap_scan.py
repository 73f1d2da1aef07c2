"""Linear, truncation-tolerant scan of an MCAP file (no summary or footer needed).

Used for recovery after a crash (the file ends mid-record, without summary) and as
the fast path of the replay: it walks the data section once, decompresses each chunk
and yields its messages as ``(channel_id, log_time_ns, payload)`` in file order.
Only what the twin's bags contain is supported: zstd/lz4/uncompressed chunks,
Schema, Channel, Message and Metadata records (others are skipped).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["McapScan", "ScanSchema", "ScanChannel", "MAGIC"]

MAGIC = b"\x89MCAP0\r\n"
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


@dataclass
class ScanSchema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class ScanChannel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass
class McapScan:
    """Result of :meth:`read`: everything readable, and where reading stopped."""

    path: Path
    profile: str = ""
    library: str = ""
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)     # name -> {key: value}
    chunks: list = field(default_factory=list)       # (start_ns, end_ns, compression, bytes)
    indexes: dict = field(default_factory=dict)      # chunk index -> {channel_id: index bytes}
    complete: bool = False                           # footer and closing magic present
    truncated_at: int | None = None                  # offset of the first unreadable byte

    @classmethod
    def read(cls, path) -> "McapScan":
        """Scan ``path``; chunk payloads are kept compressed until :meth:`messages`."""
        path = Path(path)
        buf = path.read_bytes()
        scan = cls(path)
        if buf[:8] != MAGIC:
            raise ValueError(f"{path}: not an MCAP file")
        pos, n = 8, len(buf)
        while pos < n:
            if pos + 9 > n:
                scan.truncated_at = pos
                break
            op, length = _REC.unpack_from(buf, pos)
            body = pos + 9
            end = body + length
            if end > n:
                scan.truncated_at = pos
                break
            if op == 0x01:
                scan.profile, p = _string(buf, body)
                scan.library, _ = _string(buf, p)
            elif op == 0x02:  # footer
                scan.complete = buf[end:end + 8] == MAGIC
                break
            elif op == 0x07 and scan.chunks:  # message index of the chunk just read
                cid, size = struct.unpack_from("<HI", buf, body)
                scan.indexes.setdefault(len(scan.chunks) - 1, {})[cid] = buf[body + 6:body + 6 + size]
            elif op == 0x06:
                try:
                    scan._chunk(buf, body, end)
                except (ValueError, struct.error):
                    scan.truncated_at = pos
                    break
            else:
                scan._record(op, buf, body, end)
            pos = end
        return scan

    def _chunk(self, buf, body, end):
        start_ns, end_ns, _usize, _crc = struct.unpack_from("<QQQI", buf, body)
        compression, p = _string(buf, body + 28)
        (size,) = _U64.unpack_from(buf, p)
        p += 8
        if p + size > end:
            raise ValueError("chunk records exceed the chunk")
        self.chunks.append((start_ns, end_ns, compression, buf[p:p + size]))

    def _record(self, op, buf, body, end):
        if op == 0x03:
            (sid,) = _U16.unpack_from(buf, body)
            name, p = _string(buf, body + 2)
            enc, p = _string(buf, p)
            (size,) = _U32.unpack_from(buf, p)
            self.schemas.setdefault(sid, ScanSchema(sid, name, enc, bytes(buf[p + 4:p + 4 + size])))
        elif op == 0x04:
            cid, sid = struct.unpack_from("<HH", buf, body)
            topic, p = _string(buf, body + 4)
            enc, p = _string(buf, p)
            meta, _ = _string_map(buf, p)
            self.channels.setdefault(cid, ScanChannel(cid, sid, topic, enc, meta))
        elif op == 0x0C:
            name, p = _string(buf, body)
            meta, _ = _string_map(buf, p)
            self.metadata[name] = meta

    @staticmethod
    def decompress(compression: str, data: bytes) -> bytes:
        if compression == "":
            return data
        if compression == "zstd":
            import zstandard

            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        if compression == "lz4":
            import lz4.frame

            return lz4.frame.decompress(data)
        raise ValueError(f"unsupported chunk compression {compression!r}")

    def chunk_records(self, index: int) -> bytes:
        """Decompressed records of chunk ``index``; Schema/Channel records inside it are
        registered as a side effect."""
        _, _, compression, data = self.chunks[index]
        return self.decompress(compression, data)

    def messages(self):
        """Yield ``(channel_id, log_time_ns, payload)`` of every readable message, in file order."""
        for i in range(len(self.chunks)):
            yield from self.chunk_messages(i)

    def chunk_messages(self, index: int):
        recs = self.chunk_records(index)
        pos, n = 0, len(recs)
        unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
        while pos + 9 <= n:
            op, length = unpack_rec(recs, pos)
            body = pos + 9
            end = body + length
            if end > n:
                break
            if op == 0x05:
                cid, _seq, log_time, _pub = unpack_msg(recs, body)
                yield cid, log_time, recs[body + 22:end]
            else:
                self._record(op, recs, body, end)
            pos = end

    def collect_arrays(self) -> dict:
        """All readable messages by channel, ``{channel_id: (log_times, payloads)}``, where a
        channel whose messages all have one size gets an (N, size) uint8 array, else a
        list of bytes.  Uses the message indexes written after every chunk; a chunk
        without them (a crash between chunk and index) is walked record by record."""
        import numpy as np

        parts: dict = {}
        for i in range(len(self.chunks)):
            recs = self.chunk_records(i)
            index = self.indexes.get(i)
            if not index:
                for cid, t, data in self.chunk_messages(i):
                    parts.setdefault(cid, []).append((np.array([t], dtype=np.uint64), [data]))
                continue
            # register schemas/channels stored inside the chunk (before its first message)
            first = min(int(np.frombuffer(v, dtype="<u8")[1]) if len(v) >= 16 else len(recs)
                        for v in index.values())
            pos = 0
            while pos + 9 <= first:
                op, length = _REC.unpack_from(recs, pos)
                if op != 0x05:
                    self._record(op, recs, pos + 9, pos + 9 + length)
                pos += 9 + length
            arr = np.frombuffer(recs, dtype=np.uint8)
            win8 = np.lib.stride_tricks.sliding_window_view(arr, 8)
            for cid, idx in index.items():
                entries = np.frombuffer(idx, dtype="<u8").reshape(-1, 2)
                if not entries.size:
                    continue
                offsets = entries[:, 1].astype(np.int64)
                lens = win8[offsets + 1].copy().view("<u8").ravel()
                times = win8[offsets + 15].copy().view("<u8").ravel()
                size = int(lens[0]) - 22
                if np.all(lens == lens[0]):
                    block = np.lib.stride_tricks.sliding_window_view(arr, size)[offsets + 31]
                    parts.setdefault(cid, []).append((times, block))
                else:
                    payloads = [recs[o + 31:o + 9 + int(n)] for o, n in zip(offsets, lens)]
                    parts.setdefault(cid, []).append((times, payloads))
        out = {}
        for cid, chunks in parts.items():
            times = np.concatenate([t for t, _ in chunks])
            blocks = [b for _, b in chunks]
            if all(isinstance(b, np.ndarray) for b in blocks) and len({b.shape[1] for b in blocks}) == 1:
                payloads = np.concatenate(blocks)
            else:
                payloads = [bytes(r) for b in blocks for r in (b if isinstance(b, list) else list(b))]
            order = np.argsort(times, kind="stable")
            if np.any(order != np.arange(order.size)):
                times = times[order]
                payloads = payloads[order] if isinstance(payloads, np.ndarray) else [payloads[j] for j in order]
            out[cid] = (times.astype(np.int64), payloads)
        return out

    def topic_of(self, channel_id: int) -> str:
        return self.channels[channel_id].topic

    def schema_of(self, channel_id: int) -> ScanSchema | None:
        return self.schemas.get(self.channels[channel_id].schema_id)


def _string(buf, pos):
    (size,) = _U32.unpack_from(buf, pos)
    start = pos + 4
    if start + size > len(buf):
        raise ValueError("string exceeds record")
    return bytes(buf[start:start + size]).decode("utf8"), start + size


def _string_map(buf, pos):
    (size,) = _U32.unpack_from(buf, pos)
    p, end = pos + 4, pos + 4 + size
    out = {}
    while p < end:
        key, p = _string(buf, p)
        value, p = _string(buf, p)
        out[key] = value
    return out, end
