"""Environments: the force the world applies at the robot's force frame, f_e(t, p, v).

p and v are the force frame's position [m] and linear velocity [m/s] in the world; every
environment is evaluated at every RK4 stage of the plant (:mod:`clic.sim.simulator`), so a contact is
integrated with the robot, not sampled at the control rate. The laws (each class's docstring)
are simple enough to be recomputed from the logged ``p_frame``, ``v_frame`` and ``t``
(``tests/test_world.py`` does so to 1e-10).

Every environment splits into what the compiled loop evaluates (docs/design.md section 7):

* a time part ``c(t)`` (prescribed forces, a spring's moving anchor), sampled in Python at the
  tick and stage times with :meth:`Environment.time_part`;
* a linear part ``-K p - D v`` (springs), constant 3x3 matrices;
* walls, unilateral and nonlinear, evaluated from their 12 numbers (:meth:`Wall.row`);

so f_e = c(t) - K p - D v + sum of the walls' forces. :meth:`Environment.force` is the direct
evaluation of the laws, the Python loop's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ClicError, InvalidGainError, NonFiniteError, ShapeError, UnknownNameError
from ..util.arguments import number, positive, real_array, unit_vector, vector3
from .profiles import ForceProfile, sample_forces

__all__ = ["KERNEL_ENVIRONMENTS", "WALL_LAWS", "Combined", "Environment",
           "LinearAnchor", "PrescribedForce", "Spring", "Wall", "as_environment"]

#: the normal laws of a :class:`Wall` (the kernel names the laws it has as ``WALL_LAWS`` too)
WALL_LAWS = ("kelvin_voigt", "hunt_crossley")


def _gain3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """A scalar or 3x3 symmetric positive semi-definite matrix, as 3x3."""
    arr = real_array(name, value)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(3)
    if arr.shape != (3, 3):
        raise ShapeError(f"{name} must be a scalar or a 3x3 matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidGainError(f"{name}={value!r} must be finite")
    if np.abs(arr - arr.T).max() > 1e-12 * max(1.0, np.abs(arr).max()) or \
            np.linalg.eigvalsh(arr)[0] < 0:
        raise InvalidGainError(f"{name} must be symmetric positive semi-definite")
    return arr


def wall_overflow(stiffness: float, delta: float) -> NonFiniteError:
    """The error of a wall whose force overflows double precision (both backends word it so)."""
    return NonFiniteError(
        f"the wall's force is not finite (stiffness {stiffness:.3g}, penetration "
        f"{delta:.3g} m): it overflows double precision; check the wall's stiffness and "
        "damping, and whether the robot starts inside the wall")


class Environment:
    """What the world does at the force frame: f_e(t, p, v) [N] in world coordinates."""

    def force(self, t: float, p: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """The (3,) force at time t [s], frame position p [m] and velocity v [m/s]."""
        return self.time_part(np.array([t]))[0] - self.spring_K @ p - self.spring_D @ v + sum(
            (w.contact_force(p, v) for w in self.walls), np.zeros(3))

    def time_part(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """c(t) at every time of ``t`` (any shape): shape t.shape + (3,)."""
        return np.zeros((*np.shape(t), 3))

    @property
    def spring_K(self) -> NDArray[np.float64]:
        """K of the linear part -K p - D v (3x3)."""
        return np.zeros((3, 3))

    @property
    def spring_D(self) -> NDArray[np.float64]:
        """D of the linear part -K p - D v (3x3)."""
        return np.zeros((3, 3))

    @property
    def walls(self) -> tuple[Wall, ...]:
        """The walls in this environment."""
        return ()

    @property
    def parts(self) -> tuple[Environment, ...]:
        """The elementary environments summed here."""
        return (self,)

    @property
    def state_dependent(self) -> bool:
        """Whether the force depends on the frame's position or velocity (True unless known)."""
        return not all(isinstance(part, PrescribedForce) for part in self.parts)

    def __add__(self, other: Environment) -> Combined:
        if not isinstance(other, Environment):
            return NotImplemented
        return Combined((*self.parts, *other.parts))


