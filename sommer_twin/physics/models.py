"""Registry of the structure models (each module's ``MODEL``, see :mod:`.structure`)."""
from __future__ import annotations

from . import cardan_driveline, jeffcott_shaft, lateral_rotor
from .parameter_set import ParameterError
from .structure import StructureModel

__all__ = ["StructureModel", "MODELS", "get_model"]

MODELS: dict[str, StructureModel] = {
    m.name: m for m in (lateral_rotor.MODEL, cardan_driveline.MODEL, jeffcott_shaft.MODEL)
}


def get_model(name: str) -> StructureModel:
    """The model of ``structure.model`` = ``name``; a one-line ParameterError if unknown."""
    try:
        return MODELS[name]
    except KeyError:
        raise ParameterError(
            f"unknown structure.model '{name}' (known: {', '.join(sorted(MODELS))})"
        ) from None
