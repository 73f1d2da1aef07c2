"""One grid point: the function a Dask worker (or the serial loop) runs, and its row.

:func:`evaluate_point` never raises for a problem of the point itself: a diverging
transient is stored with ``outcome = "diverged"`` and the reason in ``error``; any
other exception as ``outcome = "failed"`` with ``"ExceptionType: message"``.  The row's
figures are a pure function of (spec, point), so a point gives the same values
wherever it runs; only ``wall_time_s`` and ``worker`` differ.

A sweep is a :class:`~.spec.SweepSpec` (a grid over scenario keys, one of
:data:`~.spec.QUANTITIES` per point) or a *study*: any object, made by a layer above,
whose points are not a grid -- a population of plants supervised to targets
(:mod:`sommer_twin.supervision.population`) -- and which says itself what its rows hold
and how a point is computed.  The runner, the store and the report need of a study:

* ``quantity`` (str), ``digest`` (str: what decides the results), ``to_dict()``,
  ``n_points``, ``points()`` (:class:`~.spec.SweepPoint` each), ``keys`` (the columns that
  say which point a row is) and ``point_overrides(point)`` (their values);
* ``key_columns()`` and ``figure_columns()``: (name, Arrow type) of those columns and of
  the figures;
* ``compute(point)``: the row's ``outcome`` and figures (it may raise: the row is then
  stored as failed, as a grid point's);
* ``point_cost_s(point)``: s one point takes here, estimated (it may warm caches the
  workers then load);
* ``plot(path, table)``: its figure (or None).

The study's object travels to the workers with each task, so it must pickle and carry
values, not files.
"""
from __future__ import annotations

import math
import os
import socket
import time

import pyarrow as pa

from ..physics.parameter_set import ParameterError
from ..simulation.threshold import TransientDiverged, escape_windows
from ..simulation.transient import simulate
from .spec import SweepPoint, SweepSpec

__all__ = ["evaluate_point", "evaluate_points", "row_schema", "failed_row", "OUTCOMES", "FIGURE_COLUMNS", "is_grid",
           "figure_columns"]

#: outcome values: transients; escape_windows; analyses; any quantity
OUTCOMES = ("captured", "escaped", "diverged", "mixed", "escapes", "ok", "failed")

_EDGE = pa.struct([("command", pa.float64()), ("escapes_above", pa.bool_()),
                   ("lower", pa.float64()), ("upper", pa.float64())])
_WINDOW = pa.struct([("low", pa.float64()), ("high", pa.float64()),
                     ("open_low", pa.bool_()), ("open_high", pa.bool_())])
_INTERVAL = pa.struct([("low_rad_s", pa.float64()), ("high_rad_s", pa.float64())])
_CRITICAL = pa.struct([("mode", pa.string()), ("speed_rad_s", pa.float64())])

_TRANSIENT = [
    ("command", pa.float64()),  # V (N·m for a torque drive)
    ("mean_speed_rad_s", pa.float64()),
    ("speed_ratio", pa.float64()),
    ("whirl_amplitude", pa.float64()),  # m (rad for the Cardan twist)
    ("peak_whirl", pa.float64()),
    ("escape_time_s", pa.float64()),
]
#: quantity -> its figure columns (name, Arrow type)
FIGURE_COLUMNS = {
    "outcome": _TRANSIENT,
    "mean_speed": _TRANSIENT,
    "escape_windows": [
        ("first_escape", pa.float64()),  # lowest captured-below / escapes-above edge, V or N·m
        ("n_windows", pa.int32()),
        ("edges", pa.list_(_EDGE)),
        ("escape_windows", pa.list_(_WINDOW)),
        ("n_transients", pa.int32()),
    ],
    "critical_speeds": [
        ("first_critical_speed_rad_s", pa.float64()),
        ("critical_speeds", pa.list_(_CRITICAL)),
    ],
    "stability_boundaries": [
        ("first_boundary_rad_s", pa.float64()),
        ("boundaries_rad_s", pa.list_(pa.float64())),
        ("unstable_intervals", pa.list_(_INTERVAL)),
        ("permanent_threshold_rad_s", pa.float64()),
    ],
}


def is_grid(spec) -> bool:
    """Is ``spec`` a grid over scenario keys (a :class:`SweepSpec`), rather than a study?"""
    return isinstance(spec, SweepSpec)


def figure_columns(spec) -> list:
    """(name, Arrow type) of the figures of ``spec``'s rows (a grid's quantity's, or a study's own)."""
    return FIGURE_COLUMNS[spec.quantity] if is_grid(spec) else list(spec.figure_columns())


