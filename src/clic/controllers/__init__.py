"""Impedance controllers: CLIC, the paper's baselines and two reference points."""

from .adaptive import AdaptiveImpedance
from .base import Controller, ImpedanceController
from .clic import CLIC, beta
from .computed_torque import ComputedTorqueImpedance
from .sliding_mode import RobustImpedance, SlidingModeImpedance

__all__ = [
    "CLIC",
    "AdaptiveImpedance",
    "ComputedTorqueImpedance",
    "Controller",
    "ImpedanceController",
    "RobustImpedance",
    "SlidingModeImpedance",
    "beta",
]
