"""A Cartesian target impedance at a frame, and the joint reference q_r it gives a controller.

The target (docs/design.md section 4c) is the task-space twin of the joint target (3)::

    Md (x_r'' - x_d'') + Bd (x_r' - x_d') + Kd (x_r - x_d) = f_e

on the task coordinates x of a frame: some of its world position axes, and optionally its
orientation (world-frame rotation vectors: R_r = Exp(z_w) R_d). Md, Bd, Kd are symmetric
positive-definite matrices; :func:`cartesian_target` sets Md to the robot's own Cartesian
inertia Lambda = (J M^-1 J^T)^-1 at a posture and Bd from Md and Kd by
:func:`critical_damping` (not 2 sqrt(Kd), which is critical only for a unit mass).

:class:`CartesianReference` propagates the deviation z = x_r - x_d exactly between ticks (the
input f_e linear in between, as the joint reference generator does), and maps the reference
to the joints at every tick through the robot's differential kinematics:

* q_r solves x(q_r) = x_r by Gauss-Newton steps with a damped least-squares (singularity
  robust) inverse J#, started from q_r's prediction (so the null-space motion is the
  prediction's);
* dq_r = J# v_r + N dq_pred and ddq_r = J# (a_r - J' dq_r) + N a_null, N = I - J# J, with
  a_null = ddq_h + d_n (dq_h - dq_r) + k_n (q_h - q_r) the posture stiffness toward the home
  posture q_h (a fixed posture, or the desired joint motion).

Where J is square and away from singularities (the five-bar's point P in its plane) the
reference is the joint image of x_r: x(q_r) = x_r, dq_r = J^-1 v_r, ddq_r = J^-1 (a_r - J' dq_r).
f_e is estimated from the measured interaction torque as (J J^T + lambda^2)^-1 J tau_e, which
is exact for a force (and moment) at the frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidArgumentError, InvalidGainError, ShapeError
from ..model.state import Robot
from ..util.arguments import as_vector, positive
from .impedance import discretise
from .trajectory import Desired

__all__ = ["AXES", "CartesianImpedance", "CartesianReference", "TaskError", "cartesian_constants",
           "cartesian_target", "check_target", "deviation",
           "critical_damping", "damped_inverse", "lag_damping", "natural_frequency"]

#: the task axes, in the order of a world-aligned frame Jacobian's rows
AXES = ("x", "y", "z", "rx", "ry", "rz")
#: the singularity-robust inverse: below SINGULAR_BAND of its smallest singular value the
#: damping lambda^2 = MAX_DAMPING^2 (1 - (sigma_min / SINGULAR_BAND)^2) sets in (zero above it,
#: so the inverse is exact away from singularities)
SINGULAR_BAND, MAX_DAMPING = 0.02, 0.05
#: [1/s^2] the posture stiffness of the null space (its damping 2 sqrt of it: critical)
POSTURE_STIFFNESS = 25.0
#: Gauss-Newton steps of q_r onto x_r per tick at most, and the task residual they stop at
IK_ITERATIONS, IK_TOL = 5, 1e-12
#: relative asymmetry accepted of a given Md, Bd, Kd
SYMMETRY_TOL = 1e-12


def _spd(name: str, value: ArrayLike, m: int) -> NDArray[np.float64]:
    """``value`` (scalar, m diagonal entries or an m x m matrix) as a checked SPD matrix."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.ndim == 1:
        if arr.size != m:
            raise ShapeError(f"{name} has {arr.size} diagonal entries but the task has {m} axes")
        arr = np.diag(arr)
    if arr.shape != (m, m):
        raise ShapeError(f"{name} has shape {arr.shape}; the task has {m} axes: give ({m}, {m})")
    if not np.all(np.isfinite(arr)):
        raise InvalidGainError(f"{name} has non-finite entries: {arr.tolist()}")
    if np.abs(arr - arr.T).max() > SYMMETRY_TOL * max(1.0, np.abs(arr).max()):
        raise InvalidGainError(f"{name} must be symmetric, got {arr.tolist()}")
    arr = 0.5 * (arr + arr.T)
    if np.linalg.eigvalsh(arr).min() <= 0.0:
        raise InvalidGainError(f"{name} must be positive definite (eigenvalues "
                               f"{np.linalg.eigvalsh(arr).tolist()})")
    return arr


def _sqrt_spd(A: NDArray[np.float64]) -> NDArray[np.float64]:
    w, V = np.linalg.eigh(A)
    return (V * np.sqrt(w)) @ V.T


