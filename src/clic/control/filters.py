"""Exact discretisations of the first-order filter x' = -a x + a u.

Two input models, each exact for the inputs it claims:

* :meth:`FirstOrder.zoh`: u held constant over the period (the control torque is held);
* :meth:`FirstOrder.foh`: u linear between samples (sampled continuous signals such as the
  regressor or the interaction torque).

The filter works on arrays of any shape (a whole regressor matrix at once).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..util.arguments import positive

__all__ = ["FilterWeights", "FirstOrder", "first_order_weights"]


class FilterWeights(NamedTuple):
    """One period of x' = -a x + gain a u: x+ = decay x + b_zoh u (held), or + b0 u_k + b1 u_k+1."""

    decay: float
    b_zoh: float
    b0: float
    b1: float


def first_order_weights(a: float, dt: float, gain: float = 1.0) -> FilterWeights:
    """The exact discretisation of the low-pass a/(s + a) at period dt (see module doc)."""
    a = positive("filter pole", a)
    dt = positive("dt", dt)
    decay = float(np.exp(-a * dt))
    one = 1.0 - decay
    # response to a unit ramp over one period, divided by the period
    ramp = one - (1.0 - decay - a * dt * decay) / (a * dt)
    return FilterWeights(decay, gain * one, gain * (one - ramp), gain * ramp)


class FirstOrder:
    """The low-pass a/(s + a), Eq. (15) with a = alpha, discretised exactly at period dt.

    Args:
        a: [1/s] pole (bandwidth), > 0.
        dt: [s] sample period.
        shape: shape of the filtered signal.
        gain: DC gain (1 for the low-pass; 1/a gives x' = -a x + u).

    """

    def __init__(self, a: float, dt: float, shape: tuple[int, ...], gain: float = 1.0) -> None:
        self.weights = w = first_order_weights(a, dt, gain)
        self.decay, self.b_zoh = w.decay, w.b_zoh
        self.b0, self.b1 = w.b0, w.b1  # weights of u_k and u_{k+1}
        self.x = np.zeros(shape)

    def zoh(self, u_held: NDArray[np.float64]) -> NDArray[np.float64]:
        """Advance one period with u held at ``u_held``; returns the new state."""
        self.x *= self.decay
        self.x += self.b_zoh * u_held
        return self.x

    def foh(self, u_k: NDArray[np.float64], u_next: NDArray[np.float64]) -> NDArray[np.float64]:
        """Advance one period with u linear from ``u_k`` to ``u_next``; returns the new state."""
        self.x *= self.decay
        self.x += self.b0 * u_k + self.b1 * u_next
        return self.x
