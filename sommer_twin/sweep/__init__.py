"""Parameter sweeps on Dask: outcome, escape-window and analysis maps (no ROS).

A sweep is a grid over dotted scenario keys (``--grid KEY=START:STOP:N``, one or more
axes), one quantity computed at every point, and a result directory:

* :mod:`.spec` -- :class:`SweepSpec`, validated before anything runs;
* :mod:`.tasks` -- :func:`evaluate_point`, the task a worker runs, and the row schema;
* :mod:`.store` -- Parquet parts streamed as points finish, ``--resume``;
* :mod:`.runner` -- :func:`run_sweep`: serial, embedded ``LocalCluster`` or any cluster;
* :mod:`.report` -- ``summary.json`` and the PNG;
* :mod:`.cli` -- ``sommer-twin sweep``.

Imports only numpy, dask/distributed, pyarrow, matplotlib and the twin's physics,
simulation and analyses layers.  Names are loaded lazily, so ``sommer-twin`` commands
other than ``sweep`` import neither Dask nor pyarrow.
"""
from .. import lazy_exports

_EXPORTS = {
    "spec": ("SweepSpec", "GridAxis", "SweepPoint", "QUANTITIES", "parse_grid", "parse_range"),
    "tasks": ("evaluate_point", "row_schema"),
    "store": ("ResultStore", "read_results"),
    "runner": ("run_sweep", "SweepRun"),
    "report": ("plot_sweep", "write_summary"),
}
_MODULE_OF, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_MODULE_OF)
