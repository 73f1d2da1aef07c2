"""``sommer-twin warm`` (run by ``make``): compile every kernel and fill the plan caches once.

A node's first start on a cold cache spends its first seconds compiling: numba compiles
the RK4 stepping kernels, the detector's evidence kernels and the stability kernels on
first use (15-20 s of CPU on this kind of machine, per process that needs them), and the
supervisor scans the model's transients for its escape plan tables.  Both results are
kept on disk -- the machine code in numba's cache (the package's ``__pycache__`` folders
if writable, else ``NUMBA_CACHE_DIR`` or the user-wide cache), the plan tables in
:func:`~sommer_twin.supervision.planning.cache_dir` -- so doing it once, at install,
lets every later process start warm: the demo's five nodes are stepping seconds after
they start instead of after the slowest one has compiled.

What is warmed, for every scenario shipped in ``config/`` (and the Cardan line's geared
motor, ``drive.kind=motor``): the monolithic kernel (:func:`~sommer_twin.simulation.
transient.simulate`), the co-simulation steppers the motor and rotor nodes run, in both
couplings (:func:`~sommer_twin.cosim.run.cosimulate`; the armature coupling's kernels are
one per structure and drive kind), the detector and its vibration-free twin
(a short ROS-free supervised loop, :func:`~sommer_twin.supervision.harness.run_open_loop`),
the zone prediction and the supervisor's plan tables with the node's default settings
(:meth:`~sommer_twin.supervision.supervisor.Supervisor.prepare`); then the five nodes
themselves, for a second of Section 5 in one private process graph: what they decode
from their messages reaches the kernels in array layouts of its own.  Kernels are compiled
once (they dispatch on a model id, so the first scenario compiles them for all); each
scenario then costs its plan scans.  A second run finds everything cached and takes a
few seconds.
"""
from __future__ import annotations

import sys
import time

__all__ = ["warm", "WARMED"]

#: (scenario, overrides): what the nodes and the demo run out of the box
WARMED = (
    ("second_kind", ()),           # the demo's: first, so a short warm still serves it
    ("second_kind_kappa04", ()),
    ("third_kind", ()),
    ("third_kind_c100", ()),
    ("first_kind_lateral", ()),
    ("first_kind_torsional", ()),
    ("first_kind_torsional", ("drive.kind=motor",)),
)


def _warm_one(name: str, overrides, out) -> tuple[float, float]:
    """Compile what one scenario needs and fill its plan tables; returns (kernels s, plans s)."""
    from ..cosim.run import cosimulate
    from ..cosim.steppers import COUPLINGS
    from ..simulation.scenario import load_scenario
    from ..simulation.transient import simulate
    from ..supervision.harness import run_open_loop
    from ..supervision.supervisor import Supervisor, supervisor_settings

    sc = load_scenario(name, list(overrides))
    t0 = time.perf_counter()
    simulate(sc, sc.command, duration=0.01)
    for coupling in COUPLINGS:  # the armature coupling's kernels (the default), and the torque extrapolation's
        cosimulate(sc, sc.command, duration=0.01, coupling=coupling)
    run_open_loop(sc, [0.0, sc.command], duration=0.1)
    t1 = time.perf_counter()
    Supervisor(sc, supervisor_settings(sc)).prepare()
    return t1 - t0, time.perf_counter() - t1


def _warm_nodes(out) -> float:
    """The five nodes in one private process graph for 1 s of Section 5 with a target: the
    nodes' own paths (messages decoded into the detector's blocks, the supervisor's status
    codecs) compile array layouts of their own that the plain loops above do not.  Returns s."""
    from ..nodes.graph import InProcessTwin

    t0 = time.perf_counter()
    with InProcessTwin("second_kind", node_parameters={"speed_target": 130.0}, supervised=True,
                       private=True) as twin:
        twin.run_until(1.0, timeout=300.0)
    return time.perf_counter() - t0


def warm(names=None, out=sys.stdout, nodes: bool = True) -> int:
    """Warm the kernels and plan tables of ``names`` ((scenario, overrides) pairs; default
    :data:`WARMED`), printing one line per scenario; returns 0."""
    cases = tuple(names) if names is not None else WARMED

    def say(text):
        print(text, file=out, flush=True)

    say("sommer_twin: compiling the numba kernels and computing the supervisor's plan tables "
        "(once per install; later processes start warm)")
    start = time.perf_counter()
    import numba  # noqa: F401  (its import is part of what a first process pays)

    from ..supervision.planning import cache_dir
    for name, overrides in cases:
        label = name + "".join(f" {o}" for o in overrides)
        kernels, plans = _warm_one(name, overrides, out)
        say(f"  {label:<38s} kernels {kernels:5.1f} s, plan tables {plans:5.1f} s")
    if nodes:
        say(f"  {'the node set (one private process)':<38s} {_warm_nodes(out):5.1f} s")
    say(f"sommer_twin: warm in {time.perf_counter() - start:.0f} s (plan tables in {cache_dir()})")
    return 0


def main(argv=None) -> int:  # pragma: no cover - python -m sommer_twin.tools.warm
    return warm()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
