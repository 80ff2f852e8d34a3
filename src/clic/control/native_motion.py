"""The desired motion compiled for the kernel, so that a compiled tick makes no call into Python.

:func:`compile_motion` turns a trajectory built of :mod:`clic.control.trajectory`'s families
(:class:`~clic.control.trajectory.SumOfSines`, :class:`~clic.control.trajectory.PaperTrajectory`,
:class:`~clic.control.trajectory.Phased`, :class:`~clic.control.trajectory.Sum`, nested in any
way) into the kernel's ``Motion``, which evaluates it as the families' ``__call__`` do: the same
formulas, summed in another order than numpy's matrix product, so to rounding
(``tests/test_motion.py``). A trajectory with any other part (a class of the user's, a subclass)
gives None, and the caller evaluates it in Python as before.
"""

from __future__ import annotations

from typing import Any

from ..native import kernel
from .trajectory import PaperTrajectory, Phased, Sum, SumOfSines, Trajectory

__all__ = ["compile_motion"]


def compile_motion(trajectory: Trajectory) -> Any | None:
    """The kernel's ``Motion`` for ``trajectory``, or None if a part of it is not a family's.

    None too if the kernel refuses a part that Python accepted (then Python evaluates it, as
    for any other trajectory: the same motion, only slower).
    """
    try:
        return _build(trajectory, kernel())
    except ValueError:  # the kernel's refusals (its NonFiniteError is a ValueError)
        return None


def _build(tr: object, K: Any) -> Any | None:
    """The kernel's ``Motion`` for ``tr``, None for a part that is not a family's."""
    kind = type(tr)  # exact types: a subclass may compute its motion otherwise
    if kind is SumOfSines:
        assert isinstance(tr, SumOfSines)
        w, a0, a1, a2 = tr.coefficients()
        return K.Motion.sines(center=tr.center, a0=a0, a1=a1, a2=a2, w=w, phase=tr.phase)
    if kind is PaperTrajectory:
        return K.Motion.paper()
    if kind is Phased:
        assert isinstance(tr, Phased)
        first, second = _build(tr.first, K), _build(tr.second, K)
        if first is None or second is None:
            return None
        return K.Motion.phased(first=first, second=second, t_switch=float(tr.t_switch),
                               blend=float(tr.blend))
    if kind is Sum:
        assert isinstance(tr, Sum)
        first, second = _build(tr.task, K), _build(tr.dither, K)
        if first is None or second is None:
            return None
        return K.Motion.sum(first=first, second=second)
    return None
