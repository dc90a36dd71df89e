"""Controllers out of frdsynth: second-order sections, C99 code, MATLAB ``.mat``, python-control.

Each format is one module; every writer takes a :class:`~frdsynth.controller.Controller` and writes
atomically (temporary file + rename).
"""

from .c_code import c_sources, write_c
from .matfile import mat_variables, write_mat
from .python_control import python_snippet, to_control
from .sos import controller_sos, path_sos, sos_json

__all__ = [
    "path_sos",
    "controller_sos",
    "sos_json",
    "c_sources",
    "write_c",
    "mat_variables",
    "write_mat",
    "python_snippet",
    "to_control",
]
