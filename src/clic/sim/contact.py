"""Figures of merit of contact and of re-learning, computed from a logged run.

Contact (against the first wall of the environment; f_n = f_e . n, the logged force's normal
component, delta the penetration of the logged frame position):

* ``peak_penetration`` [m]: max delta;
* ``contact_fraction``: the share of ticks after the first contact with delta > 0;
* ``contact_losses``: how many times contact is lost after the first contact;
* ``held_from`` [s]: the instant from which contact is never lost to the end (None: not in
  contact at the end);
* ``force_overshoot``: (max f_n - f*) / f* with f* the force the target impedance implies at
  the end of the run (below);
* ``force_error_ss`` [N]: mean |f_n - f*(t)| over EQUILIBRIUM_SAMPLES ticks evenly spread
  over the last ``window`` seconds, where f*(t) is the equilibrium of the target impedance with
  the wall while the robot follows q_d's velocity: the q solving
  Kd (q - q_d(t)) = J(q)^T f_w(q, J(q) dq_d(t)), f_w the wall's law (friction and damping
  included) at the frame's position and velocity, i.e. what a perfect impedance controller would
  press with once dq = dq_d and ddq = ddq_d (the target (3) then reduces to its stiffness term).
  It leaves out the transient of the normal motion, so it is the quasi-static reference of a
  slow task. ``force_target`` [N]: f* at the end.

Re-learning (after a change of the plant at ``t_change``):

* ``theta_error_before`` / ``theta_error_after``: ||theta_hat - theta_new|| / ||theta_new||
  just before the change and at the end;
* ``e_before`` [N m]: max |e| over the second before the change; ``e_after``: over the last
  ``window`` seconds;
* ``recovery_time`` [s]: from the change until |e| stays below ``e_before`` (None: never).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..control.cartesian import CartesianImpedance
from ..control.impedance import ImpedanceModel
from ..control.trajectory import Trajectory
from ..errors import ShapeError
from ..model.state import Robot
from ..world.environments import Environment, Wall
from .metrics import settle_time
from .result import Result

__all__ = ["contact_metrics", "implied_force", "relearning_metrics"]

#: [s] the steady-state window of the contact and re-learning metrics
WINDOW = 2.0
#: relative residual of the equilibrium accepted (of the joint torques Kd q)
EQUILIBRIUM_TOL = 1e-9
#: ticks of the last window at which the static equilibrium is solved
EQUILIBRIUM_SAMPLES = 20


def implied_force(robot: Robot, frame: str, wall: Wall,
                  impedance: ImpedanceModel | CartesianImpedance, q_d: NDArray[np.float64],
                  dq_d: NDArray[np.float64] | None = None) -> float:
    """[N] f*: the wall's normal force at the equilibrium of the target impedance (docstring).

    For a Cartesian target the equilibrium is the frame's: x - x_d = Kd^-1 [f_w; 0] on the task
    axes at x_d = x(q_d), moving at J(q_d) dq_d (the posture does not enter).
    """
    dq_d = np.zeros_like(q_d) if dq_d is None else dq_d
    if isinstance(impedance, CartesianImpedance):
        return _task_force(robot, frame, wall, impedance, q_d, dq_d)

    def force(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        J = robot.frame_jacobian(q, frame)[:3]
        return J, wall.contact_force(robot.frame_position(q, frame), J @ dq_d)

    def residual(q: NDArray[np.float64]) -> NDArray[np.float64]:
        J, f = force(q)
        return impedance.kd * (q - q_d) - J.T @ f

    def energy(q: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        J = robot.frame_jacobian(q, frame)[:3]
        value, push = _wall_potential(wall, robot.frame_position(q, frame))
        spring = impedance.kd * (q - q_d)
        return 0.5 * float((q - q_d) @ spring) + value, spring - J.T @ push

    tol = EQUILIBRIUM_TOL * max(1.0, float(np.abs(impedance.kd * q_d).max()))
    return float(force(_equilibrium(energy, residual, q_d, tol, 1e-12))[1] @ wall.normal)


def _wall_potential(wall: Wall, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    """The wall's potential k delta^(e+1)/(e+1) at the point x, and its force at rest there."""
    e = wall.exponent
    delta = max(0.0, float(wall.penetration(x)))
    return wall.stiffness * delta ** (e + 1) / (e + 1), wall.stiffness * delta**e * wall.normal


def _equilibrium(energy: Callable, residual: Callable, start: NDArray[np.float64], tol: float,
                 xtol: float) -> NDArray[np.float64]:
    """The root of ``residual``, started from the minimum of ``energy``, else from ``start``.

    ``residual`` holds the whole contact law (friction and damping at the sliding velocity);
    ``energy`` is the potential whose minimum is the equilibrium at rest (BFGS does not stall
    where the contact law kinks).

    Raises:
        ShapeError: if neither start reaches a residual of ``tol``.

    """
    rest = scipy.optimize.minimize(energy, start, jac=True, method="BFGS", options={"gtol": 1e-12})
    for x0 in (rest.x, start):
        sol = scipy.optimize.root(residual, x0, method="hybr", options={"xtol": xtol})
        if np.abs(sol.fun).max() <= tol:
            return np.asarray(sol.x, dtype=float)
    raise ShapeError(f"the equilibrium with the wall was not found ({sol.message})")


