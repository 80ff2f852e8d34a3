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
    "ClicWarning",
    "ClosureError",
    "FactorisationError",
    "FloatingBaseWarning",
    "FrameNotFoundError",
    "InvalidArgumentError",
    "InvalidGainError",
    "NativeUnavailableError",
    "NonFiniteError",
    "OptionalDependencyError",
    "OutputPathError",
    "ResultFileError",
    "ShapeError",
    "SimulationError",
    "SingularInertiaError",
    "StudyError",
    "UrdfError",
    "UnknownNameError",
    "UrdfNotFoundError",
]


class ClicError(Exception):
    """Base class of every error raised by clic."""


class ClicWarning(UserWarning):
    """Base class of the warnings clic gives (the programs print them as one line each)."""


class BranchWarning(ClicWarning):
    """Another engine's closed chain left the assembly branch clic's closure solves for."""


class FloatingBaseWarning(ClicWarning):
    """A robot that looks floating-base (legged, mobile) is loaded fixed-base, as clic does."""


class UrdfNotFoundError(ClicError, FileNotFoundError):
    """A URDF file or robot name could not be found."""


class UrdfError(ClicError, ValueError):
    """A URDF file is malformed, unsafe, or describes something clic does not support."""


class ClosureError(ClicError, ValueError):
    """A loop-closure constraint is ill-defined (unknown link, unknown type, ...)."""


class AssemblyError(ClosureError):
    """The loop closures cannot be satisfied (the mechanism cannot be assembled)."""


class InvalidArgumentError(ClicError, ValueError):
    """A bad argument: of the wrong type or shape, out of its range, an unknown name."""


class ShapeError(InvalidArgumentError):
    """An array has the wrong shape."""


class NonFiniteError(ClicError, ValueError):
    """An array holds NaN or infinity (an input, or a result that overflowed)."""


class InvalidGainError(InvalidArgumentError):
    """A gain, a setting or a model parameter is out of its admissible range or type."""


class UnknownNameError(InvalidArgumentError, KeyError):
    """An unknown name (a scenario, a controller, a backend, a law); the message lists the known."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class FrameNotFoundError(UnknownNameError):
    """An unknown frame name (or id) was requested; the message lists the known frames."""


class FactorisationError(ClicError, ValueError):
    """An impedance profile has no real factorisation (s + l1)(s + l2)."""


class SingularInertiaError(ClicError, np.linalg.LinAlgError):
    """The reduced inertia matrix M(q) is singular: forward dynamics has no solution."""


class ResultFileError(ClicError, ValueError):
    """A result file is not a readable clic result (truncated, corrupt, another schema)."""


class SimulationError(ClicError, RuntimeError):
    """A closed-loop simulation diverged (non-finite state) or left the workspace.

    The message is built from the fields, which programs read instead of parsing it.

    Attributes:
        reason: what happened, without the time (``"joint q1 is at -501.3, more than ..."``).
        time: [s] the simulated time it happened at (None: not known).
        hint: the likely cause, found from the state and the inputs, with the way out (None:
            no diagnosis).
        controller: the controller's name (None: not known).
        verb: ``"failed"``, or ``"diverged"`` for the divergence guard.

    """

    def __init__(self, reason: str, *, time: float | None = None, hint: str | None = None,
                 controller: str | None = None, verb: str = "failed") -> None:
        self.reason, self.time, self.hint = str(reason), time, hint
        self.controller, self.verb = controller, verb
        super().__init__(self.describe())

    def describe(self, hint: bool = True) -> str:
        """The message: controller, time, reason and (with ``hint``) the likely cause."""
        head = f"{self.controller}: " if self.controller else ""
        when = (f"the closed loop {self.verb} at t={self.time:.4f} s: " if self.time is not None
                else "")
        tail = f". Likely cause: {self.hint}" if hint and self.hint else ""
        return f"{head}{when}{self.reason}{tail}"

    def __reduce__(self) -> tuple:  # the fields survive pickling (worker processes)
        return (_simulation_error, (self.reason, self.time, self.hint, self.controller,
                                    self.verb))


def _simulation_error(reason: str, time: float | None, hint: str | None,
                      controller: str | None, verb: str) -> SimulationError:
    return SimulationError(reason, time=time, hint=hint, controller=controller, verb=verb)


class StudyError(ClicError, RuntimeError):
    """A study cannot run: its output folder is in use, its scheduler cannot be reached, ..."""


class OutputPathError(ClicError, OSError):
    """An output path cannot be written (a folder where a file is meant, read-only, ...)."""


class OptionalDependencyError(ClicError, ImportError):
    """An optional dependency is missing; the message names the pip command."""


class NativeUnavailableError(ClicError, RuntimeError):
    """The compiled kernel cannot be built or loaded here (no compiler, no headers)."""
