"""The IEEJ dual-stage HDD benchmark (shared/benchmark/SPEC.md): plants, filters, disturbances,
slow-rate FRD, exact multi-rate simulation, stability and analysis."""

from .analyze import CaseAnalysis, PredictedThreeSigma, analyze
from .disturbances import builtin_rro, disturbance_spectra, load_rro
from .examples import example_controller
from .filters import fm_pzt, fm_vcm
from .lifting import CHANNELS, benchmark_frd, design_grid, lifted_paths
from .params import RRO_VARIANCE_NM2, TRACK_PITCH, TS, TS_FAST
from .plants import (CASES, Case, continuous_pzt_response, continuous_vcm_response, pzt_plant, resolve_cases,
                     vcm_plant)
from .simulate import CaseResult, SimResult, result_to_json, simulate
from .stability import closed_loop_poles, is_stable
from .presets import get_preset, preset_grid
from .design import design, oracle

__all__ = [
    "TS", "TS_FAST", "TRACK_PITCH", "CASES", "Case", "CHANNELS", "RRO_VARIANCE_NM2", "resolve_cases",
    "design_grid", "benchmark_frd", "lifted_paths", "disturbance_spectra", "builtin_rro", "load_rro",
    "continuous_vcm_response", "continuous_pzt_response", "vcm_plant", "pzt_plant", "fm_vcm", "fm_pzt",
    "example_controller", "simulate", "SimResult", "CaseResult", "result_to_json",
    "closed_loop_poles", "is_stable", "analyze", "CaseAnalysis", "PredictedThreeSigma",
    "get_preset", "preset_grid", "design", "oracle",
]
