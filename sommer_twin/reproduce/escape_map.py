"""A map the chapter never drew: Section 5 escape windows against external damping.

For the asymmetric Jeffcott shaft of Section 5 (Table 4, Table 5 motor, disc impulse
1 kg·m/s) every step voltage from rest between 55 and 120 V is classified captured or
escaped, for external damping c from 40 to 120 N·s/m, through the sweep machinery
(:mod:`sommer_twin.sweep`: one Dask task per c, every captured/escaped edge bisected).
The chapter gives one number of this map, the escape at 83.1 V for c = 60 N·s/m; the
map shows that the escape set is in general not an interval.

The range starts at 55 V because below ~50 V the capture rule (mean speed < 0.9 V/k_m)
no longer calls a run stuck at the 89.7-90 rad/s zone edge "captured" (V/k_m = 100
rad/s at 50 V): an edge there would be the rule's, not the rotor's.  The scan spacing
(0.5 V) is the map's resolution; narrower windows can be missed.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from ..simulation.scenario import load_scenario
from ..simulation.transient import simulate
from .report import Check

__all__ = ["escape_map_checks", "escape_map"]

RANGE = (55.0, 120.0)  # V


def escape_map(out_dir: Path, quick: bool = False, workers: int = 2):
    """Run the map; return (spec, table, run).  ``quick``: c = 60, 80, 100 and 20 s
    transients (5 s summary window: the same edges as 60 s / 10 s to 0.01 V on the full
    map); full: c = 40, 45, ..., 120 with the scenario's 60 s transients."""
    from ..sweep import SweepSpec, read_results, run_sweep

    grid = ["structure.external_damping=60:100:3"] if quick else ["structure.external_damping=40:120:17"]
    overrides = ["simulation.duration=20", "simulation.summary_window=5"] if quick else []
    spec = SweepSpec.create("second_kind", grid, "escape_windows", overrides=overrides, command_range=RANGE,
                            scan_points=131, tolerance=0.05 if quick else 0.01)
    sweep_dir = Path(out_dir) / ("escape_map_quick" if quick else "escape_map")
    shutil.rmtree(sweep_dir, ignore_errors=True)  # always recomputed: the code may have changed
    run = run_sweep(spec, sweep_dir, workers=workers if workers > 1 else 0, progress=False)
    return spec, read_results(sweep_dir), run


def _top_edge(row):
    """The escape edge above which every step in the range escapes (None if none)."""
    edges = row["edges"] or []
    if edges and edges[-1]["escapes_above"]:
        return edges[-1]["command"]
    return None


def _v(value) -> str:
    return "none" if value is None else f"{value:.2f}"


def escape_map_checks(out_dir: Path, quick: bool = False, workers: int = 2) -> list[Check]:
    """Report rows of the escape-window map (Section 5, c from 40 to 120 N·s/m)."""
    spec, table, run = escape_map(out_dir, quick=quick, workers=workers)
    rows = {r["structure.external_damping"]: r for r in table.to_pylist()}
    figure = f"{run.out_dir.name}/{run.figure.name}" if run.figure else ""
    tol = spec.tolerance
    checks = []

    c60 = rows[60.0]
    top60 = _top_edge(c60)
    checks.append(Check("s5_map_c60_escape", "5.4", "escape-window map: c = 60 edge above which every step escapes",
                        83.1, None if top60 is None else round(top60, 3), 0.1,
                        top60 is not None and abs(top60 - 83.1) <= 0.1, "V", figure=figure,
                        note=f"{run.points_total} damping values through the sweep machinery ({run.mode}), "
                             f"{RANGE[0]:g}-{RANGE[1]:g} V scanned at 0.5 V, edges bisected to {tol:g} V."))

    tops = [(c, _top_edge(rows[c])) for c in sorted(rows)]
    # up to c = 100 N·s/m the edge falls; above it stays at 71.8-72.6 V without a trend
    up_to_100 = [(c, v) for c, v in tops if c <= 100.0]
    falling = all(a[1] is not None and b[1] is not None and b[1] <= a[1] + tol for a, b in zip(up_to_100, up_to_100[1:]))
    above = [v for c, v in tops if c >= 100.0 and v is not None]
    plateau = f"; c >= 100: {min(above):.2f}-{max(above):.2f} V" if len(above) > 1 else ""
    checks.append(Check("s5_map_escape_vs_damping", "5.4 (map)",
                        "that edge falls as external damping c grows to 100 N·s/m",
                        "not drawn", f"{_v(up_to_100[0][1])} V at c = {up_to_100[0][0]:g} -> {_v(up_to_100[-1][1])} V at "
                        f"c = {up_to_100[-1][0]:g}{plateau}", "monotone", falling, figure=figure,
                        note="; ".join(f"c = {c:g}: {_v(v)} V" for c, v in tops)))

    several = [c for c in sorted(rows) if rows[c]["n_windows"] >= 2]
    c80 = rows[80.0]
    e80 = [e["command"] for e in c80["edges"] or []]
    issue = [73.75, 75.55, 81.40]  # issue 12, measured at 0.1 V: 73.8-75.5 escape, 75.6-81.3 captured
    ok80 = len(e80) == 3 and all(abs(a - b) <= 0.1 for a, b in zip(e80, issue))
    windows80 = ", ".join(f"{w['low']:.2f}-{w['high']:.2f}{'+' if w['open_high'] else ''}"
                          for w in c80["escape_windows"] or [])
    checks.append(Check("s5_map_c80_windows", "5.4 (map)", "c = 80: escape windows (V) - the escape set is no interval",
                        "not drawn (issue 12: 73.8-75.5, >= 81.4)", windows80, "0.1 V", ok80, figure=figure,
                        note="damping values with two or more escape windows in the range: "
                             + (", ".join(f"{c:g}" for c in several) or "none") + " N·s/m"))

    # a window below the chapter's threshold at c = 60: converged at half the step?
    inner = [w for w in c60["escape_windows"] or [] if not w["open_high"]]
    if inner:
        w = inner[0]
        sc = load_scenario("second_kind", spec.overrides)
        dt = sc.settings.time_step / 2
        probes = [(w["low"] - 0.1, True), (0.5 * (w["low"] + w["high"]), False), (w["high"] + 0.1, True)]
        got = [simulate(sc, v, time_step=dt).summary().captured for v, _ in probes]
        ok = got == [cap for _, cap in probes]
        checks.append(Check("s5_map_c60_inner_window", "5.4 (map)",
                            f"c = 60: escapes also in a window below the threshold (unchanged at dt = {dt:g} s)",
                            "captured 45-83.0 V", f"escapes {w['low']:.2f}-{w['high']:.2f} V", "same at dt/2", ok,
                            figure=figure,
                            note="The chapter reports capture for steps up to 83.0 V; between its sampled voltages "
                                 "the twin finds a narrow escaping window (checked at half the step)."))
    return checks
