"""``sommer-twin reproduce``: every chapter number the twin reproduces, in one report."""
from __future__ import annotations

import platform
import time
from pathlib import Path

from .report import Check, write_report
from .transients import transient_checks

__all__ = ["reproduce"]


def reproduce(out_dir: Path, quick: bool = False, workers: int = 2) -> tuple[list[Check], Path, Path]:
    """Run the transient (and, when available, analysis) checks; write the report.

    Returns the checks and the paths of ``report.md`` and ``report.json``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    checks = []
    from .analyses import analysis_checks

    checks += analysis_checks(out_dir, quick=quick)
    checks += transient_checks(out_dir, quick=quick, workers=workers)
    from .escape_map import escape_map_checks  # Section 5 escape windows vs damping (issue 12)

    checks += escape_map_checks(out_dir, quick=quick, workers=workers)
    elapsed = time.perf_counter() - start
    preamble = (
        f"{'Quick' if quick else 'Full'} run, {elapsed:.0f} s on {platform.machine()} "
        f"({platform.python_implementation()} {platform.python_version()}). "
        "Chapter values from the text of 'Three Kinds of Sommerfeld Effect in Rotor Dynamics'; "
        "missing Table 2 and Table 5 values as inferred in docs/physics.md. "
        "Transients: compiled RK4, monolithic, step sizes from each scenario file."
    )
    md, js = write_report(checks, out_dir, preamble=preamble)
    return checks, md, js
