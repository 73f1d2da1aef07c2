"""The sample bags in ``bags/`` (``sommer-twin bags make``): one run of the twin per kind.

Each recipe runs the node set in one process (:class:`~sommer_twin.nodes.graph.InProcessTwin`)
at the nodes' default rates (the armature coupling at 250 Hz, the state topics at every
exchange, ``/clock`` at 50 Hz) with an in-process recorder and stops once the recorder holds
every published message.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["SAMPLE_BAGS", "make_sample_bag"]


def _ramp_points(rate, top, hold):
    up = top / rate
    return [0.0, 0.0, up, top, up + hold, top, 2 * up + hold, 0.0]


@dataclass(frozen=True)
class SampleBag:
    """One sample bag's recipe: scenario, node parameters (SI), simulated duration (s)."""

    scenario: str
    overrides: tuple
    node_parameters: dict
    duration: float
    description: str


#: every sample bag runs the five-node graph: the detector's capture state is in each
#: (the supervisor stays idle unless the recipe gives it a ``speed_target``)
SAMPLE_BAGS = {
    "first_kind_lateral": SampleBag(
        "first_kind_lateral", ("input.command=50.0",), {"voltage_profile": [0.0, 50.0]}, 20.0,
        "coast-up from rest at a 50 V step (above the 44.74 V 1FW escape): through 1BW (48.8 rad/s) "
        "and 1FW (68.9 rad/s)"),
    "first_kind_torsional": SampleBag(
        "first_kind_torsional", ("drive.kind=motor",),
        {"voltage_profile": _ramp_points(100.0, 4000.0, 10.0)}, 90.0,
        "geared motor ramp 100 V/s to 4 kV, hold 10 s, down at 100 V/s: zones A, B1, B2, C, D"),
    "second_kind": SampleBag(
        "second_kind", (), {"voltage_profile": [0.0, 60.0, 8.0, 60.0, 8.0, 30.0, 11.0, 30.0, 11.0, 90.0]}, 22.0,
        "60 V: capture at the parametric instability (89.6 rad/s); 30 V from 8 s drops the speed below "
        "the band, the step to 90 V at 11 s escapes to 180 rad/s (a step from the captured state alone "
        "does not escape, even at 300 V)"),
    "third_kind_c100": SampleBag(
        "third_kind_c100", ("input.command=76.0",), {"voltage_profile": [0.0, 76.0]}, 12.0,
        "c = 100, 76 V (just above the 75.9 V threshold): permanent capture near 151.9 rad/s"),
    "supervised_second_kind": SampleBag(
        "second_kind", (), {"voltage_profile": [0.0, 60.0], "speed_target": 130.0, "speed_target_time": 8.0}, 20.0,
        "60 V: capture at the parametric instability; at 8 s the supervisor is given 130 rad/s: it dips "
        "below the zone, boosts to 87.3 V, dwells and descends to 65 V, holding 130 rad/s"),
}


def make_sample_bag(name: str, out_dir, domain_id: int | None = None, duration: float | None = None) -> Path:
    """Run the twin in-process for one sample bag and record it into ``out_dir/name``."""
    from ..nodes.recorder_node import RecorderNode
    from ..nodes.graph import InProcessTwin

    bag = SAMPLE_BAGS[name]
    dur = bag.duration if duration is None else duration
    out = Path(out_dir) / name
    if out.exists():
        import shutil

        shutil.rmtree(out)
    holder = []

    def recorder(ctx):
        # zstd 19 in 2 s chunks: the sample bags are small, crash safety does not matter here
        node = RecorderNode(out=str(out), scenario=bag.scenario, overrides=list(bag.overrides), context=ctx,
                            compression_level=19, chunk_interval=2.0)
        holder.append(node)
        return node

    # the publish counts freeze at the stop time; a detector slowed by a loaded machine must not
    # look stale to the supervisor (wall clock) and put a load artefact into a sample bag
    node_params = {**bag.node_parameters, "stop_time": float(dur), "detector_timeout": 60.0}
    with InProcessTwin(bag.scenario, list(bag.overrides), node_parameters=node_params, extra_nodes=[recorder],
                       domain_id=domain_id, supervised=True, private=domain_id is None) as twin:
        twin.run_until(dur)
        # the detector and supervisor finish the last control period after the rotor does
        period = twin.detector.period_n
        last = int(round(dur / twin.motor.clock_grid.step)) // period * period
        twin.spin_until(lambda: twin.supervisor.seat.ticked_k >= last, 30)
        if not twin.wait_until_recorded(holder[0].recorder, timeout=60):
            raise RuntimeError(f"sample bag {name}: the recorder did not receive every message within 60 s")
        holder[0].close()
    return out
