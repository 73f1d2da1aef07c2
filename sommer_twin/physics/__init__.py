"""Physical elements of the twin and their compiled kernels.  Imports no ROS."""
from .parameter_set import ParameterError
from .motor import MotorParameters
from .lateral_rotor import LateralRotorParameters
from .cardan_driveline import CardanParameters
from .jeffcott_shaft import JeffcottParameters
from .models import MODELS, get_model

__all__ = [
    "ParameterError", "MotorParameters", "LateralRotorParameters", "CardanParameters",
    "JeffcottParameters", "MODELS", "get_model",
]
