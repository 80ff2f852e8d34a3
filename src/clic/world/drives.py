"""The drives: what the robot's actuators apply of the commanded torque.

Off by default (a :class:`~clic.sim.simulator.Simulator` without them applies u as
commanded) and the same arithmetic on both backends (``native/loop.cpp`` beside
:class:`ActuatorChain`; docs/design.md section 7). At tick k the drives take the command of
tick max(k - d_u, 0) (``Actuators.delay``: until the first command arrives the drives hold it,
as a brake release does), clip it to ``torque_limit``, then move it at most ``rate_limit`` dt
from the torque applied at tick k - 1 (the first applied torque is not rate-limited).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidGainError
from ..util.arguments import positive_gain
from .sensors import ticks

__all__ = ["LIBFRANKA_RATE_LIMIT", "ActuatorChain", "Actuators"]

#: [N m/s] libfranka's documented limit on the commanded torque's rate (1000 N m/s = 1 N m/ms)
LIBFRANKA_RATE_LIMIT = 1000.0


@dataclass(frozen=True)
class Actuators:
    """The drives (module docstring); every effect is off by default.

    Attributes:
        torque_limit: [N m] None, ``"urdf"`` (the URDF ``effort`` of each joint), a scalar or
            one value per joint.
        rate_limit: [N m/s] None, or a scalar or one value per joint (libfranka documents
            :data:`LIBFRANKA_RATE_LIMIT`).
        delay: [ticks] command delay.

    """

    torque_limit: ArrayLike | str | None = None
    rate_limit: ArrayLike | None = None
    delay: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.torque_limit, str) and self.torque_limit != "urdf":
            raise InvalidGainError(f"torque_limit={self.torque_limit!r}: use 'urdf', a number, "
                                   "one per joint, or None")
        object.__setattr__(self, "delay", ticks("delay", self.delay))

    def limits(self, effort: NDArray[np.float64]) -> tuple[NDArray | None, NDArray | None]:
        """(torque limit, rate limit) as n positive values each, or None; ``effort``: URDF's."""
        n = effort.size
        torque = self.torque_limit
        if isinstance(torque, str):
            if np.any(effort <= 0):
                raise InvalidGainError(f"torque_limit='urdf' but the URDF gives no effort limit "
                                       f"on joints {np.flatnonzero(effort <= 0).tolist()}: "
                                       "give the limits")
            torque = effort
        t_lim = None if torque is None else positive_gain("torque_limit", torque, n)
        r_lim = None if self.rate_limit is None else positive_gain("rate_limit", self.rate_limit, n)
        return t_lim, r_lim


class ActuatorChain:
    """The Python reference of the drives: one :meth:`apply` per tick (module docstring).

    Args:
        delay: [ticks]; torque_limit, rate_limit: n values each or None; dt: [s].

    """

    def __init__(self, delay: int, torque_limit: NDArray | None, rate_limit: NDArray | None,
                 dt: float) -> None:
        self.delay, self.torque_limit, self.rate_limit, self.dt = delay, torque_limit, rate_limit, dt
        self.commands: list[NDArray] = []
        self.applied: NDArray | None = None

    def apply(self, u_cmd: NDArray[np.float64]) -> NDArray[np.float64]:
        """The torque the drives apply this tick, given this tick's command."""
        self.commands.append(u_cmd)
        if len(self.commands) > self.delay + 1:
            self.commands.pop(0)
        u = self.commands[0]
        if self.torque_limit is not None:
            u = np.clip(u, -self.torque_limit, self.torque_limit)
        if self.rate_limit is not None and self.applied is not None:
            step = self.rate_limit * self.dt
            u = self.applied + np.clip(u - self.applied, -step, step)
        self.applied = u
        return u
