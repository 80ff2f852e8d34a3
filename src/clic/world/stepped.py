"""A plant stepped by another engine, in place of the simulator's own RK4 of clic's model.

The :class:`~clic.sim.simulator.Simulator` integrates clic's model of the plant itself. A
:class:`SteppedPlant` (``clic.mujoco.MujocoPlant``) is integrated by an engine clic did not
write: the simulator gives it the world's environment once (:meth:`SteppedPlant.bind`), then
per control tick reads what the plant feels (:meth:`SteppedPlant.observe`) and holds the torque
over the period (:meth:`SteppedPlant.step`). Controllers, sensors, drives, metrics and the
log stay the same.

``twin`` is clic's own description of the same physics (a :class:`~clic.world.plant.Plant`):
what the controller's parameter error is measured against, what the divergence guard bounds,
and what the sensors' Jacobian uses.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .environments import Environment
from .plant import Plant

__all__ = ["Observation", "SteppedPlant"]


class Observation(NamedTuple):
    """What the plant feels at the current state and time.

    Attributes:
        tau_e: (n,) [N m] the environment's torque on the independent joints.
        f_e: (3,) [N] the environment's force on the robot, world frame.
        p, v: (3,) [m], [m/s] the force frame's position and velocity.
        ddq: (n,) [rad/s^2] the acceleration with the torque given to ``observe`` (None if none).

    """

    tau_e: NDArray[np.float64]
    f_e: NDArray[np.float64]
    p: NDArray[np.float64]
    v: NDArray[np.float64]
    ddq: NDArray[np.float64] | None


@runtime_checkable
class SteppedPlant(Protocol):
    """The protocol of a plant another engine steps (module docstring)."""

    #: clic's description of the same physics
    twin: Plant
    #: the engine and its version, for the run's parameters
    engine: str

    def bind(self, environment: Environment | None, frame: str | None, dt: float,
             substeps: int) -> None:
        """Build the engine's world: the environment acting at ``frame``, dt / substeps steps."""

    def reset(self, q: NDArray[np.float64], dq: NDArray[np.float64]) -> None:
        """Put the plant at the independent state (q, dq)."""

    def observe(self, t: float, u: NDArray[np.float64] | None) -> Observation:
        """What the plant feels at time t in its current state, with torque u acting (if any)."""

    def step(self, t: float, u: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
        """Hold u over one control period from t; returns the new independent (q, dq)."""
