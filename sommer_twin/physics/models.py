"""Registry of the structure models (each module's ``MODEL``, see :mod:`.structure`).

It also binds each model's compiled kernels (:mod:`.integrator`, which is built on the
model modules): ``structure`` -> model modules -> ``integrator`` -> ``models``, no
module importing one that imports it.  The package imports this module, so every
model reached through ``sommer_twin.physics`` has its kernels.
"""
from __future__ import annotations

from . import cardan_driveline, jeffcott_shaft, lateral_rotor
from .integrator import kernels_for
from .parameter_set import ParameterError
from .structure import StructureModel

__all__ = ["StructureModel", "MODELS", "get_model"]

MODELS: dict[str, StructureModel] = {}
for _module in (lateral_rotor, cardan_driveline, jeffcott_shaft):
    _model = _module.MODEL
    _model.bind_kernels(kernels_for(_module, _model.n_states, _model.spin_index))
    MODELS[_model.name] = _model
del _module, _model


def get_model(name: str) -> StructureModel:
    """The model of ``structure.model`` = ``name``; a one-line ParameterError if unknown."""
    try:
        return MODELS[name]
    except KeyError:
        raise ParameterError(
            f"unknown structure.model '{name}' (known: {', '.join(sorted(MODELS))})"
        ) from None
