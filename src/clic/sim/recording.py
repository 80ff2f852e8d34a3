"""The log of a run as it goes: chunks of ticks, decimation, streaming metrics.

Both loops (:mod:`clic.sim.simulator`'s Python loop and :mod:`clic.sim.native_loop`) hand their ticks here in
chunks of :data:`CHUNK_TICKS`; the log keeps every ``log_every``-th tick and the last, the
metrics (:mod:`clic.sim.metrics`) see every tick.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidGainError, NonFiniteError, ShapeError, SimulationError
from ..native.layout import part_size
from ..util.arguments import check_allocation
from .metrics import MetricsAccumulator

__all__ = ["CHUNK_TICKS", "CONTROLLER_SERIES", "LOOP_SERIES", "MAX_TICKS", "NON_FINITE_DESIRED",
           "PAPER_SERIES", "REQUIRED", "WORLD_SERIES", "Recorder", "check_force", "check_run_size"]

# -- the log schema: what every tick of either loop logs, as (name, size) parts in the form of
# clic.native.layout ('n' joints, 'p' parameters, '3' a 3-vector, '1' a number). The compiled
# loop's world columns are the kernel's WORLD_OUT, whose names are among WORLD_SERIES.
#: the paper's signals: in every result file since its first schema
PAPER_SERIES = (("t", "1"), ("q", "n"), ("dq", "n"), ("ddq", "n"), ("u", "n"), ("tau_e", "n"),
                ("f_e", "3"), ("q_d", "n"), ("dq_d", "n"), ("ddq_d", "n"), ("e", "n"))
#: the world's: what the controller got, what it commanded, where the frame was, the truth
WORLD_SERIES = (("u_cmd", "n"), ("q_meas", "n"), ("dq_meas", "n"), ("f_e_meas", "3"),
                ("p_frame", "3"), ("v_frame", "3"), ("theta_plant", "p"))
#: what the loops log themselves
LOOP_SERIES = PAPER_SERIES + WORLD_SERIES
#: what every controller logs beside them (its telemetry; a controller may log more)
CONTROLLER_SERIES = (("q_r", "n"), ("e2", "n"), ("theta_hat", "p"))
#: the series every Result holds, the files of schema 1 included
REQUIRED = tuple(name for name, _ in PAPER_SERIES + CONTROLLER_SERIES)

#: ticks per chunk of the loop (log decimation, metrics, guard, progress, Ctrl-C)
CHUNK_TICKS = 1000
#: the failure of a desired motion that is not finite (both loops word it so)
NON_FINITE_DESIRED = "the desired motion is not finite at this tick"
#: the most ticks a run may have (the kernel counts them in 32-bit integers: 24 days at 1 kHz)
MAX_TICKS = 2**31 - 1


def check_run_size(duration: float, dt: float, log_every: int, row_bytes: int) -> int:
    """The ticks of a run of ``duration`` s at period ``dt``, refused before anything is allocated.

    ``row_bytes``: what one kept tick of the log holds. The log keeps ticks / log_every rows,
    and is concatenated once at the end (twice that memory at the peak).

    Raises:
        InvalidGainError: for more than MAX_TICKS ticks, or a log larger than the memory
            available (naming both figures and the way out).

    """
    ticks_f = duration / dt + 1
    if not ticks_f <= MAX_TICKS:
        raise InvalidGainError(
            f"duration={duration:g} s at {1 / dt:g} Hz is {ticks_f:.4g} ticks, more than the "
            f"{MAX_TICKS} a run can hold: shorten the run or lower the rate")
    ticks = int(round(duration / dt)) + 1
    kept = -(-ticks // log_every) + 1
    check_allocation(f"the log of {ticks} ticks (one kept in {log_every})", kept, 2 * row_bytes,
                     "keep fewer ticks (log_every=K, --log-every K), shorten the run or lower "
                     "the rate")
    return ticks


class Recorder:
    """The log of a run: keeps every ``log_every``-th tick and the last, measures every tick.

    Args:
        ticks: ticks of the run.
        log_every: keep one tick in this many.
        t_end: [s] time of the last tick.

    """

    def __init__(self, ticks: int, log_every: int, t_end: float) -> None:
        self.ticks, self.every = ticks, log_every
        self.kept: dict[str, list[NDArray]] = {}
        self.metrics = MetricsAccumulator(t_end)

    def add(self, k0: int, rows: dict[str, NDArray]) -> None:
        """Add the consecutive ticks k0, k0 + 1, ... (arrays with one row per tick).

        ``rows`` holds every part of :data:`LOOP_SERIES` and :data:`CONTROLLER_SERIES` (with
        ``theta_plant`` the plant's true parameters at each tick, the truth the parameter error
        is measured against), and what else the controller logs.

        Raises:
            SimulationError: for a missing series or one of the wrong width.

        """
        check_schema(rows)
        self.metrics.add(rows["t"], rows["e"], rows["u"], rows["theta_hat"], rows["theta_plant"])
        k = k0 + np.arange(rows["t"].shape[0])
        keep = (k % self.every == 0) | (k == self.ticks - 1)
        for key, value in rows.items():
            self.kept.setdefault(key, []).append(value[keep])

    def series(self) -> dict[str, NDArray[np.float64]]:
        """The kept rows of every series."""
        return {k: np.ascontiguousarray(np.concatenate(v), dtype=float) for k, v in self.kept.items()}


def check_schema(rows: dict[str, NDArray]) -> None:
    """Refuse a chunk of ticks without a series of the schema, or with one of the wrong width.

    The joints n are q's width, the parameters p theta_plant's (none for a controller without
    a parametrisation, whose theta_hat is then whatever it logs).
    """
    missing = [k for k, _ in LOOP_SERIES + CONTROLLER_SERIES if k not in rows]
    if missing:
        raise SimulationError(f"the loop or its controller did not log {missing}")
    count = rows["t"].shape[0]
    n, p = rows["q"].shape[-1], rows["theta_plant"].shape[-1]
    for name, size in LOOP_SERIES + CONTROLLER_SERIES:
        if size == "p" and p == 0:
            continue
        want = (count,) if size == "1" else (count, part_size(size, n, p))
        if rows[name].shape != want:
            raise SimulationError(f"the series {name!r} has shape {rows[name].shape}, expected {want}")


def check_force(f: NDArray[np.float64], shape: tuple[int, ...]) -> None:
    """Refuse a force profile's output of the wrong shape or with NaN/inf in it."""
    if f.shape != shape:
        raise ShapeError(f"the force profile returned shape {f.shape}, expected {shape[-1:]} [N]")
    if not np.all(np.isfinite(f)):
        raise NonFiniteError(f"the force profile returned non-finite values "
                             f"{f[~np.isfinite(f)][:3]}")