def row_schema(spec) -> pa.Schema:
    """Arrow schema of one sweep's rows: point, axes (a study's key columns), outcome,
    figures, wall time, worker, error."""
    fields = [pa.field("point", pa.int64())]
    keys = [(k, pa.float64()) for k in spec.keys] if is_grid(spec) else list(spec.key_columns())
    fields += [pa.field(k, typ) for k, typ in keys]
    fields += [pa.field("outcome", pa.string())]
    fields += [pa.field(name, typ) for name, typ in figure_columns(spec)]
    fields += [pa.field("wall_time_s", pa.float64()), pa.field("worker", pa.string()),
               pa.field("error", pa.string())]
    return pa.schema(fields)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{socket.gethostname()}:{os.getpid()}"


def _finite_or_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _transient(spec: SweepSpec, scenario) -> dict:
    s = simulate(scenario).summary()
    outcome = "diverged" if s.diverged else ("captured" if s.captured else "escaped")
    return {
        "outcome": outcome, "command": s.final_command, "mean_speed_rad_s": _finite_or_none(s.mean_speed),
        "speed_ratio": _finite_or_none(s.speed_ratio), "whirl_amplitude": _finite_or_none(s.whirl_amplitude),
        "peak_whirl": _finite_or_none(s.peak_whirl), "escape_time_s": s.escape_time,
        "error": s.message if s.diverged else None,
    }


def _escape_windows(spec: SweepSpec, scenario) -> dict:
    lo, hi = spec.command_range
    w = escape_windows(scenario, lo, hi, n_scan=spec.scan_points, tol=spec.tolerance)
    captured = [t.captured for t in w.trials]
    outcome = "mixed" if w.edges else ("captured" if all(captured) else "escapes")
    thresholds = w.thresholds
    return {
        "outcome": outcome,
        "first_escape": thresholds[0] if thresholds else None,
        "n_windows": len(w.windows),
        "edges": [{"command": e.command, "escapes_above": e.escapes_above,
                   "lower": e.lower.command, "upper": e.upper.command} for e in w.edges],
        "escape_windows": [w_.to_dict() for w_ in w.windows],
        "n_transients": len(w.trials),
    }


def _critical_speeds(spec: SweepSpec, scenario) -> dict:
    import numpy as np

    from ..analyses.campbell import critical_speeds

    speeds = None if spec.command_range is None else np.linspace(*spec.command_range, 801)
    cs = critical_speeds(scenario.structure, speeds=speeds)
    return {"outcome": "ok", "first_critical_speed_rad_s": cs[0].speed if cs else None,
            "critical_speeds": [{"mode": c.mode, "speed_rad_s": float(c.speed)} for c in cs]}


def _stability_boundaries(spec: SweepSpec, scenario) -> dict:
    from ..analyses.stability import stability

    lo, hi = spec.command_range if spec.command_range else (None, None)
    r = stability(scenario.structure, speed_min=lo, speed_max=hi, method="rotating", scenario=scenario.name)
    b = [float(x) for x in r.boundaries_rad_s]
    return {"outcome": "ok", "first_boundary_rad_s": b[0] if b else None, "boundaries_rad_s": b,
            "unstable_intervals": [{"low_rad_s": float(a), "high_rad_s": None if c is None else float(c)}
                                   for a, c in r.unstable_intervals_rad_s],
            "permanent_threshold_rad_s": r.permanent_threshold_rad_s}


_QUANTITY = {
    "outcome": _transient,
    "mean_speed": _transient,
    "escape_windows": _escape_windows,
    "critical_speeds": _critical_speeds,
    "stability_boundaries": _stability_boundaries,
}


def _empty_row(spec, point: SweepPoint) -> dict:
    row = {"point": point.index}
    row.update(spec.point_overrides(point))
    row["outcome"] = None
    row.update({name: None for name, _ in figure_columns(spec)})
    row.update(wall_time_s=None, worker=None, error=None)
    return row


def failed_row(spec, point: SweepPoint, reason: str, worker: str = "") -> dict:
    """The row of a point whose task itself failed (e.g. its worker kept dying)."""
    row = _empty_row(spec, point)
    row.update(outcome="failed", error=reason, worker=worker or None)
    return row


def evaluate_point(spec, point: SweepPoint) -> dict:
    """Compute ``spec.quantity`` at one grid point (or a study's point); return its row
    (see :func:`row_schema`)."""
    start = time.perf_counter()
    row = _empty_row(spec, point)
    try:
        if is_grid(spec):
            row.update(_QUANTITY[spec.quantity](spec, spec.scenario_at(point)))
        else:
            row.update(spec.compute(point))
    except TransientDiverged as exc:
        row.update(outcome="diverged", error=str(exc))
    except ParameterError as exc:
        row.update(outcome="failed", error=f"ParameterError: {exc}")
    except Exception as exc:  # a failing point is stored with its reason, the sweep goes on
        row.update(outcome="failed", error=f"{type(exc).__name__}: {exc}")
    row["wall_time_s"] = time.perf_counter() - start
    row["worker"] = _worker_name()
    return row


def evaluate_points(spec, points) -> list[dict]:
    """:func:`evaluate_point` for each of ``points`` (one Dask task of several cheap points)."""
    return [evaluate_point(spec, p) for p in points]