def critical_damping(Md: ArrayLike, Kd: ArrayLike, zeta: float = 1.0) -> NDArray[np.float64]:
    """Bd = 2 zeta Md^1/2 (Md^-1/2 Kd Md^-1/2)^1/2 Md^1/2: every mode of the target at ``zeta``.

    The double-diagonalisation design (Albu-Schaeffer et al., 2003): in the coordinates that make
    Md the identity and Kd diagonal (omega_i^2), Bd is diag(2 zeta omega_i), so each mode
    m'' + 2 zeta omega_i m' + omega_i^2 m = 0 has damping ratio zeta. For one axis of mass m it is
    2 zeta sqrt(m k); 2 sqrt(k) is critical only for m = 1 (lbr_fri_ros2_stack#247).
    """
    m = np.asarray(Md, dtype=float)
    m = m if m.ndim == 2 else np.diag(np.atleast_1d(m))
    Md_, Kd_ = _spd("Md", m, m.shape[0]), _spd("Kd", Kd, m.shape[0])
    S = _sqrt_spd(Md_)
    Si = np.linalg.inv(S)
    B = 2.0 * positive("zeta", zeta) * S @ _sqrt_spd(Si @ Kd_ @ Si) @ S
    return 0.5 * (B + B.T)


def damped_inverse(J: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """(J#, lambda^2): the singularity-robust inverse J^T (J J^T + lambda^2 I)^-1 of an m x n J.

    lambda^2 is zero while J's smallest singular value is above SINGULAR_BAND (J# is then the
    pseudo-inverse, J^-1 for a square J) and grows to MAX_DAMPING^2 as it goes to zero.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    # more task axes than joints: the missing singular values are zero
    s_min = float(s[-1]) if s.size and J.shape[0] <= J.shape[1] else 0.0
    lam2 = 0.0 if s_min >= SINGULAR_BAND else MAX_DAMPING**2 * (1.0 - (s_min / SINGULAR_BAND) ** 2)
    return (Vt.T * (s / (s**2 + lam2))) @ U.T, lam2


@dataclass(frozen=True, init=False)
class CartesianImpedance:
    """A Cartesian target impedance at a frame (module docstring).

    Args:
        frame: the frame whose motion the target shapes (its origin is where f_e acts).
        axes: the task axes, names of :data:`AXES`; the rotations all three or none. They are
            kept in AXES' order (the Jacobian's rows), and Md, Bd, Kd with them.
        Md, Bd, Kd: desired inertia [kg, kg m^2], damping [N s/m, N m s/rad] and stiffness
            [N/m, N m/rad] of the task axes, in the order of ``axes``: scalars, diagonals or
            symmetric matrices.
        posture_stiffness: [1/s^2] k_n of the null-space posture term (damping 2 sqrt(k_n)).
        home: the posture the null space is pulled toward (None: the desired joint motion).

    """

    frame: str
    axes: tuple[str, ...]
    md: NDArray[np.float64]
    bd: NDArray[np.float64]
    kd: NDArray[np.float64]
    posture_stiffness: float
    home: NDArray[np.float64] | None

    def __init__(self, frame: str, axes: Sequence[str], Md: ArrayLike, Bd: ArrayLike,
                 Kd: ArrayLike, posture_stiffness: float = POSTURE_STIFFNESS,
                 home: ArrayLike | None = None) -> None:
        axes = tuple(axes)
        bad = [a for a in axes if a not in AXES]
        if bad or not axes or len(set(axes)) != len(axes):
            raise InvalidArgumentError(f"task axes {list(axes)}: give distinct names of "
                                       f"{', '.join(AXES)}")
        rot = [a for a in axes if a.startswith("r")]
        if rot and len(rot) != 3:
            raise InvalidArgumentError(f"task axes {list(axes)}: the orientation is a task of "
                                       "all three rotations (rx, ry, rz) or none")
        m = len(axes)
        # Md, Bd, Kd are given in the order of ``axes``; they are kept in the Jacobian's
        perm = np.argsort([AXES.index(a) for a in axes], kind="stable")
        object.__setattr__(self, "frame", str(frame))
        object.__setattr__(self, "axes", tuple(axes[i] for i in perm))
        for name, value in (("md", Md), ("bd", Bd), ("kd", Kd)):
            object.__setattr__(self, name, _spd(name.capitalize(), value, m)[np.ix_(perm, perm)])
        object.__setattr__(self, "posture_stiffness",
                           positive("posture_stiffness", posture_stiffness, allow_zero=True))
        object.__setattr__(self, "home", None if home is None
                           else np.asarray(home, dtype=float).copy())

    @property
    def rows(self) -> NDArray[np.intp]:
        """The task axes' rows of a world-aligned frame Jacobian."""
        return np.array([AXES.index(a) for a in self.axes])

    @property
    def m(self) -> int:
        """Number of task axes."""
        return len(self.axes)

    @property
    def rotation(self) -> bool:
        """Whether the orientation is part of the task."""
        return "rx" in self.axes

    @property
    def Md(self) -> NDArray[np.float64]:
        """Desired inertia matrix (as the joint target's, for the logs)."""
        return self.md

    @property
    def A(self) -> NDArray[np.float64]:
        """State matrix of the deviation z = x_r - x_d: z'' = Md^-1 (f_e - Bd z' - Kd z)."""
        m = self.m
        Mi = np.linalg.inv(self.md)
        return np.block([[np.zeros((m, m)), np.eye(m)], [-Mi @ self.kd, -Mi @ self.bd]])

    def energy(self, z: NDArray[np.float64], dz: NDArray[np.float64]) -> float:
        """[J] the target's stored energy 1/2 z'^T Md z' + 1/2 z^T Kd z (the passivity storage)."""
        return 0.5 * float(dz @ self.md @ dz + z @ self.kd @ z)

    def __repr__(self) -> str:
        return (f"CartesianImpedance(frame={self.frame!r}, axes={self.axes}, "
                f"Md={np.round(self.md, 6).tolist()}, Kd={np.round(self.kd, 6).tolist()})")


