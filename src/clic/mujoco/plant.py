"""A plant MuJoCo steps: CLIC on a robot simulated by an engine clic did not write.

:class:`MujocoPlant` meets the :class:`~clic.world.stepped.SteppedPlant` protocol, so the
:class:`~clic.sim.simulator.Simulator` takes it in place of its own plant::

    plant = MujocoPlant(Plant(load_robot("panda"), PlantChanges(armature=0.1, damping=1.0)))
    Simulator(plant, controller, target, wall, "panda_hand_tcp").run(q0, dq0, 10.0)

Per control tick the torque u is held over ``substeps`` MuJoCo steps, applied through
``qfrc_applied`` on the independent joints (minus the plant's torque offset, which MuJoCo has no
element for). What the robot feels (:meth:`MujocoPlant.observe`) is MuJoCo's: the contact
forces on the probe at the force frame (:mod:`clic.mujoco.model`), read with
``mj_contactForce`` and taken to the joints through MuJoCo's Jacobian at each contact point,
plus the prescribed forces, which MuJoCo applies as ``xfrc_applied`` on a massless body at the
frame, held over each MuJoCo step at their value at its middle. On a closed
chain the tree's torque reaches the independent joints through S^T (the loop's forces do not:
they are MuJoCo's equalities).

MuJoCo resets a simulation whose acceleration is not finite and says so in a warning; the plant
turns that into a :class:`~clic.errors.SimulationError` instead of going on from its reset state.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import (
    BranchWarning,
    ClicError,
    InvalidArgumentError,
    InvalidGainError,
    SimulationError,
)
from ..model.state import Robot
from ..world.environments import Environment
from ..world.plant import Plant
from ..world.stepped import Observation
from .model import BuiltModel, MujocoOptions, build_model, mjcf_model, require

__all__ = ["BRANCH_TOL", "FRAME_TOL", "MujocoPlant"]

#: [rad] a passive joint this far from clic's assembly says MuJoCo left the assembly branch
BRANCH_TOL = 0.01
#: [m] how far an MJCF file's joints and force frame may be from clic's
FRAME_TOL = 1e-6
#: random postures (besides the reference one) an MJCF file's kinematics are checked at
CHECK_POSTURES = 3


def _joint_ids(built: BuiltModel) -> list[int]:
    """MuJoCo's joint id of each of clic's tree joints (in Pinocchio's order)."""
    m = built.model
    by_dof = {int(m.jnt_dofadr[i]): i for i in range(m.njnt)}
    return [by_dof[int(d)] for d in built.dof]


def _with_file_joints(twin: Plant, options: MujocoOptions) -> Plant:
    """The twin with an MJCF file's joint values (armature, damping, dry friction).

    Raises:
        InvalidArgumentError: for plant changes (the file is the plant: edit it), joint values
            on passive joints (the twin has none there), or a gravity other than clic's.
        InvalidGainError: for the file's damping on a robot without viscous terms.

    """
    robot = twin.first
    if twin.changes.any:
        raise InvalidArgumentError(
            f"an MJCF plant takes no plant changes ({twin.changes.summary()}): the file is the "
            "plant, so edit the file, or use the URDF plant (MujocoOptions without mjcf)")
    built = mjcf_model(robot, timestep=1e-3, options=options)
    m = built.model
    gravity = np.asarray(robot.model.gravity.linear, dtype=float)
    if not np.allclose(m.opt.gravity, gravity, atol=1e-12):
        raise InvalidArgumentError(f"{options.mjcf}: its gravity {m.opt.gravity} is not clic's "
                                   f"{gravity}: set <option gravity> in the file")
    idx = built.independent
    passive = np.setdiff1d(built.dof, idx)
    for name, values in (("armature", m.dof_armature), ("damping", m.dof_damping),
                         ("frictionloss", m.dof_frictionloss)):
        if np.any(np.asarray(values)[passive] != 0):
            raise InvalidArgumentError(f"{options.mjcf}: {name} on the passive joints, which "
                                       "clic's plant has no parameter for: remove it there")
    damping = np.asarray(m.dof_damping)[idx]
    if np.any(damping != 0) and not robot.description.terms.has("viscous"):
        raise InvalidGainError(f"{options.mjcf} has joint damping, and {robot.name} is loaded "
                               "without viscous friction: load it with friction='viscous'")
    # the twin's Coulomb level adds to its URDF's own; the file's replaces it
    own = np.asarray(robot.description.coulomb, dtype=float)[robot.description.independent]
    return twin.with_joint_values(
        armature=np.asarray(m.dof_armature)[idx],
        damping=damping if robot.description.terms.has("viscous") else None,
        coulomb=np.maximum(np.asarray(m.dof_frictionloss)[idx] - own, 0.0))


class MujocoPlant:
    """A :class:`~clic.world.plant.Plant` simulated by MuJoCo (module docstring).

    Args:
        plant: clic's plant (a Robot, or a Plant with its changes: armature, Coulomb friction,
            a payload attached from t = 0, scaled inertias). It is the twin the parameter
            error is measured against; MuJoCo gets the same links and joints.
        options: how MuJoCo simulates it (:class:`~clic.mujoco.model.MujocoOptions`: joint
            values replacing the plant's, in MuJoCo and in the twin, such as
            :data:`~clic.mujoco.model.MENAGERIE_PANDA`; the integrator; the friction's slope).

    Raises:
        OptionalDependencyError: without MuJoCo.
        InvalidArgumentError: for a plant that changes during the run (a payload attached
            after t = 0: attach it from the start, or use clic's own plant).

    """

    def __init__(self, plant: Robot | Plant, options: MujocoOptions | None = None) -> None:
        mujoco = require()
        self._mj = mujoco
        # the warnings MuJoCo raises before it resets a state it cannot integrate
        self._bad = tuple((kind[7:].lower(), int(getattr(mujoco.mjtWarning, kind)))
                          for kind in ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL"))
        twin = Plant.of(plant)
        options = options or MujocoOptions()
        if len(twin.phases) > 1:
            pl = twin.changes.payload
            what = ("attached at" if pl is not None and pl.t_on > 0 else "removed at")
            raise InvalidArgumentError(
                f"the MuJoCo plant cannot change during a run (a payload {what} "
                f"t = {twin.events[0]:g} s): keep it for the whole run, or use clic's own plant")
        joints = options.joints
        if options.mjcf is None:
            # the twin carries the joint values, and MuJoCo's model is built from the twin
            if joints is not None:
                twin = twin.with_joint_values(armature=joints.armature, damping=joints.damping,
                                              coulomb=joints.frictionloss)
            self._build_options = dataclasses.replace(options, joints=None)
        else:
            # the file's joint values (with the overrides) are the twin's
            twin = _with_file_joints(twin, options)
            self._build_options = options
        self.twin = twin
        self.robot: Robot = twin.first
        self.options = options
        self.engine = f"mujoco {mujoco.__version__}"
        self.built: BuiltModel | None = None
        n = self.robot.n
        desc = self.robot.description
        indep = desc.independent
        self._offset = np.asarray(desc.offset, dtype=float)[indep]
        coulomb = np.asarray(desc.coulomb, dtype=float)[indep].copy()
        if twin.coulomb is not None:
            coulomb = coulomb + twin.coulomb
        self._coulomb = coulomb
        self._n = n
        pm = self.robot.model
        self._pin_q = np.array([pm.joints[j].idx_q for j in range(1, pm.njoints)], dtype=np.intp)
        self._pin_v = np.array([pm.joints[j].idx_v for j in range(1, pm.njoints)], dtype=np.intp)
        self._passive = np.array([pm.joints[pm.getJointId(name)].idx_q
                                  for name in self.robot.passive_names], dtype=np.intp)
        #: the largest branch gap of the run and when it first passed BRANCH_TOL (closed chains)
        self.branch: dict[str, float | None] = {"max_gap": 0.0, "left_at": None}

    def __repr__(self) -> str:
        return f"MujocoPlant({self.robot.name!r}, {self.engine}, {self.options})"

    def bind(self, environment: Environment | None, frame: str | None, dt: float,
             substeps: int) -> None:
        """Build MuJoCo's model with the environment at ``frame``, dt / substeps per step."""
        self.built = build_model(self.robot, timestep=dt / substeps, options=self._build_options,
                                 coulomb=self._coulomb, environment=environment, frame=frame)
        self.data = self._mj.MjData(self.built.model)
        self.dt, self.substeps = float(dt), int(substeps)
        self._force_at: tuple[float, NDArray[np.float64]] = (float("nan"), np.zeros(3))
        #: [s] the wall time spent in observe and step (MuJoCo and this class), for clic-bench
        self.seconds = {"observe": 0.0, "step": 0.0}
        nv = self.built.model.nv
        self._jacp, self._jacr = np.zeros((3, nv)), np.zeros((3, nv))
        self._force6 = np.zeros(6)
        if self.options.mjcf is not None:
            self._check_file(frame)

    def _check_file(self, frame: str | None) -> None:
        """Refuse an MJCF file whose kinematics are not the URDF's.

        At the reference posture and CHECK_POSTURES random ones, every mapped joint's axis
        must pass through clic's joint, and the force frame be where clic's is (within
        FRAME_TOL).
        """
        rng = np.random.default_rng(0)
        robot, b = self.robot, self._model()
        pm, pd = robot.model, robot.model.createData()
        postures = [robot.q_ref] + [robot.q_ref + 0.5 * rng.standard_normal(self._n)
                                    for _ in range(CHECK_POSTURES)]
        ids = _joint_ids(b)  # MuJoCo's joint of each tree joint j, at ids[j - 1]
        for q in postures:
            try:
                x = robot.full_configuration(q)
            except ClicError:  # a posture the closure cannot assemble
                continue
            self.reset(q, np.zeros(self._n))
            pin.forwardKinematics(pm, pd, x)
            for j in range(1, pm.njoints):
                i = ids[j - 1]
                # a joint may sit anywhere on its own axis: the gap across the axis counts
                off = self.data.xanchor[i] - pd.oMi[j].translation
                axis = self.data.xaxis[i]
                gap = float(np.linalg.norm(off - (off @ axis) * axis))
                if gap > FRAME_TOL:
                    raise InvalidArgumentError(
                        f"{self.options.mjcf}: joint {b.model.joint(i).name!r} is {gap:.3g} m from "
                        f"clic's {pm.names[j]!r} at q = {np.round(q, 3)}: the file's kinematics "
                        "are not the URDF's (check joint_map, the joint's position and axis)")
            if frame is not None:
                ours = robot.frame_position(q, robot.frame_id(frame))
                gap = float(np.linalg.norm(self.data.site_xpos[b.probe_site] - ours))
                if gap > FRAME_TOL:
                    raise InvalidArgumentError(
                        f"{self.options.mjcf}: the frame {frame!r} lands {gap:.3g} m from "
                        f"clic's at q = {np.round(q, 3)}: check joint_map and the file's axes")

    def _model(self) -> BuiltModel:
        if self.built is None:
            raise InvalidArgumentError("the MuJoCo plant is not bound to a world: the Simulator "
                                       "binds it (or call bind(environment, frame, dt, "
                                       "substeps))")
        return self.built

    def reset(self, q: NDArray[np.float64], dq: NDArray[np.float64]) -> None:
        """Put MuJoCo at the independent state (q, dq), the passive joints solved by clic."""
        b = self._model()
        x = self.robot.full_configuration(q)
        xd = self.robot.tangent_map(q) @ np.asarray(dq, dtype=float)
        self.data.qpos[b.qpos] = x[self._pin_q]
        self.data.qvel[b.dof] = xd[self._pin_v]
        self.data.qacc_warmstart[:] = 0.0
        self._mj.mj_forward(b.model, self.data)
        self.branch = {"max_gap": 0.0, "left_at": None}

    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The independent (q, dq) MuJoCo is at."""
        b = self._model()
        return self.data.qpos[b.independent_qpos].copy(), self.data.qvel[b.independent].copy()

    def tree_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """MuJoCo's state in clic's tree coordinates (Pinocchio's order), passive joints too."""
        b = self._model()
        x = np.empty(self.robot.model.nq)
        xd = np.empty(self.robot.model.nv)
        x[self._pin_q] = self.data.qpos[b.qpos]
        xd[self._pin_v] = self.data.qvel[b.dof]
        return x, xd

    def to_tree(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """A MuJoCo vector (nv,) or matrix (nv, nv) in clic's tree velocities (Pinocchio's order)."""
        b = self._model()
        values = np.asarray(values, dtype=float)
        out = np.empty_like(values)
        if values.ndim == 1:
            out[self._pin_v] = values[b.dof]
        else:
            out[np.ix_(self._pin_v, self._pin_v)] = values[np.ix_(b.dof, b.dof)]
        return out

    def _prescribed(self, t: float) -> NDArray[np.float64]:
        """The forces of time at t (the last value kept: observe and step ask twice)."""
        if self._force_at[0] != t:
            b = self._model()
            f = np.zeros(3)
            for part in b.prescribed:
                f += np.asarray(part.force(t, np.zeros(3), np.zeros(3)), dtype=float)
            self._force_at = (t, f)
        return self._force_at[1]

    def _apply(self, t: float, u: NDArray[np.float64]) -> None:
        b, d = self._model(), self.data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[b.independent] = u - self._offset
        if b.prescribed:  # at the massless body on the frame: its centre of mass is the point
            d.xfrc_applied[b.probe_body, :3] = self._prescribed(t)

    def _check(self, t: float) -> None:
        warnings = self.data.warning
        for kind, index in self._bad:
            if warnings[index].number > 0:
                raise SimulationError(
                    f"MuJoCo's state became non-finite ({kind}, at its degree of freedom "
                    f"{warnings[index].lastinfo}); MuJoCo would reset it", time=t)

    def observe(self, t: float, u: NDArray[np.float64] | None) -> Observation:
        """What the robot feels now (module docstring); ddq with u acting if u is given."""
        start = time.perf_counter()
        b, d, mj = self._model(), self.data, self._mj
        self._apply(t, np.zeros(self._n) if u is None else np.asarray(u, dtype=float))
        mj.mj_forward(b.model, d)
        S = self.robot.tangent_map(self.state()[0]) if self.robot.closures is not None else None
        tau_tree = np.zeros(b.model.nv)
        f_e = np.zeros(3)
        p = v = np.zeros(3)
        if b.probe_site >= 0:
            p = d.site_xpos[b.probe_site].copy()
            mj.mj_jacSite(b.model, d, self._jacp, self._jacr, b.probe_site)
            v = self._jacp @ d.qvel
            if b.prescribed:
                f = self._prescribed(t)
                f_e = f_e + f
                tau_tree += self._jacp.T @ f
        for i in range(d.ncon):
            con = d.contact[i]
            if b.probe_geom not in (con.geom1, con.geom2) or con.efc_address < 0:
                continue
            mj.mj_contactForce(b.model, d, i, self._force6)
            # the force of geom1 on geom2, in the contact frame (rows: normal, tangents)
            f = con.frame.reshape(3, 3).T @ self._force6[:3]
            on_probe = f if con.geom2 == b.probe_geom else -f
            mj.mj_jac(b.model, d, self._jacp, self._jacr, con.pos, b.probe_body)
            tau_tree += self._jacp.T @ on_probe
            f_e = f_e + on_probe
        tau_v = self.to_tree(tau_tree)
        tau_e = tau_v[self.robot.description.independent] if S is None else S.T @ tau_v
        ddq = None if u is None else d.qacc[b.independent].copy()
        self.seconds["observe"] += time.perf_counter() - start
        return Observation(tau_e, f_e, p, v, ddq)

    def step(self, t: float, u: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
        """Hold u over one control period from t (``substeps`` MuJoCo steps)."""
        start = time.perf_counter()
        b, d, mj = self._model(), self.data, self._mj
        h = self.dt / self.substeps
        u = np.asarray(u, dtype=float)
        for j in range(self.substeps):
            self._apply(t + (j + 0.5) * h, u)  # a force of time held at its midpoint value
            mj.mj_step(b.model, d)
        self._check(t)
        self.seconds["step"] += time.perf_counter() - start
        if self.robot.closures is not None:
            gap = self.branch_gap()
            if gap > self.branch["max_gap"]:
                self.branch["max_gap"] = gap
            if gap > BRANCH_TOL and self.branch["left_at"] is None:
                self.branch["left_at"] = t + self.dt
                warnings.warn(BranchWarning(
                    f"MuJoCo left clic's assembly branch at t = {t + self.dt:g} s (passive "
                    f"joints {gap:.3g} rad from it): from now on its state is another posture "
                    "of the mechanism than the one clic's model, sensors and guard assume "
                    "(docs/mujoco.md)"), stacklevel=2)
        return self.state()

    def branch_gap(self) -> float:
        """[rad] max |x_MuJoCo - x_clic| over the passive joints, at MuJoCo's independent q.

        x_clic is the assembly clic's closure solves on its own branch
        (:meth:`~clic.model.state.Robot.full_configuration`): a gap beyond BRANCH_TOL says MuJoCo
        has left that branch (constraint-based engines can, at a singular posture; 0 on a tree).
        """
        if self.robot.closures is None:
            return 0.0
        q, _ = self.state()
        x_mj, _ = self.tree_state()
        x = self.robot.full_configuration(q)
        wrapped = (x_mj[self._passive] - x[self._passive] + np.pi) % (2 * np.pi) - np.pi
        return float(np.max(np.abs(wrapped)))

    def report(self) -> dict[str, object]:
        """What the run's parameters keep of the engine.

        Its name and integrator, the joint values' source and, on a closed chain, whether it
        stayed on clic's assembly branch (``branch``: max_gap [rad], left_at [s] or None).
        """
        opts = self.options
        out: dict[str, object] = {"engine": self.engine, "integrator": opts.integrator,
                                  "friction_damping": opts.friction_damping,
                                  "seconds": dict(self.seconds)}
        if opts.joints is not None:
            out["joints"] = opts.joints.source or repr(opts.joints)
        if self.robot.closures is not None:
            out["branch"] = dict(self.branch)
        return out
