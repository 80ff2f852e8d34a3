"""The backend, chosen once: the compiled kernel or the Python reference for every part of a run.

``backend=`` arguments (``"auto"``, ``"native"``, ``"python"``, :data:`clic.native.BACKENDS`)
resolve here, once, into a :class:`Backend`; it gives each part of a run its implementation:

* the robot model evaluated per tick (:meth:`Backend.dynamics`: a
  :class:`~clic.model.native_robot.NativeRobot` or the Python :class:`~clic.model.state.Robot`,
  both :class:`~clic.model.dynamics.Dynamics`), for the plant and the excitation design;
* the controller (:meth:`Backend.controller`): a CLIC variant's tick compiled
  (:class:`~clic.control.native_clic.NativeCLIC`), the other controllers' regressor compiled;
* the loop (:meth:`Backend.loop`): the compiled closed loop when the controller's tick and the
  environment are compiled too, else the Python loop.

A run records which part ran where (``Result.params["backend"]``: ``plant``, ``controller``,
``loop``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..control.base import Controller, ImpedanceController
from ..control.clic import CLIC
from ..control.native_clic import NativeCLIC
from ..model.dynamics import Dynamics
from ..model.native_robot import NativeRobot
from ..model.state import Robot
from ..native import use_native

__all__ = ["Backend", "resolve"]


@dataclass(frozen=True)
class Backend:
    """A resolved backend (:func:`resolve`).

    Attributes:
        native: whether the compiled kernel is used.
        requested: what was asked for (``"auto"``, ``"native"`` or ``"python"``).

    """

    native: bool
    requested: str = "auto"

    @property
    def name(self) -> str:
        """``"native"`` or ``"python"``."""
        return "native" if self.native else "python"

    def dynamics(self, robot: Robot) -> Dynamics:
        """What evaluates ``robot``'s model per tick: compiled, or the Python state itself."""
        return NativeRobot(robot) if self.native else robot

    def controller(self, cls: type, args: Sequence[Any], kwargs: dict[str, Any]) -> Controller:
        """``cls(*args, **kwargs)``, with its tick (CLIC) or its regressor compiled if native.

        ``args`` start with the controller's model (a :class:`~clic.model.state.Robot`).
        """
        if self.native and issubclass(cls, CLIC):
            return NativeCLIC(*args, **kwargs)  # the same arguments and gains, compiled
        ctrl = cls(*args, **kwargs)
        if self.native and isinstance(ctrl, ImpedanceController):
            ctrl.use_compiled_model(NativeRobot(args[0]))
        return ctrl

    def loop(self, controller: object, kernel_environment: bool) -> str:
        """``"native"`` (the compiled loop) or ``"python"``, for ``controller``.

        The compiled loop runs a compiled CLIC tick with an environment the kernel evaluates
        (clic.world's own classes); anything else runs the Python loop (with the compiled
        plant and regressor where the backend has them).
        """
        compiled = self.native and isinstance(controller, NativeCLIC) and kernel_environment
        return "native" if compiled else "python"

    @staticmethod
    def part(controller: object) -> str:
        """Where a controller's tick runs: ``"native"`` or ``"python"``."""
        if isinstance(controller, NativeCLIC):
            return "native"
        compiled = isinstance(controller, ImpedanceController) and controller.compiled_model
        return "native (regressor)" if compiled else "python"


def resolve(backend: str | Backend) -> Backend:
    """``backend`` as a :class:`Backend`, resolved once.

    Raises:
        UnknownNameError: for an unknown name.
        NativeUnavailableError: for ``"native"`` when the kernel is not usable here.

    """
    if isinstance(backend, Backend):
        return backend
    return Backend(use_native(backend), backend)
