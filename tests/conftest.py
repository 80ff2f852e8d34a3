"""Shared fixtures: robots are loaded once per session."""

from __future__ import annotations

import numpy as np
import pytest

import clic
from clic.paper import PaperFiveBar


@pytest.fixture(scope="session", autouse=True)
def native_kernel() -> None:
    """Build the compiled kernel once, before any test (the scripts' subprocesses then find it
    in the cache instead of compiling under their own timeouts)."""
    from clic.native.build import library

    library()


@pytest.fixture(scope="session")
def five_bar() -> clic.Robot:
    return clic.load_robot("five_bar")


@pytest.fixture(scope="session")
def paper() -> PaperFiveBar:
    return PaperFiveBar()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def paper_trajectory(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's desired trajectory (37) and its derivatives."""
    w = np.pi / 5
    q = np.stack([0.2 + 0.5 * np.cos(w * t), 0.2 + 0.5 * np.sin(w * t)], axis=-1)
    dq = np.stack([-0.5 * w * np.sin(w * t), 0.5 * w * np.cos(w * t)], axis=-1)
    ddq = np.stack([-0.5 * w**2 * np.cos(w * t), -0.5 * w**2 * np.sin(w * t)], axis=-1)
    return q, dq, ddq
