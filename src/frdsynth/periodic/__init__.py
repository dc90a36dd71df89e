"""Learning of a periodic disturbance (repeatable runout, cogging, spindle harmonics) from the error.

:mod:`.law` the exact per-period table update and its lifted simulation for any linear loop;
:mod:`.gains` the learning gains designed per harmonic from the FRD (robust convergence, noise trade-off)
and their verification.
"""

from .law import LearningLaw, learning_matrix

__all__ = ["LearningLaw", "learning_matrix"]
