"""MuJoCo as an independent plant: clic's robot simulated by an engine clic did not write.

The ``mujoco`` extra (``pip install -e ".[mujoco]"``). :mod:`clic.mujoco.model` builds MuJoCo's
model of a robot from its URDF (its parameters, loops as equalities, the world's walls as
planes); :mod:`clic.mujoco.plant` steps it in the closed loop in place of clic's own plant
(:class:`~clic.world.stepped.SteppedPlant`); :mod:`clic.mujoco.validation` checks MuJoCo's
dynamics against clic's (``clic-validate --mujoco``). See docs/mujoco.md. Importing this
package does not import MuJoCo: its functions raise an OptionalDependencyError naming the
extra when it is missing.
"""

from .model import MENAGERIE_PANDA, JointValues, MujocoOptions, build_model, require
from .plant import MujocoPlant

__all__ = ["MENAGERIE_PANDA", "JointValues", "MujocoOptions", "MujocoPlant", "build_model",
           "require"]