def task_axes(robot: Robot, frame: str, q: NDArray[np.float64], axes: str | Sequence[str]
              ) -> tuple[str, ...]:
    """``"position"`` (the world axes the frame moves along), ``"pose"`` (also the rotations)."""
    if not isinstance(axes, str):
        names = tuple(axes)
        bad = [a for a in names if a not in AXES]
        if bad or not names or len(set(names)) != len(names):
            raise InvalidArgumentError(f"task axes {list(names)}: give distinct names of "
                                       f"{', '.join(AXES)}, 'position' or 'pose'")
        return tuple(a for a in AXES if a in names)  # the Jacobian's row order
    if axes not in ("position", "pose"):
        raise InvalidArgumentError(f"axes={axes!r}: use 'position', 'pose' or a list of {AXES}")
    J = robot.frame_jacobian(q, frame)
    moving = tuple(AXES[i] for i in range(3) if np.abs(J[i]).max() > 1e-9)
    return moving + (AXES[3:] if axes == "pose" else ())


def lag_damping(stiffness: float, normal: ArrayLike, lag: float, lin: int) -> NDArray[np.float64]:
    """[N s/m] the damping a contact of ``stiffness`` along ``normal`` takes from a lag.

    The reference answers the measured force, which lags the true one by ``lag``: against a
    surface of stiffness k the target Md x'' + Bd x' + Kd x = f(t - lag), f = -k x, has the
    characteristic Md s^2 + (Bd - k lag) s + (Kd + k) to first order: the lag takes k lag of
    the target's damping along the normal. Returned on the first ``lin`` (translational) task
    axes: k lag n n^T.
    """
    n = as_vector("normal", normal, 3)
    n = n / np.linalg.norm(n)
    return (positive("stiffness", stiffness, allow_zero=True) * positive("lag", lag, allow_zero=True)
            * np.outer(n, n))[:lin, :lin]


