"""Shared fixtures: robots are loaded once per session."""

from __future__ import annotations

import os

import numpy as np
import pytest

import clic
from clic.model.paper import PaperFiveBar


@pytest.fixture(scope="session", autouse=True)
def native_kernel() -> None:
    """The compiled kernel is built when clic is installed; a run without it would test half of
    clic silently, so it stops the session, unless CLIC_DISABLE_NATIVE=1 says so on purpose
    (then the native half of every backend-parametrised test is skipped)."""
    from clic.errors import NativeUnavailableError
    from clic.native import kernel

    try:
        kernel()
    except NativeUnavailableError as exc:
        if os.environ.get("CLIC_DISABLE_NATIVE") != "1":
            pytest.exit(f"clic's compiled kernel is not usable: {exc}", returncode=3)


def _native_available() -> bool:
    from clic.native import available

    return available()


#: both backends, for the tests that must hold on each (the compiled one skipped only when
#: the kernel is disabled on purpose, see native_kernel)
BACKENDS = ["python", pytest.param("native", marks=pytest.mark.skipif(
    not _native_available(), reason="CLIC_DISABLE_NATIVE=1: no compiled kernel"))]


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    """The backend a test runs on: "python" (the reference) and "native" (compiled)."""
    return str(request.param)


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
