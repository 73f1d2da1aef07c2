"""Sweep results on disk: Parquet, streamed as the points complete.

Layout of ``DIR``::

    sweep.json          the sweep's definition (scenario values, grid, quantity) and digest
    parts/part-*.parquet  rows as they arrived, one small file per batch (while running)
    results.parquet     every row, sorted by point (written when the sweep completes)
    summary.json, <quantity>.png

Why Parquet (pyarrow): a row per point with mixed types -- floats, the outcome and
error strings, the worker address, and variable-length lists of edges and windows --
is a table, not an N-d array of one dtype (Zarr's model); Arrow has typed list and
struct columns for those, the schema carries the units and the sweep definition as
metadata, and pandas, polars, DuckDB or Spark read the file as it is.  pyarrow is
already installed with rerun-sdk.

Why part files: a Parquet file is valid only once its footer is written, so one
growing file would lose everything if the client died.  Each batch of finished points
is written to its own file under a temporary name and renamed into place (atomic on
POSIX), so every point that reached the client is on disk before the client waits for
the next; an interrupted or killed client loses at most the results still in flight,
and ``--resume`` recomputes exactly the points not on disk.  Completion compacts the
parts into ``results.parquet``; readers take the union of both and drop repeated
points, so a crash in the middle of compaction loses nothing either.
"""
from __future__ import annotations

import itertools
import json
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ..physics.parameter_set import ParameterError
from .spec import SweepSpec
from .tasks import row_schema

__all__ = ["ResultStore", "read_results", "SPEC_FILE", "TABLE_FILE", "PARTS_DIR"]

SPEC_FILE = "sweep.json"
TABLE_FILE = "results.parquet"
PARTS_DIR = "parts"
_FORMAT = 1


def _tables(out_dir: Path):
    files = []
    if (out_dir / TABLE_FILE).is_file():
        files.append(out_dir / TABLE_FILE)
    parts = out_dir / PARTS_DIR
    if parts.is_dir():
        files += sorted(p for p in parts.glob("part-*.parquet"))
    read, tables = [], []
    for f in files:
        try:
            tables.append(pq.read_table(f))
        except FileNotFoundError:  # a part merged by a compaction running meanwhile
            continue
        read.append(f)
    return read, tables


def read_results(out_dir) -> pa.Table:
    """Every stored row of the sweep in ``out_dir`` (finished or interrupted), by point.

    Rows repeated by an interrupted compaction are dropped (they are identical).
    """
    out_dir = Path(out_dir)
    _, tables = _tables(out_dir)
    if not tables:
        raise FileNotFoundError(f"no sweep results in {out_dir}")
    table = pa.concat_tables(tables, promote_options="default")
    points = table.column("point").to_pylist()
    keep, seen = [], set()
    for i, p in enumerate(points):
        if p not in seen:
            seen.add(p)
            keep.append(i)
    table = table.take(pa.array(keep, pa.int64()))
    order = pc.sort_indices(table, sort_keys=[("point", "ascending")])
    return table.take(order)


class ResultStore:
    """The result directory of one sweep (see the module docstring for the layout)."""

    def __init__(self, out_dir, spec: SweepSpec):
        self.out_dir = Path(out_dir)
        self.spec = spec
        self.schema = row_schema(spec).with_metadata({
            "sommer_twin.sweep": json.dumps({"format": _FORMAT, "digest": spec.digest, **spec.to_dict()},
                                            default=repr),
        })
        self._seq = itertools.count()
        self._tag = f"{time.time_ns():x}-{os.getpid()}"

    # -- before anything is written ----------------------------------------------------
    def check(self, resume: bool) -> set[int]:
        """Raise ParameterError if ``out_dir`` holds another sweep, or results without
        ``resume``; return the points already stored (nothing is written)."""
        if self.out_dir.exists() and not self.out_dir.is_dir():
            raise ParameterError(f"--out {self.out_dir} exists and is not a directory")
        spec_file = self.out_dir / SPEC_FILE
        if not spec_file.is_file():
            if self.out_dir.is_dir() and any(self.out_dir.iterdir()):
                raise ParameterError(f"--out {self.out_dir} is not empty and holds no sweep: choose another")
            return set()
        try:
            stored = json.loads(spec_file.read_text())
        except (OSError, ValueError) as exc:
            raise ParameterError(f"cannot read {spec_file}: {exc}") from None
        if stored.get("digest") != self.spec.digest:
            raise ParameterError(f"--out {self.out_dir} holds a different sweep "
                                 f"({stored.get('quantity')} of {stored.get('scenario')}): choose another --out")
        done = self.stored_points()
        if done and not resume:
            raise ParameterError(f"--out {self.out_dir} already holds {len(done)} points of this sweep: "
                                 "pass --resume to complete it, or choose another --out")
        return done

    def stored_points(self) -> set[int]:
        _, tables = _tables(self.out_dir)
        return {p for t in tables for p in t.column("point").to_pylist()}

    # -- writing -------------------------------------------------------------------------
    def open(self) -> None:
        """Create ``out_dir`` and write ``sweep.json`` (kept if it is already there)."""
        (self.out_dir / PARTS_DIR).mkdir(parents=True, exist_ok=True)
        spec_file = self.out_dir / SPEC_FILE
        if not spec_file.is_file():
            payload = {"format": _FORMAT, "digest": self.spec.digest, **self.spec.to_dict()}
            self._atomic_write_text(spec_file, json.dumps(payload, indent=2, default=repr))

    def write(self, rows: list[dict]) -> Path | None:
        """Store ``rows`` as one part file (atomically); return its path."""
        if not rows:
            return None
        table = pa.Table.from_pylist(rows, schema=self.schema)
        path = self.out_dir / PARTS_DIR / f"part-{self._tag}-{next(self._seq):06d}.parquet"
        tmp = path.with_name("." + path.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        return path

    def compact(self) -> pa.Table:
        """Merge every stored row into ``results.parquet`` (sorted by point); drop the parts."""
        files, _ = _tables(self.out_dir)
        table = read_results(self.out_dir).cast(self.schema)
        target = self.out_dir / TABLE_FILE
        tmp = target.with_name("." + target.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, target)
        for f in files:
            if f != target:
                f.unlink(missing_ok=True)
        try:
            (self.out_dir / PARTS_DIR).rmdir()  # only when empty (a stray .tmp stays visible)
        except OSError:
            pass
        return table

    @staticmethod
    def _atomic_write_text(path: Path, text: str) -> None:
        tmp = path.with_name("." + path.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
