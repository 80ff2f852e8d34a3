"""Figures of merit of a closed-loop run (used by reports, tests and the README tables).

Definitions (all on the logged samples; e is the impedance error (5), |.| the max norm over
joints unless stated):

* ``e_max_last2s``: max |e| over the last 2 s [N m];
* ``e_rms_transient``: RMS of the Euclidean norm ||e|| over [0, 8] s; ``e_rms``: over the run;
* ``settle_0.05`` / ``settle_0.01``: the time after which |e| stays below 0.05 / 0.01 (None if
  it never does);
* ``theta_rel_error``: ||theta_hat - theta|| / ||theta|| at the end (in the controller's
  parametrisation);
* ``u_peak``: max |u| [N m];
* ``chattering``: total variation of u per second, sum_k ||u_{k+1} - u_k||_1 / duration
  [N m/s]. For a smooth u it is the mean of ||du/dt||_1, independent of the rate; a switching
  u adds ~ 2 delta per sign flip, so sliding modes score high and grow with the rate.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["compute_metrics", "settle_time"]


def settle_time(t: NDArray[np.float64], err: NDArray[np.float64], level: float) -> float | None:
    """First time after which ``err`` (one value per sample) stays below ``level``."""
    above = np.flatnonzero(err >= level)
    if above.size == 0:
        return float(t[0])
    if above[-1] == t.size - 1:
        return None
    return float(t[above[-1] + 1])


def compute_metrics(t: NDArray, e: NDArray, u: NDArray, theta_hat: NDArray,
                    theta_true: NDArray, T_e: float | None) -> dict[str, float | None]:
    """The metrics of one run (see module docstring)."""
    emax = np.max(np.abs(e), axis=1)
    enorm2 = np.sum(e**2, axis=1)
    last = t >= t[-1] - 2.0
    trans = t <= 8.0
    duration = float(t[-1] - t[0]) or 1.0
    theta_err = float(np.linalg.norm(theta_hat[-1] - theta_true) / np.linalg.norm(theta_true))
    return {
        "e_max_last2s": float(np.max(emax[last])),
        "e_rms_transient": float(np.sqrt(np.mean(enorm2[trans]))),
        "e_rms": float(np.sqrt(np.mean(enorm2))),
        "settle_0.05": settle_time(t, emax, 0.05),
        "settle_0.01": settle_time(t, emax, 0.01),
        "theta_rel_error": theta_err,
        "theta_rel_error_start": float(np.linalg.norm(theta_hat[0] - theta_true)
                                       / np.linalg.norm(theta_true)),
        "u_peak": float(np.max(np.abs(u))),
        "chattering": float(np.sum(np.abs(np.diff(u, axis=0))) / duration),
        "T_e": T_e,
    }