def _task_force(robot: Robot, frame: str, wall: Wall, target: CartesianImpedance,
                q_d: NDArray[np.float64], dq_d: NDArray[np.float64]) -> float:
    """f* of a Cartesian target: the frame's equilibrium on its translational task axes."""
    rows = target.rows
    lin = rows[rows < 3]
    if lin.size == 0:
        raise ShapeError(f"the target {target} has no translational axis: it presses no force")
    p_d = robot.frame_position(q_d, frame)
    v_d = robot.frame_jacobian(q_d, frame)[:3] @ dq_d
    C = np.linalg.inv(target.kd)[:lin.size, :lin.size]  # displacement per unit force
    Ci = np.linalg.inv(C)

    def at(y: NDArray[np.float64]) -> NDArray[np.float64]:
        x = p_d.copy()
        x[lin] = y
        return x

    def energy(y: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        d = y - p_d[lin]
        value, push = _wall_potential(wall, at(y))
        return 0.5 * float(d @ Ci @ d) + value, Ci @ d - push[lin]

    def residual(y: NDArray[np.float64]) -> NDArray[np.float64]:
        return y - p_d[lin] - C @ wall.contact_force(at(y), v_d)[lin]

    tol = EQUILIBRIUM_TOL * max(1.0, float(np.abs(p_d).max()))
    y = _equilibrium(energy, residual, p_d[lin], tol, 1e-13)
    return float(wall.contact_force(at(y), v_d) @ wall.normal)


def contact_metrics(result: Result, environment: Environment, robot: Robot,
                    impedance: ImpedanceModel | CartesianImpedance, trajectory: Trajectory,
                    frame: str,
                    window: float = WINDOW) -> dict[str, Any]:
    """The contact metrics of the module docstring (the first wall of ``environment``)."""
    if not environment.walls:
        raise ShapeError("the environment has no wall: contact metrics need one")
    wall = environment.walls[0]
    t = result.t
    delta = wall.penetration(result.p_frame)
    f_n = result.f_e @ wall.normal
    touching = delta > 0
    first = int(np.argmax(touching)) if touching.any() else t.size
    after = touching[first:]
    losses = int(np.count_nonzero(after[:-1] & ~after[1:])) if after.size > 1 else 0
    regained = np.flatnonzero(~after[:-1] & after[1:]) + first + 1 if after.size > 1 else []
    held = after[-1] if after.size else False  # in contact at the end: since the last regain
    last = np.flatnonzero(t >= t[-1] - window)
    picks = last[np.linspace(0, last.size - 1, min(EQUILIBRIUM_SAMPLES, last.size)).astype(int)]
    desired = [trajectory(float(t[k])) for k in picks]
    target = np.array([implied_force(robot, frame, wall, impedance, d.q, d.dq) for d in desired])
    f_star = float(target[-1])
    return {
        "peak_penetration": float(delta.max()),
        "contact_fraction": float(after.mean()) if after.size else 0.0,
        "contact_losses": losses,
        "held_from": (float(t[regained[-1]] if len(regained) else t[first]) if held else None),
        "force_target": f_star,
        "force_overshoot": float((f_n.max() - f_star) / f_star) if f_star > 0 else None,
        "force_error_ss": float(np.mean(np.abs(f_n[picks] - target))),
        "force_end": float(f_n[-1]),
    }


def relearning_metrics(result: Result, t_change: float, theta_new: NDArray[np.float64],
                       window: float = WINDOW) -> dict[str, Any]:
    """The re-learning metrics of the module docstring."""
    t, theta = result.t, result.theta_hat
    norm = float(np.linalg.norm(theta_new))
    k = max(int(np.searchsorted(t, t_change)) - 1, 0)
    e = np.abs(result.e).max(axis=1)
    before = (t >= t_change - 1.0) & (t < t_change)
    e_before = float(e[before].max()) if before.any() else float("nan")
    later = t >= t_change
    settled = settle_time(t[later], e[later], e_before) if later.any() else None
    return {
        "theta_error_before": float(np.linalg.norm(theta[k] - theta_new) / norm),
        "theta_error_after": float(np.linalg.norm(theta[-1] - theta_new) / norm),
        "e_before": e_before,
        "e_after": float(e[t >= t[-1] - window].max()),
        "recovery_time": None if settled is None else float(settled - t_change),
        "rearm_times": list(result.params.get("rearm_times", [])),
    }
