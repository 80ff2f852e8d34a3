"""Interval excitation: the sliding-window integrals Q(t), N(t) and the choice of T_e.

Eqs. (19)-(20), (31)::

    Q(t) = int_{t - tau_d}^{t} W^T W,     N(t) = int_{t - tau_d}^{t} W^T y

Both are trapezoidal sums over the window, kept as running sums with a ring buffer of the last
samples of W and y, so one tick costs O(n p^2) whatever the window length; the running sums are
recomputed from the buffer once per window to stop rounding drift.

T_e (not given by the paper, docs/design.md section 4):

* ``rule="first"`` (default): the first instant at which the window is full and
  lambda_min(Q) >= rho; Q_e, N_e are frozen there;
* ``rule="max"``: the most exciting full window seen so far (largest lambda_min >= rho),
  re-checked every ``stride`` ticks.

Re-learning (``relearn``, docs/design.md section 7): the paper freezes Q_e, N_e for ever; after
the plant changes (a payload) they describe the old plant and the composite term pulls theta_hat
back to it. With a threshold r*, every ``stride`` ticks after T_e the frozen estimate
theta_e = Q_e^-1 N_e is tested on the current full window: r = ||N - Q theta_e|| / ||N||. The
same plant gives r ~ 0 (N = Q theta for y = W theta); r > r* re-arms: T_e is forgotten (the
composite term stops), the window restarts empty, and T_e is searched anew on data after the
detection only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidGainError
from ..util.arguments import check_allocation, positive

__all__ = ["LAMBDA_STRIDE", "TE_RULES", "Excitation", "SlidingWindow", "window_periods"]

#: ticks between lambda_min evaluations once T_e is found (both CLICs: the compiled one takes it
#: as ClicConstants.stride)
LAMBDA_STRIDE = 10
#: the rules that fix T_e (module docstring)
TE_RULES = ("first", "max")


#: [periods] the longest window (the kernel counts its samples in 32-bit integers)
MAX_WINDOW = 2**31 - 2


def window_periods(dt: float, tau_d: float, n: int, p: int) -> int:
    """Control periods in a window of tau_d seconds (at least one), for n x p regressors W.

    Raises:
        InvalidGainError: if the window's samples (W and y, kept on both backends) would not
            fit in memory or in the kernel's counters: before anything is allocated.

    """
    periods = positive("tau_d", tau_d) / positive("dt", dt)
    fix = "shorten tau_d or lower the control rate"
    if not periods <= MAX_WINDOW:
        raise InvalidGainError(f"the excitation window tau_d={tau_d:g} s at dt={dt:g} s holds "
                               f"{periods:.4g} samples, more than {MAX_WINDOW}: {fix}")
    m = max(1, int(round(periods)))
    check_allocation(f"the excitation window (tau_d={tau_d:g} s at {1 / dt:g} Hz, {m} samples)",
                     m + 1, 8 * n * (p + 1), fix)
    return m


def _exceeds(Q: NDArray[np.float64], level: float) -> bool:
    """Whether lambda_min(Q) > level: Q - level I has a Cholesky factor.

    The T_e search's test at every tick: a Cholesky costs a tenth of the eigenvalues of a
    50 x 50 window (Panda's), and lambda_min itself is computed only when it passes (and every
    stride ticks for the log).
    """
    try:
        np.linalg.cholesky(Q - level * np.eye(Q.shape[0]))
    except np.linalg.LinAlgError:
        return False
    return True


class SlidingWindow:
    """Trapezoidal integrals of W^T W and W^T y over the last ``tau_d`` seconds.

    Args:
        n: rows of W.
        p: columns of W (parameters).
        dt: [s] sample period.
        tau_d: [s] window length (a whole number of periods after rounding).

    """

    def __init__(self, n: int, p: int, dt: float, tau_d: float) -> None:
        self.dt = positive("dt", dt)
        self.m = window_periods(dt, tau_d, n, p)
        self.W = np.zeros((self.m + 1, n, p))
        self.y = np.zeros((self.m + 1, n))
        self.count = 0  # samples pushed
        self._SQ = np.zeros((p, p))  # sum of W_j^T W_j over the samples in the window
        self._SN = np.zeros(p)
        self.Q = np.zeros((p, p))
        self.N = np.zeros(p)

    @property
    def full(self) -> bool:
        """Whether the window [t - tau_d, t] lies inside the recorded history."""
        return self.count > self.m

    def push(self, W: NDArray[np.float64], y: NDArray[np.float64]) -> None:
        """Add the sample at the current tick and update Q, N.

        Trapezoid over samples k-m..k: Q = dt (sum_j F_j - (F_{k-m} + F_k) / 2), F_j = W_j^T W_j.
        The end term F_{k-m} of this tick is the sample that leaves at the next one, so each
        tick computes two products W^T W (the new sample's and the new first sample's).
        """
        slots = self.m + 1
        slot = self.count % slots
        F_new, G_new = W.T @ W, W.T @ y
        if self.count > self.m:  # the oldest sample leaves the window: its F was cached
            self._SQ -= self._F_first
            self._SN -= self._G_first
        self.W[slot] = W
        self.y[slot] = y
        self._SQ += F_new
        self._SN += G_new
        self.count += 1
        if self.count % slots == 0:  # once per window (buffer full): exact sums, no drift
            self._SQ = np.einsum("kij,kil->jl", self.W, self.W)
            self._SN = np.einsum("kij,ki->j", self.W, self.y)
        if self.count == 1:
            self._F_first, self._G_first = F_new, G_new
            self.Q[:] = 0.0
            self.N[:] = 0.0
            return
        if self.full:
            first = self.count % slots
            Wf, yf = self.W[first], self.y[first]
            self._F_first, self._G_first = Wf.T @ Wf, Wf.T @ yf
        self.Q = self.dt * (self._SQ - 0.5 * (self._F_first + F_new))
        self.N = self.dt * (self._SN - 0.5 * (self._G_first + G_new))


class Excitation:
    """The window integrals plus the interval-excitation test that fixes T_e.

    Args:
        n: rows of W; p: number of parameters.
        dt: [s] control period; tau_d: [s] window length.
        rho: IE threshold on lambda_min(Q), Definition 1.
        rule: ``"first"`` (the paper's reading) or ``"max"`` (most exciting window so far).
        stride: ticks between lambda_min evaluations once they only serve the log (and, for
            ``"max"``, between re-checks).
        relearn: the re-learning threshold r* (module docstring), None: the paper's rule.

    """

    def __init__(self, n: int, p: int, dt: float, tau_d: float, rho: float,
                 rule: str = "first", stride: int = LAMBDA_STRIDE, relearn: float | None = None) -> None:
        if rule not in TE_RULES:
            raise InvalidGainError(f"rule={rule!r}: use 'first' or 'max'")
        if stride < 1:
            raise InvalidGainError(f"stride={stride} must be >= 1")
        self.window = SlidingWindow(n, p, dt, tau_d)
        self._shape = (n, p, dt, tau_d)
        self.relearn = None if relearn is None else positive("relearn", relearn)
        self.rearms: list[float] = []
        self.residual = 0.0
        self._theta_e = np.zeros(p)
        self.rho = positive("rho", rho)
        self.rule = rule
        self.stride = stride
        self.dt = dt
        self.T_e: float | None = None
        self.Q_e = np.zeros((p, p))
        self.N_e = np.zeros(p)
        self.lambda_min = 0.0
        self.lambda_e = 0.0
        self._ticks = 0

    def push(self, t: float, W: NDArray[np.float64], y: NDArray[np.float64]) -> None:
        """Add the sample of time t [s]; update lambda_min and, if the rule says so, T_e."""
        win = self.window
        win.push(W, y)
        self._ticks += 1
        searching = self.T_e is None or self.rule == "max"
        if not (searching and win.full) and self._ticks % self.stride:
            return  # lambda_min is only logged here: every stride ticks is enough
        if self._ticks % self.stride and not _exceeds(win.Q, max(self.rho, self.lambda_e)):
            return  # a search tick: the window does not pass the test (a Cholesky, not eig)
        self.lambda_min = float(np.linalg.eigvalsh(win.Q)[0])
        if win.full and self.lambda_min >= self.rho and (
            self.T_e is None or (self.rule == "max" and self.lambda_min > self.lambda_e)
        ):
            self.T_e = t
            self.Q_e = win.Q.copy()
            self.N_e = win.N.copy()
            self.lambda_e = self.lambda_min
            if self.relearn is not None:
                self._theta_e = np.linalg.solve(self.Q_e, self.N_e)
            return
        if self.relearn is not None and self.T_e is not None and win.full and \
                self._ticks % self.stride == 0:
            self.residual = float(np.linalg.norm(win.N - win.Q @ self._theta_e)
                                  / max(float(np.linalg.norm(win.N)), np.finfo(float).tiny))
            if self.residual > self.relearn:
                self.rearms.append(t)
                self.T_e = None
                self.Q_e = np.zeros_like(self.Q_e)
                self.N_e = np.zeros_like(self.N_e)
                self.lambda_e = 0.0
                self.window = SlidingWindow(*self._shape)

    def prediction_error(self, theta_hat: NDArray[np.float64]) -> NDArray[np.float64]:
        """e_p = N_e - Q_e theta_hat (= Q_e theta_tilde), zero before T_e, Eq. (19), (31)."""
        if self.T_e is None:
            return np.zeros_like(theta_hat)
        return self.N_e - self.Q_e @ theta_hat