@dataclass(frozen=True)
class PrescribedForce(Environment):
    """A force given as a function of time only: f_e = profile(t) (the paper's Eq. (38)).

    Attributes:
        profile: a :class:`~clic.world.profiles.ForceProfile` (t -> (3,) [N]).

    """

    profile: ForceProfile

    def force(self, t: float, p: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """f_e = profile(t), whatever p and v."""
        return np.asarray(self.profile(t), dtype=float)

    def time_part(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """profile(t) at every time of ``t``."""
        return sample_forces(self.profile, t)


#: [m] the penetration at which a Hunt-Crossley wall is linearised (:meth:`Wall.linearised`):
#: its stiffness for the simulator's step rule, and its stiffness and damping for MuJoCo
LINEARISATION_DEPTH = 1e-3


@dataclass(frozen=True)
class Wall(Environment):
    """A unilateral compliant plane: it pushes, it never pulls.

    With n the unit normal (pointing out of the wall, into free space) and p0 a point of its
    surface, the penetration is delta = (p0 - p) . n and its rate ddelta = -v . n. The normal
    force is, for delta > 0 (zero otherwise)::

        kelvin_voigt:   f_n = max(0, k delta + d ddelta)
        hunt_crossley:  f_n = max(0, k delta^e + d delta^e ddelta)   (e = ``exponent``)

    (Hunt-Crossley's damping vanishes with the penetration: no force jump at impact.) With
    ``mu`` > 0, a regularised Coulomb friction opposes the tangential velocity
    v_t = v - (v . n) n::

        f_t = -mu f_n v_t / sqrt(|v_t|^2 + v_slip^2)

    and f_e = f_n n + f_t. The clamp max(0, .) removes the pulling force a Kelvin-Voigt model
    gives while the surface springs back faster than the tool leaves it.

    Attributes:
        point: [m] a point of the surface; normal: its outward normal (normalised here).
        stiffness: [N/m] k (> 0); damping: [N s/m] d (>= 0), per unit penetration^e for
            Hunt-Crossley.
        law: one of :data:`WALL_LAWS`; exponent: e of Hunt-Crossley (>= 1).
        mu: Coulomb friction coefficient (>= 0); v_slip: [m/s] regularisation speed (> 0).

    """

    point: ArrayLike
    normal: ArrayLike
    stiffness: float = 1e4
    damping: float = 0.0
    law: str = "kelvin_voigt"
    exponent: float = 1.0
    mu: float = 0.0
    v_slip: float = 1e-3

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", vector3("point", self.point, "m, world frame"))
        object.__setattr__(self, "normal", unit_vector("the wall's normal", self.normal))
        positive("stiffness", self.stiffness)
        positive("damping", self.damping, allow_zero=True)
        positive("mu", self.mu, allow_zero=True)
        positive("v_slip", self.v_slip)
        if not isinstance(self.law, str) or self.law not in WALL_LAWS:
            raise UnknownNameError(f"law={self.law!r}: use one of {', '.join(WALL_LAWS)}")
        exponent = number("exponent", self.exponent)
        if not (np.isfinite(exponent) and exponent >= 1.0):
            raise InvalidGainError(f"exponent={self.exponent!r} must be finite and >= 1")
        for name in ("stiffness", "damping", "mu", "v_slip"):
            object.__setattr__(self, name, number(name, getattr(self, name)))
        object.__setattr__(self, "exponent", exponent)

    def penetration(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Delta = (p0 - p) . n at every position of ``p`` (shape (..., 3))."""
        return (self.point - np.asarray(p, dtype=float)) @ self.normal

    def force(self, t: float, p: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """The law of the class docstring (a wall does not depend on time)."""
        return self.contact_force(p, v)

    def contact_force(self, p: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """The law of the class docstring at frame position p [m], velocity v [m/s]."""
        p, v = np.asarray(p, dtype=float), np.asarray(v, dtype=float)
        n = self.normal
        delta = float((self.point - p) @ n)
        if delta <= 0.0:
            return np.zeros(3)
        rate = -float(v @ n)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
            if self.law == "kelvin_voigt":
                fn = self.stiffness * delta + self.damping * rate
            else:
                de = float(np.power(delta, self.exponent))
                fn = self.stiffness * de + self.damping * de * rate
            fn = max(0.0, fn) if fn == fn else fn  # max() would drop a NaN
            f = fn * n
            if self.mu > 0.0:
                vt = v - (v @ n) * n
                f = f - self.mu * fn * vt / np.sqrt(vt @ vt + self.v_slip ** 2)
        if not np.all(np.isfinite(f)):
            raise wall_overflow(self.stiffness, delta)
        return f

    def linearised(self, depth: float = LINEARISATION_DEPTH, secant: bool = False
                   ) -> tuple[float, float]:
        """([N/m], [N s/m]) the normal law's stiffness and damping at penetration ``depth``.

        Kelvin-Voigt: k and d. Hunt-Crossley: the tangent stiffness d f_n / d delta =
        k e delta^(e - 1) (what sets an integrator's step), or with ``secant`` k delta^(e - 1),
        the linear spring through the origin with the same force at ``depth`` (MuJoCo's
        contact); the damping d delta^e. ``depth`` defaults to :data:`LINEARISATION_DEPTH`.
        """
        if self.law == "kelvin_voigt":
            return float(self.stiffness), float(self.damping)
        e = self.exponent
        slope = 1.0 if secant else e
        return (float(self.stiffness * slope * depth ** (e - 1.0)),
                float(self.damping * depth ** e))

    @property
    def walls(self) -> tuple[Wall, ...]:
        """The wall itself, as a one-element tuple."""
        return (self,)


@dataclass(frozen=True)
class LinearAnchor:
    """An anchor moving at constant velocity: a(t) = start + velocity t."""

    start: ArrayLike
    velocity: ArrayLike = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", vector3("start", self.start, "m, world frame"))
        object.__setattr__(self, "velocity", vector3("velocity", self.velocity, "m/s, world frame"))

    def __call__(self, t: NDArray[np.float64] | float) -> tuple[NDArray, NDArray]:
        """Position [m] and velocity [m/s] at every time of ``t``: shapes t.shape + (3,)."""
        t = np.asarray(t, dtype=float)[..., None]
        return self.start + self.velocity * t, np.broadcast_to(self.velocity, t.shape[:-1] + (3,))


@dataclass(frozen=True)
class Spring(Environment):
    """A spring-damper from the force frame to a moving anchor (a hand guiding the tool).

    f_e = K (a(t) - p) + D (da/dt(t) - v), with K, D symmetric positive semi-definite (scalars
    for isotropic ones) and the anchor a(t) a function of time: a :class:`LinearAnchor`, a fixed
    point (3 numbers), or any callable t -> (a, da/dt) that accepts arrays of times.

    Attributes:
        anchor: the anchor; stiffness: [N/m] K; damping: [N s/m] D.

    """

    anchor: LinearAnchor | ArrayLike | Callable[[NDArray[np.float64]], tuple[NDArray, NDArray]]
    stiffness: ArrayLike = 100.0
    damping: ArrayLike = 0.0

    def __post_init__(self) -> None:
        anchor = self.anchor
        if not callable(anchor):
            anchor = LinearAnchor(anchor)
        object.__setattr__(self, "anchor", anchor)
        object.__setattr__(self, "stiffness", _gain3("stiffness", self.stiffness))
        object.__setattr__(self, "damping", _gain3("damping", self.damping))
        self.anchor_at(np.array([0.0, 1e-3]))  # refuse an anchor the loops cannot evaluate

    def anchor_at(self, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(a(t), da/dt(t)) at every time of ``t``, each of shape t.shape + (3,), checked.

        Both backends evaluate the anchor on arrays of times (the Python loop on one-element
        arrays, the compiled loop on a chunk's ticks and stage times), so an anchor that
        handles only a scalar t fails alike on both: :meth:`__post_init__` tries it once.

        Raises:
            ShapeError: if the anchor fails on an array of times or returns anything but a
                pair of t.shape + (3,) (or (3,)) arrays.

        """
        t = np.asarray(t, dtype=float)
        shape = (*t.shape, 3)
        contract = ("a spring's anchor takes an array of times t and returns (a, da/dt), each "
                    "of shape t.shape + (3,) or (3,) [m, m/s]")
        try:
            out = self.anchor(t)  # type: ignore[operator]
        except ClicError:
            raise
        except Exception as exc:  # the user's callable: whatever it raises is reported
            raise ShapeError(f"the spring's anchor failed on times of shape {t.shape} "
                             f"({type(exc).__name__}: {exc}); {contract}") from None
        if not isinstance(out, (tuple, list)) or len(out) != 2:
            raise ShapeError(f"the spring's anchor returned {type(out).__name__}; {contract}")
        parts = []
        for name, value in zip(("position", "velocity"), out, strict=True):
            arr = real_array(f"the spring's anchor {name}", value)
            if arr.shape not in (shape, (3,)):
                raise ShapeError(f"the spring's anchor {name} has shape {arr.shape} for times "
                                 f"of shape {t.shape}; {contract}")
            if not np.all(np.isfinite(arr)):
                raise NonFiniteError(f"the spring's anchor {name} is not finite at some time "
                                     f"in [{t.min():.4f}, {t.max():.4f}] s")
            parts.append(np.broadcast_to(arr, shape))
        return parts[0], parts[1]

    def time_part(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """K a(t) + D da/dt(t)."""
        a, da = self.anchor_at(t)
        return a @ self.stiffness.T + da @ self.damping.T

    @property
    def spring_K(self) -> NDArray[np.float64]:
        """K."""
        return self.stiffness  # type: ignore[return-value]

    @property
    def spring_D(self) -> NDArray[np.float64]:
        """D."""
        return self.damping  # type: ignore[return-value]


@dataclass(frozen=True)
class Combined(Environment):
    """The sum of several environments (``wall + spring + PrescribedForce(...)``)."""

    members: tuple[Environment, ...] = field(default_factory=tuple)

    def force(self, t: float, p: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """The sum of the members' forces."""
        return sum((m.force(t, p, v) for m in self.members), np.zeros(3))

    def time_part(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The sum of the members' time parts."""
        return sum((m.time_part(t) for m in self.members), np.zeros((*np.shape(t), 3)))

    @property
    def spring_K(self) -> NDArray[np.float64]:
        """The members' K, summed."""
        return sum((m.spring_K for m in self.members), np.zeros((3, 3)))

    @property
    def spring_D(self) -> NDArray[np.float64]:
        """The members' D, summed."""
        return sum((m.spring_D for m in self.members), np.zeros((3, 3)))

    @property
    def walls(self) -> tuple[Wall, ...]:
        """Every member's walls."""
        return tuple(w for m in self.members for w in m.walls)

    @property
    def parts(self) -> tuple[Environment, ...]:
        """The members."""
        return self.members


#: the environments the compiled loop evaluates itself (time part, linear part, walls); any
#: other Environment subclass runs in the Python loop, through its ``force`` method
KERNEL_ENVIRONMENTS = (PrescribedForce, Wall, Spring)


def as_environment(value: Environment | ForceProfile | Sequence[Environment] | None
                   ) -> Environment | None:
    """An :class:`Environment` from an environment, a force profile f(t), or a list of them."""
    if value is None or isinstance(value, Environment):
        return value
    if isinstance(value, (list, tuple)):
        members = [as_environment(v) for v in value]
        return Combined(tuple(m for m in members if m is not None))
    if callable(value):
        return PrescribedForce(value)
    raise ShapeError(f"{value!r} is not an environment: pass a clic.world.environments.Environment (Wall, "
                     "Spring, PrescribedForce, a sum of them) or a force profile f(t)")
