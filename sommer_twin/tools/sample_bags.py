"""The sample bags in ``bags/`` (``sommer-twin bags make``): one run of the twin per kind.

Each recipe runs the node set in one process (:class:`~sommer_twin.nodes.graph.InProcessTwin`)
with an in-process recorder and stops once the recorder holds every published message.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["SAMPLE_BAGS", "make_sample_bag"]


def _ramp_points(rate, top, hold):
    up = top / rate
    return [0.0, 0.0, up, top, up + hold, top, 2 * up + hold, 0.0]


#: name -> (scenario, overrides, motor/rotor node parameters, duration s, description)
SAMPLE_BAGS = {
    "first_kind_lateral": (
        "first_kind_lateral", ["input.command=50.0"], {"voltage_profile": [0.0, 50.0]}, 20.0,
        "coast-up from rest at a 50 V step (above the 44.74 V 1FW escape): through 1BW (48.8 rad/s) "
        "and 1FW (68.9 rad/s)"),
    "first_kind_torsional": (
        "first_kind_torsional", ["drive.kind=motor"],
        {"voltage_profile": _ramp_points(100.0, 4000.0, 10.0), "exchange_rate_hz": 250.0}, 90.0,
        "geared motor ramp 100 V/s to 4 kV, hold 10 s, down at 100 V/s: zones A, B1, B2, C, D "
        "(exchange at 250 Hz to keep the 90 s run under 5 MB; zones shift by < 4 s vs 1 kHz)"),
    "second_kind": (
        "second_kind", [], {"voltage_profile": [0.0, 60.0, 8.0, 60.0, 8.0, 30.0, 11.0, 30.0, 11.0, 90.0]}, 22.0,
        "60 V: capture at the parametric instability (89.6 rad/s); 30 V from 8 s drops the speed below "
        "the band, the step to 90 V at 11 s escapes to 180 rad/s (a step from the captured state alone "
        "does not escape, even at 300 V)"),
    "third_kind_c100": (
        "third_kind_c100", ["input.command=76.0"], {"voltage_profile": [0.0, 76.0]}, 12.0,
        "c = 100, 76 V (just above the 75.9 V threshold): permanent capture near 151.9 rad/s"),
}


def make_sample_bag(name: str, out_dir, domain_id: int | None = None, duration: float | None = None) -> Path:
    """Run the twin in-process for one sample bag and record it into ``out_dir/name``."""
    from ..nodes.recorder_node import RecorderNode
    from ..nodes.graph import InProcessTwin

    scenario, overrides, node_params, dur, _ = SAMPLE_BAGS[name]
    dur = dur if duration is None else duration
    out = Path(out_dir) / name
    if out.exists():
        import shutil

        shutil.rmtree(out)
    holder = []

    def recorder(ctx):
        node = RecorderNode(out=str(out), scenario=scenario, overrides=overrides, context=ctx,
                            compression_level=19)
        holder.append(node)
        return node

    node_params = {**node_params, "stop_time": float(dur)}  # the publish counts freeze at the end
    with InProcessTwin(scenario, overrides, node_parameters=node_params, extra_nodes=[recorder],
                       domain_id=domain_id) as twin:
        twin.run_until(dur)
        if not twin.wait_until_recorded(holder[0].recorder, timeout=60):
            raise RuntimeError(f"sample bag {name}: the recorder did not receive every message within 60 s")
        holder[0].close()
    return out
