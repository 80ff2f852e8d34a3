"""A scenario: everything that defines a run but the controller and the rate.

:class:`Scenario` is the record :func:`clic.sim.run.run` simulates (the robot, its target
impedance, the desired motion, the world around it and the initial estimate);
:func:`with_realism` replaces some of its realism settings (:class:`clic.world.realism.Realism`).
The named scenarios are built in :mod:`clic.scenarios`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..control.cartesian import CartesianImpedance, TaskError
from ..control.impedance import ImpedanceModel
from ..control.trajectory import Trajectory
from ..errors import UnknownNameError
from ..model.description import load_robot
from ..model.regressor import Parametrisation
from ..model.state import Robot
from ..mujoco.model import MujocoOptions
from ..world.drives import Actuators
from ..world.plant import Plant, PlantChanges
from ..world.profiles import ForceProfile
from ..world.realism import REALISM, Realism
from ..world.sensors import Sensors
from ..world.stepped import SteppedPlant
from .guard import DivergenceGuard
from .simulator import DEFAULT_GUARD

__all__ = ["ENGINES", "Scenario", "with_engine", "with_realism"]

#: what may simulate a scenario's plant
ENGINES = ("clic", "mujoco")


@dataclass
class Scenario:
    """Everything that defines a run, except the controller and the rate.

    Attributes:
        name: short name (``case1``, ``case2``, ...).
        robot: robot name or URDF path.
        impedance: target impedance.
        trajectory: desired motion.
        force: the environment (:mod:`clic.world.environments`) or a force profile f_e(t), at ``frame``.
        frame: frame of the interaction point.
        q0, dq0: initial state.
        duration: [s] simulated time.
        theta_hat0: initial estimate in the parametrisation (None: zeros).
        parametrisation: ``"paper"`` (the five-bar's 5 parameters) or ``"base"``.
        gains: per-controller keyword overrides, e.g. ``{"clic": {"rho": 0.02}}``.
        robot_kwargs: extra arguments of :func:`clic.load_robot` (locked joints).
        task: the task part of ``trajectory`` when an excitation is mixed in (None: the
            trajectory is the task), to measure what the excitation costs the task.
        sensors, actuators: :class:`~clic.world.sensors.Sensors`, :class:`~clic.world.drives.Actuators`
            (None: ideal); changes: what the plant has that the model has not
            (:class:`~clic.world.plant.PlantChanges`, None: the plant is the URDF).
        guard: the divergence guard of its runs (:class:`~clic.sim.guard.DivergenceGuard`, None:
            none).
        cartesian: a Cartesian target (:class:`~clic.control.cartesian.CartesianImpedance`)
            the CLIC variants take their reference from (None: the joint target
            ``impedance``); its impedance error is what the runs log as e.
        engine: what simulates the plant: ``"clic"`` (its own RK4 of its model) or
            ``"mujoco"`` (:class:`~clic.mujoco.plant.MujocoPlant`, the ``mujoco`` extra);
            engine_options: how MuJoCo simulates it (:class:`~clic.mujoco.model.MujocoOptions`,
            None: the defaults).

    """

    name: str
    robot: str
    impedance: ImpedanceModel
    trajectory: Trajectory
    force: ForceProfile | None
    frame: str | None
    q0: NDArray[np.float64]
    dq0: NDArray[np.float64]
    duration: float
    theta_hat0: NDArray[np.float64] | None = None
    parametrisation: str = "base"
    gains: dict[str, dict[str, Any]] = field(default_factory=dict)
    robot_kwargs: dict[str, Any] = field(default_factory=dict)
    task: Trajectory | None = None
    sensors: Sensors | None = None
    actuators: Actuators | None = None
    changes: PlantChanges | None = None
    guard: DivergenceGuard | None = DEFAULT_GUARD
    cartesian: CartesianImpedance | None = None
    engine: str = "clic"
    engine_options: MujocoOptions | None = None

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise UnknownNameError(f"engine={self.engine!r}: use one of {', '.join(ENGINES)}")

    def make_plant(self) -> Plant | SteppedPlant:
        """The plant of a run: clic's own, or the one MuJoCo steps (``engine``)."""
        plant = Plant(self.load_robot(), self.changes)
        if self.engine == "mujoco":
            from ..mujoco.plant import MujocoPlant

            return MujocoPlant(plant, self.engine_options)
        return plant

    def load_robot(self) -> Robot:
        """A fresh robot instance (plant and controller each get their own)."""
        return load_robot(self.robot, **self.robot_kwargs)

    def initial_estimate(self, parametrisation: Parametrisation) -> NDArray[np.float64] | None:
        """theta_hat(0) in ``parametrisation``: ``theta_hat0``, zeros for parameters beyond it.

        The paper's parametrisation of a robot with more joint terms (Coulomb friction, ...)
        has them after the paper's five (:func:`~clic.model.paper.paper_parametrisation`): the
        paper's initial estimate is kept for its five and the others start at zero.
        """
        if self.theta_hat0 is None:
            return None
        theta0 = np.asarray(self.theta_hat0, dtype=float)
        extra = parametrisation.size - theta0.size
        if self.parametrisation == "paper" and theta0.ndim == 1 and extra > 0:
            return np.concatenate([theta0, np.zeros(extra)])
        return theta0

    def make_parametrisation(self, robot: Robot) -> Parametrisation:
        """The controller's parametrisation on ``robot``."""
        if self.parametrisation == "paper":
            from ..model.paper import paper_parametrisation

            return paper_parametrisation(robot)
        return robot.parametrisation()

    def target(self) -> ImpedanceModel | TaskError:
        """What a run's impedance error e is measured against (a Cartesian one on its own robot)."""
        return self.impedance if self.cartesian is None else TaskError(self.load_robot(),
                                                                       self.cartesian)


def with_realism(scenario: Scenario, **settings: object) -> Scenario:
    """``scenario`` with some realism settings replaced (the fields of :class:`Realism`).

    ``noise``: a :func:`~clic.world.realism.typical_sensors` level; ``delay`` /
    ``command_delay``: [ticks]; ``torque_limit``: ``"urdf"``, a number [N m], or ``"none"``;
    ``rate_limit``: [N m/s]; ``sensor_seed``: the sensors' seed; ``coulomb``: [N m] Coulomb
    friction on every joint of the plant. None keeps the scenario's.

    Raises:
        UnknownNameError: for a setting that is not one (the message lists them).

    """
    unknown = sorted(set(settings) - set(REALISM))
    if unknown:
        raise UnknownNameError(f"unknown realism settings {unknown}; they are {', '.join(REALISM)}")
    sens, act, changes = Realism(**settings).apply(  # type: ignore[arg-type]
        scenario.sensors, scenario.actuators, scenario.changes)
    return dataclasses.replace(scenario, sensors=sens, actuators=act, changes=changes)


def with_engine(scenario: Scenario, engine: str, options: MujocoOptions | None = None
                ) -> Scenario:
    """``scenario`` with its plant simulated by ``engine`` (one of :data:`ENGINES`).

    ``options``: how MuJoCo simulates it (None keeps the scenario's).
    """
    return dataclasses.replace(scenario, engine=engine,
                               engine_options=scenario.engine_options if options is None
                               else options)
