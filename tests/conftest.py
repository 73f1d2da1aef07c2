import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")


import pytest  # noqa: E402

#: the Rerun CLI installed with rerun-sdk in this interpreter's environment
RERUN = str(Path(sys.executable).parent / "rerun")


@pytest.fixture
def rerun_env(tmp_path, monkeypatch):
    """A private HOME for the rerun CLI (it writes its config there)."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    return {"HOME": str(home), "PATH": "/usr/bin:/bin"}
