"""The end of a sweep: ``summary.json`` (one entry per point) and a PNG of the map.

One axis: a curve of the quantity against the axis (escape windows and unstable speed
ranges as bands).  Two axes: a heat map (first axis across, second up).  More axes: no
figure (the table has every point).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa

from .spec import SweepSpec, key_unit

__all__ = ["point_entries", "write_summary", "plot_sweep"]

_OUTCOME_COLOURS = {
    "captured": "#d62728", "escaped": "#2ca02c", "diverged": "#000000", "failed": "#7f7f7f",
    "mixed": "#ff7f0e", "escapes": "#2ca02c", "ok": "#1f77b4",
}


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


def point_entries(spec, table: pa.Table) -> list[dict]:
    """One JSON-ready dict per point: parameters, outcome, figures, wall time, worker, error."""
    out = []
    keys = set(spec.keys)
    for row in table.to_pylist():
        entry = {"point": row.pop("point"), "parameters": {k: row.pop(k) for k in spec.keys}}
        entry.update({k: v for k, v in row.items() if k not in keys})
        out.append(_clean(entry))
    return out


def write_summary(path, spec, table: pa.Table, run_info: dict) -> Path:
    """``summary.json``: the sweep definition, counts, this run's figures and every point."""
    outcomes = table.column("outcome").to_pylist()
    counts = {o: outcomes.count(o) for o in sorted(set(outcomes), key=str)}
    payload = {
        "sweep": {"digest": spec.digest, **spec.to_dict()},
        "points_total": spec.n_points,
        "points_stored": table.num_rows,
        "counts": counts,
        **run_info,
        "points": point_entries(spec, table),
    }
    path = Path(path)
    path.write_text(json.dumps(_clean(payload), indent=1, default=repr))
    return path


def _edges(values: np.ndarray) -> np.ndarray:
    if values.size == 1:
        return np.array([values[0] - 0.5, values[0] + 0.5])
    mid = 0.5 * (values[1:] + values[:-1])
    return np.concatenate([[2 * values[0] - mid[0]], mid, [2 * values[-1] - mid[-1]]])


def _label(scenario, key: str) -> str:
    unit = key_unit(scenario, key)
    return f"{key} [{unit}]" if unit else key


def _scalar(spec: SweepSpec, rows: list[dict]) -> tuple[list, str]:
    q = spec.quantity
    unit = "N·m" if spec.base_scenario().drive is None else "V"
    if q == "mean_speed" or q == "outcome":
        return [r["mean_speed_rad_s"] for r in rows], "mean speed [rad/s]"
    if q == "escape_windows":
        return [r["first_escape"] for r in rows], f"lowest escape from capture [{unit}]"
    if q == "critical_speeds":
        return [r["first_critical_speed_rad_s"] for r in rows], "lowest critical speed [rad/s]"
    return [r["first_boundary_rad_s"] for r in rows], "first stability boundary [rad/s]"