def cartesian_target(robot: Robot, frame: str, q: ArrayLike, stiffness: ArrayLike,
                     axes: str | Sequence[str] = "position", zeta: float = 1.0,
                     posture_stiffness: float = POSTURE_STIFFNESS,
                     home: ArrayLike | None = None,
                     contact: tuple[float, ArrayLike] | None = None,
                     lag: float = 0.0) -> CartesianImpedance:
    """A target with the robot's own Cartesian inertia at ``q`` and critical damping.

    Md = Lambda(q) = (J M^-1 J^T)^-1 on the task rows, Kd = ``stiffness`` (per axis or a
    matrix, in AXES' order), Bd = :func:`critical_damping` (Md, Kd, zeta); with ``contact`` = (k [N/m],
    normal) and the measurement's ``lag`` [s], plus :func:`lag_damping` (k lag along the
    normal), so that the target keeps its damping against that surface under that lag.

    Raises:
        InvalidArgumentError: if the task is not reachable at q (J has rank < task axes), or
            a contact is given for a task without the three position axes.

    """
    q = as_vector("q", q, robot.n)
    names = task_axes(robot, frame, q, axes)
    rows = [AXES.index(a) for a in names]
    J = robot.frame_jacobian(q, frame)[rows]
    if np.linalg.matrix_rank(J, tol=1e-9) < len(rows):
        raise InvalidArgumentError(f"{robot.name}: {frame} cannot move along every task axis "
                                   f"{list(names)} at q={q.tolist()} (J has rank "
                                   f"{np.linalg.matrix_rank(J, tol=1e-9)}); drop an axis")
    Lam = np.linalg.inv(J @ np.linalg.solve(robot.mass_matrix(q), J.T))
    Lam = 0.5 * (Lam + Lam.T)
    Kd = _spd("Kd", stiffness, len(rows))
    Bd = critical_damping(Lam, Kd, zeta)
    if contact is not None:
        lin = sum(1 for a in names if not a.startswith("r"))
        if lin != 3:
            raise InvalidArgumentError(f"a contact's damping needs the three position axes in "
                                       f"the task, not {list(names)}")
        Bd[:3, :3] += lag_damping(contact[0], contact[1], lag, 3)
    return CartesianImpedance(frame, names, Lam, Bd, Kd, posture_stiffness, home)


def natural_frequency(target: CartesianImpedance) -> float:
    """[rad/s] the target's fastest mode: sqrt of the largest eigenvalue of Md^-1 Kd."""
    return float(np.sqrt(np.linalg.eigvals(np.linalg.solve(target.md, target.kd)).real.max()))


class Task(NamedTuple):
    """The frame's task motion: position, rotation, velocity and acceleration on its rows."""

    p: NDArray[np.float64]
    R: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]


