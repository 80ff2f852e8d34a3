"""Base parameters and user parametrisations of a robot's dynamics regressor.

The 10 inertial parameters per body (plus friction) are not all identifiable: some regressor
columns vanish or are linear combinations of others for every motion. The base set is found
numerically (docs/design.md section 3): stack the full regressor over random states, take a QR
decomposition with column pivoting, keep the ``r`` independent columns ``Y_I`` and express the
others as ``Y_D = Y_I K``; then ``Y pi = Y_I (pi_I + K pi_D) = Y_b theta_b``.

A :class:`Parametrisation` ``theta_b = T theta'`` encodes prior knowledge (for instance the
paper's 5-parameter model of the five-bar) on top of the base set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ..errors import ShapeError

__all__ = ["BaseParameters", "Parametrisation", "compute_base_parameters"]

# relative threshold on |R_ii| / |R_00| of the pivoted QR below which a column is dependent
BASE_RANK_RTOL = 1e-9
# entries of K smaller than this are rounding noise, set to zero for readable combinations
_K_CLEAN = 1e-10


@dataclass(frozen=True)
class BaseParameters:
    """A numerical base-parameter set.

    Attributes:
        independent: indices of the full parameters kept as base columns (``Y_b = Y[:, idx]``).
        B: (r, p) map from full to base parameters, ``theta_b = B @ pi``.
        names: one readable expression per base parameter.
        sample_error: max |Y_full - Y_b B| on the samples used (should be ~1e-13).

    """

    independent: NDArray[np.intp]
    B: NDArray[np.float64]
    names: tuple[str, ...]
    sample_error: float

    @property
    def rank(self) -> int:
        """Number of base parameters."""
        return int(self.independent.size)


def compute_base_parameters(
    Y_stack: NDArray[np.float64], full_names: list[str]
) -> BaseParameters:
    """Base parameters from a regressor stacked over many random states.

    A pivoted QR of the column-scaled stack (its R only) ranks the columns; a least-squares
    fit gives the combinations. Both cost O(rows p^2) with rows ~ 3p: the bulk of loading a
    long chain (100 joints 1.5 s, 200 joints 10 s and 1 GB here), hence
    :data:`clic.model.description.MAX_JOINTS`.

    Args:
        Y_stack: (rows, p) full regressor stacked over states.
        full_names: the p full parameter names.

    """
    p = Y_stack.shape[1]
    if len(full_names) != p:
        raise ShapeError(f"{len(full_names)} names for {p} regressor columns")
    # Columns are scaled to unit norm for the rank decision only (units differ: kg, kg m, ...).
    # A column that is rounding noise must not be scaled up into a "direction": columns below
    # BASE_RANK_RTOL x the largest norm are zeroed first (their parameter is not identifiable).
    norms = np.linalg.norm(Y_stack, axis=0)
    live = norms > BASE_RANK_RTOL * (norms.max() if norms.size else 0.0)
    scaled = Y_stack / np.where(live, norms, 1.0)
    scaled[:, ~live] = 0.0
    R, piv = scipy.linalg.qr(scaled, mode="r", pivoting=True, overwrite_a=True, check_finite=False)
    del scaled
    diag = np.abs(np.diag(R))
    r = int(np.sum(diag > BASE_RANK_RTOL * diag[0])) if diag.size and diag[0] > 0 else 0
    indep, dep = piv[:r], piv[r:]
    # K from a least-squares fit on the unscaled columns, Y_D = Y_I K: its minimum-norm
    # solution stays small where the base columns are nearly dependent (R11^-1 R12 does not)
    K = (np.linalg.lstsq(Y_stack[:, indep], Y_stack[:, dep], rcond=None)[0]
         if dep.size else np.zeros((r, 0)))
    K[np.abs(K) < _K_CLEAN] = 0.0
    B = np.zeros((r, p))
    B[np.arange(r), indep] = 1.0
    B[:, dep] = K
    order = np.argsort(indep)  # keep base parameters in the natural column order
    indep, B = indep[order], B[order]
    names = []
    for row in B:
        terms = []
        for j in np.flatnonzero(row):
            c = row[j]
            terms.append(full_names[j] if abs(c - 1) < 1e-12 else f"{c:.4g}*{full_names[j]}")
        names.append(" + ".join(terms).replace("+ -", "- "))
    err = 0.0
    for rows in range(0, Y_stack.shape[0], 512):  # in blocks: no second copy of the stack
        block = Y_stack[rows:rows + 512]
        err = max(err, float(np.max(np.abs(block - block[:, indep] @ B))))
    return BaseParameters(indep, B, tuple(names), err)


@dataclass(frozen=True)
class Parametrisation:
    """A linear parametrisation of the base parameters, ``theta_b = T @ theta_prime``.

    Attributes:
        T: (r, p') matrix.
        names: the p' parameter names.
        theta_true: the true theta' (from the robot's base parameters), if consistent.

    """

    T: NDArray[np.float64]
    names: tuple[str, ...]
    theta_true: NDArray[np.float64]

    @property
    def size(self) -> int:
        """Number of parameters p'."""
        return int(self.T.shape[1])

    def express(self, theta_b: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """Base parameters theta_b in this parametrisation: (theta', relative residual).

        theta' is the least-squares solution of T theta' = theta_b; the residual
        ||theta_b - T theta'|| / ||theta_b|| is zero (to rounding) when the parametrisation
        can express theta_b, and says how much of it it cannot otherwise (a plant whose
        change breaks the prior structure, as a payload does the paper's 5-parameter model).
        """
        theta_b = np.asarray(theta_b, dtype=float)
        theta = np.linalg.lstsq(self.T, theta_b, rcond=None)[0]
        norm = float(np.linalg.norm(theta_b))
        residual = float(np.linalg.norm(theta_b - self.T @ theta)) / norm if norm > 0 else 0.0
        return theta, residual

    @classmethod
    def identity(cls, names: tuple[str, ...], theta_b: NDArray[np.float64]) -> Parametrisation:
        """The base parametrisation itself."""
        return cls(np.eye(len(names)), tuple(names), np.array(theta_b, dtype=float))

    def __repr__(self) -> str:
        return f"Parametrisation(size={self.size}, names={list(self.names)})"
