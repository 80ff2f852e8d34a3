"""Identification from logged data: base parameters, friction and armature from t, q, dq, tau.

See docs/identification.md.

:mod:`clic.identify.logs` reads and prepares a log (CSV, NPZ, a folder of text files);
:mod:`clic.identify.fit` builds the regressor rows in CLIC's filtered form or the classic one
and fits them by weighted least squares; :mod:`clic.identify.consistent` the physically
consistent fit; :mod:`clic.identify.published` a published model measured alike.
"""

from .fit import FORMS, Identification, fit, rows
from .logs import JointLog, Preparation, prepare, read_log
from .published import PublishedModel, load_published

__all__ = ["FORMS", "Identification", "JointLog", "Preparation", "PublishedModel", "fit",
           "load_published", "prepare", "read_log", "rows"]
