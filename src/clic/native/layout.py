"""Rows that cross the Python/C++ boundary, sliced and packed by name.

A layout is a sequence of ``(name, size)`` parts, size ``"n"`` (one entry per joint), ``"p"``
(per parameter), ``"3"`` (a 3-vector) or ``"1"`` (a number). The kernel declares each of its
rows once in ``kernel.hpp`` and exports it (``TELEMETRY``, ``WORLD_OUT``, ``NOISE``, ``WALL``);
Python reads them by name with these functions, so no offset is written on this side.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ShapeError

__all__ = ["Layout", "columns", "pack", "pack_rows", "part_size", "split", "width"]

Layout = Iterable[tuple[str, str]]


def part_size(size: str, n: int, p: int = 0) -> int:
    """Entries of a part of size ``size`` ("n", "p", "3" or "1")."""
    return {"n": n, "p": p, "3": 3, "1": 1}[size]


def width(layout: Layout, n: int, p: int = 0) -> int:
    """Entries of one row."""
    return sum(part_size(size, n, p) for _, size in layout)


def columns(layout: Layout, n: int, p: int = 0) -> dict[str, slice]:
    """Name -> the columns of that part in a row."""
    out, at = {}, 0
    for name, size in layout:
        w = part_size(size, n, p)
        out[name] = slice(at, at + w)
        at += w
    return out


def split(layout: Layout, rows: NDArray, n: int, p: int = 0) -> dict[str, NDArray]:
    """Row(s) ``(..., width)`` as named parts; a ``"1"`` part loses its last axis."""
    sizes = dict(layout)
    return {name: rows[..., cols.start] if sizes[name] == "1" else rows[..., cols]
            for name, cols in columns(layout, n, p).items()}


def pack(layout: Layout, parts: Mapping[str, ArrayLike], n: int, p: int = 0,
         what: str = "a row") -> NDArray[np.float64]:
    """One row from named parts (every part of the layout, no other): :func:`pack_rows` of one.

    Raises:
        ShapeError: for a missing or unknown part, or a part of the wrong size.

    """
    return pack_rows(layout, {name: np.reshape(np.asarray(value, dtype=float), (1, -1))
                              for name, value in parts.items()}, 1, n, p, what)[0]


def pack_rows(layout: Layout, parts: Mapping[str, ArrayLike], count: int, n: int,
              p: int = 0, what: str = "a row") -> NDArray[np.float64]:
    """``(count, width)`` C-contiguous rows from named parts of ``count`` rows each.

    Raises:
        ShapeError: for a missing or unknown part, or a part of the wrong shape (naming ``what``).

    """
    cols = columns(layout, n, p)
    if set(parts) != set(cols):
        raise ShapeError(f"{what} needs exactly the parts {sorted(cols)}, got {sorted(parts)}")
    rows = np.empty((count, width(layout, n, p)))
    for name, c in cols.items():
        value = np.asarray(parts[name], dtype=float)
        if value.shape != (count, c.stop - c.start):
            raise ShapeError(f"{what}: {name} has shape {value.shape}, expected "
                             f"{(count, c.stop - c.start)}")
        rows[:, c] = value
    return rows
