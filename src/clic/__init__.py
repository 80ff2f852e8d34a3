"""clic: composite-learning impedance control of robots on top of Pinocchio."""

from .errors import (
    AssemblyError,
    ClicError,
    ClosureError,
    FactorisationError,
    FrameNotFoundError,
    InvalidGainError,
    NativeUnavailableError,
    NonFiniteError,
    OptionalDependencyError,
    ShapeError,
    UrdfError,
    UrdfNotFoundError,
)
from .model.description import Robot, load_robot
from .model.regressor import BaseParameters, Parametrisation
from .model.urdf import known_robots

__all__ = [
    "AssemblyError",
    "BaseParameters",
    "ClicError",
    "ClosureError",
    "FactorisationError",
    "FrameNotFoundError",
    "InvalidGainError",
    "NativeUnavailableError",
    "NonFiniteError",
    "OptionalDependencyError",
    "Parametrisation",
    "Robot",
    "ShapeError",
    "UrdfError",
    "UrdfNotFoundError",
    "known_robots",
    "load_robot",
]

__version__ = "0.1.0"
