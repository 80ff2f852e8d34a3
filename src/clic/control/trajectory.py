"""Desired joint trajectories q_d(t) with exact derivatives."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidGainError, NonFiniteError, ShapeError

__all__ = ["Desired", "PaperTrajectory", "Phased", "Sum", "SumOfSines", "Trajectory", "sample"]


class Desired(NamedTuple):
    """q_d, dq_d, ddq_d at one instant."""

    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    ddq: NDArray[np.float64]


class Trajectory(Protocol):
    """Anything that gives the desired motion at time t [s]."""

    n: int

    def __call__(self, t: float) -> Desired:
        """Desired position, velocity and acceleration at t."""
        ...


def sample(trajectory: Trajectory, t: NDArray[np.float64]) -> Desired:
    """The desired motion at every time of ``t``: (len(t), n) arrays q, dq, ddq.

    Uses the trajectory's vectorised ``sample`` when it has one, else calls it per instant.
    """
    vectorised = getattr(trajectory, "sample", None)
    if vectorised is not None:
        return vectorised(t)
    rows = [trajectory(float(tk)) for tk in t]
    return Desired(*(np.array([r[i] for r in rows], dtype=float).reshape(len(rows), -1)
                     for i in range(3)))


@dataclass(frozen=True)
class SumOfSines:
    """q_d(t) = center + sum_k amp_k sin(2 pi t / period_k + phase_k), per joint.

    Attributes:
        center: (n,) [rad] posture the motion is centred on.
        amplitude: (n, K) [rad].
        period: (n, K) [s].
        phase: (n, K) [rad].

    """

    center: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    period: NDArray[np.float64]
    phase: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.center.size)

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=float)
        shapes = {name: np.shape(getattr(self, name)) for name in ("amplitude", "period", "phase")}
        if center.ndim != 1 or len(set(shapes.values())) != 1 or len(shapes["period"]) != 2 \
                or shapes["period"][0] != center.size:
            raise ShapeError(f"center has shape {center.shape} and amplitude/period/phase have "
                             f"{shapes}: give (n,) and three (n, K) arrays")
        for name in ("center", "amplitude", "period", "phase"):
            if not np.all(np.isfinite(np.asarray(getattr(self, name), dtype=float))):
                raise NonFiniteError(f"SumOfSines.{name} holds non-finite values")
        if np.any(np.asarray(self.period, dtype=float) <= 0):
            raise InvalidGainError(f"SumOfSines.period={self.period} must be > 0")
        for name in ("center", "amplitude", "period", "phase"):
            # read-only copies: the motion stays the one built (its G below, the kernel's copy)
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        # per call: one sin, one cos and one matrix product [q - center; dq; ddq] = G [s; c]
        w, a0, a1, a2 = self.coefficients()
        n, k = a0.shape
        G = np.zeros((3 * n, 2 * n * k))
        for j in range(n):
            cols = slice(j * k, (j + 1) * k)
            G[j, cols] = a0[j]
            G[n + j, n * k + j * k:n * k + (j + 1) * k] = a1[j]
            G[2 * n + j, cols] = a2[j]
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_G", G)

    def coefficients(self) -> tuple[NDArray[np.float64], ...]:
        """(w, a0, a1, a2), each (n, K): the frequencies and the sines' coefficients.

        w = 2 pi / period, q - center = sum_k a0 sin(w t + phase), dq = sum_k a1 cos(w t +
        phase), ddq = sum_k a2 sin(w t + phase). What ``__call__`` evaluates (its matrix G
        holds a0, a1, a2) and what the kernel's copy is built from
        (:mod:`clic.control.native_motion`).
        """
        w = 2 * np.pi / self.period
        return w, self.amplitude, self.amplitude * w, -self.amplitude * w**2

    def __call__(self, t: float) -> Desired:
        """Desired position, velocity and acceleration at t [s]."""
        arg = self._w * t + self.phase
        v = self._G @ np.concatenate((np.sin(arg).ravel(), np.cos(arg).ravel()))
        n = self.center.size
        return Desired(self.center + v[:n], v[n:2 * n], v[2 * n:])

    def sample(self, t: NDArray[np.float64]) -> Desired:
        """The same at every time of ``t`` at once: (len(t), n) arrays."""
        t = np.asarray(t, dtype=float)
        arg = self._w * t[:, None, None] + self.phase
        sc = np.concatenate((np.sin(arg).reshape(t.size, -1), np.cos(arg).reshape(t.size, -1)),
                            axis=1)
        v = sc @ self._G.T
        n = self.center.size
        return Desired(self.center + v[:, :n], v[:, n:2 * n], v[:, 2 * n:])


class PaperTrajectory:
    """The paper's desired trajectory, Eq. (37): q_d1 = 0.2 + 0.5 cos(pi t/5), q_d2 = 0.2 + 0.5 sin."""

    n = 2

    def __call__(self, t: float) -> Desired:
        """Desired position, velocity and acceleration at t [s]."""
        w = math.pi / 5
        c, s = math.cos(w * t), math.sin(w * t)
        rows = np.array([(0.2 + 0.5 * c, 0.2 + 0.5 * s), (-0.5 * w * s, 0.5 * w * c),
                         (-0.5 * w**2 * c, -0.5 * w**2 * s)])
        return Desired(rows[0], rows[1], rows[2])

    def sample(self, t: NDArray[np.float64]) -> Desired:
        """The same at every time of ``t`` at once: (len(t), 2) arrays."""
        w = np.pi / 5
        wt = w * np.asarray(t, dtype=float)
        c, s = np.cos(wt), np.sin(wt)
        return Desired(np.stack([0.2 + 0.5 * c, 0.2 + 0.5 * s], axis=1),
                       np.stack([-0.5 * w * s, 0.5 * w * c], axis=1),
                       np.stack([-0.5 * w**2 * c, -0.5 * w**2 * s], axis=1))

    def __repr__(self) -> str:
        return "PaperTrajectory(Eq. 37)"