class _Kinematics:
    """The task kinematics of a target on one robot state: x(q), J(q), J'(q, dq) dq."""

    def __init__(self, robot: Robot, target: CartesianImpedance) -> None:
        self.robot, self.frame = robot, target.frame
        self.rows, self.rot = target.rows, target.rotation
        self.lin = self.rows[self.rows < 3]

    def pose(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        M = self.robot.frame_placement(q, self.frame)
        return M.translation.copy(), M.rotation.copy()

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.robot.frame_jacobian(q, self.frame)[self.rows]

    def task(self, q: NDArray, dq: NDArray, ddq: NDArray) -> Task:
        """The frame's motion at (q, dq, ddq) on the task rows."""
        p, R = self.pose(q)
        J = self.robot.frame_jacobian(q, self.frame)
        return Task(p, R, (J @ dq)[self.rows],
                    (J @ ddq + self.robot.frame_bias(q, dq, self.frame))[self.rows])

    def difference(self, p: NDArray, R: NDArray, q: NDArray) -> NDArray[np.float64]:
        """The task error (p, R) - x(q): positions, then the world rotation vector log(R R(q)^T)."""
        p_q, R_q = self.pose(q)
        e = (p - p_q)[self.lin]
        return np.concatenate([e, pin.log3(R @ R_q.T)]) if self.rot else e

    def force(self, q: NDArray[np.float64], tau_e: NDArray[np.float64]) -> NDArray[np.float64]:
        """f_e on the task rows from the interaction torque: (J J^T + lambda^2)^-1 J tau_e."""
        J = self.jacobian(q)
        _, lam2 = damped_inverse(J)
        return np.linalg.solve(J @ J.T + lam2 * np.eye(J.shape[0]), J @ tau_e)


def deviation(kin: _Kinematics, now: Task, d: Task
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(z, z', z''): a frame's motion ``now`` as the target's deviation from the desired ``d``.

    The inverse of :meth:`CartesianReference._reference_task`: positions subtract; the
    rotation z_w = log(R R_d^T), z_w' = Jl^-1 (w - Exp(z_w) w_d) and z_w'' = Jl^-1 (alpha -
    Exp(z_w) alpha_d - (Jl z_w') x Exp(z_w) w_d) (the term dJl/dt z_w' left out, as there).
    """
    k = kin.lin.size
    z, dz, ddz = (now.p - d.p)[kin.lin], now.v[:k] - d.v[:k], now.a[:k] - d.a[:k]
    if not kin.rot:
        return z, dz, ddz
    zw = pin.log3(now.R @ d.R.T)
    E = pin.exp3(zw)
    Jl = pin.Jexp3(zw).T
    w_d = E @ d.v[k:]
    dzw = np.linalg.solve(Jl, now.v[k:] - w_d)
    ddzw = np.linalg.solve(Jl, now.a[k:] - E @ d.a[k:] - np.cross(Jl @ dzw, w_d))
    return (np.concatenate([z, zw]), np.concatenate([dz, dzw]), np.concatenate([ddz, ddzw]))


class CartesianReference:
    """The joint reference (q_r, dq_r, ddq_r) of a Cartesian target (module docstring).

    Args:
        robot: a robot state of its own (its kinematics are queried every tick).
        target: the :class:`CartesianImpedance`.
        dt: [s] control period.

    """

    def __init__(self, robot: Robot, target: CartesianImpedance, dt: float) -> None:
        check_target(robot, target)
        self.robot, self.target, self.dt = robot, target, positive("dt", dt)
        self.n, self.m = robot.n, target.m
        self.kin = _Kinematics(robot, target)
        self.Phi, self.G0, self.G1 = discretise(target.A, dt)
        self._Mi = np.linalg.inv(target.md)
        self._kn = target.posture_stiffness
        self._dn = 2.0 * np.sqrt(self._kn)
        self.z = np.zeros(2 * self.m)  # (z, z') = x_r - x_d and its rate
        self._xi = np.zeros(self.m)
        self.q_r = np.zeros(self.n)
        self.dq_r = np.zeros(self.n)
        self.ddq_r = np.zeros(self.n)
        self.f_e = np.zeros(self.m)

    def update(self, desired: Desired, tau_e: NDArray[np.float64], q: NDArray[np.float64],
               dq: NDArray[np.float64], first: bool) -> None:
        """Advance to the next tick (or start, with x_r = x(q), x_r' = J dq and q_r = q)."""
        kin, m = self.kin, self.m
        self.f_e = f = kin.force(q, tau_e)
        xi = self._Mi @ f
        d = kin.task(desired.q, desired.dq, desired.ddq)
        if first:
            q_pred, dq_pred = q.copy(), dq.copy()
            z, dz, _ = deviation(kin, kin.task(q, dq, np.zeros(self.n)), d)
            self.z = np.concatenate([z, dz])
        else:
            dt = self.dt
            q_pred = self.q_r + dt * self.dq_r + 0.5 * dt * dt * self.ddq_r
            dq_pred = self.dq_r + dt * self.ddq_r
            self.z = self.Phi @ self.z + self.G0 @ self._xi + self.G1 @ (xi - self._xi)
        self._xi = xi
        z, dz = self.z[:m], self.z[m:]
        ddz = xi - self._Mi @ (self.target.kd @ z + self.target.bd @ dz)
        p_r, R_r, v_r, a_r = self._reference_task(d, z, dz, ddz)
        q_r = q_pred if first else self._solve(p_r, R_r, q_pred)
        J = kin.jacobian(q_r)
        Jp, _ = damped_inverse(J)
        N = np.eye(self.n) - Jp @ J
        dq_r = Jp @ v_r + N @ dq_pred
        bias = self.robot.frame_bias(q_r, dq_r, self.target.frame)[kin.rows]
        self.q_r, self.dq_r = q_r, dq_r
        self.ddq_r = Jp @ (a_r - bias) + N @ self._posture(desired, q_r, dq_r)

    def _reference_task(self, d: Task, z: NDArray, dz: NDArray, ddz: NDArray) -> Task:
        """x_r = x_d + z: positions add; R_r = Exp(z_w) R_d, w_r = Jl z_w' + Exp(z_w) w_d."""
        kin = self.kin
        p = d.p.copy()
        p[kin.lin] += z[:kin.lin.size]
        if not kin.rot:
            return Task(p, d.R, d.v + dz, d.a + ddz)
        k = kin.lin.size
        zw, dzw, ddzw = z[k:], dz[k:], ddz[k:]
        E = pin.exp3(zw)
        Jl = pin.Jexp3(zw).T  # the left Jacobian of SO(3): d/dt Exp(z) = [Jl z']x Exp(z)
        w_z = Jl @ dzw
        w_d, al_d = E @ d.v[k:], E @ d.a[k:]
        # (the term dJl/dt z' is left out: second order in |z| |z'|)
        w = w_z + w_d
        al = Jl @ ddzw + np.cross(w_z, w_d) + al_d
        return Task(p, E @ d.R, np.concatenate([d.v[:k] + dz[:k], w]),
                    np.concatenate([d.a[:k] + ddz[:k], al]))

    def _solve(self, p: NDArray, R: NDArray, q: NDArray) -> NDArray[np.float64]:
        """Q near ``q`` with x(q) = (p, R): Gauss-Newton with the damped inverse."""
        q = q.copy()
        for _ in range(IK_ITERATIONS):
            e = self.kin.difference(p, R, q)
            if np.abs(e).max() < IK_TOL:
                break
            q += damped_inverse(self.kin.jacobian(q))[0] @ e
        return q

    def _posture(self, desired: Desired, q_r: NDArray, dq_r: NDArray) -> NDArray[np.float64]:
        """a_null: the posture stiffness toward home (or the desired joint motion)."""
        home = self.target.home
        if home is None:
            return desired.ddq + self._dn * (desired.dq - dq_r) + self._kn * (desired.q - q_r)
        return -self._dn * dq_r + self._kn * (home - q_r)

    @property
    def deviation(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(z, z'): x_r - x_d and its rate on the task axes."""
        return self.z[:self.m].copy(), self.z[self.m:].copy()


def check_target(robot: Robot, target: CartesianImpedance) -> None:
    """Refuse a target ``robot`` cannot follow (more task axes than joints, a wrong home).

    Raises:
        ShapeError: naming the axes or the posture.

    """
    if target.m > robot.n:
        raise ShapeError(f"the target has {target.m} task axes {list(target.axes)} but "
                         f"{robot.name} has {robot.n} joints: drop axes (at most {robot.n})")
    if target.home is not None and target.home.shape != (robot.n,):
        raise ShapeError(f"the target's home posture has {target.home.size} joints but "
                         f"{robot.name} has {robot.n}")


def cartesian_constants(K: object, robot: Robot, target: CartesianImpedance, dt: float
                        ) -> object:
    """The kernel's CartesianConstants of ``target`` on ``robot`` at period dt (``K``: the kernel)."""
    check_target(robot, target)
    ref = discretise(target.A, dt)
    kn = target.posture_stiffness
    return K.CartesianConstants(  # type: ignore[attr-defined]
        rows=[int(r) for r in target.rows], fid=robot.frame_id(target.frame), Phi=ref.Phi,
        G0=ref.G0, G1=ref.G1, Mi=np.linalg.inv(target.md), kd=target.kd, bd=target.bd, kn=kn,
        dn=2.0 * np.sqrt(kn), home=np.zeros(0) if target.home is None else target.home,
        band=SINGULAR_BAND, max_damping=MAX_DAMPING, ik_tol=IK_TOL, ik_iterations=IK_ITERATIONS,
        dt=positive("dt", dt))


class TaskError:
    """The Cartesian impedance error of a run, mapped to the joints (what the logs call e).

    e_x = f_e - (Md z'' + Bd z' + Kd z) on the task axes, the frame's motion taken as the
    target's deviation z from the desired (:func:`deviation`; for positions that is
    Md (a_d - a) + Bd (v_d - v) + Kd (x_d - x) + f_e), and e = J^T e_x [N m]: zero when the
    frame follows the target exactly. Has the joint target's signature
    (:meth:`clic.control.impedance.ImpedanceModel.error`), so the simulator logs it as e.

    Args:
        robot: a robot state of its own.
        target: the :class:`CartesianImpedance`.

    """

    def __init__(self, robot: Robot, target: CartesianImpedance) -> None:
        self.target, self.kin = target, _Kinematics(robot, target)
        self.md, self.bd, self.kd = target.md, target.bd, target.kd

    def error(self, q: NDArray, dq: NDArray, ddq: NDArray, qd: NDArray, dqd: NDArray,
              ddqd: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """The error J(q)^T e_x [N m] (class docstring); rows of ticks give rows of e."""
        if np.ndim(q) == 2:
            return np.array([self.error(*row) for row in zip(q, dq, ddq, qd, dqd, ddqd, tau_e,
                                                             strict=True)]).reshape(np.shape(q))
        kin, t = self.kin, self.target
        z, dz, ddz = deviation(kin, kin.task(q, dq, ddq), kin.task(qd, dqd, ddqd))
        e_x = kin.force(q, tau_e) - (t.md @ ddz + t.bd @ dz + t.kd @ z)
        return kin.jacobian(q).T @ e_x
