"""Loop-closure constraints on an open Pinocchio tree, and the passive-joint solver.

A closure makes frames on two links coincide. Every supported type is written as coincident
point pairs (a revolute cut: two points on its axis; spherical: one point; fixed: three
non-collinear points), so the residual, its Jacobian and the acceleration bias are all those of
points: ``c(x) = p_parent(x) - p_child(x)``, ``Jc = J_parent - J_child`` and
``gamma = a_parent - a_child`` (classical accelerations at zero joint acceleration).

With tree coordinates ``x`` split into independent ``x_a = q`` and passive ``x_p``::

    dx  = S(x) dq,        S_a = I,  S_p = -Jp^+ Jq
    ddx = S ddq + b,      b_a = 0,  b_p = -Jp^+ gamma(x, S dq)

The model must be a function of the state alone: the same q gives the same x and S (to
rounding) whatever was queried before. So Newton runs until the residual is at its rounding
floor and S is evaluated at the x it returns, and the tangent map falls back on the previous one
only along a direction v_i of Jp where the solved S cannot be told from it: where the
difference is within the solved map's own rounding noise, NOISE_ULPS eps (sigma_max/sigma_i)
(sigma_max/sigma_min) max(1, |S|), or where sigma_i is below SINGULAR_RTOL sigma_max
(numerically singular). At the five-bar's flat parallelogram (q1 = q2) Jp loses rank and the
previous S is kept exactly (there S is constant); away from singular postures the solved S is
used. The acceleration bias drops, in the same way, its components along v_i that are within
their rounding noise. Near the edge of a workspace, where two branches meet, the branch is the
one reached from the reference assembly.
(docs/design.md section 2.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import AssemblyError, ClosureError
from .urdf import ConstraintSpec

__all__ = ["Assembly", "ClosureSet", "continuation"]

_EPS = float(np.finfo(float).eps)
# [m] lever between the points that pin a revolute or fixed cut's orientation
_LEVER = 0.1
# relative singular value of Jp below which a direction counts as singular (truncated)
SINGULAR_RTOL = 1e-9
# rounding noise of a solved tangent map along v_i, in units of eps (sigma_max/sigma_i)
# (sigma_max/sigma_min) max(1, |S|) (see ClosureSet.tangent); a larger difference between two
# tangent maps is a real change of S
NOISE_ULPS = 64.0
# Newton stops when max |c| is within this many eps of the closure points' size [m]
RESIDUAL_FLOOR_ULPS = 16.0
# [m] residual beyond which the mechanism is declared impossible to assemble
ASSEMBLY_FAIL_TOL = 1e-9
# Newton iterations of one solve
MAX_NEWTON = 30
# [rad or m] largest step of the continuation (a step is halved while Newton's correction
# exceeds half of it: the sign of a jump to another assembly branch)
CONTINUATION_STEP = 0.1
# [rad or m] smallest step of the continuation before it gives up; near a fold of the
# workspace (its edge) the steps shrink as (distance to the edge)^1.5, so this reaches to ~1e-7
MIN_CONTINUATION_STEP = 1e-10
# Newton solves one continuation may spend beyond its steps of CONTINUATION_STEP (near a fold
# the steps shrink: ~1/sqrt(distance to the edge) of them)
MAX_CONTINUATION_SOLVES = 2_000
# [rad or m] a step this small asks whether q can be assembled at all (by Newton from the
# last assembly): beyond the edge of the workspace it cannot, and the walk stops at once
FOLD_PROBE_STEP = 1e-6
# condition number of Jp above which a walk is redone from the reference assembly (near a fold
# of the workspace the branches are within ~1/kappa of each other)
KAPPA_CANONICAL = 100.0
# [rad or m] a jump from the last assembled posture beyond which the state has diverged (the
# continuation would take millions of steps)
MAX_JUMP = 1e3


@dataclass
class Assembly:
    """A solved configuration of the tree for independent coordinates ``q``.

    Attributes:
        q: independent coordinates.
        x: full tree configuration (passive revolute angles in (-pi, pi]).
        S: (nv, n) tangent map, dx = S dq.
        U, inv, V: thin SVD of the passive closure Jacobian Jp = U diag(1/inv) V^T, with
            inv = 0 on numerically singular directions (for the acceleration bias).
        noise: rounding noise unit NOISE_ULPS eps (sigma_max/sigma_i) (sigma_max/sigma_min) per
            direction (inf where singular), see :meth:`ClosureSet.tangent`.
        residual: [m] max |c(x)| of the closure residual.
        rank: numerical rank of the passive closure Jacobian.

    """

    q: NDArray[np.float64]
    x: NDArray[np.float64]
    S: NDArray[np.float64]
    U: NDArray[np.float64]
    inv: NDArray[np.float64]
    V: NDArray[np.float64]
    noise: NDArray[np.float64]
    residual: float
    rank: int
    cache: dict = field(default_factory=dict)  # per-configuration results (gravity regressor)

    @property
    def kappa(self) -> float:
        """Condition number of the passive closure Jacobian (1 for a tree, inf if singular)."""
        if not self.inv.size:
            return 1.0
        return float(self.inv[-1] / self.inv[0]) if self.inv[-1] > 0 else float("inf")

    @staticmethod
    def of_tree(q: NDArray[np.float64], x: NDArray[np.float64], S: NDArray[np.float64]) -> Assembly:
        """The trivial assembly of a robot without closures."""
        empty = np.zeros((0, 0))
        return Assembly(q, x, S, empty, np.zeros(0), empty, np.zeros(0), 0.0, 0)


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
        # passive revolute joints (tree configuration indices; nq = nv = 1 for every joint)
        revolute = {model.joints[j].idx_v for j in range(1, model.njoints)
                    if model.joints[j].shortname().startswith("JointModelR")}
        self.revolute = np.array([j for j in self.passive if j in revolute], dtype=np.intp)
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

    def gamma(self, model: pin.Model, data: pin.Data) -> tuple[NDArray[np.float64], float]:
        """Acceleration bias dJc dx, and the largest closure-point acceleration [m/s^2].

        Needs ``forwardKinematics(x, v, 0)``; the scale sets the bias's rounding noise.
        """
        lwa, acc = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, pin.getFrameClassicalAcceleration
        with np.errstate(invalid="ignore", over="ignore"):  # overflow: the caller's check reports it
            pairs = [(acc(model, data, fp, lwa).linear, acc(model, data, fc, lwa).linear)
                     for fp, fc in self.pairs]
            gamma = np.concatenate([a - b for a, b in pairs])
            scale = max(max(float(np.abs(a).max()), float(np.abs(b).max())) for a, b in pairs)
        return gamma, scale

    def size(self, data: pin.Data) -> float:
        """[m] largest coordinate of a closure point: the scale of the residual's rounding."""
        return max(max(float(np.abs(data.oMf[fp].translation).max()),
                       float(np.abs(data.oMf[fc].translation).max())) for fp, fc in self.pairs)

    # -- solving -------------------------------------------------------------------------------

    def tangent(
        self, Jc: NDArray[np.float64], S_prev: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], tuple[NDArray, ...], int]:
        """Tangent map S, the SVD factors of Jp with their noise units, and Jp's rank.

        S_p = -Jp^+ Jq, written along the right singular vectors v_i of Jp as the rows
        k_i = -u_i^T Jq / sigma_i. Where Jp is nearly singular the positions are known only
        to about eps sigma_max / sigma_min along its weak direction, so Jp carries an error of
        that relative size and k_i one of about eps (sigma_max / sigma_i) (sigma_max /
        sigma_min) |S|: (sigma_max / sigma_min)^2 along the weak direction itself. Along v_i
        the previous tangent map's row is kept when the solved one differs from it by less
        than NOISE_ULPS times that noise (the two cannot be told apart: on the parallelogram,
        whose S is constant, this keeps S exact through the singularity) or when sigma_i is
        below SINGULAR_RTOL sigma_max. Elsewhere S is the solved one, a function of x alone.
        """
        Jp = Jc[:, self.passive]
        U, s, Vt = np.linalg.svd(Jp, full_matrices=False)
        smax = float(s[0]) if s.size and s[0] > 0 else 1.0
        keep = s > SINGULAR_RTOL * smax
        r = int(np.count_nonzero(keep))
        inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        weakest = max(float(s[-1]) if s.size else smax, SINGULAR_RTOL * smax)
        noise = np.where(keep, NOISE_ULPS * _EPS * (smax / weakest) * (smax / np.where(keep, s, 1.0)),
                         np.inf)
        k = -(U.T @ Jc[:, self.independent]) * inv[:, None]
        if S_prev is not None:
            k_prev = Vt @ S_prev[self.passive]
            unit = noise * max(1.0, float(np.abs(k).max()) if k.size else 1.0)
            hold = ~keep | (np.abs(k - k_prev).max(axis=1, initial=0.0) <= unit)
            k[hold] = k_prev[hold]
        S = self._S_template.copy()
        S[self.passive] = Vt.T @ k
        return S, (U, inv, Vt.T, noise), r

    def bias_passive(self, asm: Assembly, gamma: NDArray[np.float64], scale: float
                     ) -> NDArray[np.float64]:
        """Passive part of the acceleration bias, -Jp^+ gamma, without its rounding noise.

        Along v_i the component -u_i^T gamma / sigma_i is dropped where it is within its
        rounding noise noise_i * scale / sigma_max (scale: the closure points' accelerations),
        which is pure rounding on the parallelogram (its bias is zero) and negligible elsewhere.
        """
        k = (asm.U.T @ gamma) * asm.inv
        smax = 1.0 / asm.inv[0] if asm.inv.size and asm.inv[0] > 0 else 1.0
        k[np.abs(k) <= asm.noise * (scale / smax)] = 0.0
        return -(asm.V @ k)

    def wrap(self, x: NDArray[np.float64]) -> None:
        """Passive revolute angles into (-pi, pi], in place (one x per posture, any path)."""
        if self.revolute.size:
            a = x[self.revolute]
            x[self.revolute] = a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))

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

        Newton runs until the residual is at its rounding floor (RESIDUAL_FLOOR_ULPS eps times
        the closure points' size) or stops decreasing; S is evaluated at the x returned.

        Raises:
            AssemblyError: if the closure residual cannot be brought below 1e-9 m.

        """
        x = x_guess.copy()
        x[self.independent] = q
        best: tuple | None = None
        res = np.inf
        for _ in range(max_iter):
            pin.computeJointJacobians(model, data, x)  # forward kinematics included
            pin.updateFramePlacements(model, data)
            c = self.residual(data)
            res = float(np.abs(c).max())
            if not np.isfinite(res) or (best is not None and res >= best[0]):
                break  # diverged or no progress: the best iterate is the answer
            S, svd, r = self.tangent(self.jacobian(model, data), S_prev)
            best = (res, x.copy(), S, svd, r)
            if res <= RESIDUAL_FLOOR_ULPS * _EPS * self.size(data):
                break
            U, inv, V, _ = svd
            x[self.passive] -= V @ ((U.T @ c) * inv)
        if best is not None and best[0] < ASSEMBLY_FAIL_TOL:
            res, x, S, (U, inv, V, noise), r = best
            self.wrap(x)
            return Assembly(q.copy(), x, S, U, inv, V, noise, res, r)
        names = ", ".join(s.name for s in self.specs)
        raise AssemblyError(
            f"closure {names} cannot be assembled at q={np.array2string(q, precision=4)}: "
            f"residual {res:.3g} m after Newton; the configuration is outside the mechanism's "
            "workspace (or the constraint's two points can never coincide)"
        )


def _wrapped(closures: ClosureSet, d: NDArray[np.float64]) -> NDArray[np.float64]:
    """A difference of tree configurations with its passive revolute angles in (-pi, pi]."""
    d = d.copy()
    closures.wrap(d)
    return d


def _walk(closures: ClosureSet, model: pin.Model, data: pin.Data, asm: Assembly,
          q: NDArray[np.float64]) -> tuple[Assembly, float]:
    """Predictor-corrector continuation from ``asm`` to q along the straight segment.

    Returns the assembly at q and the largest condition number of Jp met on the way.
    """
    q_start, delta = asm.q, q - asm.q
    length = float(np.max(np.abs(delta)))
    if length == 0.0:
        asm = closures.solve(model, data, q, asm.x, asm.S)
        return asm, asm.kappa
    t, h = 0.0, min(1.0, CONTINUATION_STEP / length)
    kappa, probed = 1.0, False
    for _ in range(int(np.ceil(length / CONTINUATION_STEP)) + MAX_CONTINUATION_SOLVES):
        if t == 1.0:
            return asm, kappa
        t_next = min(1.0, t + h)
        qk = q if t_next == 1.0 else q_start + delta * t_next
        dq = qk - asm.q
        guess = asm.x + asm.S @ dq
        try:
            new = closures.solve(model, data, qk, guess, asm.S)
            correction = float(np.max(np.abs(_wrapped(closures, new.x - guess)[closures.passive])))
        except AssemblyError:
            new, correction = None, np.inf
        if new is None or correction > 0.5 * float(np.max(np.abs(dq))):
            # Newton went far from the predictor: likely another branch (or none): halve
            h *= 0.5
            if h * length < MIN_CONTINUATION_STEP:
                break
            if h * length < FOLD_PROBE_STEP and not probed:
                probed = True  # creeping towards a fold: is q beyond it?
                try:
                    closures.solve(model, data, q, asm.x, asm.S)
                except AssemblyError:
                    break
            continue
        asm, t = new, t_next
        kappa = max(kappa, asm.kappa)
        h = min(2.0 * h, CONTINUATION_STEP / length)
    raise AssemblyError(
        f"the closure cannot be assembled at q={np.array2string(q, precision=4)} on its "
        f"assembly branch: the continuation stopped at q={np.array2string(asm.q, precision=4)} "
        "(at, or outside, the edge of the mechanism's workspace)")


def continuation(closures: ClosureSet, model: pin.Model, data: pin.Data, asm: Assembly,
                 q: NDArray[np.float64], reference: Assembly | None = None) -> Assembly:
    """The assembly at q, reached from ``asm`` by predictor-corrector continuation.

    Each step's guess is the previous solution moved along its tangent map; a step whose
    Newton correction exceeds half the step is halved, which keeps the solver on the
    assembly branch it started on. Near the edge of a workspace (a fold, where two branches
    meet) a path from elsewhere could still arrive on the other branch, so a walk that met a
    condition number above KAPPA_CANONICAL, or that failed (a segment leaving a non-convex
    workspace), is replaced by the walk from ``reference`` (the state's reference assembly):
    the branch is then that of the straight segment from the reference posture, a function of
    q alone.

    Raises:
        AssemblyError: if q is more than MAX_JUMP from ``asm`` (a diverged state) or cannot be
            reached on the branch.

    """
    jump = float(np.max(np.abs(q - asm.q)))
    if not jump <= MAX_JUMP:
        raise AssemblyError(
            f"the closure cannot be assembled at q={np.array2string(q, precision=4)}: it is "
            f"{jump:.3g} rad from the last assembled posture (more than {MAX_JUMP:g}); the "
            "state has diverged")
    # a walk from the reference posture is already the reference's walk: not done twice
    from_reference = reference is None or np.array_equal(asm.q, reference.q)
    try:
        found, kappa = _walk(closures, model, data, asm, q)
    except AssemblyError:
        if from_reference:
            raise
        return _walk(closures, model, data, reference, q)[0]
    if kappa <= KAPPA_CANONICAL or from_reference:
        return found
    try:
        return _walk(closures, model, data, reference, q)[0]
    except AssemblyError:
        return found  # the reference's segment leaves the workspace: the walk's branch
