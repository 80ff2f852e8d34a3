"""Checks applied at the library's boundary (shapes, finiteness, positivity)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InvalidGainError, NonFiniteError, ShapeError

__all__ = ["all_finite", "as_matrix", "as_vector", "finite_output", "positive", "positive_gain"]


_F64 = np.dtype(np.float64)


def all_finite(*arrays: NDArray[np.float64]) -> bool:
    """Whether every entry of these small float arrays is finite (fast: one Python sum).

    A NaN or an infinity makes the sum NaN or infinite; a sum that overflows from finite
    entries (beyond 1e307) is checked entry by entry.
    """
    total = 0.0
    for a in arrays:
        total += sum(a.tolist())
    if total - total == 0.0:
        return True
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def as_vector(name: str, value: ArrayLike, n: int) -> NDArray[np.float64]:
    """Return ``value`` as a finite float vector of length ``n``.

    Raises:
        ShapeError: if the size is not ``n``.
        NonFiniteError: if an entry is NaN or infinite.

    """
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,):
        if all_finite(value):  # the control loop's fast path
            return value
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 or arr.reshape(-1).size != n or arr.ndim > 1 and arr.squeeze().ndim > 1:
        raise ShapeError(f"{name} has shape {arr.shape} but the robot has n={n}: pass {n} values")
    arr = arr.reshape(n)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} holds non-finite values {arr}: check its source")
    return arr


def as_matrix(name: str, value: ArrayLike, shape: tuple[int, int]) -> NDArray[np.float64]:
    """Return ``value`` as a finite float matrix of the given shape."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ShapeError(f"{name}.shape={arr.shape} but {shape} is required")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} holds non-finite values: check its source")
    return arr


def positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float after checking it is (strictly) positive and finite."""
    v = float(value)
    ok = np.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidGainError(f"{name}={value!r} must be finite and {bound}")
    return v


def positive_gain(name: str, value: ArrayLike, n: int, *,
                  allow_zero: bool = False) -> NDArray[np.float64]:
    """A scalar or per-joint value (gain, limit, level) as n finite positive entries.

    ``allow_zero`` accepts zero entries too (a friction level, an armature).
    """
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if np.ndim(value) == 0 \
        else as_vector(name, value, n)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0 if allow_zero else arr <= 0):
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidGainError(f"{name}={value!r} must be finite and {bound} (scalar or {n} "
                               "entries)")
    return arr


def finite_output(what: str, value: NDArray[np.float64], q: NDArray[np.float64],
                  dq: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Return ``value`` if every entry is finite; else raise, naming the inputs that caused it.

    Finite inputs can still overflow double precision (a velocity of 1e300 rad/s squared):
    NaN or infinity must never leave the model silently.

    Raises:
        NonFiniteError: if an entry of ``value`` is NaN or infinite.

    """
    total = float(value.sum())
    if total - total == 0.0 or np.all(np.isfinite(value)):  # the sum alone may overflow
        return value
    speed = "" if dq is None else f", max |dq| = {float(np.max(np.abs(dq))):.3g}"
    raise NonFiniteError(
        f"{what} is not finite at q={np.array2string(np.asarray(q), precision=4)}{speed}: the "
        "inputs overflow double precision for this robot; check their units and source")
