"""A fleet of measured units (``frdsynth fleet``): FRD files -> distances -> clusters -> one verified
controller per cluster (and per unit) designed from a TOML specification -> every unit checked and
scored with its strategy's controller on its own measured points.

Every plant in the files is a unit (a CSV file holds one; ``.npz``/``.mat``/``.pkl`` files may hold
several), named by the files' plant names (the CSV file's stem). All units must share one frequency grid
and channel set (the distance compares them point by point; nothing is interpolated). The distance
(:func:`frdsynth.fleet.distance.distance_matrix`) is taken over the whole measured band. Designs follow
``frdsynth design`` (a quarter of the points, verified on every measured point of every member); the
score is :func:`frdsynth.fleet.tasks.objective_pct`, the stability the winding number.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..errors import ValidationError
from .store import file_sha256
from .tasks import measured_design, measured_score
from .workflow import FleetRun, Plan, Unit, check_strategies, run_fleet

SUFFIXES = (".csv", ".txt", ".npz", ".mat")
# never read from a directory scan: unpickling runs code from the file, and nobody named these files
PICKLE_SUFFIXES = (".pkl", ".pickle")


def frd_dir_files(directory) -> tuple[list[Path], list[Path]]:
    """The FRD files of ``directory`` (suffixes :data:`SUFFIXES`) and the pickle files left out
    (:data:`PICKLE_SUFFIXES`), each sorted by name; a directory with none of the former is a one-line
    ``ValidationError`` (which says why its pickles were not read)."""
    d = Path(directory)
    if not d.is_dir():
        raise ValidationError(f"--frd-dir {d}: not a directory")
    entries = sorted(p for p in d.iterdir() if p.is_file())
    files = [p for p in entries if p.suffix.lower() in SUFFIXES]
    pickles = [p for p in entries if p.suffix.lower() in PICKLE_SUFFIXES]
    if not files:
        why = f"; {skipped_pickles_words(pickles)}" if pickles else ""
        raise ValidationError(f"--frd-dir {d}: no FRD files ({', '.join(SUFFIXES)}){why}")
    return files, pickles


def skipped_pickles_words(pickles: list[Path]) -> str:
    """Why the pickles of a directory scan were not read, and how to read them."""
    names = ", ".join(p.name for p in pickles[:3]) + (", ..." if len(pickles) > 3 else "")
    return (f"{len(pickles)} pickle file(s) not read ({names}): a directory scan never unpickles, which runs "
            "code from the file; name them with --frd and --allow-pickle if you trust them")


def measured_units(files, Ts: float | None, *, allow_pickle: bool = False):
    """Read every file (checking formats, grids and channels as ``frdsynth design`` does): the stacked
    FRD and one unit payload per plant (``name``, ``file`` absolute, ``plant`` index in it, ``sha256``;
    ``allow_pickle`` true for a unit of a pickle file, which the workers may then read too). Pickle files
    need ``allow_pickle``."""
    from ..io.frd_files import read_frd

    paths = [Path(f) for f in files]
    full = read_frd([str(p) for p in paths] if len(paths) > 1 else str(paths[0]), Ts=Ts, allow_pickle=allow_pickle)
    payloads = []
    for p in paths:
        n = read_frd(str(p), Ts=Ts, allow_pickle=allow_pickle).n_plants
        digest = file_sha256(p)
        # only pickles carry the key: the payloads (and so the task fingerprints) of other files are unchanged
        pickled = {"allow_pickle": True} if p.suffix.lower() in PICKLE_SUFFIXES else {}
        for j in range(n):
            payloads.append({"file": str(p.resolve()), "plant": j, "sha256": digest, **pickled})
    names = list(full.plant_names)
    if len(set(names)) != len(names) or any(not n for n in names):
        names = [f"unit{i + 1}" for i in range(len(names))]
    for name, pl in zip(names, payloads):
        pl["name"] = name
    return full, payloads


def measured_fleet(
    out,
    *,
    files,
    spec_file,
    Ts: float | None = None,
    clusters: tuple[int, ...] = (1, 4, 16),
    per_unit: bool = False,
    order: int | None = None,
    iterations: int | None = None,
    design_points: int | None = None,
    solver: str | None = None,
    seed: int = 0,
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
    say: Callable[[str], None] | None = None,
    client=None,
    report: bool = True,
    allow_pickle: bool = False,
    retry: bool | None = None,
) -> FleetRun:
    """Cluster the measured units of ``files``, design per strategy from ``spec_file``, check and score
    every unit, write ``out``. Bad input (files, spec, a pole count the data contradict, more clusters
    than units) is a one-line ``ValidationError`` before any work.

    Parameters
    ----------
    Ts : sampling time in s (required for CSV files).
    order, iterations, design_points, solver : override the spec's ``[design]`` table.
    seed : the k-medoids initialisation.
    scheduler, workers, quiet, say, client, report, retry : as :func:`.workflow.run_fleet`.
    allow_pickle : read the pickle files among ``files`` (on the client and the workers): unpickling runs
        code from the file.
    """
    from ..io.spec_toml import load_spec
    from ..verify import check_declared, estimate_poles_at_one
    from .distance import describe, distance_matrix

    say = say or (lambda _line: None)
    files = list(files)
    if not files:
        raise ValidationError("no FRD files given (--frd FILES... or --frd-dir DIR)")
    full, payloads = measured_units(files, Ts, allow_pickle=allow_pickle)
    check_strategies(len(payloads), tuple(clusters), per_unit, "units")
    sf = load_spec(spec_file)
    check_declared(sf.spec.poles_at_one, estimate_poles_at_one(full))
    sf.spec.check_against(full, sf.spectra(full.omega, full.n_plants))
    spec_path = Path(spec_file).resolve()
    band = (float(full.freq_hz[0]), float(full.freq_hz[-1]))
    D = distance_matrix(full, band_hz=band)
    say(f"units: {len(payloads)} measured unit(s) from {len(files)} file(s), {full.omega.size} points, "
        f"channels {', '.join(full.channel_names)}")
    settings = {"Ts": full.Ts, "order": order, "iterations": iterations, "design_points": design_points,
                "solver": solver}
    spec_in = {"spec": str(spec_path), "spec_sha256": file_sha256(spec_path)}
    plan = Plan(
        kind="measured", units=[Unit(p["name"], p) for p in payloads], D=D, clusters=tuple(clusters),
        per_unit="per-unit" if per_unit else None, seed=seed, design_fn=measured_design, score_fn=measured_score,
        design_inputs={**spec_in, "settings": settings}, score_inputs={**spec_in, "Ts": full.Ts, "channels": list(full.channel_names)},
        unit_key="unit_data",
        describe={"spec": str(spec_path), "settings": settings,
                  "distance": describe("chordal", band, full.omega.size)})
    return run_fleet(out, plan, scheduler=scheduler, workers=workers, quiet=quiet, say=say, client=client,
                     report=report, retry=retry)
