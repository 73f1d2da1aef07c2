"""Judging reproduction-report rows against the tests' own chapter values (chapter_values.yaml)."""
from __future__ import annotations

import math
from pathlib import Path

import yaml

VALUES = yaml.safe_load((Path(__file__).with_name("chapter_values.yaml")).read_text())


def judge(row, want: dict) -> list[str]:
    """Every way ``row`` (a reproduce Check) misses ``want``; empty when it meets it."""
    problems = []
    twin, measured = row.twin, row.measured

    def number(x):
        try:
            v = float(x)
        except (TypeError, ValueError):
            return None
        return v if math.isfinite(v) else None

    if "chapter" in want and ("abs" in want or "rel" in want):
        tol = want["abs"] if "abs" in want else want["rel"] * abs(want["chapter"])
        v = number(twin)
        if v is None or abs(v - want["chapter"]) > tol:
            problems.append(f"twin {twin!r} not within {tol:g} of the chapter's {want['chapter']}")
        key = want.get("each")
        if key:
            off = [x for x in measured[key] if abs(x - want["chapter"]) > tol]
            if off:
                problems.append(f"{key} {off} not within {tol:g} of {want['chapter']}")
    if "range" in want:
        lo, hi = want["range"]
        v = number(twin)
        if v is None or not lo <= v <= hi:
            problems.append(f"twin {twin!r} outside [{lo}, {hi}]")
    if "twin" in want and str(twin) != str(want["twin"]):
        problems.append(f"twin {twin!r}, expected {want['twin']!r}")
    for key, value in (want.get("measured") or {}).items():
        if measured.get(key) != value:
            problems.append(f"measured {key} = {measured.get(key)!r}, expected {value!r}")
    key = want.get("increasing")
    if key:
        seq = measured[key]
        if not all(a < b for a, b in zip(seq, seq[1:])):
            problems.append(f"{key} {seq} does not increase")
    for a, b in want.get("greater", ()):
        if not measured[a] > measured[b]:
            problems.append(f"{a} = {measured[a]:.3g} not above {b} = {measured[b]:.3g}")
    zones = want.get("zones_in_order")
    if zones:
        if measured.get("zones") != zones:
            problems.append(f"zones {measured.get('zones')}, expected {zones}")
        times = measured.get("times", [])
        if times != sorted(times):
            problems.append(f"zone times {times} out of order")
    known = {"chapter", "abs", "rel", "each", "range", "twin", "measured", "increasing", "greater",
             "zones_in_order"}
    if set(want) - known or not set(want) & (known - {"abs", "rel", "each"}):
        problems.append(f"bad test entry {want}")
    return problems
