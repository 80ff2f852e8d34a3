"""Exciting trajectories designed for a robot, for CLIC's interval excitation.

CLIC learns at a rate of about gamma k_p lambda_min(Q_e), with Q_e the information matrix of the
filtered base regressor W over the window (Eqs. (19), (21)); a generic motion leaves lambda_min
tiny on most robots, so they learn nothing. Following Swevers et al. (1997), the motion here is
a finite Fourier series per joint whose fundamental period is the window tau_d::

    q_j(t) = c_j + s_j sum_{l=1..L} [a_jl sin(l w t) + b_jl cos(l w t)],   w = 2 pi / tau_d

so every window holds one period and Q(t) is the same for every window once the filter has
settled. The coefficients maximise log lambda_min(Q) over one period, W computed along the
desired motion exactly as CLIC computes it (W = alpha Y_p + LP[Y_o - alpha Y_p], the low-pass
run to its periodic steady state). Each joint's scale s_j is the largest that keeps it within
its position, velocity and acceleration limits, so the limits hold by construction; a motion
that leaves the closure's workspace, or comes nearer a fold than the largest tangent map
|S| <= ``max_transmission`` (passive joint speed per unit input speed), is shrunk until it does
not. The search is a (1+1) evolution strategy with the 1/5 success rule from the best of a few
random starts, with a fixed seed and a bounded number of evaluations (and a time bound, which
stops it earlier only on a slow machine): the same call gives the same design
(docs/design.md section 4b).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import AssemblyError, InvalidGainError
from ..model.dynamics import Dynamics
from ..model.state import Robot
from ..util.arguments import positive
from .filters import FirstOrder
from .trajectory import SumOfSines, sample

__all__ = ["MAX_TRANSMISSION", "ExcitationDesign", "ExcitationLimits", "design_excitation",
           "filtered_regressor", "information_matrix", "max_transmission"]

#: largest tangent-map entry |S| a designed or generic motion may reach on a closed chain: a
#: margin from the folds of the workspace, which the interaction force's displacement from q_d
#: eats into (with 5 the heavy five-bar's actual path reached |S| = 11 and diverged at 3.9 s)
MAX_TRANSMISSION = 3.0


@dataclass(frozen=True)
class ExcitationLimits:
    """Bounds of a designed motion, per joint.

    Attributes:
        amplitude: [rad or m] largest |q - center|.
        velocity: [rad/s or m/s] largest |dq|.
        acceleration: [rad/s^2 or m/s^2] largest |ddq|.
        max_transmission: largest entry of the tangent map |S| along the motion (closed
            chains; keeps a margin from the folds of the workspace, where |S| -> inf).

    """

    amplitude: NDArray[np.float64]
    velocity: NDArray[np.float64]
    acceleration: NDArray[np.float64]
    max_transmission: float = MAX_TRANSMISSION

    @staticmethod
    def for_robot(robot: Robot, center: NDArray[np.float64], *, amplitude: float = 2.5,
                  velocity: float = 2.0, acceleration: float = 8.0,
                  effort_share: float = 0.25) -> ExcitationLimits:
        """Rules from the URDF, within caps a 1 kHz loop tracks on every robot here.

        Position: 90 % of the room to the nearer position limit, at most ``amplitude``.
        Velocity: half the velocity limit, at most ``velocity``. Acceleration: what
        ``effort_share`` of the effort limit gives the joint's own inertia M_jj at ``center``,
        at most ``acceleration``. The caps: with 3 rad/s and 30 rad/s^2 the light five-bar and
        the double pendulum diverge at 1 kHz before T_e (their actual motion strays from the
        design towards a fold, or the sampled loop is too slow for it); raise them for a robot
        and a rate that allow it.
        """
        limited = (robot.upper > robot.lower) & (robot.upper - robot.lower < 1e3)
        room = np.minimum(center - robot.lower, robot.upper - center)
        amp = np.where(limited, np.minimum(amplitude, 0.9 * np.maximum(room, 0.0)), amplitude)
        vel = np.where(robot.velocity_limit > 0, np.minimum(velocity, 0.5 * robot.velocity_limit),
                       velocity)
        inertia = np.diag(robot.mass_matrix(center))
        acc = np.where(robot.effort_limit > 0,
                       np.minimum(acceleration, effort_share * robot.effort_limit / inertia),
                       acceleration)
        return ExcitationLimits(amp, vel, acc)


@dataclass(frozen=True)
class ExcitationDesign:
    """A designed exciting motion and what the design found.

    Attributes:
        trajectory: the motion (a :class:`~clic.control.trajectory.SumOfSines` of period ``period``).
        period: [s] its fundamental period (the excitation window tau_d).
        lambda_min: lambda_min of Q over one period along the motion, at the design.
        condition: lambda_max / lambda_min of that Q.
        initial_lambda_min: the same for the best random start (before the search).
        max_transmission: the largest |S| along the motion (1 for a tree).
        evaluations: information matrices computed.
        seconds: [s] wall time of the design.

    """

    trajectory: SumOfSines
    period: float
    lambda_min: float
    condition: float
    initial_lambda_min: float
    max_transmission: float
    evaluations: int
    seconds: float

    def __repr__(self) -> str:
        return (f"ExcitationDesign(period={self.period:g} s, lambda_min={self.lambda_min:.3g} "
                f"(start {self.initial_lambda_min:.3g}), condition={self.condition:.3g}, "
                f"evaluations={self.evaluations}, {self.seconds:.1f} s)")


def _fourier(center: NDArray, coef: NDArray, period: float) -> SumOfSines:
    """The series with coefficients coef (n, L, 2) [a_jl, b_jl] as a SumOfSines."""
    n, L, _ = coef.shape
    harmonic = np.arange(1, L + 1, dtype=float)
    amplitude = np.hypot(coef[..., 0], coef[..., 1])
    phase = np.arctan2(coef[..., 1], coef[..., 0])  # a sin x + b cos x = r sin(x + phase)
    return SumOfSines(center, amplitude, np.broadcast_to(period / harmonic, (n, L)).copy(), phase)


def _scaled(coef: NDArray, period: float, limits: ExcitationLimits, t: NDArray) -> NDArray:
    """Coef scaled per joint to the largest motion within the limits (on the samples)."""
    L = coef.shape[1]
    w = 2 * np.pi / period * np.arange(1, L + 1)
    arg = np.outer(t, w)  # (N, L)
    s, c = np.sin(arg), np.cos(arg)
    a, b = coef[..., 0], coef[..., 1]  # (n, L)
    d = s @ a.T + c @ b.T
    v = (c * w) @ a.T - (s * w) @ b.T
    acc = -(s * w**2) @ a.T - (c * w**2) @ b.T
    peak = np.maximum.reduce([np.abs(d).max(axis=0) / limits.amplitude,
                              np.abs(v).max(axis=0) / limits.velocity,
                              np.abs(acc).max(axis=0) / limits.acceleration])
    return coef / np.where(peak > 0, peak, 1.0)[:, None, None]


def filtered_regressor(robot: Robot, trajectory: SumOfSines | object, period: float,
                       samples: int = 48, alpha: float = 1.0, dynamics: Dynamics | None = None
                       ) -> NDArray[np.float64]:
    """CLIC's filtered regressor W at ``samples`` instants of one period of a periodic motion.

    W = alpha Y_p + LP[Y_o - alpha Y_p] on the base parameters (Eq. (17) without
    accelerations, docs/design.md section 3), the low-pass alpha/(s+alpha) run over three
    periods, to its periodic steady state within exp(-2 alpha period), with a first-order hold
    between the samples. Returns a (samples, n, p) array. ``dynamics``: what evaluates the
    regressors (:class:`~clic.model.dynamics.Dynamics`: a compiled one, or ``robot`` itself).

    Raises:
        AssemblyError: if the motion leaves the closure's workspace.

    """
    t = np.arange(samples) * (period / samples)
    des = sample(trajectory, t)  # type: ignore[arg-type]
    Yp, Z = [], []
    dyn = dynamics or robot
    for q, dq in zip(des.q, des.dq, strict=True):
        yp, yo = dyn.momentum_remaining(q, dq)
        Yp.append(yp)
        Z.append(yo - alpha * yp)
    lp = FirstOrder(alpha, period / samples, Yp[0].shape)
    lp.x = -alpha * Yp[0]  # W(0) = 0 as in CLIC.reset: phi * d/dt(Y_p) starts from zero
    W = np.empty((samples, *Yp[0].shape))
    for rep in range(3):
        for k in range(samples):
            if rep or k:
                lp.foh(Z[k - 1], Z[k])
            if rep == 2:
                W[k] = alpha * Yp[k] + lp.x
    return W


def information_matrix(robot: Robot, trajectory: SumOfSines | object, period: float,
                       samples: int = 48, alpha: float = 1.0, dynamics: Dynamics | None = None
                       ) -> NDArray[np.float64]:
    """Q = int W^T W dt over one period of a periodic motion (see :func:`filtered_regressor`).

    Raises:
        AssemblyError: if the motion leaves the closure's workspace.

    """
    W = filtered_regressor(robot, trajectory, period, samples, alpha, dynamics)
    return np.einsum("kij,kil->jl", W, W) * (period / samples)


def max_transmission(state: Dynamics, trajectory: SumOfSines, t: NDArray) -> float:
    """Largest |S| along the motion (inf where it cannot be assembled).

    ``state``: a closed chain's :class:`~clic.model.dynamics.Dynamics` (the model is a function
    of the state, so one state serves every query).
    """
    des = sample(trajectory, t)
    worst = 0.0
    try:
        for q in des.q:
            worst = max(worst, float(np.max(np.abs(state.tangent_map(q)))))
    except AssemblyError:
        return float("inf")
    return worst


def design_excitation(
    robot: Robot,
    center: ArrayLike | None = None,
    *,
    period: float = 2.0,
    harmonics: int = 3,
    samples: int = 48,
    alpha: float = 1.0,
    limits: ExcitationLimits | None = None,
    evaluations: int = 300,
    budget_s: float = 60.0,
    seed: int = 0,
    dynamics: Dynamics | None = None,
) -> ExcitationDesign:
    """A Fourier-series motion of period ``period`` maximising lambda_min(Q) for ``robot``.

    Args:
        robot: the model (its base parameters, friction included, are what Q is about).
        center: [rad or m] posture the motion is centred on (default: the reference posture).
        period: [s] fundamental period; use CLIC's window tau_d.
        harmonics: L, harmonics per joint.
        samples: points per period at which W is evaluated.
        alpha: [1/s] CLIC's filter bandwidth.
        limits: the bounds (default :meth:`ExcitationLimits.for_robot`).
        evaluations: information matrices the search may compute (its reproducible bound).
        budget_s: [s] wall-time bound of the search (stops it earlier on a slow machine).
        seed: seed of the random starts and of the search.
        dynamics: what evaluates the regressors and the closure
            (:class:`~clic.model.dynamics.Dynamics`, from the resolved backend; None: a new
            Python state of ``robot``).

    Raises:
        InvalidGainError: for a non-positive period, harmonics, samples or evaluations.
        AssemblyError: if no motion of any size around ``center`` can be assembled.

    """
    start = time.perf_counter()
    period = positive("period", period)
    if harmonics < 1 or samples < 4 * harmonics or evaluations < 1:
        raise InvalidGainError(f"harmonics={harmonics} must be >= 1, samples={samples} >= "
                               f"4 harmonics and evaluations={evaluations} >= 1")
    c = robot.q_ref.copy() if center is None else np.asarray(center, dtype=float).copy()
    limits = limits or ExcitationLimits.for_robot(robot, c)
    # a state of its own: the search walks the closure far from where the caller left it
    closed = robot.create_state() if dynamics is None or dynamics is robot else dynamics
    t = np.arange(samples) * (period / samples)
    dense = np.arange(16 * samples) * (period / (16 * samples))  # for the limits, between samples
    rng = np.random.default_rng(seed)
    decay = 1.0 / np.arange(1, harmonics + 1)[None, :, None]  # smaller higher harmonics
    count = 0

    def evaluate(coef: NDArray) -> tuple[float, NDArray, float, NDArray]:
        """(log lambda_min, scaled coefficients, |S| max, Q), shrunk until assembled."""
        nonlocal count
        coef = _scaled(coef, period, limits, dense)
        for _ in range(8):
            traj = _fourier(c, coef, period)
            transmission = 1.0 if robot.closures is None else max_transmission(closed, traj, t)
            if transmission <= limits.max_transmission:
                count += 1
                Q = information_matrix(robot, traj, period, samples, alpha, closed)
                lam = float(np.linalg.eigvalsh(Q)[0])
                return (np.log(lam) if lam > 0 else -np.inf), coef, transmission, Q
            coef = 0.7 * coef
        return -np.inf, coef, float("inf"), np.zeros((1, 1))

    best = None
    for _ in range(6):  # random starts
        cand = evaluate(rng.standard_normal((robot.n, harmonics, 2)) * decay)
        if best is None or cand[0] > best[0]:
            best = cand
    assert best is not None
    if not np.isfinite(best[0]) and best[2] == float("inf"):
        raise AssemblyError(f"{robot.name}: no excitation around {np.array2string(c, precision=3)} "
                            "stays in the closure's workspace; give another center")
    initial = float(np.exp(best[0]))
    sigma = 0.3
    while count < evaluations and time.perf_counter() - start < budget_s:
        x = best[1] / max(float(np.abs(best[1]).max()), 1e-300)  # the shape; the scale is set
        cand = evaluate(x + sigma * rng.standard_normal(x.shape) * decay)
        if cand[0] > best[0]:
            best, sigma = cand, sigma * 1.5
        else:
            sigma *= 1.5 ** -0.25
        sigma = float(np.clip(sigma, 1e-3, 1.0))
    lam_all = np.linalg.eigvalsh(best[3])
    lam = float(lam_all[0])
    return ExcitationDesign(
        trajectory=_fourier(c, best[1], period), period=period, lambda_min=lam,
        condition=float(lam_all[-1] / lam) if lam > 0 else float("inf"),
        initial_lambda_min=initial, max_transmission=best[2], evaluations=count,
        seconds=time.perf_counter() - start)
