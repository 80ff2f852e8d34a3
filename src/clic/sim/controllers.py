"""The controllers by name: one table of what each is, the class that implements it, its gains.

:data:`CONTROLLERS` maps every name the programs, the studies and the errors know to a
:class:`ControllerSpec`: its description, its class, the gains the variant fixes itself and
whether it starts from an estimate. :func:`make_controller` builds one for a scenario, with the
compiled tick or regressor the backend gives (:mod:`clic.sim.backend`).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..control.adaptive import AdaptiveImpedance
from ..control.base import Controller, ImpedanceController, ImpedanceSetup
from ..control.clic import BETA_DEADZONE, BETA_FILTER, CLIC, CLICGains
from ..control.computed_torque import ComputedTorqueImpedance
from ..control.sliding_mode import RobustImpedance, SlidingModeImpedance
from ..errors import InvalidArgumentError, InvalidGainError, UnknownNameError
from ..model.state import Robot
from .backend import Backend, resolve
from .scenario import Scenario

__all__ = ["CONTROLLERS", "ControllerSpec", "cartesian_controllers", "controller_gains",
           "make_controller"]


@dataclass(frozen=True)
class ControllerSpec:
    """One controller name of :data:`CONTROLLERS`.

    Attributes:
        description: one line, with the paper's equation numbers.
        cls: the class that implements it (a CLIC variant is compiled when the backend is).
        fixed: gains the variant sets itself (not its user's to set).
        estimate: whether it starts from the scenario's theta_hat(0) (the computed-torque
            oracle is given the truth instead).

    """

    description: str
    cls: type[ImpedanceSetup]
    fixed: Mapping[str, object] = field(default_factory=dict)
    estimate: bool = True

    @property
    def gains(self) -> tuple[str, ...]:
        """The gains (keyword overrides) a user may set."""
        if issubclass(self.cls, CLIC):
            names = [f.name for f in dataclasses.fields(CLICGains)]
        else:
            shared = set(inspect.signature(ImpedanceController.__init__).parameters)
            names = [p for p in inspect.signature(self.cls.__init__).parameters
                     if p not in shared and p != "theta"]
        return tuple(p for p in names if p not in self.fixed)


#: every controller, by the name the programs, the studies and the errors use
CONTROLLERS: dict[str, ControllerSpec] = {
    "clic": ControllerSpec("CLIC, Eqs. (12), (13), (21)", CLIC),
    "clic_no_beta": ControllerSpec(
        "CLIC without the encouragement term (beta = tau_e), Figs 3, 6", CLIC,
        {"encourage": False}),
    "clic_kp0": ControllerSpec("CLIC with k_p = 0 (no composite learning: plain adaptation)",
                               CLIC, {"k_p": 0.0}),
    "clic_beta_filtered": ControllerSpec(
        "CLIC whose beta decides on 20 Hz filtered e2 and tau_e", CLIC,
        {"beta_filter": BETA_FILTER}),
    "clic_real": ControllerSpec(
        "CLIC for a real robot: beta decides on filtered e2, tau_e outside a dead zone of 3 "
        "noise deviations (measured online), and learns from the torque the drives applied",
        CLIC, {"beta_filter": BETA_FILTER, "beta_deadzone": BETA_DEADZONE,
               "learn_from": "applied"}),
    "adaptive": ControllerSpec(
        "adaptive impedance control [24, 25] (needs a real factorisation)", AdaptiveImpedance),
    "smc": ControllerSpec("sliding-mode impedance control [19], Eq. (39)", SlidingModeImpedance),
    "robust": ControllerSpec("robust impedance control [20] with the boundary layer, Eq. (42)",
                             RobustImpedance),
    "robust_pure": ControllerSpec(
        "robust impedance control [20] without boundary layer, Eq. (41)", RobustImpedance,
        {"boundary": 0.0}),
    "ct": ControllerSpec("computed-torque impedance control with the exact model (the ideal)",
                         ComputedTorqueImpedance, estimate=False),
}


def spec(name: str) -> ControllerSpec:
    """The :class:`ControllerSpec` of ``name``.

    Raises:
        UnknownNameError: for an unknown name (lists the known ones).

    """
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise UnknownNameError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name]


def cartesian_controllers() -> list[str]:
    """The controllers that take a Cartesian target (the CLIC variants)."""
    return [name for name, s in CONTROLLERS.items() if issubclass(s.cls, CLIC)]


def controller_gains(name: str) -> tuple[str, ...]:
    """The gains (keyword overrides) controller ``name`` of :data:`CONTROLLERS` accepts."""
    return spec(name).gains


def make_controller(name: str, scenario: Scenario, robot: Robot, dt: float,
                    backend: str | Backend = "auto", **overrides: Any) -> Controller:
    """Build controller ``name`` of :data:`CONTROLLERS` for ``scenario`` on ``robot``.

    ``backend`` (a name or a resolved :class:`~clic.sim.backend.Backend`) gives the CLIC
    variants their compiled tick and the other controllers their compiled regressor.

    Raises:
        UnknownNameError: for an unknown name (lists the known ones).
        InvalidGainError: for a gain the controller does not take (lists its gains).
        FactorisationError: for ``adaptive`` on an impedance without real factorisation.

    """
    s = spec(name)
    unknown = sorted(set(overrides) - set(s.gains))
    if unknown:
        raise InvalidGainError(f"{name} has no gain {', '.join(map(repr, unknown))}; its gains "
                               f"are {', '.join(s.gains) or 'none'}")
    be = resolve(backend)
    # a CLIC variant without gains of its own in the scenario takes the scenario's CLIC gains
    own = scenario.gains.get(name, scenario.gains.get("clic", {}) if issubclass(s.cls, CLIC) else {})
    kw: dict[str, Any] = {**own, **overrides, **s.fixed}
    if scenario.cartesian is not None:
        if not issubclass(s.cls, CLIC):
            raise InvalidArgumentError(
                f"{name} has a joint-space target only, and {scenario.name}'s target is "
                f"Cartesian: use a CLIC variant ({', '.join(cartesian_controllers())})")
        kw["cartesian"] = scenario.cartesian
    par = scenario.make_parametrisation(robot)
    args: tuple[Any, ...] = (robot, scenario.impedance, scenario.trajectory, dt, par)
    if s.estimate:
        args += (scenario.initial_estimate(par),)
    ctrl = be.controller(s.cls, args, kw)
    if s.fixed:  # a variant is known by its registry name (in logs, results and errors)
        ctrl.name = name
    return ctrl
