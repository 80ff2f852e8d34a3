"""Interaction-force profiles f_e(t): world-frame forces [N] applied at a robot frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import ShapeError

__all__ = ["ForceProfile", "PaperForce", "ScaledPaperForce", "sample_forces"]


class ForceProfile(Protocol):
    """A force [N] in world coordinates, as a function of time [s]."""

    def __call__(self, t: float) -> NDArray[np.float64]:
        """The (3,) force at time t."""
        ...


def sample_forces(force: ForceProfile, t: NDArray[np.float64]) -> NDArray[np.float64]:
    """f_e at every time of ``t`` (any shape): an array of shape t.shape + (3,).

    Uses the profile's vectorised ``sample`` when it has one, else calls it per instant.
    """
    t = np.asarray(t, dtype=float)
    vectorised = getattr(force, "sample", None)
    if vectorised is not None:
        return vectorised(t)
    out = np.empty((t.size, 3))
    for k, tk in enumerate(t.ravel()):
        f = np.asarray(force(float(tk)), dtype=float)
        if f.shape != (3,):
            raise ShapeError(f"the force profile returned shape {f.shape} at t={tk:.4f} s, "
                             "expected (3,) [N]")
        out[k] = f
    return out.reshape(*t.shape, 3)


def paper_magnitudes(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`paper_magnitude` at every time of ``t`` (the same expressions, elementwise)."""
    t = np.asarray(t, dtype=float)
    return np.where(t <= 3.0, 5.0, np.where(
        t <= 5.0, 5.0 + 2.5 * (t - 3.0), np.where(
            t <= 10.0, 10.0, np.where(
                t <= 14.0, 10.0 + 2.0 * (t - 10.0), 18.0 - 3.0 * (np.minimum(t, 18.0) - 14.0)))))


def paper_magnitude(t: float) -> float:
    """f_e1 = f_e2 of Eq. (38) [N]; held at its final value 6 N after 18 s."""
    if t <= 3.0:
        return 5.0
    if t <= 5.0:
        return 5.0 + 2.5 * (t - 3.0)
    if t <= 10.0:
        return 10.0
    if t <= 14.0:
        return 10.0 + 2.0 * (t - 10.0)
    return 18.0 - 3.0 * (min(t, 18.0) - 14.0)


@dataclass(frozen=True)
class PaperForce:
    """The paper's interaction force (38): f_e = [f, f, 0] in the robot's plane."""

    def __call__(self, t: float) -> NDArray[np.float64]:
        """The force [N] at time t [s]."""
        f = paper_magnitude(t)
        return np.array([f, f, 0.0])

    def sample(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The force at every time of ``t``: shape t.shape + (3,)."""
        f = paper_magnitudes(t)
        return np.stack([f, f, np.zeros_like(f)], axis=-1)


@dataclass(frozen=True)
class ScaledPaperForce:
    """The shape of (38), scaled: f_e(t) = scale * (f(t) / 18 N) * direction.

    Attributes:
        direction: (3,) unit direction in the world.
        scale: [N] peak force (reached at t = 14 s).

    """

    direction: NDArray[np.float64]
    scale: float

    def __call__(self, t: float) -> NDArray[np.float64]:
        """The force [N] at time t [s]."""
        return self.scale * paper_magnitude(t) / 18.0 * self.direction

    def sample(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The force at every time of ``t``: shape t.shape + (3,)."""
        return (self.scale * paper_magnitudes(t) / 18.0)[..., None] * self.direction
