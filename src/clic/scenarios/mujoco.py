"""The scenarios whose plant MuJoCo simulates (the ``mujoco`` extra; docs/mujoco.md).

* :func:`panda_mujoco`: the generic Panda task on a Menagerie-like Panda, clic's Panda URDF read
  by MuJoCo with MuJoCo Menagerie's joint values (armature 0.1 kg m^2, damping 1 N m s/rad on
  every arm joint, :data:`~clic.mujoco.model.MENAGERIE_PANDA`), driven by torque. The model has
  the armature and viscous columns of "CLIC for a real robot".
* :func:`panda_mujoco_surface`: the Cartesian contact task of
  :func:`~clic.scenarios.contact.panda_surface` on a MuJoCo table, the same Menagerie-like Panda,
  with the realism of a real arm on (:data:`SURFACE_REALISM`: the typical sensors, whose force
  is filtered at 200 Hz, a one-tick delay, the drives' rate and torque limits).
"""

from __future__ import annotations

import dataclasses

from ..mujoco.model import MENAGERIE_PANDA, MujocoOptions
from ..sim.scenario import Scenario, with_engine, with_realism
from ..world.plant import PlantChanges
from .contact import panda_surface
from .generic import generic_scenario

__all__ = ["SURFACE_REALISM", "panda_mujoco", "panda_mujoco_surface"]

#: panda_mujoco_surface's realism (clic.world.realism): a real arm's sensors, delay and drives
SURFACE_REALISM = {"noise": 1.0, "delay": 1, "rate_limit": 1000.0, "torque_limit": "urdf"}


def _menagerie(sc: Scenario) -> Scenario:
    """``sc``'s plant with Menagerie's joint values, as a change of the plant.

    Both engines (``with_engine(sc, "clic")`` too) then simulate the same physics.
    """
    changes = sc.changes or PlantChanges()
    return dataclasses.replace(sc, changes=dataclasses.replace(
        changes, armature=MENAGERIE_PANDA.armature, damping=MENAGERIE_PANDA.damping))


def panda_mujoco() -> Scenario:
    """The generic Panda task (10 s) on MuJoCo's Menagerie-like Panda (module docstring)."""
    sc = generic_scenario("panda", duration=10.0, armature=True)
    return with_engine(_menagerie(dataclasses.replace(sc, name="panda_mujoco")), "mujoco",
                       MujocoOptions())


def panda_mujoco_surface() -> Scenario:
    """The Panda's Cartesian contact task on a MuJoCo table (module docstring)."""
    sc = with_realism(panda_surface(armature=True), **SURFACE_REALISM)  # type: ignore[arg-type]
    return with_engine(_menagerie(dataclasses.replace(sc, name="panda_mujoco_surface")),
                       "mujoco", MujocoOptions())
