"""The joint terms beyond the rigid bodies: friction and armature, as parameters of the model.

Per joint with a friction parameter (every actuated joint, and a passive one the URDF gives
``<dynamics damping>``, or ``friction`` when Coulomb friction is a term), in tree velocity
v_j = S_j dq (docs/design.md section 3):

* viscous friction ``f_v v_j`` (``kv_<joint>``: the URDF ``damping``);
* Coulomb friction ``f_c tanh(v_j / v_c)`` (``fc_<joint>``: the URDF ``friction``), smooth so
  that RK4 integrates it and the regressor stays continuous; v_c is :data:`COULOMB_VELOCITY`
  unless the robot is loaded with another;
* an offset ``f_o`` (``fo_<joint>``): a constant torque, such as a torque sensor's bias (zero
  for a URDF);
* armature ``I_a`` (``Ia_<joint>``): rotor inertia reflected through the gear, added to the
  tree's inertia on the joint's own axis, so that it multiplies the tree acceleration
  ``a_j = S_j ddq + b_j(dq)``; in the Slotine-Li form it multiplies ``S_j ddq_r`` plus the
  closure's polarised bias term, and on a closed chain it adds to C through S (zero for URDFs,
  which cannot give it; a plant's or an identified value otherwise).

Every term acts on the joint through S^T: ``tau = S_j^T f_j``, so the same columns serve trees
and closed chains, actuated and passive joints. Each enabled term is one column per friction
joint of the full regressor; the base parameters are chosen among them with the inertial ones.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InvalidArgumentError, UnknownNameError
from ..util.arguments import positive

__all__ = ["COULOMB_VELOCITY", "FRICTION_TERMS", "PREFIX", "JointTerms"]

#: [rad/s] default v_c of the smooth Coulomb sign tanh(v / v_c): 0.01 rad/s (0.6 deg/s), so
#: that |tanh| > 0.96 above 0.02 rad/s (a sign on any motion a robot tracks) while the term stays
#: smooth for RK4 at 1 kHz; the plant's Coulomb friction (clic.world.plant) uses the same default
COULOMB_VELOCITY = 0.01

#: the friction terms, in column order (their code is the index: the kernel reads them so)
FRICTION_TERMS = ("viscous", "coulomb", "offset")

#: parameter-name prefix of each term (and of armature)
PREFIX = {"viscous": "kv", "coulomb": "fc", "offset": "fo", "armature": "Ia"}


@dataclass(frozen=True)
class JointTerms:
    """Which joint terms the model has as parameters (module docstring).

    Args:
        friction: ``"none"``, or terms of :data:`FRICTION_TERMS` joined by ``+`` (in any
            order): ``"viscous"`` (the default, the paper's), ``"viscous+coulomb"``,
            ``"viscous+coulomb+offset"``, ...
        armature: whether armature is a parameter (one column per friction joint).
        coulomb_velocity: [rad/s] v_c of tanh(v / v_c) (> 0).

    Raises:
        UnknownNameError: for a friction term that is not one of :data:`FRICTION_TERMS`.
        InvalidArgumentError: for a term named twice, or a friction that is not a str.
        InvalidGainError: for a v_c that is not finite and > 0.

    """

    friction: str = "viscous"
    armature: bool = False
    coulomb_velocity: float = COULOMB_VELOCITY

    def __post_init__(self) -> None:
        if not isinstance(self.friction, str):
            raise InvalidArgumentError(f"friction={self.friction!r} must be a str such as "
                                       "'viscous', 'viscous+coulomb' or 'none'")
        if not isinstance(self.armature, bool):
            raise InvalidArgumentError(f"armature={self.armature!r} must be True or False")
        terms = [] if self.friction.strip() == "none" else \
            [t.strip() for t in self.friction.split("+")]
        unknown = [t for t in terms if t not in FRICTION_TERMS]
        if unknown:
            raise UnknownNameError(f"friction={self.friction!r}: unknown term(s) {unknown}; "
                                   f"use 'none' or terms of {list(FRICTION_TERMS)} joined by '+' "
                                   "(e.g. 'viscous+coulomb')")
        if len(set(terms)) != len(terms):
            raise InvalidArgumentError(f"friction={self.friction!r} names a term twice")
        object.__setattr__(self, "coulomb_velocity",
                           positive("coulomb_velocity", self.coulomb_velocity))
        ordered = tuple(t for t in FRICTION_TERMS if t in terms)
        object.__setattr__(self, "friction", "+".join(ordered) or "none")

    @property
    def kinds(self) -> tuple[str, ...]:
        """The friction terms, in column order."""
        return () if self.friction == "none" else tuple(self.friction.split("+"))

    @property
    def codes(self) -> list[int]:
        """The friction terms' codes (their index in :data:`FRICTION_TERMS`), for the kernel."""
        return [FRICTION_TERMS.index(k) for k in self.kinds]

    def has(self, term: str) -> bool:
        """Whether a term (a friction term or ``"armature"``) is a parameter."""
        return self.armature if term == "armature" else term in self.kinds

    def __repr__(self) -> str:
        return (f"JointTerms(friction={self.friction!r}, armature={self.armature}, "
                f"coulomb_velocity={self.coulomb_velocity:g})")
