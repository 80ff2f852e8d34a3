"""The divergence guard: stop a simulation whose state has left every physical bound.

A sampled-data loop with a rate too low for its gains (``rate_hz=1`` with the paper's gains)
does not fail by itself: it integrates finite garbage (|q| of hundreds of radians, impedance
errors of 1e12) until something overflows, or to the end. The guard checks every tick's logged
state and torque against the robot's URDF limits and stops the run with a
:class:`~clic.errors.SimulationError` naming the time, the joint, the bound and the likely
cause. A tick has diverged when, on some independent joint,

* q is outside its URDF position limits by more than ``position_margin`` times the range
  (joints with a finite range only; continuous joints have none);
* |dq| exceeds ``velocity_factor`` times its URDF velocity limit (where the URDF gives one),
  or ``max_speed`` whatever the URDF says;
* |u| exceeds ``torque_factor`` times its URDF effort limit (where the URDF gives one, and
  ``torque_factor`` is not None). u is the applied torque, after ``torque_limit``: a saturated
  robot is bounded by its limit.

The bounds are generous on purpose: they separate "diverged" from "aggressive", not a good
run from a bad one. Both backends check the same rows (the compiled loop after each chunk of
ticks, the first violation wins), so they stop at the same tick. ``guard=None`` disables it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ClicError, NonFiniteError, SimulationError
from ..model.state import Robot
from ..util.arguments import positive

__all__ = ["UNLIMITED", "DivergenceGuard", "GuardBounds", "gravity_over_effort", "known", "limited",
           "placeholder_message", "ran_away"]

#: URDF limits at or beyond this are "no limit" (clic writes 1e6 for continuous joints)
UNLIMITED = 1e5


def limited(lower: NDArray[np.float64], upper: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which joints have a finite position range in the URDF."""
    return (upper > lower) & (np.abs(lower) < UNLIMITED) & (np.abs(upper) < UNLIMITED)


def known(limit: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which joints have a velocity or effort limit in the URDF (> 0 and not 'unlimited')."""
    return (limit > 0) & (limit < UNLIMITED)


@dataclass(frozen=True)
class DivergenceGuard:
    """Bounds beyond which a run has diverged (see the module docstring).

    Attributes:
        position_margin: allowed excursion beyond the position limits, in ranges.
        velocity_factor: allowed multiple of the URDF velocity limit.
        torque_factor: allowed multiple of the URDF effort limit (None: no torque bound, for
            a URDF whose effort limits are placeholders).
        max_speed: [rad/s or m/s] speed no joint of any robot reaches.

    """

    position_margin: float = 0.5
    velocity_factor: float = 10.0
    torque_factor: float | None = 10.0
    max_speed: float = 1e3

    def __post_init__(self) -> None:
        for name in ("position_margin", "velocity_factor", "torque_factor", "max_speed"):
            if getattr(self, name) is not None or name != "torque_factor":
                positive(name, getattr(self, name))

    def bounds(self, robot: Robot) -> GuardBounds:
        """The per-joint bounds for ``robot``."""
        lo, hi = robot.lower, robot.upper
        span = hi - lo
        finite = limited(lo, hi)
        margin = self.position_margin * span
        vel = robot.velocity_limit
        vel_ok = known(vel)
        eff = robot.effort_limit
        eff_ok = known(eff)
        return GuardBounds(
            names=tuple(robot.joint_names),
            q_lo=np.where(finite, lo - margin, -np.inf), q_hi=np.where(finite, hi + margin, np.inf),
            dq_max=np.minimum(np.where(vel_ok, self.velocity_factor * vel, np.inf), self.max_speed),
            u_max=(np.where(eff_ok, self.torque_factor * eff, np.inf)
                   if self.torque_factor is not None else np.full(robot.n, np.inf)),
            lower=lo, upper=hi, velocity=np.where(vel_ok, vel, np.nan),
            effort=np.where(eff_ok, eff, np.nan), guard=self)


@dataclass(frozen=True)
class GuardBounds:
    """The guard's bounds for one robot; :meth:`first_violation` checks logged rows."""

    names: tuple[str, ...]
    q_lo: NDArray[np.float64]
    q_hi: NDArray[np.float64]
    dq_max: NDArray[np.float64]
    u_max: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]
    guard: DivergenceGuard

    def first_violation(self, q: NDArray, dq: NDArray, u: NDArray
                        ) -> tuple[int, str, str, int] | None:
        """(row, reason, bound, joint) of the first row (of (rows, n) arrays) outside the bounds.

        ``bound`` is ``"position"``, ``"velocity"`` or ``"torque"``; None if every row is
        inside.
        """
        bad_q = (q < self.q_lo) | (q > self.q_hi)
        bad_dq = np.abs(dq) > self.dq_max
        bad_u = np.abs(u) > self.u_max
        bad = (bad_q | bad_dq | bad_u).any(axis=1)
        if not bad.any():
            return None
        k = int(np.argmax(bad))
        g = self.guard
        if bad_q[k].any():
            kind = "position"
            j = int(np.argmax(bad_q[k]))
            why = (f"joint {self.names[j]} is at {q[k, j]:.4g}, more than {g.position_margin:g} "
                   f"x its range outside its limits [{self.lower[j]:.4g}, {self.upper[j]:.4g}]")
        elif bad_dq[k].any():
            kind = "velocity"
            j = int(np.argmax(bad_dq[k]))
            limit = (f"{g.velocity_factor:g} x its velocity limit {self.velocity[j]:.4g}"
                     if np.isfinite(self.velocity[j]) and g.velocity_factor * self.velocity[j]
                     <= g.max_speed else f"{g.max_speed:g}")
            why = f"joint {self.names[j]} moves at {dq[k, j]:.4g} /s, faster than {limit}"
        else:
            kind = "torque"
            j = int(np.argmax(bad_u[k]))
            why = (f"the torque on joint {self.names[j]} is {u[k, j]:.4g}, more than "
                   f"{g.torque_factor:g} x its effort limit {self.effort[j]:.4g}")
        return k, why, kind, j


def gravity_over_effort(robot: Robot, q: NDArray[np.float64]) -> list[tuple[str, float, float]]:
    """The joints whose gravity torque at q exceeds the URDF's effort limit.

    Returns [(joint, |g| [N m], effort [N m])]: limits that cannot be the drives' (they look
    like placeholders).
    """
    g = np.abs(robot.gravity(q))
    eff = robot.effort_limit
    return [(robot.joint_names[j], float(g[j]), float(eff[j]))
            for j in np.flatnonzero(known(eff) & (g > eff))]


def placeholder_message(over: list[tuple[str, float, float]]) -> str:
    """Why effort limits that gravity exceeds (:func:`gravity_over_effort`) look like placeholders."""
    joint, g, eff = max(over, key=lambda x: x[1] / x[2])
    return (f"the URDF's effort limits look like placeholders: gravity alone needs {g:.3g} N m "
            f"on joint {joint} at the start, more than its effort limit {eff:g} N m "
            f"({len(over)} joint(s) so)")


def ran_away(exc: ClicError) -> bool:
    """Whether an error inside the loop means the state ran away (diagnosed, not just reported).

    A non-finite torque or state, or an overflow, is a divergence; a posture outside the
    workspace or a bad user input is not.
    """
    return isinstance(exc, (SimulationError, NonFiniteError))
