"""Checks applied at the library's boundary (types, shapes, finiteness, positivity, sizes).

Every setting a user gives goes through one of these helpers, so the same bad value gives the
same :class:`~clic.errors.ClicError` wherever it enters and on both backends: a string, a bool,
None or a list where a number is meant, NaN or infinity, a value out of range, a whole number
that is not whole, or a size that would not fit in memory.
"""

from __future__ import annotations

import numbers
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidGainError, NonFiniteError, ShapeError

__all__ = ["all_finite", "as_matrix", "as_vector", "available_memory", "check_allocation",
           "finite_output", "number", "positive", "positive_gain", "real_array", "unit_vector",
           "vector3", "whole"]


_F64 = np.dtype(np.float64)
#: numpy kinds accepted as numbers: signed and unsigned integers, floats (not bool, str, object)
_NUMERIC_KINDS = "iuf"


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


def _describe(value: object) -> str:
    text = repr(value)
    return f"{text[:60]}{'...' if len(text) > 60 else ''} ({type(value).__name__})"


def number(name: str, value: object) -> float:
    """``value`` as a float, if it is a real number (not a bool, a string, None or a sequence).

    Raises:
        InvalidGainError: naming ``name`` and what was given.

    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidGainError(f"{name} must be a number, got {_describe(value)}")
    try:
        return float(value)
    except OverflowError:  # an int beyond 1.8e308
        raise InvalidGainError(f"{name}={value!r} is too large for double precision") from None


def whole(name: str, value: object, lo: int = 0, hi: int | None = None) -> int:
    """``value`` as an int, if it is a whole number in lo..hi (a float without fraction too).

    Raises:
        InvalidGainError: for anything else (a bool, a fraction, NaN, a string, out of range).

    """
    span = f"{lo}..{hi}" if hi is not None else f">= {lo}"
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidGainError(f"{name} must be a whole number ({span}), got {_describe(value)}")
    if isinstance(value, numbers.Integral):
        out = int(value)
    else:
        try:
            v = float(value)
        except OverflowError:  # a Fraction beyond double precision
            raise InvalidGainError(f"{name}={value!r} must be a whole number ({span})") from None
        if not (np.isfinite(v) and v == int(v)):
            raise InvalidGainError(f"{name}={value!r} must be a whole number ({span})")
        out = int(v)
    if out < lo or (hi is not None and out > hi):
        raise InvalidGainError(f"{name}={value!r} must be a whole number in {span}")
    return out


def real_array(name: str, value: object) -> NDArray[np.float64]:
    """``value`` (a number or an array-like of numbers) as a float array, any shape.

    Raises:
        ShapeError: if it is not numbers (strings, None, ragged lists, objects).

    """
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:  # ragged nesting
        raise ShapeError(f"{name} must be numbers, got {_describe(value)} ({exc})") from None
    if arr.dtype.kind not in _NUMERIC_KINDS:
        raise ShapeError(f"{name} must be numbers within double precision, got "
                         f"{_describe(value)}")
    return arr.astype(float, copy=False)


def as_vector(name: str, value: ArrayLike, n: int, size: str = "the robot has n"
              ) -> NDArray[np.float64]:
    """Return ``value`` as a finite float vector of length ``n``.

    ``size`` names what n counts in the message (``"the parametrisation has p"`` for an
    estimate).

    Raises:
        ShapeError: if the size is not ``n`` or the entries are not numbers.
        NonFiniteError: if an entry is NaN or infinite.

    """
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,):
        if all_finite(value):  # the control loop's fast path
            return value
    arr = real_array(name, value)
    if arr.ndim == 0 or arr.reshape(-1).size != n or arr.ndim > 1 and arr.squeeze().ndim > 1:
        raise ShapeError(f"{name} has shape {arr.shape} but {size}={n}: pass {n} values")
    arr = arr.reshape(n)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} holds non-finite values {arr}: check its source")
    return arr


def as_matrix(name: str, value: ArrayLike, shape: tuple[int, int]) -> NDArray[np.float64]:
    """Return ``value`` as a finite float matrix of the given shape."""
    arr = real_array(name, value)
    if arr.shape != shape:
        raise ShapeError(f"{name}.shape={arr.shape} but {shape} is required")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} holds non-finite values: check its source")
    return arr


def vector3(name: str, value: ArrayLike, unit: str = "") -> NDArray[np.float64]:
    """``value`` as 3 finite numbers (a point, a direction, a force).

    Raises:
        ShapeError: naming ``name``, what was given and the ``unit`` expected.

    """
    arr = real_array(name, value)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}={value!r} must be 3 finite numbers{unit and f' [{unit}]'}")
    return arr


def unit_vector(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` (3 finite numbers, not all zero) scaled to unit length, without overflow.

    The vector is divided by its largest entry before its norm is taken, so components of any
    finite size (1e-300 or 1e300) give the same direction.

    Raises:
        ShapeError: if it is not 3 finite numbers, or is zero (no direction).

    """
    arr = vector3(name, value)
    scale = float(np.abs(arr).max())
    if scale == 0.0:
        raise ShapeError(f"{name} is zero ({value!r}): give a direction")
    arr = arr / scale
    return arr / float(np.linalg.norm(arr))


def positive(name: str, value: object, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float after checking it is a (strictly) positive finite number."""
    v = number(name, value)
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
    if np.ndim(real_array(name, value)) == 0:
        arr = np.full(n, positive(name, value, allow_zero=allow_zero))
    else:
        arr = as_vector(name, value, n)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0 if allow_zero else arr <= 0):
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidGainError(f"{name}={value!r} must be finite and {bound} (scalar or {n} "
                               "entries)")
    return arr


def _read_number(path: str, field: str | None = None) -> int | None:
    """A number from a /proc or /sys file (the value of ``field``, in kB, if given)."""
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    try:
        if field is None:
            return int(text.split()[0])
        for line in text.splitlines():
            if line.startswith(field):
                return int(line.split()[1]) * 1024
    except (ValueError, IndexError):
        pass
    return None


def available_memory() -> int:
    """[bytes] memory this process can still allocate, or 8 GiB if nothing says.

    The least of: the machine's MemAvailable, the room left under this process' address-space
    limit (``ulimit -v``) and under its cgroup's memory limit (a container's).
    """
    import resource

    room = [v for v in (_read_number("/proc/meminfo", "MemAvailable:"),) if v is not None]
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    size = _read_number("/proc/self/status", "VmSize:")
    if soft != resource.RLIM_INFINITY and size is not None:
        room.append(max(soft - size, 0))
    limit = _read_number("/sys/fs/cgroup/memory.max")
    used = _read_number("/sys/fs/cgroup/memory.current")
    if limit is not None and used is not None:
        room.append(max(limit - used, 0))
    return min(room) if room else 8 << 30


def check_allocation(what: str, count: float, bytes_each: float, fix: str,
                     limit: int | None = None) -> None:
    """Refuse, before allocating it, an array of ``count`` items that would not fit.

    ``limit``: [bytes] at most this (default: half the memory available now).

    Raises:
        InvalidGainError: naming what, how much it needs, what is available, and ``fix``.

    """
    need = float(count) * float(bytes_each)
    allowed = available_memory() // 2 if limit is None else limit
    if not need <= allowed:
        raise InvalidGainError(f"{what} needs {need / 2**30:.3g} GiB ({count:.4g} x "
                               f"{bytes_each:g} bytes), more than the {allowed / 2**30:.3g} GiB "
                               f"available: {fix}")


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
