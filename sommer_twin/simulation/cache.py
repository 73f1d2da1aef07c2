"""Results kept on disk between processes: the supervisor's plan tables, the capture zones.

A node, a CLI command and a Dask worker are new processes that would otherwise repeat the
same step scans and stability analyses of the same scenario.  :class:`DiskCache` keeps a
JSON value per key in ``$SOMMER_TWIN_CACHE`` (else ``$XDG_CACHE_HOME/sommer_twin``, else
``~/.cache/sommer_twin``), one folder per kind (``plans/``, ``zones/``).  A key is hashed
together with the content of the code the value depends on (``depends``: the files'
bytes), so an edit of any of them makes every stored value stale.  Writes are atomic
(a temporary file renamed) and best effort: a read-only or full cache directory only
costs the next process the computation.
"""
from __future__ import annotations

import hashlib
import json
import os
from functools import cached_property
from pathlib import Path

__all__ = ["DiskCache", "cache_root"]


def cache_root() -> Path:
    """``$SOMMER_TWIN_CACHE``, else ``$XDG_CACHE_HOME/sommer_twin``, else ``~/.cache/sommer_twin``."""
    root = os.environ.get("SOMMER_TWIN_CACHE")
    if not root:
        root = str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "sommer_twin")
    return Path(root)


class DiskCache:
    """JSON values by key for one ``kind``, stale once any file of ``depends`` changes.

    Parameters
    ----------
    kind : str
        The folder under :func:`cache_root` (``"plans"``).
    depends : callable
        Returns the source files (paths) the values depend on; called once, at the first use.
    """

    def __init__(self, kind: str, depends):
        self.kind = kind
        self._depends = depends

    @property
    def directory(self) -> Path:
        return cache_root() / self.kind

    @cached_property
    def digest(self) -> str:
        h = hashlib.sha256()
        for f in sorted(Path(p) for p in self._depends()):
            h.update(f.name.encode())
            h.update(f.read_bytes())
        return h.hexdigest()

    def path(self, key) -> Path:
        text = json.dumps([self.digest, key], sort_keys=True, default=str)
        return self.directory / (hashlib.sha256(text.encode()).hexdigest()[:32] + ".json")

    def get(self, key):
        """The value stored for ``key``, or None."""
        try:
            return json.loads(self.path(key).read_text())["value"]
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def put(self, key, value) -> None:
        path = self.path(key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"key": key, "value": value}, default=str))
            os.replace(tmp, path)
        except OSError:
            pass
