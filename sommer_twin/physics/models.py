"""Registry of structure models: names, state layout and their compiled kernels."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from types import ModuleType

from . import cardan_driveline, jeffcott_shaft, lateral_rotor
from .integrator import Kernels, kernels_for

__all__ = ["StructureModel", "MODELS", "get_model"]


@dataclass(frozen=True)
class StructureModel:
    """One structure model: its module, parameter class and state layout."""

    name: str
    module: ModuleType
    parameters: type
    #: index of the speed the chapter reports (output shaft for the Cardan line)
    reported_speed_index: int

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.module.STATE_NAMES

    @property
    def n_states(self) -> int:
        return len(self.module.STATE_NAMES)

    @property
    def spin_index(self) -> int:
        return self.module.SPIN_INDEX

    @property
    def whirl_names(self) -> tuple[str, ...]:
        return self.module.WHIRL_NAMES

    @property
    def whirl_index(self) -> tuple[int, ...]:
        return self.module.WHIRL_INDEX

    @property
    def spin_joints(self) -> tuple[str, ...]:
        return self.module.SPIN_JOINTS

    @cached_property
    def kernels(self) -> Kernels:
        """``Kernels(run, advance_structure, advance_motor)``: compiled on first use, or
        loaded from numba's disk cache (see :mod:`sommer_twin.physics.integrator`)."""
        return kernels_for(self.module, self.n_states, self.spin_index)

    def __hash__(self):
        return hash(self.name)


MODELS = {
    "lateral_rotor": StructureModel("lateral_rotor", lateral_rotor, lateral_rotor.LateralRotorParameters, 9),
    "cardan_driveline": StructureModel(
        "cardan_driveline", cardan_driveline, cardan_driveline.CardanParameters,
        cardan_driveline.OUTPUT_SPEED_INDEX,
    ),
    "jeffcott_shaft": StructureModel("jeffcott_shaft", jeffcott_shaft, jeffcott_shaft.JeffcottParameters, 5),
}


def get_model(name: str) -> StructureModel:
    from .parameter_set import ParameterError

    try:
        return MODELS[name]
    except KeyError:
        raise ParameterError(
            f"unknown structure.model '{name}' (known: {', '.join(sorted(MODELS))})"
        ) from None