def _smoothstep(u: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Quintic s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] (clipped) and its first two derivatives."""
    u = np.clip(u, 0.0, 1.0)
    return (u**3 * (10 - 15 * u + 6 * u**2), 30 * u**2 * (1 - u) ** 2,
            60 * u * (1 - u) * (1 - 2 * u))


@dataclass(frozen=True)
class Phased:
    """``first`` until ``t_switch``, then ``second``, blended over ``blend`` seconds.

    q_d = (1 - s) q_first + s q_second with s the quintic smoothstep of (t - t_switch) / blend,
    so position, velocity and acceleration stay continuous (exact derivatives by the product
    rule). Used for an excitation phase before a task.
    """

    first: Trajectory
    second: Trajectory
    t_switch: float
    blend: float = 1.0

    def __post_init__(self) -> None:
        if self.first.n != self.second.n:
            raise ShapeError(f"the two phases move {self.first.n} and {self.second.n} joints")
        if not (np.isfinite(self.t_switch) and self.t_switch >= 0 and self.blend > 0):
            raise InvalidGainError(f"t_switch={self.t_switch} must be >= 0 and blend={self.blend} > 0")

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.first.n

    def sample(self, t: NDArray[np.float64]) -> Desired:
        """The desired motion at every time of ``t``: (len(t), n) arrays."""
        t = np.asarray(t, dtype=float)
        a, b = sample(self.first, t), sample(self.second, t)
        s, ds, dds = (v[:, None] for v in _smoothstep((t - self.t_switch) / self.blend))
        ds, dds = ds / self.blend, dds / self.blend**2
        return Desired((1 - s) * a.q + s * b.q,
                       (1 - s) * a.dq + s * b.dq + ds * (b.q - a.q),
                       (1 - s) * a.ddq + s * b.ddq + 2 * ds * (b.dq - a.dq) + dds * (b.q - a.q))

    def __call__(self, t: float) -> Desired:
        """Desired position, velocity and acceleration at t [s]."""
        if t <= self.t_switch:  # the tick's fast path: one phase only
            return self.first(t)
        if t >= self.t_switch + self.blend:
            return self.second(t)
        return Desired(*(v[0] for v in self.sample(np.array([t]))))


@dataclass(frozen=True)
class Sum:
    """A task trajectory plus a dither (e.g. a small designed excitation about zero)."""

    task: Trajectory
    dither: Trajectory

    def __post_init__(self) -> None:
        if self.task.n != self.dither.n:
            raise ShapeError(f"the task moves {self.task.n} joints and the dither {self.dither.n}")

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.task.n

    def sample(self, t: NDArray[np.float64]) -> Desired:
        """The desired motion at every time of ``t``: (len(t), n) arrays."""
        a, b = sample(self.task, t), sample(self.dither, t)
        return Desired(a.q + b.q, a.dq + b.dq, a.ddq + b.ddq)

    def __call__(self, t: float) -> Desired:
        """Desired position, velocity and acceleration at t [s]."""
        a, b = self.task(t), self.dither(t)
        return Desired(a.q + b.q, a.dq + b.dq, a.ddq + b.ddq)
