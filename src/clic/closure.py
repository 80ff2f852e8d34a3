"""Loop-closure constraints on an open Pinocchio tree, and the passive-joint solver.

A closure makes frames on two links coincide. Every supported type is written as coincident
point pairs (a revolute cut: two points on its axis; spherical: one point; fixed: three
non-collinear points), so the residual, its Jacobian and the acceleration bias are all those of
points: ``c(x) = p_parent(x) - p_child(x)``, ``Jc = J_parent - J_child`` and
``gamma = a_parent - a_child`` (classical accelerations at zero joint acceleration).

With tree coordinates ``x`` split into independent ``x_a = q`` and passive ``x_p``::

    dx  = S(x) dq,        S_a = I,  S_p = -Jp^+ Jq
    ddx = S ddq + b,      b_a = 0,  b_p = -Jp^+ gamma(x, S dq)

At a singular configuration of the closure (the five-bar's flat parallelogram, q1 = q2) Jp loses
rank. There the pseudo-inverse is truncated and the missing direction of S_p is taken from the
previous tangent map, which keeps the solver on its assembly branch and never yields NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .errors import AssemblyError, ClosureError
from .urdf import ConstraintSpec

__all__ = ["Assembly", "ClosureSet", "continuation"]

# [m] lever between the points that pin a revolute or fixed cut's orientation
_LEVER = 0.1
# relative singular-value cut-off of Jp: below it a direction counts as singular
SINGULAR_RTOL = 1e-9
# relative singular value s_c of the tangent-map filter (see ClosureSet.tangent)
TANGENT_FILTER_RTOL = 1e-2
# [m] closure residual accepted by Newton; far below any physical tolerance
RESIDUAL_TOL = 1e-13
# [m] residual beyond which the mechanism is declared impossible to assemble
ASSEMBLY_FAIL_TOL = 1e-9
# Newton iterations of one solve
MAX_NEWTON = 30
# [rad or m] largest step of the continuation that keeps the closure solver on its branch
CONTINUATION_STEP = 0.1
# [rad or m] a jump from the last assembled posture beyond which the state has diverged (the
# continuation would take millions of steps)
MAX_JUMP = 1e3


@dataclass
class Assembly:
    """A solved configuration of the tree for independent coordinates ``q``.

    Attributes:
        q: independent coordinates.
        x: full tree configuration.
        S: (nv, n) tangent map, dx = S dq.
        Jp_pinv: (np, 3m) filtered pseudo-inverse of the passive closure Jacobian (for the
            acceleration bias, see :meth:`ClosureSet.tangent`).
        residual: [m] max |c(x)| of the closure residual.
        rank: numerical rank of the passive closure Jacobian.

    """

    q: NDArray[np.float64]
    x: NDArray[np.float64]
    S: NDArray[np.float64]
    Jp_pinv: NDArray[np.float64]
    residual: float
    rank: int
    cache: dict = field(default_factory=dict)  # per-configuration results (gravity regressor)


class ClosureSet:
    """The loop closures of a robot, attached to its Pinocchio model as point frames.

    Args:
        model: the tree; frames for the constraint points are added to it (so build
            ``pin.Data`` after this constructor).
        specs: the parsed ``<constraint>`` elements.
        independent: tree velocity indices of the independent coordinates.
        passive: tree velocity indices of the passive joints.

    """

    def __init__(
        self,
        model: pin.Model,
        specs: list[ConstraintSpec],
        independent: NDArray[np.intp],
        passive: NDArray[np.intp],
    ) -> None:
        self.specs = list(specs)
        self.independent = np.asarray(independent, dtype=np.intp)
        self.passive = np.asarray(passive, dtype=np.intp)
        self.pairs: list[tuple[int, int]] = []
        for spec in self.specs:
            for k, (off_p, off_c) in enumerate(self._offsets(spec)):
                fp = self._add_point(model, f"{spec.name}_parent_{k}", spec.parent,
                                     spec.parent_xyz, spec.parent_rpy, off_p)
                fc = self._add_point(model, f"{spec.name}_child_{k}", spec.child,
                                     spec.child_xyz, spec.child_rpy, off_c)
                self.pairs.append((fp, fc))
        self.m = 3 * len(self.pairs)
        self._S_template = np.zeros((model.nv, self.independent.size))
        self._S_template[self.independent] = np.eye(self.independent.size)

    @staticmethod
    def _offsets(spec: ConstraintSpec) -> list[tuple[NDArray, NDArray]]:
        zero = np.zeros(3)
        if spec.type == "spherical":
            return [(zero, zero)]
        if spec.type == "revolute":
            # offsets along each side's axis, in the cut frame (rpy applied afterwards)
            rp = pin.rpy.rpyToMatrix(*spec.parent_rpy).T @ spec.parent_axis
            rc = pin.rpy.rpyToMatrix(*spec.child_rpy).T @ spec.child_axis
            return [(zero, zero), (_LEVER * rp, _LEVER * rc)]
        ex, ey = np.array([_LEVER, 0, 0]), np.array([0, _LEVER, 0])
        return [(zero, zero), (ex, ex), (ey, ey)]

    @staticmethod
    def _add_point(model: pin.Model, name: str, link: str, xyz: NDArray, rpy: NDArray,
                   offset: NDArray) -> int:
        if not model.existFrame(link):
            known = sorted({f.name for f in model.frames if f.type == pin.FrameType.BODY})
            raise ClosureError(f"constraint link {link!r} is not in the model; links: {known}")
        body = model.frames[model.getFrameId(link)]
        cut = pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, dtype=float))
        placement = body.placement * cut * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
        frame = pin.Frame(name, body.parentJoint, model.getFrameId(link), placement,
                          pin.FrameType.OP_FRAME)
        return int(model.addFrame(frame, False))

    # -- quantities read from a pin.Data on which kinematics were computed ---------------------

    def residual(self, data: pin.Data) -> NDArray[np.float64]:
        """Closure residual c(x) [m]; needs ``forwardKinematics`` + ``updateFramePlacements``."""
        oMf = data.oMf
        return np.concatenate([oMf[fp].translation - oMf[fc].translation for fp, fc in self.pairs])

    def jacobian(self, model: pin.Model, data: pin.Data) -> NDArray[np.float64]:
        """Closure Jacobian dc/dx (m, nv); needs ``computeJointJacobians``."""
        lwa, nv = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, model.nv

        def get(frame: int) -> NDArray[np.float64]:  # (6, nv) even when Pinocchio gives (6,)
            return pin.getFrameJacobian(model, data, frame, lwa).reshape(6, nv)

        return np.concatenate([get(fp)[:3] - get(fc)[:3] for fp, fc in self.pairs])

    def gamma(self, model: pin.Model, data: pin.Data) -> NDArray[np.float64]:
        """Acceleration bias dJc dx; needs ``forwardKinematics(x, v, 0)``."""
        lwa, acc = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, pin.getFrameClassicalAcceleration
        with np.errstate(invalid="ignore", over="ignore"):  # overflow: the caller's check reports it
            return np.concatenate([acc(model, data, fp, lwa).linear - acc(model, data, fc, lwa).linear
                                   for fp, fc in self.pairs])

    # -- solving -------------------------------------------------------------------------------

    def tangent(
        self, Jc: NDArray[np.float64], S_prev: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
        """Tangent map S, filtered and truncated pseudo-inverses of Jp, and Jp's rank.

        Along a singular direction v_i of Jp (singular value sigma_i) the solved S_p is
        blended with ``S_prev`` by the spectral filter f_i = sigma_i^8 / (sigma_i^8 + s_c^8),
        s_c = TANGENT_FILTER_RTOL * sigma_max (the acceleration bias uses the same filtered
        pseudo-inverse). Near a singularity the positions are only known to rounding / sigma_i
        along v_i, so the solved S is unreliable there while the previous tangent map is exact
        on the five-bar's parallelogram (S constant). Away from singularities
        (sigma_i > 0.1 sigma_max) 1 - f_i < 1e-8 and S is the exact -Jp^+ Jq.
        """
        Jp = Jc[:, self.passive]
        U, s, Vt = np.linalg.svd(Jp, full_matrices=False)
        smax = float(s[0]) if s.size and s[0] > 0 else 1.0
        keep = s > SINGULAR_RTOL * smax
        r = int(np.count_nonzero(keep))
        s8 = (s / (TANGENT_FILTER_RTOL * smax)) ** 8
        f = s8 / (s8 + 1.0)
        inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        UT = U.T
        Jp_trunc = (Vt.T * inv) @ UT
        Jp_filt = (Vt.T * (f * inv)) @ UT
        S = self._S_template.copy()
        JqS = Jc[:, self.independent]
        if S_prev is None:  # no history: the plain truncated solution
            S[self.passive] = -Jp_trunc @ JqS
        else:
            Sp_prev = S_prev[self.passive]
            S[self.passive] = -Jp_filt @ JqS + Sp_prev - (Vt.T * f) @ (Vt @ Sp_prev)
        return S, Jp_filt, Jp_trunc, r

    def solve(
        self,
        model: pin.Model,
        data: pin.Data,
        q: NDArray[np.float64],
        x_guess: NDArray[np.float64],
        S_prev: NDArray[np.float64] | None,
        max_iter: int = MAX_NEWTON,
    ) -> Assembly:
        """Newton on the passive joints from ``x_guess`` with the independent ones set to q.

        Raises:
            AssemblyError: if the closure residual cannot be brought below 1e-9 m.

        """
        x = x_guess.copy()
        x[self.independent] = q
        res, prev_step = np.inf, np.inf
        for _ in range(max_iter):
            pin.forwardKinematics(model, data, x)
            pin.updateFramePlacements(model, data)
            c = self.residual(data)
            res = float(np.abs(c).max())
            pin.computeJointJacobians(model, data, x)
            S, Jp_pinv, Jp_trunc, r = self.tangent(self.jacobian(model, data), S_prev)
            if res < RESIDUAL_TOL:
                # Converged: one last polishing step with the filtered pseudo-inverse corrects
                # the well-conditioned directions to rounding level but leaves the weak
                # direction of a singularity alone (a step there only amplifies rounding
                # noise and pushes x off its branch). S changes by O(step) < 1e-12: kept.
                x[self.passive] -= Jp_pinv @ c
                return Assembly(q.copy(), x, S, Jp_pinv, res, r)
            step = Jp_trunc @ c
            x[self.passive] -= step
            if not np.all(np.isfinite(x)):
                break
            size = float(np.max(np.abs(step)))
            if size < 1e-15 or size > 0.9 * prev_step:
                break  # Newton stalled: the residual cannot be reduced further
            prev_step = size
        if res < ASSEMBLY_FAIL_TOL:
            return Assembly(q.copy(), x, S, Jp_pinv, res, r)
        names = ", ".join(s.name for s in self.specs)
        raise AssemblyError(
            f"closure {names} cannot be assembled at q={np.array2string(q, precision=4)}: "
            f"residual {res:.3g} m after Newton; the configuration is outside the mechanism's "
            "workspace (or the constraint's two points can never coincide)"
        )


def continuation(closures: ClosureSet, model: pin.Model, data: pin.Data, asm: Assembly,
                 q: NDArray[np.float64]) -> Assembly:
    """The assembly at q, reached from ``asm`` in steps of at most CONTINUATION_STEP.

    Each step's guess is the previous solution moved along its tangent map, which keeps the
    solver on the assembly branch it started on.

    Raises:
        AssemblyError: if q is more than MAX_JUMP from ``asm`` (a diverged state) or a step
            cannot be assembled.

    """
    delta = q - asm.q
    jump = float(np.max(np.abs(delta)))
    if not jump <= MAX_JUMP:
        raise AssemblyError(
            f"the closure cannot be assembled at q={np.array2string(q, precision=4)}: it is "
            f"{jump:.3g} rad from the last assembled posture (more than {MAX_JUMP:g}); the "
            "state has diverged")
    steps = max(1, int(np.ceil(jump / CONTINUATION_STEP)))
    q_start = asm.q
    for k in range(1, steps + 1):
        qk = q if k == steps else q_start + delta * (k / steps)
        guess = asm.x + asm.S @ (qk - asm.q)
        asm = closures.solve(model, data, qk, guess, asm.S)
    return asm
