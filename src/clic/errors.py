"""Exceptions raised by clic.

Every error derives from :class:`ClicError` and from the built-in exception a caller would
naturally catch (``ValueError`` for bad values, ``FileNotFoundError`` for missing files, ...),
so ``except ValueError`` keeps working. Messages name the problem and the fix.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "AssemblyError",
    "ClicError",
    "ClosureError",
    "FactorisationError",
    "FrameNotFoundError",
    "InvalidGainError",
    "NativeUnavailableError",
    "NonFiniteError",
    "OptionalDependencyError",
    "OutputPathError",
    "ResultFileError",
    "ShapeError",
    "SimulationError",
    "SingularInertiaError",
    "UrdfError",
    "UrdfNotFoundError",
]


class ClicError(Exception):
    """Base class of every error raised by clic."""


class UrdfNotFoundError(ClicError, FileNotFoundError):
    """A URDF file or robot name could not be found."""


class UrdfError(ClicError, ValueError):
    """A URDF file is malformed, unsafe, or describes something clic does not support."""


class ClosureError(ClicError, ValueError):
    """A loop-closure constraint is ill-defined (unknown link, unknown type, ...)."""


class AssemblyError(ClosureError):
    """The loop closures cannot be satisfied (the mechanism cannot be assembled)."""


class FrameNotFoundError(ClicError, KeyError):
    """An unknown frame name was requested; the message lists the known frames."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ShapeError(ClicError, ValueError):
    """An array has the wrong shape."""


class NonFiniteError(ClicError, ValueError):
    """An array holds NaN or infinity."""


class InvalidGainError(ClicError, ValueError):
    """A gain or model parameter is out of its admissible range."""


class FactorisationError(ClicError, ValueError):
    """An impedance profile has no real factorisation (s + l1)(s + l2)."""


class SingularInertiaError(ClicError, np.linalg.LinAlgError):
    """The reduced inertia matrix M(q) is singular: forward dynamics has no solution."""


class ResultFileError(ClicError, ValueError):
    """A result file is not a readable clic result (truncated, corrupt, another schema)."""


class SimulationError(ClicError, RuntimeError):
    """A closed-loop simulation diverged (non-finite state) or left the workspace."""


class OutputPathError(ClicError, OSError):
    """An output path cannot be written (a folder where a file is meant, read-only, ...)."""


class OptionalDependencyError(ClicError, ImportError):
    """An optional dependency is missing; the message names the pip command."""


class NativeUnavailableError(ClicError, RuntimeError):
    """The compiled kernel cannot be built or loaded here (no compiler, no headers)."""