def plot_sweep(path, spec, table: pa.Table, title: str | None = None) -> Path | None:
    """Draw the map (1 or 2 axes) to ``path`` (PNG); return None for 3 or more axes.  A
    study (not a grid) draws its own figure."""
    if not isinstance(spec, SweepSpec):
        return spec.plot(path, table)
    if len(spec.axes) > 2:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    by_point = {r["point"]: r for r in table.to_pylist()}
    points = spec.points()
    rows = [by_point.get(p.index) for p in points]
    blank = {k: None for k in table.column_names}
    rows = [r if r is not None else {**blank, "outcome": "missing"} for r in rows]
    sc = spec.base_scenario()
    unit = sc.command_unit
    fig, ax = plt.subplots(figsize=(8, 5.2))
    q = spec.quantity
    x_axis = spec.axes[0]
    x = np.array(x_axis.values)
    if len(spec.axes) == 1:
        if q in ("outcome", "mean_speed"):
            y = np.array([np.nan if r["mean_speed_rad_s"] is None else r["mean_speed_rad_s"] for r in rows])
            ax.plot(x, y, color="0.6", lw=0.8)
            for outcome in sorted({r["outcome"] for r in rows}):
                sel = [r["outcome"] == outcome for r in rows]
                ax.scatter(x[sel], y[sel], s=18, color=_OUTCOME_COLOURS.get(outcome, "c"), label=outcome, zorder=3)
            ax.set_ylabel("mean speed [rad/s]")
            ax.legend(fontsize=8)
        elif q in ("escape_windows", "stability_boundaries"):
            width = 0.8 * (np.min(np.diff(x)) if x.size > 1 else 1.0)
            if q == "escape_windows":
                lo, hi = spec.command_range
                ax.bar(x, hi - lo, bottom=lo, width=width, color="#f4c7c3", label="captured")
                for xi, r in zip(x, rows):
                    for w in r["escape_windows"] or ():
                        ax.bar(xi, w["high"] - w["low"], bottom=w["low"], width=width, color="#2ca02c")
                    for e in r["edges"] or ():
                        ax.plot([xi - width / 2, xi + width / 2], [e["command"]] * 2, color="k", lw=0.6)
                handles = [Patch(color="#f4c7c3", label="captured"), Patch(color="#2ca02c", label="escapes")]
                ax.set_ylabel(f"step command from rest [{unit}]")
                ax.set_ylim(lo, hi)
            else:
                top = spec.command_range[1] if spec.command_range else None
                for xi, r in zip(x, rows):
                    for iv in r["unstable_intervals"] or ():
                        high = iv["high_rad_s"] if iv["high_rad_s"] is not None else (top or iv["low_rad_s"] * 1.2)
                        ax.bar(xi, high - iv["low_rad_s"], bottom=iv["low_rad_s"], width=width, color="#d62728")
                handles = [Patch(color="#d62728", label="unstable")]
                ax.set_ylabel("spin speed [rad/s]")
            bad = [xi for xi, r in zip(x, rows) if r["outcome"] in ("failed", "diverged", "missing")]
            if bad:
                ax.scatter(bad, [ax.get_ylim()[0]] * len(bad), marker="x", color="k", zorder=4)
                handles.append(plt.Line2D([], [], marker="x", ls="", color="k", label="failed / diverged"))
            ax.legend(handles=handles, fontsize=8, loc="upper left")
        else:  # critical speeds
            modes = sorted({c["mode"] for r in rows for c in (r["critical_speeds"] or ())})
            for m in modes:
                pts = [(xi, c["speed_rad_s"]) for xi, r in zip(x, rows) for c in (r["critical_speeds"] or ())
                       if c["mode"] == m]
                ax.plot(*zip(*pts), marker="o", ms=3, label=m)
            ax.set_ylabel("critical speed [rad/s]")
            ax.legend(fontsize=8)
        ax.set_xlabel(_label(sc, x_axis.key))
    else:
        y_axis = spec.axes[1]
        y = np.array(y_axis.values)
        shape = (x.size, y.size)
        if q == "outcome":
            names = sorted({r["outcome"] for r in rows})
            codes = np.array([names.index(r["outcome"]) for r in rows], float).reshape(shape)
            cmap = ListedColormap([_OUTCOME_COLOURS.get(n, "c") for n in names])
            ax.pcolormesh(_edges(x), _edges(y), codes.T, cmap=cmap, vmin=-0.5, vmax=len(names) - 0.5)
            ax.legend(handles=[Patch(color=_OUTCOME_COLOURS.get(n, "c"), label=n) for n in names], fontsize=8,
                      loc="upper left", bbox_to_anchor=(1.01, 1.0))
        else:
            values, label = _scalar(spec, rows)
            grid = np.array([np.nan if v is None else v for v in values], float).reshape(shape)
            mesh = ax.pcolormesh(_edges(x), _edges(y), grid.T, cmap="viridis")
            fig.colorbar(mesh, ax=ax, label=label)
            if q == "escape_windows" and x.size * y.size <= 400:
                for i, xi in enumerate(x):
                    for j, yj in enumerate(y):
                        n = rows[i * y.size + j]["n_windows"]
                        if n is not None and n > 1:
                            ax.text(xi, yj, f"{n}", ha="center", va="center", fontsize=7, color="w")
        ax.set_xlabel(_label(sc, x_axis.key))
        ax.set_ylabel(_label(sc, y_axis.key))
    ax.grid(alpha=0.3)
    ax.set_title(title or f"{sc.name}: {q.replace('_', ' ')} ({spec.n_points} points)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
