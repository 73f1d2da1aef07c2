"""``sommer-twin reproduce``: the chapter reproduction report."""
from __future__ import annotations

from pathlib import Path

__all__ = ["register"]


def _cmd_reproduce(args) -> int:
    from ..reproduce.run import reproduce

    checks, md, _ = reproduce(Path(args.out), quick=args.quick, workers=args.workers)
    failed = [c for c in checks if not c.passed]
    print(f"{len(checks) - len(failed)} of {len(checks)} checks pass; report: {md}")
    for c in failed:
        print(f"  FAIL {c.id}: chapter {c.chapter} twin {c.twin} tolerance {c.tolerance}")
    return 1 if failed else 0


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="chapter reproduction report")
    p.add_argument("--quick", action="store_true", help="the fast subset (< 2 min)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.set_defaults(func=_cmd_reproduce)
