"""Validation of a robot model against independent references, as a table of checks.

Used by ``scripts/validate_model.py`` so that users can check their own URDF robots:

* every robot: the URDF as Pinocchio read it against yourdfpy's reading of the same text
  (:mod:`clic.model.consistency`), the regressor identity ``Y theta == inverse_dynamics``
  (Pinocchio RNEA of the tree with the closure's acceleration bias), the reduced inertia
  against CRBA, the momentum
  and remaining regressors against d/dt(M dq) + ..., skew symmetry of M' - 2C;
* robots with loop closures: forward dynamics against Pinocchio's constraint dynamics of the
  full tree (proximal solver), and the closure residual;
* the five-bar: M, C, F, J and the regressor against the paper's closed form (Eqs. 32-36).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import AssemblyError
from .consistency import READER_TOL, compare_readers, read_reference
from .state import Robot

__all__ = ["HISTORY_TOL", "Check", "constraint_dynamics", "history_error", "random_states", "run_checks"]

#: relative change of S, M, C, Y allowed when the same state is queried after another history
HISTORY_TOL = 1e-12


@dataclass(frozen=True)
class Check:
    """One row of the validation table: max error of ``quantity`` against ``reference``."""

    quantity: str
    reference: str
    max_error: float
    tolerance: float

    @property
    def passed(self) -> bool:
        """Whether the error is within tolerance (NaN fails)."""
        return bool(self.max_error <= self.tolerance)


def constraint_dynamics(robot: Robot, q: NDArray, dq: NDArray, tau: NDArray,
                        mu: float = 1e-8) -> NDArray[np.float64]:
    """Ddq from Pinocchio's constraint dynamics of the full tree with the closures as contacts.

    An independent algorithm (a proximal KKT solve on the tree) used to cross-check
    :meth:`Robot.forward_dynamics`. Friction enters as a joint torque -F(v) per tree joint.
    """
    model = robot.model
    cmodels = []
    assert robot.closures is not None
    for fp, fc in robot.closures.pairs:
        a, b = model.frames[fp], model.frames[fc]
        cmodels.append(pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D, model, a.parentJoint, a.placement,
            b.parentJoint, b.placement, pin.ReferenceFrame.LOCAL))
    data = model.createData()
    cdatas = [c.createData() for c in cmodels]
    pin.initConstraintDynamics(model, data, cmodels, cdatas)
    x = robot.full_configuration(q)
    v = robot.tangent_map(q) @ dq
    tau_tree = np.zeros(model.nv)
    tau_tree[robot.independent] = tau
    # the model's friction per tree joint (its joint terms: clic.model.joint_terms)
    tau_tree -= (robot.damping * v + robot.coulomb * np.tanh(v / robot.terms.coulomb_velocity)
                 + robot.offset)
    prox = pin.ProximalSettings(1e-12, mu, 200)
    ddx = pin.constraintDynamics(model, data, x, v, tau_tree, cmodels, cdatas, prox)
    return np.array(ddx)[robot.independent]


def random_states(robot: Robot, count: int, seed: int) -> list[tuple[NDArray, ...]]:
    """Random states around the reference posture that the mechanism can reach.

    Postures whose closure cannot be assembled are skipped.
    """
    rng = np.random.default_rng(seed)
    half = 1.0
    limited = robot.upper > robot.lower
    span = np.where(limited, np.minimum(robot.upper - robot.lower, 2 * half), 2 * half)
    out: list[tuple[NDArray, ...]] = []
    for _ in range(50 * count):
        if len(out) == count:
            break
        q = robot.q_ref + span * rng.uniform(-0.5, 0.5, robot.n)
        q = np.where(limited, np.clip(q, robot.lower, robot.upper), q)
        try:
            robot.full_configuration(q)
        except AssemblyError:
            continue
        out.append((q, *rng.standard_normal((4, robot.n))))
    return out


def run_checks(robot: Robot, count: int = 100, seed: int = 1) -> list[Check]:
    """Compare the robot's dynamics and regressors with independent references.

    Args:
        robot: the model to check.
        count: number of random states.
        seed: random seed of the states.

    """
    states = random_states(robot, count, seed)
    err: dict[str, float] = {k: 0.0 for k in
                             ("id", "crba", "ypo", "skew", "fd", "closure", "paper_M",
                              "paper_C", "paper_Y", "paper_J", "paper_W")}
    scale_tau = 1.0
    paper = None
    if robot.name == "five_bar":
        from .paper import PaperFiveBar, paper_parametrisation

        paper = PaperFiveBar()
        T = paper_parametrisation(robot).T[:, :5]  # the paper's five (joint terms follow them)
    h = 1e-6
    for q, dq, ddq, phi1, phi2 in states:
        tau = robot.inverse_dynamics(q, dq, ddq)
        scale_tau = max(scale_tau, float(np.max(np.abs(tau))))
        Y = robot.regressor(q, dq, phi1, phi2)
        ref = (robot.mass_matrix(q) @ phi1 + robot.coriolis_matrix(q, dq) @ phi2
               + robot.gravity(q) + robot.friction(q, dq))
        err["id"] = max(err["id"], np.max(np.abs(robot.regressor(q, dq, ddq, dq) @ robot.theta - tau)),
                        np.max(np.abs(Y @ robot.theta - ref)))
        M = robot.mass_matrix(q)
        # M column by column from the regressor (an algorithm independent of CRBA)
        eye, zero = np.eye(robot.n), np.zeros(robot.n)
        M_reg = np.column_stack([robot.regressor(q, zero, eye[i], zero) @ robot.theta
                                 for i in range(robot.n)]) - robot.gravity(q)[:, None]
        err["crba"] = max(err["crba"], np.max(np.abs(M_reg - _crba_reduced(robot, q))))
        # d/dt(Y_p theta) + Y_o theta = inverse dynamics, d/dt by central differences
        Yp_plus = robot.momentum_regressor(q + h * dq, dq + h * ddq)
        Yp_minus = robot.momentum_regressor(q - h * dq, dq - h * ddq)
        lhs = (Yp_plus - Yp_minus) / (2 * h) @ robot.theta + robot.remaining_regressor(q, dq) @ robot.theta
        err["ypo"] = max(err["ypo"], np.max(np.abs(lhs - robot.inverse_dynamics(q, dq, ddq))))
        # 4th-order central differences: near a closure singularity M's third derivative is
        # large (2nd order leaves 1e-2 of 2e4 on a heavy five-bar), and M is known to ~1e-12,
        # so a step of 1e-4 keeps both the truncation and the rounding below 1e-8 of |C|
        hm = 1e-4
        Mdot = (8 * (robot.mass_matrix(q + hm * dq) - robot.mass_matrix(q - hm * dq))
                - robot.mass_matrix(q + 2 * hm * dq) + robot.mass_matrix(q - 2 * hm * dq)) / (12 * hm)
        C = robot.coriolis_matrix(q, dq)
        N = Mdot - 2 * C
        err["skew"] = max(err["skew"], np.max(np.abs(N + N.T)) / max(1.0, float(np.max(np.abs(C)))))
        if robot.closures is not None:
            fd = robot.forward_dynamics(q, dq, tau)
            err["fd"] = max(err["fd"], np.max(np.abs(constraint_dynamics(robot, q, dq, tau) - fd)))
            err["closure"] = max(err["closure"], robot.closure_residual(q))
        if paper is not None:
            err["paper_M"] = max(err["paper_M"], np.max(np.abs(M - paper.mass_matrix(q))))
            err["paper_C"] = max(err["paper_C"], np.max(np.abs(
                robot.coriolis_matrix(q, dq) - paper.coriolis_matrix(q, dq))))
            err["paper_Y"] = max(err["paper_Y"], np.max(np.abs(
                Y @ T - paper.regressor(q, dq, phi1, phi2))))
            err["paper_J"] = max(err["paper_J"], np.max(np.abs(
                robot.frame_jacobian(q, "P")[:2] - paper.jacobian(q))))
            err["paper_W"] = max(
                err["paper_W"],
                np.max(np.abs(robot.momentum_regressor(q, dq) @ T - paper.momentum_regressor(q, dq))),
                np.max(np.abs(robot.remaining_regressor(q, dq) @ T - paper.remaining_regressor(q, dq))))
    rel = 1.0 / scale_tau
    readers = compare_readers(read_reference(robot.doc), pin.buildModelFromXML(robot.doc.xml))
    rows = [
        Check("URDF read by Pinocchio [rel]", "yourdfpy: poses, axes, body inertias",
              readers.error, READER_TOL),
        Check("Y(q,dq,ddq,dq) theta, Y theta", "RNEA (+ closure bias), M phi1 + C phi2 + g + F [rel]",
              err["id"] * rel, 1e-9),
        Check("Y(q,0,e_i,0) theta - g", "CRBA of the tree, S^T M S", err["crba"], 1e-10),
        Check("d/dt(Y_p theta) + Y_o theta", "inverse dynamics (central diff., h=1e-6) [rel]",
              err["ypo"] * rel, 1e-6),
        Check("M' - 2C [rel. to max |C|]", "skew-symmetric (4th-order central diff., h=1e-4)",
              err["skew"], 1e-6),
        Check("S, M, C, Y after another history [rel]",
              "the same states, reverse order, on a new state", history_error(robot, states),
              HISTORY_TOL),
    ]
    if robot.closures is not None:
        rows += [
            Check("forward_dynamics", "pin.constraintDynamics, proximal mu=1e-8", err["fd"], 1e-6),
            Check("closure residual [m]", "0", err["closure"], 1e-12),
        ]
    if paper is not None:
        rows += [
            Check("M(q)", "paper Eq. (33)", err["paper_M"], 1e-10),
            Check("C(q,dq)", "paper Eqs. (32)-(33)", err["paper_C"], 1e-10),
            Check("Y T", "paper Eq. (34)", err["paper_Y"], 1e-10),
            Check("J(q) of P", "l2 e(q2) + l3 e(q1)", err["paper_J"], 1e-10),
            Check("Y_p T, Y_o T", "paper Eq. (36) entries", err["paper_W"], 1e-10),
        ]
    return rows


def history_error(robot: Robot, states: list[tuple[NDArray, ...]]) -> float:
    """Largest change of S, M, C and Y when the same states are queried after another history.

    The states are evaluated on ``robot`` in the given order and on a new state of the same
    model in the reverse order (so each query follows a different posture); the model is a
    function of the state alone when the two agree to rounding. Each quantity's difference is
    relative to its largest entry over the states.
    """
    other = robot.create_state()

    def values(r: Robot, q: NDArray, dq: NDArray, phi1: NDArray, phi2: NDArray) -> list[NDArray]:
        return [r.tangent_map(q), r.mass_matrix(q), r.coriolis_matrix(q, dq),
                r.regressor(q, dq, phi1, phi2)]

    first = [values(robot, q, dq, p1, p2) for q, dq, _, p1, p2 in states]
    again = [values(other, q, dq, p1, p2) for q, dq, _, p1, p2 in reversed(states)][::-1]
    worst = 0.0
    for k in range(4):
        scale = max([1.0] + [float(np.max(np.abs(v[k]))) for v in first])
        diff = max([0.0] + [float(np.max(np.abs(a[k] - b[k]))) for a, b in zip(first, again, strict=True)])
        worst = max(worst, diff / scale)
    return worst


def _crba_reduced(robot: Robot, q: NDArray) -> NDArray[np.float64]:
    """S^T M S from a fresh pin.Data (independent of the robot's cached data)."""
    data = robot.model.createData()
    x = robot.full_configuration(q)
    S = robot.tangent_map(q)
    M = pin.crba(robot.model, data, x)
    M = np.triu(M) + np.triu(M, 1).T
    return S.T @ M @ S
