"""MuJoCo's dynamics of a robot against clic's: the rows of ``clic-validate --mujoco``.

On random states (:func:`clic.model.validation.random_states`) MuJoCo's model of the robot
(:func:`~clic.mujoco.model.build_model`) gives its mass matrix (``mj_fullM``), its bias
C dq + g (``qfrc_bias``) and g alone (dq = 0), compared with clic's in the robot's tree
coordinates. On a closed chain MuJoCo's loops are soft equalities, so its accelerations are
compared with clic's reduced forward dynamics to what the softness allows
(:data:`CLOSED_ACC_TOL`), away from the chain's folds (:data:`FOLD_CONDITION`), where the
equalities are singular. (:meth:`~clic.mujoco.plant.MujocoPlant.branch_gap` says how far
MuJoCo's passive joints are from the assembly clic's closure solves: constraint-based engines
can leave an assembly branch at a singular posture.)
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model.state import Robot
from ..model.validation import Check, random_states
from .model import LOOP_SOLIMP, relative_gap, require
from .plant import MujocoPlant

__all__ = ["CLOSED_ACC_TOL", "DYNAMICS_TOL", "FOLD_CONDITION", "dynamics_checks"]

#: M, g and C dq of the same URDF through two engines: rounding only (relative)
DYNAMICS_TOL = 1e-12
#: the closure's condition number beyond which a state is near a fold (the five-bar's q1 = q2):
#: there the tree has an instantaneous extra degree of freedom and the equalities are singular
FOLD_CONDITION = 10.0
#: relative gap of a closed chain's accelerations: MuJoCo's equality with impedance d resolves
#: its constraint softly, regularised by (1 - d) = 1e-4 of its own estimate of the inverse
#: inertia; the gap grows as the condition number squared (measured on the five-bar: median
#: 2.2e-4, 2.6e-3 at condition 10, 0.06 at 100, 2 at its fold): (1 - d) FOLD_CONDITION^2
CLOSED_ACC_TOL = (1 - LOOP_SOLIMP[1]) * FOLD_CONDITION ** 2


def dynamics_checks(robot: Robot, count: int = 20, seed: int = 1) -> list[Check]:
    """The rows comparing MuJoCo's dynamics of ``robot`` with clic's (module docstring)."""
    mujoco = require()
    plant = MujocoPlant(robot)
    plant.bind(None, None, 1e-3, 1)
    assert plant.built is not None
    model, data = plant.built.model, plant.data
    pm, pd = robot.model, robot.model.createData()

    gaps = {"M": 0.0, "g": 0.0, "C dq": 0.0, "ddq": 0.0}
    M = np.zeros((model.nv, model.nv))
    near_fold = 0
    for q, dq, _, tau, _ in random_states(robot, count, seed):
        plant.reset(q, dq)  # mj_forward at (x, xd), the assembly of (q, dq)
        x, xd = plant.tree_state()
        mujoco.mj_fullM(model, data, M)
        bias = plant.to_tree(data.qfrc_bias)
        zero = np.zeros_like(xd)
        M_clic = pin.crba(pm, pd, x)
        M_clic = np.triu(M_clic) + np.triu(M_clic, 1).T
        g_clic = pin.rnea(pm, pd, x, zero, zero)
        b_clic = pin.rnea(pm, pd, x, xd, zero)
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        g_mj = plant.to_tree(data.qfrc_bias)
        gaps["M"] = max(gaps["M"], relative_gap(plant.to_tree(M), M_clic))
        gaps["g"] = max(gaps["g"], relative_gap(g_mj, g_clic))
        gaps["C dq"] = max(gaps["C dq"], relative_gap(bias - g_mj, b_clic - g_clic))
        if robot.closures is not None:
            if robot.closure_condition(q) > FOLD_CONDITION:
                near_fold += 1
                continue
            plant.reset(q, dq)
            seen = plant.observe(0.0, tau)
            assert seen.ddq is not None
            gaps["ddq"] = max(gaps["ddq"], relative_gap(seen.ddq,
                                                        robot.forward_dynamics(q, dq, tau)))
    where = "the tree" if robot.closures is not None else "the robot"
    rows = [Check(f"M of {where}", "MuJoCo mj_fullM", gaps["M"], DYNAMICS_TOL),
            Check(f"g of {where}", "MuJoCo qfrc_bias (dq = 0)", gaps["g"], DYNAMICS_TOL),
            Check(f"C dq of {where}", "MuJoCo qfrc_bias - g", gaps["C dq"], DYNAMICS_TOL)]
    if robot.closures is not None:
        if near_fold == count:  # nothing compared: the row must not pass
            gaps["ddq"] = float("nan")
        rows.append(Check(f"closed-chain ddq ({near_fold} of {count} near a fold left out)",
                          "MuJoCo, loops as soft equalities",
                          gaps["ddq"], CLOSED_ACC_TOL))
    return rows
