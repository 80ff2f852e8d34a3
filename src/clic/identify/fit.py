"""Identification of a robot's base parameters from a log, in two forms, by weighted least squares.

The model is Y(q, dq, ddq) theta_b = tau + tau_e on the robot's base parameters (its
inertial base, then the friction and armature columns of its joint terms, :func:`~clic.load_robot`'s
``friction=`` and ``armature=``), on a serial arm or a closed chain (through S). Two forms give
the rows (docs/identification.md):

* ``"filtered"`` (a), the one CLIC uses: W = alpha Y_p + LP[Y_o - alpha Y_p] and y = LP[tau + tau_e]
  with LP = alpha / (s + alpha), exact for signals linear between samples, started as CLIC's
  are, so that W theta = y holds from the first sample. It needs no acceleration. The first
  TRANSIENT / alpha seconds are left out.
* ``"classic"`` (b): q, dq and tau through a zero-phase Butterworth low-pass (order
  BUTTER_ORDER, cut-off ``cutoff``), ddq the derivative of the filtered dq; EDGE seconds at each
  end (the zero-phase filter's edges) are left out.

The fit (:func:`fit`) is least squares on column-scaled rows, weighted per joint by 1/sigma_j
(sigma_j the RMS residual of joint j, from a first unweighted fit). Where the data do not see a
direction (singular value below RANK_RTOL of the largest) the estimate keeps the prior's (the
URDF's) component: theta = theta_0 + V_r S_r^-1 U_r^T (y - Y theta_0). The report gives the
rank, the condition number of the scaled regressor, standard errors (for a residual correlated
from sample to sample, as a filtered one is), and the relative RMS of
each joint's torque on the training and the held-out data, always in form (b) so that every
model is measured alike.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from ..control.filters import first_order_weights
from ..errors import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..model.state import Robot
from ..util.arguments import positive
from .consistent import consistent_fit, inconsistent_bodies, preimage
from .logs import VELOCITIES, JointLog, Preparation, velocity_from_positions

__all__ = ["ALPHA", "CUTOFF", "FORMS", "Identification", "Rows", "ShortLogError", "evaluate",
           "fit", "rows"]

#: the forms of the rows
FORMS = ("filtered", "classic")
#: [1/s] the filtered form's bandwidth
ALPHA = 10.0
#: [Hz] the classic form's zero-phase low-pass cut-off, and the Butterworth order
CUTOFF, BUTTER_ORDER = 15.0, 4
#: the filtered form's start left out, in time constants 1/alpha (the rows are exact from the
#: first sample; what is left out is the filters' memory of a log's first, noisiest samples)
TRANSIENT = 1.0
#: [s] left out at each end of a zero-phase filtered record
EDGE = 0.2
#: singular values below this fraction of the largest are directions the data do not see
RANK_RTOL = 1e-6
#: the held-out fraction of the log (its end) by default
HOLDOUT = 0.3
#: the largest lag-one autocorrelation of the residual the standard errors take
MAX_RHO = 0.9999


@dataclass
class Rows:
    """Regressor rows (N, n, p) and torques (N, n) of the samples used.

    ``dq``: the velocity the classic form's rows were built at (its zero-phase filtered dq), for
    a model whose friction is not in the regressor (:mod:`clic.identify.published`); None for
    the filtered form, whose rows are filtered through time.
    """

    Y: NDArray[np.float64]
    y: NDArray[np.float64]
    t: NDArray[np.float64]
    dq: NDArray[np.float64] | None = None


def _butter(x: NDArray[np.float64], cutoff: float, rate: float) -> NDArray[np.float64]:
    b, a = scipy.signal.butter(BUTTER_ORDER, cutoff / (0.5 * rate))
    return scipy.signal.filtfilt(b, a, x, axis=0)


def rows(dynamics: Dynamics, log: JointLog, form: str = "filtered", alpha: float = ALPHA,
         cutoff: float = CUTOFF, held: bool = False,
         progress: Callable[[float], None] | None = None) -> Rows:
    """The rows of one form on a log, segment by segment (module docstring, :func:`_rows`).

    A log cut at its gaps (``JointLog.breaks``) gets each segment's rows on their own: the
    filters restart, the zero-phase filter's edges are left out of each.

    Raises:
        InvalidArgumentError: for an unknown form, or no segment long enough for it.

    """
    if form not in FORMS:
        raise InvalidArgumentError(f"form={form!r}: use one of {', '.join(FORMS)}")
    segments = log.segments()
    if len(segments) == 1:
        return _rows(dynamics, segments[0], form, alpha, cutoff, held, progress)
    total = sum(seg.t.size for seg in segments)
    done, out = 0, []
    for seg in segments:
        part = (None if progress is None  # noqa: E731
                else (lambda f, d=done, w=seg.t.size: progress((d + f * w) / total)))
        try:
            out.append(_rows(dynamics, seg, form, alpha, cutoff, held, part))
        except ShortLogError:
            pass  # a segment too short for this form gives no rows
        done += seg.t.size
    if not out:
        raise InvalidArgumentError(f"{log.source}: no segment is long enough for the {form} form")
    return Rows(np.concatenate([r.Y for r in out]), np.concatenate([r.y for r in out]),
                np.concatenate([r.t for r in out]),
                None if out[0].dq is None else np.concatenate([r.dq for r in out]))


class ShortLogError(InvalidArgumentError):
    """A log (or a segment of one) too short for a form."""


def _rows(dynamics: Dynamics, log: JointLog, form: str, alpha: float, cutoff: float,
          held: bool, progress: Callable[[float], None] | None) -> Rows:
    """The rows of one form on a uniformly sampled log (module docstring).

    ``dynamics``: the robot's model per sample (a :class:`~clic.model.state.Robot` or its
    compiled :class:`~clic.model.native_robot.NativeRobot`). ``held``: the logged torque is
    the command held from each sample to the next (a simulator's or a drive's zero-order
    hold), not a sampled measurement: the filtered form then filters it exactly as held, and
    the classic form takes the mean of the torques on either side of each sample.
    """
    dt = float(np.median(np.diff(log.t)))
    rate = 1.0 / dt
    N, n = log.t.size, log.n
    ext = log.tau if log.tau_e is None else log.tau + log.tau_e
    step = max(N // 50, 1)
    if form == "classic":
        cutoff = positive("cutoff", cutoff)
        if cutoff >= 0.5 * rate:
            raise InvalidArgumentError(f"cutoff={cutoff} Hz is above the log's Nyquist "
                                       f"frequency ({0.5 * rate:g} Hz)")
        edge = int(np.ceil(EDGE * rate))
        if N <= max(2 * edge + 10, 3 * (BUTTER_ORDER + 1) * 2):
            raise ShortLogError(f"{log.source}: {N} samples is too short for the classic form "
                                f"(it leaves out {EDGE} s at each end)")
        if held:  # the torque acting at t_k: half the period before, half after
            ext = np.concatenate([ext[:1], 0.5 * (ext[1:] + ext[:-1])])
        q, dq, tau = (_butter(x, cutoff, rate) for x in (log.q, log.dq, ext))
        ddq = np.gradient(dq, dt, axis=0)
        keep = np.arange(edge, N - edge)
        Y = np.empty((keep.size, n, 0))
        for i, k in enumerate(keep):
            Yk = dynamics.regressor(q[k], dq[k], ddq[k], dq[k])
            if i == 0:
                Y = np.empty((keep.size, *Yk.shape))
            Y[i] = Yk
            if progress is not None and i % step == 0:
                progress(i / keep.size)
        return Rows(Y, tau[keep], log.t[keep], dq[keep])
    alpha = positive("alpha", alpha)
    Yp = Z = np.empty(0)
    for k in range(N):
        momentum, remaining = dynamics.momentum_remaining(log.q[k], log.dq[k])
        if k == 0:
            Yp, Z = np.empty((N, *momentum.shape)), np.empty((N, *momentum.shape))
        Yp[k], Z[k] = momentum, remaining - alpha * momentum
        if progress is not None and k % step == 0:
            progress(k / N)
    w = first_order_weights(alpha, dt)
    b, a = [w.b1, w.b0], [1.0, -w.decay]  # x_k = decay x_{k-1} + b0 u_{k-1} + b1 u_k

    def lowpass(u: NDArray[np.float64], start: NDArray[np.float64]) -> NDArray[np.float64]:
        """LP of u (linear between samples) whose output at the first sample is ``start``."""
        return scipy.signal.lfilter(b, a, u, axis=0, zi=(start - w.b1 * u[0])[None])[0]

    # as CLIC's filters: from rest at the first sample, LP[Y_o - alpha Y_p] starting at
    # -alpha Y_p(0), so that W theta = y holds exactly from the first sample on
    # (docs/design.md section 3); no transient to leave out
    W = alpha * Yp + lowpass(Z, -alpha * Yp[0])
    if held:  # x_k = decay x_{k-1} + b_zoh u_{k-1}, tau_e sampled (first-order hold)
        y = scipy.signal.lfilter([0.0, w.b_zoh], a, log.tau, axis=0,
                                 zi=np.zeros((1, n)))[0]
        if log.tau_e is not None:
            y += lowpass(log.tau_e, np.zeros(n))
    else:
        y = lowpass(ext, np.zeros(n))
    keep = log.t - log.t[0] >= TRANSIENT / alpha
    if keep.sum() < 10:
        raise ShortLogError(f"{log.source}: shorter than the filtered form's start "
                            f"({TRANSIENT / alpha:g} s): raise alpha, or give a longer log")
    return Rows(W[keep], y[keep], log.t[keep])


def _correlation(res: NDArray[np.float64]) -> float:
    """(1 + rho) / (1 - rho): how many samples a filtered residual's one independent one spans.

    rho is the lag-one autocorrelation of each joint's residual (an AR(1) model, averaged over
    the joints, at most MAX_RHO): the variance of a mean of correlated samples is that factor
    times the white-noise formula's, so the standard errors are not those of N independent rows.
    """
    r0, r1 = (res * res).sum(axis=0), (res[1:] * res[:-1]).sum(axis=0)
    rho = float(np.clip(np.mean(r1 / np.maximum(r0, np.finfo(float).tiny)), 0.0, MAX_RHO))
    return (1.0 + rho) / (1.0 - rho)


def _scaled_lstsq(A: NDArray, b: NDArray, w: NDArray, theta0: NDArray, n: int
                  ) -> tuple[NDArray, NDArray, int, float, NDArray, tuple[NDArray, NDArray]]:
    """The weighted least-squares solution of A theta = b, and what the report needs of it.

    Returns theta, its covariance, the rank, the scaled condition number, the residuals, and
    the weighted rows reduced by QR (R, c with ||A_w theta - b_w||^2 = ||R theta - c||^2 + k).
    Rows (samples x n joints) weighted by ``w``; columns scaled to unit norm; the directions
    below RANK_RTOL keep theta0's component; the covariance accounts for the residual's
    correlation from sample to sample (:func:`_correlation`).
    """
    Aw, bw = A * w[:, None], b * w
    scale = np.linalg.norm(Aw, axis=0)
    scale[scale == 0.0] = 1.0
    As = Aw / scale
    Q, R = np.linalg.qr(As)  # the SVD of the tall matrix through its R
    U, s, Vt = np.linalg.svd(R)
    r = int(np.count_nonzero(s > RANK_RTOL * s[0]))
    x0 = theta0 * scale
    rhs = Q.T @ (bw - As @ x0)
    xs = x0 + Vt[:r].T @ ((U[:, :r].T @ rhs) / s[:r])
    res = bw - As @ xs
    dof = max(As.shape[0] - r, 1)
    s2 = float(res @ res) / dof * _correlation(res.reshape(-1, n))
    Vr = Vt[:r].T / s[:r]
    cov = s2 * (Vr @ Vr.T) / np.outer(scale, scale)
    cond = float(s[0] / s[r - 1])
    return xs / scale, cov, r, cond, (b - A @ (xs / scale)), (R * scale, Q.T @ bw)


@dataclass
class Identification:
    """An identified model (:func:`fit`) and how well it explains the log.

    Attributes:
        robot: the robot's name; form: the rows' form; names: the base parameters' names.
        theta, sigma: the estimate and its standard errors, in the robot's base order.
        theta_prior: the URDF's base parameters (the directions the data do not see keep them).
        rank, cond: the data's rank of the scaled regressor and its condition number.
        joint_sigma: [N m] each joint's RMS residual (the weights were 1/sigma).
        rms_train, rms_holdout: per joint relative RMS ||tau - Y theta|| / ||tau|| (form (b)).
        preparation: what was done to the log; seconds: how long the identification took
            (the rows and the fit, not the measurement on the training and held-out data).
        consistent: the physically consistent fit (``physical=True``): its base parameters
            ``theta``, full parameters ``pi`` and their relative RMS; None if not asked.
        inconsistent: the bodies (indices into ``bodies``, named by their joints) whose
            pseudo-inertia is not positive semidefinite in the full parameters that give
            ``theta`` nearest the consistent fit's (the URDF's without one): where the
            unconstrained estimate is not physical.

    """

    robot: str
    form: str
    names: tuple[str, ...]
    theta: NDArray[np.float64]
    sigma: NDArray[np.float64]
    theta_prior: NDArray[np.float64]
    rank: int
    cond: float
    joint_sigma: NDArray[np.float64]
    rms_train: NDArray[np.float64]
    rms_holdout: NDArray[np.float64] | None
    joint_names: tuple[str, ...]
    preparation: Preparation | None = None
    options: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    consistent: dict[str, Any] | None = None
    inconsistent: list[int] = field(default_factory=list)
    bodies: list[str] = field(default_factory=list)
    urdf_pi: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def to_json(self) -> dict[str, Any]:
        """Everything as plain JSON (the parameters by name, in the robot's base order)."""
        return {
            "robot": self.robot, "form": self.form, "options": self.options,
            "joint_names": list(self.joint_names),
            "parameters": [{"name": nm, "value": float(v), "sigma": float(s),
                            "urdf": float(u)}
                           for nm, v, s, u in zip(self.names, self.theta, self.sigma,
                                                  self.theta_prior, strict=True)],
            "rank": self.rank, "parameters_count": len(self.names), "cond": self.cond,
            "joint_sigma": self.joint_sigma.tolist(),
            "rms_train": self.rms_train.tolist(), "rms_train_mean": float(self.rms_train.mean()),
            "rms_holdout": None if self.rms_holdout is None else self.rms_holdout.tolist(),
            "rms_holdout_mean": (None if self.rms_holdout is None
                                 else float(self.rms_holdout.mean())),
            "preparation": None if self.preparation is None else self.preparation.describe(),
            "seconds": self.seconds,
            "inconsistent_bodies": [self.bodies[i] for i in self.inconsistent],
            "consistent": None if self.consistent is None else {
                "status": self.consistent["status"],
                "min_pseudo_inertia_eigenvalue": self.consistent["min_eigenvalue"],
                "base": dict(zip(self.names, map(float, self.consistent["theta"]), strict=True)),
                "full": [float(v) for v in self.consistent["pi"]],
                "full_names": list(self.consistent["full_names"]),
                "rms_train_mean": float(np.mean(self.consistent["rms_train"])),
                "rms_holdout_mean": (None if self.consistent["rms_holdout"] is None
                                     else float(np.mean(self.consistent["rms_holdout"])))},
        }


def relative_rms(measured: NDArray[np.float64], predicted: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    """Per joint ||measured - predicted|| / ||measured|| over the samples."""
    return (np.linalg.norm(measured - predicted, axis=0)
            / np.maximum(np.linalg.norm(measured, axis=0), np.finfo(float).tiny))


def evaluate(check: Rows, theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per joint relative RMS of ``theta`` on rows ``check``."""
    return relative_rms(check.y, check.Y @ theta)


def fit(robot: Robot, dynamics: Dynamics, train: JointLog, check: JointLog | None = None,
        form: str = "filtered", alpha: float = ALPHA, cutoff: float = CUTOFF,
        preparation: Preparation | None = None, fixed: NDArray[np.bool_] | None = None,
        held: bool = False, velocity: str = "log", physical: bool = False,
        evaluation: tuple[Rows, Rows | None] | None = None,
        progress: Callable[[float], None] | None = None) -> Identification:
    """Identify ``robot``'s base parameters on ``train``; measure them on ``check`` (module doc).

    ``fixed``: base parameters kept at the URDF's (e.g. the inertial ones, to fit the
    friction only). ``held``: the torque is held between samples (:func:`rows`).
    ``velocity``: ``"log"`` (the logged dq) or ``"position"`` (q differentiated through a
    zero-phase filter, :func:`~clic.identify.logs.velocity_from_positions`: no lag).
    ``physical``: also the physically consistent fit (:mod:`clic.identify.consistent`; needs
    the ``identify`` extra). ``evaluation``: the classic-form rows of ``train`` and ``check``
    (after ``velocity``), when the caller has them already (several fits measured on the same
    log); None: built here. ``progress``: called with the fraction done.
    """
    start = time.perf_counter()
    if physical and fixed is not None:
        raise InvalidArgumentError("the consistent fit fits every parameter: give no fixed=")
    for log in (train, check):
        if log is not None:
            log.check_finite()
    if train.joint_names != tuple(robot.joint_names):
        train = train.ordered(list(robot.joint_names))
    if check is not None and check.joint_names != tuple(robot.joint_names):
        check = check.ordered(list(robot.joint_names))
    if velocity not in VELOCITIES:
        raise InvalidArgumentError(f"velocity={velocity!r}: use one of {', '.join(VELOCITIES)}")
    if velocity == "position":
        train = velocity_from_positions(train)
        check = None if check is None else velocity_from_positions(check)
    par = robot.parametrisation()
    prior = np.asarray(par.theta_true, dtype=float)
    stage = (lambda lo, hi: None if progress is None  # noqa: E731
             else (lambda f: progress(lo + (hi - lo) * f)))
    R = rows(dynamics, train, form, alpha, cutoff, held, stage(0.0, 0.45))
    N, n, p = R.Y.shape
    if p != prior.size:
        raise InvalidArgumentError(f"the regressor has {p} columns but {robot.name} has "
                                   f"{prior.size} base parameters")
    free = np.ones(p, dtype=bool) if fixed is None else ~np.asarray(fixed, dtype=bool)
    A = R.Y.reshape(N * n, p)
    b = R.y.reshape(N * n)
    b_free = b - A[:, ~free] @ prior[~free]
    A_free = A[:, free]
    w = np.ones(N * n)
    for _ in range(2):  # unweighted, then weighted by each joint's residual
        x, cov, rank, cond, res, reduced = _scaled_lstsq(A_free, b_free, w, prior[free], n)
        sigma_j = np.sqrt(np.mean(res.reshape(N, n) ** 2, axis=0))
        w = np.tile(1.0 / np.maximum(sigma_j, 1e-12 * max(sigma_j.max(), 1e-300)), N)
    theta = prior.copy()
    theta[free] = x
    sig = np.zeros(p)
    sig[free] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    consistent: dict[str, Any] | None = None
    if physical:
        pi, info = consistent_fit(robot, *reduced)
        consistent = {"theta": robot.base.B @ pi, "pi": pi,
                      "full_names": list(robot.full_parameter_names), **info}
    seconds = time.perf_counter() - start  # the identification; what follows measures it
    # every model is measured in the classic form (the filtered torque of the log)
    if evaluation is not None:
        train_b, check_b = evaluation
    else:
        train_b = R if form == "classic" else rows(dynamics, train, "classic", alpha, cutoff,
                                                   held, stage(0.45, 0.75))
        check_b = None if check is None else rows(dynamics, check, "classic", alpha, cutoff,
                                                  held, stage(0.75, 1.0))
    if progress is not None:
        progress(1.0)
    if consistent is not None:
        consistent["rms_train"] = evaluate(train_b, consistent["theta"])
        consistent["rms_holdout"] = None if check_b is None else evaluate(check_b,
                                                                          consistent["theta"])
    bodies = robot.model.njoints - 1
    return Identification(
        robot.name, form, tuple(par.names), theta, sig, prior, rank, cond, sigma_j,
        evaluate(train_b, theta), None if check_b is None else evaluate(check_b, theta),
        tuple(robot.joint_names), preparation,
        {"alpha": alpha, "cutoff_hz": cutoff, "samples_train": int(train.t.size),
         "samples_check": None if check is None else int(check.t.size),
         "fixed": int((~free).sum()), "held_torque": held, "velocity": velocity},
        seconds, consistent,
        inconsistent_bodies(preimage(robot, theta, None if consistent is None
                                     else consistent["pi"]), bodies),
        [str(robot.model.names[i + 1]) for i in range(bodies)], np.asarray(robot.pi, dtype=float))
