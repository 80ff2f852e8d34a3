"""The seed paper's closed-form model of the five-bar robot, Eqs. (32)-(36): the yardstick.

Everything here is written from the paper's formulas and table (section 4), independently of
Pinocchio, so that the URDF model can be checked against it. One erratum (docs/design.md section 2):
the paper writes theta_2 = m3 l2 lc3 + m4 lc4^2; the physics gives m4 l1 lc4, equal here since
l1 = lc4 = 0.3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FiveBarParameters", "PAPER_THETA", "PaperFiveBar", "paper_parametrisation"]

#: theta of Eq. (34) from the paper's table, to full precision.
PAPER_THETA = np.array([1.06828125, 0.64125, 1.68, 0.6, 0.6])


@dataclass(frozen=True)
class FiveBarParameters:
    """The link table of section 4. Lengths [m], masses [kg], inertias [kg m^2], kv [N m s]."""

    l1: float = 0.3
    l2: float = 0.6
    l3: float = 0.75
    l4: float = 0.6
    lc1: float = 0.15
    lc2: float = 0.3
    lc3: float = 0.375
    lc4: float = 0.3
    m1: float = 0.75
    m2: float = 1.5
    m3: float = 2.25
    m4: float = 1.5
    I1: float = 0.15
    I2: float = 0.3
    I3: float = 0.45
    I4: float = 0.3
    kv1: float = 0.6
    kv2: float = 0.6


class PaperFiveBar:
    """Closed-form dynamics of the paper's five-bar in (q1, q2), Eqs. (32)-(36).

    It also serves as a controller model (``regressor``, ``momentum_regressor``,
    ``remaining_regressor``, ``parametrisation``), the closed-form path of the benchmark.
    """

    n = 2
    name = "five_bar (closed form)"

    def __init__(self, params: FiveBarParameters | None = None) -> None:
        self.p = params or FiveBarParameters()

    @property
    def theta(self) -> NDArray[np.float64]:
        """Theta of Eq. (34), computed from the link table."""
        p = self.p
        return np.array([
            p.m1 * p.lc1**2 + p.m3 * p.lc3**2 + p.m4 * p.l1**2 + p.I1 + p.I3,
            p.m3 * p.l2 * p.lc3 + p.m4 * p.l1 * p.lc4,
            p.m2 * p.lc2**2 + p.m3 * p.l2**2 + p.m4 * p.lc4**2 + p.I2 + p.I4,
            p.kv1,
            p.kv2,
        ])

    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """M(q), Eq. (33)."""
        t = self.theta
        c = np.cos(q[1] - q[0])
        return np.array([[t[0], t[1] * c], [t[1] * c, t[2]]])

    def coriolis_matrix(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """C(q, dq) = [[0, h dq2], [-h dq1, 0]], h = -theta_2 sin(q2 - q1), Eqs. (32)-(33)."""
        h = -self.theta[1] * np.sin(q[1] - q[0])
        return np.array([[0.0, h * dq[1]], [-h * dq[0], 0.0]])

    def gravity(self, q: ArrayLike) -> NDArray[np.float64]:
        """G(q) = 0: the robot is horizontal."""
        return np.zeros(2)

    def friction(self, dq: ArrayLike) -> NDArray[np.float64]:
        """F(dq) = diag(kv1, kv2) dq, Eq. (32)."""
        return np.array([self.p.kv1 * dq[0], self.p.kv2 * dq[1]])

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """J(q) of the point P = l2 e(q2) + l3 e(q1): tau_e = J^T f_e."""
        p = self.p
        return np.array([
            [-p.l3 * np.sin(q[0]), -p.l2 * np.sin(q[1])],
            [p.l3 * np.cos(q[0]), p.l2 * np.cos(q[1])],
        ])

    def point(self, q: ArrayLike) -> NDArray[np.float64]:
        """[m] position (x, y) of P."""
        p = self.p
        return np.array([p.l2 * np.cos(q[1]) + p.l3 * np.cos(q[0]),
                         p.l2 * np.sin(q[1]) + p.l3 * np.sin(q[0])])

    def regressor(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike) -> NDArray:
        """Y(phi1, phi2, q, dq) of Eq. (34): ``Y theta = M phi1 + C phi2 + G + F``."""
        c, s = np.cos(q[1] - q[0]), np.sin(q[1] - q[0])
        return np.array([
            [phi1[0], phi1[1] * c - dq[1] * phi2[1] * s, 0.0, dq[0], 0.0],
            [0.0, phi1[0] * c + dq[0] * phi2[0] * s, phi1[1], 0.0, dq[1]],
        ])

    def momentum_regressor(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Y_p, the entries behind alpha s/(s+alpha) in Eq. (36): ``Y_p theta = M dq``."""
        c = np.cos(q[1] - q[0])
        return np.array([[dq[0], dq[1] * c, 0.0, 0.0, 0.0], [0.0, dq[0] * c, dq[1], 0.0, 0.0]])

    def remaining_regressor(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Y_o, the entries behind alpha/(s+alpha) in Eq. (36): ``Y_o theta = -C^T dq + G + F``."""
        s = np.sin(q[1] - q[0])
        w = dq[0] * dq[1] * s
        return np.array([[0.0, -w, 0.0, dq[0], 0.0], [0.0, w, 0.0, 0.0, dq[1]]])

    def parametrisation(self):  # type: ignore[no-untyped-def]
        """The paper's 5 parameters as the controller's parametrisation (T = I)."""
        from .regressor import Parametrisation

        names = ("theta1", "theta2", "theta3", "theta4", "theta5")
        return Parametrisation(np.eye(5), names, self.theta)

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> NDArray:
        """Ddq from M ddq + C dq + F = tau."""
        rhs = np.asarray(tau) - self.coriolis_matrix(q, dq) @ dq - self.friction(dq)
        return np.linalg.solve(self.mass_matrix(q), rhs)


#: full-parameter prefixes of the joint terms the paper's model has not (clic.model.joint_terms)
_JOINT_TERM_PREFIXES = ("fc_", "fo_", "Ia_")


def paper_parametrisation(robot):  # type: ignore[no-untyped-def]
    """The paper's 5 parameters on top of ``robot``'s base set: ``theta_b = T theta_paper``.

    A robot loaded with more joint terms (``friction="viscous+coulomb"``, ...) has them as
    parameters after the paper's five, named as its base parameters.

    T is fitted so that ``robot.regressor(...) @ T == PaperFiveBar().regressor(...)`` on random
    states, and the fit is checked to be exact.

    Raises:
        ValueError: if the robot's regressor is not a linear map of the paper's (not the
            paper's five-bar).

    """
    from ..errors import UrdfError
    from .regressor import Parametrisation

    if robot.n != 2:
        raise UrdfError(f"the paper's parametrisation is for the five-bar (n=2), not n={robot.n}")
    if not robot.terms.has("viscous"):
        raise UrdfError(f"the paper's parametrisation has viscous friction (theta4, theta5), but "
                        f"the robot is loaded with friction={robot.terms.friction!r}: load it "
                        "with a friction that includes 'viscous'")
    paper = PaperFiveBar()
    rng = np.random.default_rng(7)
    Yb, Yp = [], []
    for _ in range(20):
        q, dq, phi1, phi2 = rng.uniform(-1.5, 1.5, (4, 2))
        Yb.append(robot.regressor(q, dq, phi1, phi2))
        Yp.append(paper.regressor(q, dq, phi1, phi2))
    A, Bm = np.vstack(Yb), np.vstack(Yp)
    T, *_ = np.linalg.lstsq(A, Bm, rcond=None)
    T[np.abs(T) < 1e-10] = 0.0
    err = float(np.max(np.abs(A @ T - Bm)))
    if err > 1e-8:
        raise UrdfError(f"{robot.name}: regressor is not a linear map of the paper's (err {err:.2g})")
    names, theta = ["theta1", "theta2", "theta3", "theta4", "theta5"], paper.theta
    # joint terms the paper has not (Coulomb friction, offsets, an armature no body's inertia
    # absorbs: clic.model.joint_terms) are parameters of their own beside the paper's five
    extra = [k for k, row in enumerate(robot.base.B)
             if all(robot.full_parameter_names[j].startswith(_JOINT_TERM_PREFIXES)
                    for j in np.flatnonzero(row))]
    if extra:
        E = np.zeros((T.shape[0], len(extra)))
        E[extra, np.arange(len(extra))] = 1.0
        T = np.hstack([T, E])
        names += [robot.base.names[k] for k in extra]
        theta = np.concatenate([theta, robot.theta[extra]])
    return Parametrisation(T, tuple(names), theta)
