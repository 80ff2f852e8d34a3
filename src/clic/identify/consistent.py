"""Physically consistent parameters: every link's pseudo-inertia positive semidefinite.

The base parameters theta_b = B pi of a least-squares fit need not come from any real set of
links. The consistent fit searches the full parameters pi (10 per body in Pinocchio's order
m, m c, I about the body frame: Ixx, Ixy, Iyy, Ixz, Iyz, Izz; then the friction and armature
terms) that minimise

    || R (B pi) - c ||^2 + REGULARISATION * ||(pi - pi_urdf) / s||^2   (the links' 10 each)

with R, c the fit's weighted rows reduced by QR, s a per-parameter scale (the URDF's value, at
least a floor of its kind), the pull on the links' parameters only (a URDF knows no friction or
armature), subject to the pseudo-inertia of every body being positive
semidefinite (the LMI of Wensing, Kim and Slotine, 2017):

    J = [[tr(I)/2 1 - I, h], [h^T, m]]  >= 0,   h = m c,

and friction and armature non-negative. The regularisation pulls the directions the data do
not see toward the URDF, so that they stay plausible. It is solved with cvxpy and clarabel
(the ``identify`` extra: ``pip install -e ".[identify]"``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ClicError, OptionalDependencyError
from ..model.state import Robot

__all__ = ["REGULARISATION", "consistent_fit", "inconsistent_bodies", "preimage",
           "pseudo_inertia", "pseudo_inertia_eigenvalues"]

#: the weight of the pull toward the URDF, relative to the data term's scale ||c||^2 / p per
#: unit of scaled parameter. Chosen from a measured table (the real Panda log, classic form,
#: docs/identification.md): the largest weight that costs the held-out fit about 1 % (0.0628
#: against 0.0621 unconstrained), with every mass within 30 % of the URDF's; 1e-2 costs 11 %,
#: 1e-8 lets link 2's mass drift to 7.2 kg and 1e-10 to 34 kg
REGULARISATION = 1e-4
#: the scale floor of each kind of full parameter (kg, kg m, kg m^2; joint terms)
SCALE_FLOOR = {"m": 0.1, "h": 0.01, "I": 1e-3, "terms": 0.01}
#: a pseudo-inertia eigenvalue below -this (relative to the largest) is inconsistent
INCONSISTENT_RTOL = 1e-9


def pseudo_inertia(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 4 x 4 pseudo-inertia of one body's 10 parameters (Pinocchio's order)."""
    m, h = p[0], p[1:4]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = p[4:10]
    inertia = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def pseudo_inertia_eigenvalues(pi: NDArray[np.float64], bodies: int) -> NDArray[np.float64]:
    """(bodies, 4) eigenvalues of each body's pseudo-inertia."""
    return np.array([np.linalg.eigvalsh(pseudo_inertia(pi[10 * i:10 * i + 10]))
                     for i in range(bodies)])


def inconsistent_bodies(pi: NDArray[np.float64], bodies: int) -> list[int]:
    """The bodies whose pseudo-inertia is not positive semidefinite."""
    ev = pseudo_inertia_eigenvalues(pi, bodies)
    scale = np.maximum(np.abs(ev).max(axis=1), np.finfo(float).tiny)
    return [i for i in range(bodies) if ev[i].min() < -INCONSISTENT_RTOL * scale[i]]


def preimage(robot: Robot, theta: NDArray[np.float64],
             near: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """The full parameters nearest ``near`` (default the URDF's) whose base parameters are theta."""
    B = robot.base.B
    pi0 = np.asarray(robot.pi if near is None else near, dtype=float)
    return pi0 + np.linalg.pinv(B) @ (theta - B @ pi0)


def _scale(pi0: NDArray[np.float64], bodies: int) -> NDArray[np.float64]:
    floor = np.full(pi0.size, SCALE_FLOOR["terms"])
    for i in range(bodies):
        floor[10 * i] = SCALE_FLOOR["m"]
        floor[10 * i + 1:10 * i + 4] = SCALE_FLOOR["h"]
        floor[10 * i + 4:10 * i + 10] = SCALE_FLOOR["I"]
    return np.maximum(np.abs(pi0), floor)


def consistent_fit(robot: Robot, R: NDArray[np.float64], c: NDArray[np.float64],
                   regularisation: float = REGULARISATION) -> tuple[NDArray, dict[str, Any]]:
    """(pi, info): the consistent full parameters (module docstring) from reduced rows R, c.

    ``R`` (p_b, p_b) and ``c`` (p_b,): the weighted base rows A = Q R, c = Q^T y.

    Raises:
        OptionalDependencyError: without cvxpy and clarabel (the ``identify`` extra).

    """
    try:
        import cvxpy as cp
    except ImportError:
        raise OptionalDependencyError(
            "the consistent fit needs cvxpy and clarabel: pip install -e \".[identify]\"") from None
    if "CLARABEL" not in cp.installed_solvers():
        raise OptionalDependencyError("the consistent fit needs the clarabel solver: pip install "
                                      "-e \".[identify]\"")
    B = robot.base.B
    pi0 = np.asarray(robot.pi, dtype=float)
    bodies = robot.model.njoints - 1
    s = _scale(pi0, bodies)
    x = cp.Variable(pi0.size)  # pi / s
    data = cp.sum_squares(R @ (B * s) @ x - c)
    weight = regularisation * max(float(c @ c), 1.0) / pi0.size
    inertial = 10 * bodies  # the pull is on the links only: the URDF knows no joint terms
    objective = data + weight * cp.sum_squares(x[:inertial] - pi0[:inertial] / s[:inertial])
    constraints = []
    for i in range(bodies):
        k = 10 * i
        p = cp.multiply(s[k:k + 10], x[k:k + 10])
        m, h = p[0], p[1:4]
        Ixx, Ixy, Iyy, Ixz, Iyz, Izz = (p[j] for j in range(4, 10))
        tr = 0.5 * (Ixx + Iyy + Izz)
        J = cp.bmat([[tr - Ixx, -Ixy, -Ixz, h[0]],
                     [-Ixy, tr - Iyy, -Iyz, h[1]],
                     [-Ixz, -Iyz, tr - Izz, h[2]],
                     [h[0], h[1], h[2], m]])
        constraints.append(0.5 * (J + J.T) >> 0)
    terms = np.arange(10 * bodies, pi0.size)
    if terms.size:  # viscous and Coulomb friction, armature: not negative (offsets: free)
        names = robot.full_parameter_names
        nonneg = [j for j in terms if not str(names[j]).startswith("fo_")]
        if nonneg:
            constraints.append(x[nonneg] >= 0)
    problem = cp.Problem(cp.Minimize(objective), constraints)
    problem.solve(solver="CLARABEL")
    if x.value is None:
        raise ClicError(f"the consistent fit did not solve ({problem.status}): the log may not "
                        "excite the robot; try a larger regularisation")
    pi = np.asarray(x.value, dtype=float) * s
    return pi, {"status": problem.status, "bodies": bodies,
                "min_eigenvalue": float(pseudo_inertia_eigenvalues(pi, bodies).min())}
