"""Exact discretisations of the first-order filter x' = -a x + a u.

Two input models, each exact for the inputs it claims:

* :meth:`FirstOrder.zoh`: u held constant over the period (the control torque is held);
* :meth:`FirstOrder.foh`: u linear between samples (sampled continuous signals such as the
  regressor or the interaction torque).

The filter works on arrays of any shape (a whole regressor matrix at once).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .validation import positive

__all__ = ["FirstOrder"]


class FirstOrder:
    """The low-pass a/(s + a), Eq. (15) with a = alpha, discretised exactly at period dt.

    Args:
        a: [1/s] pole (bandwidth), > 0.
        dt: [s] sample period.
        shape: shape of the filtered signal.
        gain: DC gain (1 for the low-pass; 1/a gives x' = -a x + u).

    """

    def __init__(self, a: float, dt: float, shape: tuple[int, ...], gain: float = 1.0) -> None:
        a = positive("filter pole", a)
        dt = positive("dt", dt)
        self.decay = float(np.exp(-a * dt))
        one = 1.0 - self.decay
        # response to a unit ramp over one period, divided by the period (see module doc)
        ramp = one - (1.0 - self.decay - a * dt * self.decay) / (a * dt)
        self.b_zoh = gain * one
        self.b0 = gain * (one - ramp)  # weight of u_k
        self.b1 = gain * ramp          # weight of u_{k+1}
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
