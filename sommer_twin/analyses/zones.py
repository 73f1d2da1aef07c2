"""Speeds a scenario's rotor cannot simply run through, from its own parameters.

One table, :data:`REFERENCE_ANALYSES`, maps each structure's parameter class to the
analysis that gives its reference speeds (no case by model name):

* lateral rotor (Section 3): the critical speeds of the Campbell diagram;
* asymmetric Jeffcott shaft (Sections 5-6): the stability boundaries and, with material
  damping, the permanent-instability threshold (rotating frame / Floquet);
* Cardan driveline (Section 4): omega_n0 and omega_n0 / 2 (Zones B and A).
"""
from __future__ import annotations

from ..physics.cardan_driveline import CardanParameters
from ..physics.jeffcott_shaft import JeffcottParameters
from ..physics.lateral_rotor import LateralRotorParameters

__all__ = ["reference_speeds", "REFERENCE_ANALYSES"]


def _lateral(structure) -> list[tuple[str, float]]:
    from .campbell import critical_speeds

    return [(f"critical {c.mode}", float(c.speed)) for c in critical_speeds(structure)]


def _jeffcott(structure) -> list[tuple[str, float]]:
    from .stability import stability

    res = stability(structure, n_speeds=301)
    out = [(f"boundary {i + 1}", float(b)) for i, b in enumerate(res.boundaries_rad_s)]
    if res.permanent_threshold_rad_s is not None and not any(
            abs(b - res.permanent_threshold_rad_s) < 1e-6 for _, b in out):
        out.append(("permanent threshold", float(res.permanent_threshold_rad_s)))
    return out


def _cardan(structure) -> list[tuple[str, float]]:
    wn = float(structure.natural_frequency)
    return [("omega_n0", wn), ("omega_n0/2", wn / 2)]


#: parameter class -> reference-speed analysis
REFERENCE_ANALYSES = {
    LateralRotorParameters: _lateral,
    JeffcottParameters: _jeffcott,
    CardanParameters: _cardan,
}


def reference_speeds(scenario) -> list[tuple[str, float]]:
    """(label, rad/s) reference lines of ``scenario`` (empty for None)."""
    if scenario is None:
        return []
    return REFERENCE_ANALYSES[type(scenario.structure)](scenario.structure)
