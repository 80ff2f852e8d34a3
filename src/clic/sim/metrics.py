"""Figures of merit of a closed-loop run (used by reports, tests and the docs' tables).

Definitions (all on the samples of every tick; e is the impedance error (5), |.| the max norm
over joints unless stated):

* ``e_max_last2s``: max |e| over the last 2 s [N m];
* ``e_rms_transient``: RMS of the Euclidean norm ||e|| over [0, 8] s; ``e_rms``: over the run;
* ``settle_0.05`` / ``settle_0.01``: the time after which |e| stays below 0.05 / 0.01 (None if
  it never does);
* ``theta_rel_error``: ||theta_hat - theta|| / ||theta|| at the end, theta the plant's true
  parameters in the controller's parametrisation at that tick (the logged ``theta_plant``: a
  payload or scaled inertias move it; :meth:`clic.world.plant.Plant.truth` says what it leaves out);
  ``theta_rel_error_start``: the same at the start; None without a truth to compare with;
* ``u_peak``: max |u| [N m];
* ``chattering``: total variation of u per second, sum_k ||u_{k+1} - u_k||_1 / duration
  [N m/s]. For a smooth u it is the mean of ||du/dt||_1, independent of the rate; a switching
  u adds ~ 2 delta per sign flip, so sliding modes score high and grow with the rate.

Every metric is a running quantity, so :class:`MetricsAccumulator` computes them chunk by chunk
while a simulation runs: on the full-rate signal even when the log keeps only every k-th tick
(``log_every``), in memory that does not grow with the run. :func:`compute_metrics` feeds a
whole logged run at once, so both are one definition.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["METRICS", "MetricsAccumulator", "compute_metrics", "relative_error", "settle_time"]

#: [s] window of e_max_last2s, measured back from the end of the run
LAST_WINDOW = 2.0
#: [s] end of the transient of e_rms_transient
TRANSIENT_END = 8.0
#: levels of the settling times
SETTLE_LEVELS = (0.05, 0.01)
#: the names of the metrics :meth:`MetricsAccumulator.result` gives
METRICS = ("e_max_last2s", "e_rms_transient", "e_rms", *(f"settle_{lv}" for lv in SETTLE_LEVELS),
           "theta_rel_error", "theta_rel_error_start", "u_peak", "chattering", "T_e")


def settle_time(t: NDArray[np.float64], err: NDArray[np.float64], level: float) -> float | None:
    """First time after which ``err`` (one value per sample) stays below ``level``."""
    above = np.flatnonzero(err >= level)
    if above.size == 0:
        return float(t[0])
    if above[-1] == t.size - 1:
        return None
    return float(t[above[-1] + 1])


class MetricsAccumulator:
    """The metrics of the module docstring, fed in consecutive chunks of ticks.

    Args:
        t_end: [s] time of the run's last tick (it fixes the last-2-s window).

    """

    def __init__(self, t_end: float) -> None:
        self.t_end = float(t_end)
        self.truth_first: NDArray[np.float64] | None = None
        self.truth_last: NDArray[np.float64] | None = None
        self.t_first: float | None = None
        self.t_last = 0.0
        self.e_max_last = -np.inf
        self.sum_sq = self.sum_sq_trans = 0.0
        self.count = self.count_trans = 0
        # per level: (settling time candidate, whether the last sample seen was above)
        self.settle: dict[float, tuple[float | None, bool]] = {}
        self.u_peak = 0.0
        self.variation = 0.0
        self.u_last: NDArray[np.float64] | None = None
        self.theta_first: NDArray[np.float64] | None = None
        self.theta_last: NDArray[np.float64] | None = None

    def add(self, t: NDArray, e: NDArray, u: NDArray, theta_hat: NDArray,
            theta_true: NDArray) -> None:
        """Add the ticks ``t`` (1-D, increasing, after every tick already added).

        ``theta_true``: the true parameters at each tick (rows like ``theta_hat``), or one
        vector for all of them.
        """
        if t.size == 0:
            return
        truth = np.asarray(theta_true, dtype=float)
        truth = np.broadcast_to(truth, np.shape(theta_hat)) if truth.ndim == 1 else truth
        if self.t_first is None:
            self.t_first = float(t[0])
            self.theta_first = np.array(theta_hat[0], dtype=float)
            self.truth_first = np.array(truth[0], dtype=float)
            self.settle = {lv: (float(t[0]), False) for lv in SETTLE_LEVELS}
        emax = np.max(np.abs(e), axis=1)
        enorm2 = np.sum(e**2, axis=1)
        last = t >= self.t_end - LAST_WINDOW
        if last.any():
            self.e_max_last = max(self.e_max_last, float(np.max(emax[last])))
        trans = t <= TRANSIENT_END
        self.sum_sq += float(np.sum(enorm2))
        self.count += t.size
        self.sum_sq_trans += float(np.sum(enorm2[trans]))
        self.count_trans += int(np.count_nonzero(trans))
        for level, (when, pending) in self.settle.items():
            above = np.flatnonzero(emax >= level)
            if pending:  # the previous chunk ended above the level: it settles now, if at all
                when = float(t[0])
            if above.size:
                k = int(above[-1])
                when, pending = (float(t[k + 1]), False) if k + 1 < t.size else (None, True)
            else:
                pending = False
            self.settle[level] = (when, pending)
        self.u_peak = max(self.u_peak, float(np.max(np.abs(u))))
        steps = np.abs(np.diff(u, axis=0))
        if self.u_last is not None:
            steps = np.vstack([np.abs(u[0] - self.u_last), steps])
        self.variation += float(np.sum(steps))
        self.u_last = np.array(u[-1], dtype=float)
        self.theta_last = np.array(theta_hat[-1], dtype=float)
        self.truth_last = np.array(truth[-1], dtype=float)
        self.t_last = float(t[-1])

    def result(self, T_e: float | None) -> dict[str, float | None]:
        """The metrics of every tick added so far."""
        if (self.t_first is None or self.theta_first is None or self.theta_last is None
                or self.truth_first is None or self.truth_last is None):
            raise ValueError("no tick was added: nothing to measure")
        duration = (self.t_last - self.t_first) or 1.0
        return {
            "e_max_last2s": float(self.e_max_last),
            "e_rms_transient": float(np.sqrt(self.sum_sq_trans / max(self.count_trans, 1))),
            "e_rms": float(np.sqrt(self.sum_sq / self.count)),
            **{f"settle_{lv}": (None if pending else when)
               for lv, (when, pending) in self.settle.items()},
            # None for a controller without parameters (no truth to compare with)
            "theta_rel_error": relative_error(self.theta_last, self.truth_last),
            "theta_rel_error_start": relative_error(self.theta_first, self.truth_first),
            "u_peak": self.u_peak,
            "chattering": self.variation / duration,
            "T_e": T_e,
        }


def relative_error(theta_hat: NDArray, theta_true: NDArray) -> float | None:
    """||theta_hat - theta|| / ||theta|| (None without a finite, non-zero truth)."""
    norm = float(np.linalg.norm(theta_true))
    if not (np.isfinite(norm) and norm > 0):
        return None
    return float(np.linalg.norm(np.asarray(theta_hat) - theta_true) / norm)


def compute_metrics(t: NDArray, e: NDArray, u: NDArray, theta_hat: NDArray,
                    theta_true: NDArray, T_e: float | None) -> dict[str, float | None]:
    """The metrics of one logged run (see module docstring); ``theta_true`` per tick or one."""
    acc = MetricsAccumulator(float(t[-1]))
    acc.add(np.asarray(t, dtype=float), np.asarray(e, dtype=float), np.asarray(u, dtype=float),
            np.asarray(theta_hat, dtype=float), np.asarray(theta_true, dtype=float))
    return acc.result(T_e)
