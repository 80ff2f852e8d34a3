"""Target impedance (Md, Bd, Kd), the reference generator (6)/(8) and the impedance error (5).

The target is the spring-damper behaviour (3)::

    -tau_e = Md (ddq_d - ddq) + Bd (dq_d - dq) + Kd (q_d - q)

The reference q_r is the response of this impedance to the measured tau_e, Eq. (6); the
controller then tracks q_r, and ``e = Md dde1 + Bd de1 + Kd e1`` with e1 = q_r - q, Eq. (7).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ..errors import FactorisationError, InvalidGainError, ShapeError
from ..util.arguments import as_vector, positive
from .trajectory import Desired

__all__ = ["ImpedanceModel", "ReferenceGenerator", "ReferenceMatrices", "discretise",
           "reference_matrices"]


def _diag(name: str, value: ArrayLike, n: int | None) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2:
        if arr.shape[0] != arr.shape[1] or np.any(arr != np.diag(np.diag(arr))):
            raise InvalidGainError(f"{name} must be a diagonal matrix, got shape {arr.shape}")
        arr = np.diag(arr)
    elif arr.ndim == 0:
        if n is None:
            raise ShapeError(f"{name} is a scalar: give n, or a vector of diagonal entries")
        arr = np.full(n, float(arr))
    if n is not None and arr.shape != (n,):
        raise ShapeError(f"{name} has {arr.size} diagonal entries but n={n}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidGainError(f"{name}={arr} must be finite and positive definite (entries > 0)")
    return arr


@dataclass(frozen=True, init=False)
class ImpedanceModel:
    """A diagonal, positive-definite target impedance.

    Args:
        Md: desired inertia [kg m^2]: scalar, diagonal entries or diagonal matrix.
        Bd: desired damping [N m s/rad].
        Kd: desired stiffness [N m/rad].
        n: number of joints (needed when all three are scalars).

    """

    md: NDArray[np.float64]
    bd: NDArray[np.float64]
    kd: NDArray[np.float64]

    def __init__(self, Md: ArrayLike, Bd: ArrayLike, Kd: ArrayLike, n: int | None = None) -> None:
        if n is None:
            sizes = [np.size(np.diag(v)) if np.ndim(v) == 2 else np.size(v)
                     for v in (Md, Bd, Kd) if np.ndim(v) > 0]
            n = sizes[0] if sizes else None
        object.__setattr__(self, "md", _diag("Md", Md, n))
        object.__setattr__(self, "bd", _diag("Bd", Bd, n))
        object.__setattr__(self, "kd", _diag("Kd", Kd, n))

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.md.size)

    @property
    def Md(self) -> NDArray[np.float64]:
        """Desired inertia matrix."""
        return np.diag(self.md)

    @property
    def Bd(self) -> NDArray[np.float64]:
        """Desired damping matrix."""
        return np.diag(self.bd)

    @property
    def Kd(self) -> NDArray[np.float64]:
        """Desired stiffness matrix."""
        return np.diag(self.kd)

    @property
    def A(self) -> NDArray[np.float64]:
        """State matrix of the reference generator, Eq. (9)."""
        n = self.n
        return np.block([[np.zeros((n, n)), np.eye(n)],
                         [-np.diag(self.kd / self.md), -np.diag(self.bd / self.md)]])

    def xi(self, qd: NDArray, dqd: NDArray, ddqd: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Input of the reference generator, xi in Eq. (8)."""
        return ddqd + (self.bd * dqd + self.kd * qd + tau_e) / self.md

    def error(self, q: NDArray, dq: NDArray, ddq: NDArray, qd: NDArray, dqd: NDArray,
              ddqd: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Impedance error e, Eq. (5) [N m]."""
        return self.md * (ddqd - ddq) + self.bd * (dqd - dq) + self.kd * (qd - q) + tau_e

    def factorisation(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Real factorisation s^2 + Md^-1 Bd s + Md^-1 Kd = (s + l1)(s + l2), l1 <= l2.

        Raises:
            FactorisationError: if some joint's characteristic polynomial has complex roots
                (Bd^2 < 4 Md Kd), as in the paper's Case 2.

        """
        b, k = self.bd / self.md, self.kd / self.md
        disc = b**2 - 4 * k
        if np.any(disc < 0):
            bad = np.flatnonzero(disc < 0).tolist()
            raise FactorisationError(
                f"the impedance profile has no real factorisation (s+l1)(s+l2) on joints {bad}: "
                f"Bd^2 < 4 Md Kd ({self}); use a controller that does not need one (CLIC, "
                "sliding-mode, robust) or raise Bd"
            )
        root = np.sqrt(disc)
        return (b - root) / 2, (b + root) / 2

    def __repr__(self) -> str:
        return f"ImpedanceModel(Md={self.md.tolist()}, Bd={self.bd.tolist()}, Kd={self.kd.tolist()})"


class ReferenceMatrices(NamedTuple):
    """One period of the reference system (8) with xi linear in between (first-order hold)."""

    Phi: NDArray[np.float64]  # state transition
    G0: NDArray[np.float64]  # gain on xi_k
    G1: NDArray[np.float64]  # gain on xi_{k+1} - xi_k


def reference_matrices(impedance: ImpedanceModel, dt: float) -> ReferenceMatrices:
    """Exact discretisation of (8) at period dt, from the exponential of an augmented system."""
    return discretise(impedance.A, dt)


def discretise(A: NDArray[np.float64], dt: float) -> ReferenceMatrices:
    """Exact discretisation of x' = A x + [0; I] xi, xi linear over each period dt.

    ``A`` is the (2n, 2n) state matrix of a second-order system in (position, velocity)
    (a joint-space target (8), or a Cartesian one, :mod:`clic.control.cartesian`).
    """
    n = A.shape[0] // 2
    dt = positive("dt", dt)
    B = np.vstack([np.zeros((n, n)), np.eye(n)])
    aug = np.zeros((4 * n, 4 * n))
    aug[:2 * n, :2 * n] = A * dt
    aug[:2 * n, 2 * n:3 * n] = B * dt
    aug[2 * n:3 * n, 3 * n:] = np.eye(n)
    E = scipy.linalg.expm(aug)
    return ReferenceMatrices(E[:2 * n, :2 * n], E[:2 * n, 2 * n:3 * n], E[:2 * n, 3 * n:])


class ReferenceGenerator:
    """The generated reference q_r of Eq. (6), propagated exactly between control ticks.

    The input xi is taken piecewise linear between samples (first-order hold), and the linear
    system (8) is propagated with the matrix exponential of an augmented system, so the
    discretisation is exact for piecewise-linear xi.

    Args:
        impedance: the target impedance.
        dt: [s] control period.

    """

    def __init__(self, impedance: ImpedanceModel, dt: float) -> None:
        n = impedance.n
        self.Phi, self.G0, self.G1 = reference_matrices(impedance, dt)
        self.impedance = impedance
        self.n = n
        self.state = np.zeros(2 * n)
        self._xi = np.zeros(n)

    def reset(self, q_r: ArrayLike, dq_r: ArrayLike, xi: ArrayLike) -> None:
        """Set q_r, dq_r and the current input xi."""
        self.state = np.concatenate([as_vector("q_r", q_r, self.n), as_vector("dq_r", dq_r, self.n)])
        self._xi = as_vector("xi", xi, self.n).copy()

    def update(self, desired: Desired, tau_e: NDArray[np.float64], q: NDArray[np.float64],
               dq: NDArray[np.float64], first: bool) -> None:
        """Advance to the next tick with the measured tau_e (or start at q_r = q, dq_r = dq)."""
        xi = self.impedance.xi(desired.q, desired.dq, desired.ddq, tau_e)
        if first:
            self.reset(q, dq, xi)
        else:
            self.advance(xi)

    def advance(self, xi_next: NDArray[np.float64]) -> None:
        """Propagate over one period to the next sample, whose input is ``xi_next``."""
        self.state = self.Phi @ self.state + self.G0 @ self._xi + self.G1 @ (xi_next - self._xi)
        self._xi = xi_next.copy()

    @property
    def q_r(self) -> NDArray[np.float64]:
        """Reference position."""
        return self.state[:self.n]

    @property
    def dq_r(self) -> NDArray[np.float64]:
        """Reference velocity."""
        return self.state[self.n:]

    @property
    def ddq_r(self) -> NDArray[np.float64]:
        """Reference acceleration at the current sample, from (8)."""
        imp = self.impedance
        return self._xi - (imp.kd * self.q_r + imp.bd * self.dq_r) / imp.md
