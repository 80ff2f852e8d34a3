"""What the controller measures: the sensors (the drives are :mod:`clic.world.drives`).

Off by default (a :class:`~clic.sim.simulator.Simulator` without them measures q, dq and f_e
exactly) and the same arithmetic on both backends (``native/loop.cpp`` beside
:class:`MeasurementChain`; docs/design.md section 7). At tick k, with the plant's true q, dq
and force f_e:

* encoders: q_m = res round(q / res) + sigma_q n_q, res = 2 pi / ``encoder_counts`` on revolute
  joints (prismatic joints are not quantised); without counts, q_m = q + sigma_q n_q;
* velocity: with ``velocity_cutoff`` f_c [Hz], dq_m = LP[(q_m,k - q_m,k-1) / dt] (differentiated
  encoder readings), else dq_m = dq + sigma_dq n_dq;
* force/torque sensor at the force frame: f_m = LP[f_e + bias + sigma_f n_f] with cutoff
  ``force_cutoff`` [Hz] (None: no filter), and the controller's tau_e = J(q_m)^T f_m;
* a measurement delay of ``delay`` ticks: the controller at tick k gets tick max(k - d, 0)'s
  (q_m, dq_m, tau_e_m).

LP is the first-order low-pass y_k = a y_{k-1} + (1 - a) x_k, a = exp(-2 pi f_c dt), started at
y_0 = x_0; the differentiated velocity's x_0 is the true dq(0) (no earlier reading).

Noise: n_q, n_dq (n each) and n_f (3) per tick are standard normal, drawn by
:func:`noise_block` in blocks of NOISE_BLOCK ticks from ``numpy.random.default_rng((seed,
block))``: the same seed gives the same run on both backends whatever the chunks the loops run
in, and a different seed a different one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..native.layout import split, width
from ..util.arguments import positive, vector3, whole

__all__ = ["MAX_DELAY", "NOISE", "NOISE_BLOCK", "MeasurementChain", "Noise", "Sensors", "noise_block",
           "ticks"]

#: ticks of noise drawn from one seed (the draws of tick k do not depend on how a loop chunks)
NOISE_BLOCK = 1000
#: one tick's draws, as the kernel reads them too (its ``NOISE``, checked equal when it is used):
#: the encoders' (n), the velocity's (n), the force sensor's (3)
NOISE = (("q", "n"), ("dq", "n"), ("f", "3"))



#: [ticks] the longest delay accepted (10 s at 1 kHz; the kernel holds that many readings)
MAX_DELAY = 10_000


def ticks(name: str, value: int) -> int:
    """A delay in control ticks, checked (a whole number in 0..MAX_DELAY)."""
    return whole(f"{name} [ticks]", value, 0, MAX_DELAY)


@dataclass(frozen=True)
class Sensors:
    """The controller's sensors (module docstring); every effect is off by default.

    Attributes:
        encoder_counts: counts per revolution of the joint encoders (None: no quantisation).
        q_noise: [rad] sigma of the position noise.
        velocity_cutoff: [Hz] velocity from differentiated encoder readings through a
            first-order filter at this cutoff (None: the true velocity plus ``dq_noise``).
        dq_noise: [rad/s] sigma of the velocity noise (without ``velocity_cutoff``).
        force_noise: [N] sigma of the force sensor's noise; force_bias: [N] its bias (3).
        force_cutoff: [Hz] the force sensor's first-order cutoff (None: no filter).
        delay: [ticks] measurement delay.
        seed: the noise's seed.

    """

    encoder_counts: int | None = None
    q_noise: float = 0.0
    velocity_cutoff: float | None = None
    dq_noise: float = 0.0
    force_noise: float = 0.0
    force_bias: ArrayLike = (0.0, 0.0, 0.0)
    force_cutoff: float | None = None
    delay: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        # every value is stored as the type the loops use (a delay of 2.0 is the int 2)
        if self.encoder_counts is not None:
            object.__setattr__(self, "encoder_counts",
                               whole("encoder_counts (counts per revolution, or None)",
                                     self.encoder_counts, 1))
        for name in ("q_noise", "dq_noise", "force_noise"):
            object.__setattr__(self, name, positive(name, getattr(self, name), allow_zero=True))
        for name in ("velocity_cutoff", "force_cutoff"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, positive(name, getattr(self, name)))
        object.__setattr__(self, "force_bias", vector3("force_bias", self.force_bias, "N"))
        object.__setattr__(self, "delay", ticks("delay", self.delay))
        object.__setattr__(self, "seed", whole("seed", self.seed, 0))

    def resolution(self, revolute: NDArray[np.bool_]) -> NDArray[np.float64]:
        """[rad] encoder resolution per joint (0: not quantised)."""
        if self.encoder_counts is None:
            return np.zeros(revolute.size)
        return np.where(revolute, 2 * np.pi / self.encoder_counts, 0.0)

    @staticmethod
    def weight(cutoff: float | None, dt: float) -> float:
        """A = exp(-2 pi f_c dt) of the first-order filter (0: no filter)."""
        return 0.0 if cutoff is None else float(np.exp(-2 * np.pi * cutoff * dt))




def noise_block(seed: int, block: int, n: int) -> NDArray[np.float64]:
    """(NOISE_BLOCK, width(NOISE)) standard normal draws of block ``block``."""
    return np.random.default_rng((seed, block)).standard_normal((NOISE_BLOCK, width(NOISE, n)))


@dataclass
class Noise:
    """The noise of ticks k0 .. k0 + count - 1, from the blocks of :func:`noise_block`."""

    seed: int
    n: int
    _cache: dict[int, NDArray[np.float64]] = field(default_factory=dict)

    def rows(self, k0: int, count: int) -> NDArray[np.float64]:
        """(count, width(NOISE)) the draws of ticks k0 .. k0 + count - 1."""
        out = np.empty((count, width(NOISE, self.n)))
        k = k0
        while k < k0 + count:
            block, offset = divmod(k, NOISE_BLOCK)
            if block not in self._cache:
                self._cache = {block: noise_block(self.seed, block, self.n)}
            take = min(NOISE_BLOCK - offset, k0 + count - k)
            out[k - k0:k - k0 + take] = self._cache[block][offset:offset + take]
            k += take
        return out


class MeasurementChain:
    """The Python reference of the sensors: one :meth:`measure` per tick (module docstring).

    Args:
        sensors: the settings; dt: [s] the control period; revolute: which joints are revolute.

    """

    def __init__(self, sensors: Sensors, dt: float, revolute: NDArray[np.bool_]) -> None:
        self.s = sensors
        self.dt = dt
        self.res = sensors.resolution(revolute)
        self.a_v = Sensors.weight(sensors.velocity_cutoff, dt)
        self.a_f = Sensors.weight(sensors.force_cutoff, dt)
        self.noise = Noise(sensors.seed, revolute.size)
        self.history: list[tuple[NDArray, NDArray, NDArray]] = []
        self._q_prev: NDArray | None = None
        self._v: NDArray | None = None
        self._f: NDArray | None = None

    def measure(self, k: int, q: NDArray, dq: NDArray, f: NDArray
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(q_m, dq_m, f_m) of tick k, before the delay."""
        s, n = self.s, q.size
        draw = split(NOISE, self.noise.rows(k, 1)[0], n)
        q_m = q.copy()
        quantised = self.res > 0
        q_m[quantised] = self.res[quantised] * np.round(q[quantised] / self.res[quantised])
        q_m = q_m + s.q_noise * draw["q"]
        if s.velocity_cutoff is not None:
            x = dq.copy() if self._q_prev is None else (q_m - self._q_prev) / self.dt
            self._v = x if self._v is None else self.a_v * self._v + (1 - self.a_v) * x
            dq_m = self._v.copy()
        else:
            dq_m = dq + s.dq_noise * draw["dq"]
        self._q_prev = q_m
        x_f = f + s.force_bias + s.force_noise * draw["f"]
        self._f = x_f if self._f is None else self.a_f * self._f + (1 - self.a_f) * x_f
        return q_m, dq_m, self._f.copy()

    def delayed(self, values: tuple[NDArray, ...]) -> tuple[NDArray, ...]:
        """What the controller gets this tick: the values of ``delay`` ticks ago (or the first)."""
        self.history.append(values)
        d = self.s.delay
        if len(self.history) > d + 1:
            self.history.pop(0)
        return self.history[0]


