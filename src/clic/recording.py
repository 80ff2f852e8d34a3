"""The log of a run as it goes: chunks of ticks, decimation, streaming metrics.

Both loops (:mod:`clic.sim`'s Python loop and :mod:`clic.native.loop`) hand their ticks here in
chunks of :data:`CHUNK_TICKS`; the log keeps every ``log_every``-th tick and the last, the
metrics (:mod:`clic.metrics`) see every tick.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .errors import NonFiniteError, ShapeError, SimulationError
from .metrics import MetricsAccumulator

__all__ = ["CHUNK_TICKS", "Recorder", "check_force"]

#: ticks per chunk of the loop (log decimation, metrics, guard, progress, Ctrl-C)
CHUNK_TICKS = 1000


class Recorder:
    """The log of a run: keeps every ``log_every``-th tick and the last, measures every tick.

    Args:
        ticks: ticks of the run.
        log_every: keep one tick in this many.
        theta_true: for the metrics.
        t_end: [s] time of the last tick.

    """

    def __init__(self, ticks: int, log_every: int, theta_true: NDArray, t_end: float) -> None:
        self.ticks, self.every = ticks, log_every
        self.kept: dict[str, list[NDArray]] = {}
        self.metrics = MetricsAccumulator(t_end, theta_true)

    def add(self, k0: int, rows: dict[str, NDArray]) -> None:
        """Add the consecutive ticks k0, k0 + 1, ... (arrays with one row per tick)."""
        missing = [k for k in ("t", "e", "u", "theta_hat") if k not in rows]
        if missing:
            raise SimulationError(f"the controller did not log {missing}")
        self.metrics.add(rows["t"], rows["e"], rows["u"], rows["theta_hat"])
        k = k0 + np.arange(rows["t"].shape[0])
        keep = (k % self.every == 0) | (k == self.ticks - 1)
        for key, value in rows.items():
            self.kept.setdefault(key, []).append(value[keep])

    def series(self) -> dict[str, NDArray[np.float64]]:
        """The kept rows of every series."""
        return {k: np.ascontiguousarray(np.concatenate(v), dtype=float) for k, v in self.kept.items()}


def check_force(f: NDArray[np.float64], shape: tuple[int, ...]) -> None:
    """Refuse a force profile's output of the wrong shape or with NaN/inf in it."""
    if f.shape != shape:
        raise ShapeError(f"the force profile returned shape {f.shape}, expected {shape[-1:]} [N]")
    if not np.all(np.isfinite(f)):
        raise NonFiniteError(f"the force profile returned non-finite values {f[~np.isfinite(f)][:3]}")
