"""What evaluates a robot's per-tick model, whichever backend: the :class:`Dynamics` protocol.

The Python :class:`~clic.model.state.Robot` and the compiled
:class:`~clic.model.native_robot.NativeRobot` implement it with the same names and return
shapes. The simulator's plant, the controllers' regressors and the excitation design take a
:class:`Dynamics` and never ask which one it is; :class:`clic.sim.backend.Backend` gives one.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Dynamics"]


class Dynamics(Protocol):
    """A robot's model at a state q (independent coordinates), as both backends evaluate it."""

    n: int

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
        """Acceleration ddq of M ddq + C dq + g + F = tau."""
        ...

    def regressor(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike
                  ) -> NDArray[np.float64]:
        """Slotine-Li regressor on the base parameters: Y theta = M phi1 + C(q, dq) phi2 + g + F."""
        ...

    def regressors(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(Slotine-Li Y, momentum Y_p, remaining Y_o) on the base parameters."""
        ...

    def momentum_remaining(self, q: ArrayLike, dq: ArrayLike
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(momentum Y_p, remaining Y_o) on the base parameters: what the filtered regressor needs."""
        ...

    def full_configuration(self, q: ArrayLike) -> NDArray[np.float64]:
        """The tree configuration x at q (passive joints solved)."""
        ...

    def tangent_map(self, q: ArrayLike) -> NDArray[np.float64]:
        """S = dx/dq at q."""
        ...

    def frame_jacobian3(self, q: ArrayLike, frame: str | int) -> NDArray[np.float64]:
        """(3, n) linear rows of a frame's world-aligned Jacobian."""
        ...

    def frame_state(self, q: ArrayLike, frame: str | int
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """((3, n) linear Jacobian, [m] world position) of a frame."""
        ...
