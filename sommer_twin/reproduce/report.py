"""Reproduction report rows: one :class:`Check` per chapter quantity."""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

__all__ = ["Check", "write_report"]


@dataclass
class Check:
    """One reproduced quantity: the chapter's value beside the twin's.

    ``chapter`` and ``twin`` are numbers (or short strings for qualitative checks);
    ``tolerance`` is a number (absolute, in ``unit``) or a short text such as
    ``"755-775"`` or ``"3 %"``; ``passed`` is the report's verdict.  ``measured`` holds
    the raw measured values behind a qualitative row (captured flags, amplitudes, zone
    times) so that the test suite can judge every row against numbers of its own
    (``tests/chapter_values.yaml``) rather than trusting ``passed``.
    """

    id: str
    section: str
    quantity: str
    chapter: object
    twin: object
    tolerance: object
    passed: bool
    unit: str = ""
    note: str = ""
    figure: str = ""
    measured: dict = field(default_factory=dict)

    @property
    def error(self):
        try:
            return float(self.twin) - float(self.chapter)
        except (TypeError, ValueError):
            return None

    def to_json(self) -> dict:
        d = asdict(self)
        d["pass"] = bool(d.pop("passed"))
        e = self.error
        d["error"] = None if e is None or not math.isfinite(e) else e
        return d


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.3e}"
    return str(v)


def write_report(checks: list[Check], out_dir: Path, title: str = "sommer_twin reproduction report",
                 preamble: str = "") -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.json`` into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [f"# {title}", ""]
    if preamble:
        lines += [preamble, ""]
    n_pass = sum(c.passed for c in checks)
    lines += [f"{n_pass} of {len(checks)} checks pass.", ""]
    lines += ["| id | section | quantity | chapter | twin | error | tolerance | pass |",
              "|---|---|---|---|---|---|---|---|"]
    for c in checks:
        err = c.error
        unit = f" {c.unit}" if c.unit else ""
        lines.append(
            f"| {c.id} | {c.section} | {c.quantity} | {_fmt(c.chapter)}{unit} | {_fmt(c.twin)}{unit} | "
            f"{'' if err is None else _fmt(err)} | {_fmt(c.tolerance)} | {'yes' if c.passed else '**NO**'} |"
        )
    notes = [c for c in checks if c.note]
    if notes:
        lines += ["", "## Notes", ""] + [f"- **{c.id}**: {c.note}" for c in notes]
    figures = sorted({c.figure for c in checks if c.figure})
    if figures:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    md = out_dir / "report.md"
    md.write_text("\n".join(lines) + "\n")
    js = out_dir / "report.json"
    js.write_text(json.dumps({"checks": [c.to_json() for c in checks]}, indent=2, default=str))
    return md, js
