"""clic: composite-learning impedance control of robots on top of Pinocchio.

The front door: what a user types first. ``load_robot`` (and the ``Robot``/``RobotModel`` it
gives), the controller (``CLIC``, ``CLICGains``, ``ImpedanceModel``), a run (``run``,
``scenario(name)``, ``Scenario``, ``Simulator``, ``Result``), the world around it (``Wall``,
``Spring``, ``Sensors``, ``Actuators``, ``Payload``, ``PlantChanges``, ``Realism``) and the
errors. The rest stays in its layer's package: ``clic.model`` (URDF, closures, description and
state, regressors), ``clic.control`` (impedance, trajectories, excitation, the controllers),
``clic.world`` (environments, sensors, drives, plant, realism), ``clic.sim`` (simulator, backend,
controllers by name, results, metrics, diagnosis), ``clic.scenarios``, ``clic.studies``,
``clic.native`` (the compiled kernel), ``clic.util`` and ``clic.cli``.
"""

from .control.clic import CLIC, CLICGains
from .control.impedance import ImpedanceModel
from .errors import (
    AssemblyError,
    ClicError,
    ClicWarning,
    ClosureError,
    FactorisationError,
    FloatingBaseWarning,
    FrameNotFoundError,
    InvalidArgumentError,
    InvalidGainError,
    NativeUnavailableError,
    NonFiniteError,
    OptionalDependencyError,
    OutputPathError,
    ResultFileError,
    ShapeError,
    SimulationError,
    SingularInertiaError,
    StudyError,
    UnknownNameError,
    UrdfError,
    UrdfNotFoundError,
)
from .model.description import RobotModel, load_robot
from .model.state import Robot
from .model.urdf import known_robots
from .scenarios import get as scenario
from .scenarios.generic import generic_scenario
from .sim.result import Result
from .sim.run import run
from .sim.scenario import Scenario, with_realism
from .sim.simulator import Simulator
from .world.drives import Actuators
from .world.environments import Spring, Wall
from .world.plant import Payload, PlantChanges
from .world.realism import Realism
from .world.sensors import Sensors

__all__ = [
    "CLIC",
    "Actuators",
    "AssemblyError",
    "CLICGains",
    "ClicError",
    "ClicWarning",
    "ClosureError",
    "FactorisationError",
    "FloatingBaseWarning",
    "FrameNotFoundError",
    "ImpedanceModel",
    "InvalidArgumentError",
    "InvalidGainError",
    "NativeUnavailableError",
    "NonFiniteError",
    "OptionalDependencyError",
    "OutputPathError",
    "Payload",
    "PlantChanges",
    "Realism",
    "Result",
    "ResultFileError",
    "Robot",
    "RobotModel",
    "Scenario",
    "Sensors",
    "ShapeError",
    "SimulationError",
    "Simulator",
    "SingularInertiaError",
    "Spring",
    "StudyError",
    "UnknownNameError",
    "UrdfError",
    "UrdfNotFoundError",
    "Wall",
    "generic_scenario",
    "known_robots",
    "load_robot",
    "run",
    "scenario",
    "with_realism",
]

__version__ = "0.1.0"
