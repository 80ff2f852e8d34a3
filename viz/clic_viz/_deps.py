"""Import optional dependencies with an error that names the fix."""

from __future__ import annotations

import importlib
from types import ModuleType

from clic.errors import OptionalDependencyError


def require(module: str, extra: str = "viz") -> ModuleType:
    """Import ``module`` or raise :class:`OptionalDependencyError` with the pip command."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise OptionalDependencyError(
            f"{module} is needed for this: pip install -e \".[{extra}]\" "
            f"(or pip install {module.split('.')[0]})"
        ) from None
