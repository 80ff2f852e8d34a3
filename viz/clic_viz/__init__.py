"""Presentation layer of clic: matplotlib figures and the Meshcat animation.

The core package ``clic`` never imports this one, so it installs without a browser or
plotting stack. Missing optional dependencies raise an error naming the pip command.
"""

from __future__ import annotations

from typing import Any

__all__ = ["animate", "paper_figure"]


def paper_figure(*args: Any, **kwargs: Any):  # type: ignore[no-untyped-def]
    """See :func:`clic_viz.figures.paper_figure`."""
    from .figures import paper_figure as impl

    return impl(*args, **kwargs)


def animate(*args: Any, **kwargs: Any):  # type: ignore[no-untyped-def]
    """See :func:`clic_viz.animation.animate`."""
    from .animation import animate as impl

    return impl(*args, **kwargs)
