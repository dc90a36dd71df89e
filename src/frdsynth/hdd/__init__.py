"""The IEEJ dual-stage HDD benchmark (shared/benchmark/SPEC.md): plants, filters, disturbances,
slow-rate FRD, exact multi-rate simulation, stability and analysis.

The design side (``analyze``, ``design``, ``oracle``, the presets) loads on first use, so that
``frdsynth hdd simulate`` does not import the synthesis stack."""

import sys
import types
from importlib import import_module

from .disturbances import builtin_rro, disturbance_spectra, load_rro
from .examples import example_controller
from .filters import fm_pzt, fm_vcm
from .lifting import CHANNELS, benchmark_frd, design_grid, lifted_paths
from .params import RRO_VARIANCE_NM2, TRACK_PITCH, TS, TS_FAST
from .plants import (CASES, Case, continuous_pzt_response, continuous_vcm_response, pzt_plant, resolve_cases,
                     vcm_plant)
from .simulate import CaseResult, SimResult, result_to_json, simulate
from .stability import closed_loop_poles, is_stable

_LAZY = {
    "CaseAnalysis": "analyze", "PredictedThreeSigma": "analyze", "analyze": "analyze",
    "get_preset": "presets", "preset_grid": "presets", "design": "design", "oracle": "design",
}


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


class _Package(types.ModuleType):
    """``frdsynth.hdd.design`` and ``frdsynth.hdd.analyze`` name the functions, as when they were
    imported eagerly: loading the submodules of the same names does not rebind them (the modules
    stay reachable with ``importlib.import_module``)."""

    def __setattr__(self, name, value):
        if name in ("design", "analyze") and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

__all__ = [
    "TS", "TS_FAST", "TRACK_PITCH", "CASES", "Case", "CHANNELS", "RRO_VARIANCE_NM2", "resolve_cases",
    "design_grid", "benchmark_frd", "lifted_paths", "disturbance_spectra", "builtin_rro", "load_rro",
    "continuous_vcm_response", "continuous_pzt_response", "vcm_plant", "pzt_plant", "fm_vcm", "fm_pzt",
    "example_controller", "simulate", "SimResult", "CaseResult", "result_to_json",
    "closed_loop_poles", "is_stable", "analyze", "CaseAnalysis", "PredictedThreeSigma",
    "get_preset", "preset_grid", "design", "oracle",
]
