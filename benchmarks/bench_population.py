"""How many drives of the default population model a controller loses: closed-loop eigenvalues with both
actuators and with the PZT failed, and the learning table's lifted convergence radius when it has one.

    python benchmarks/bench_population.py results/controller.json learning/controller.json --seeds 1,2

Prints one line per controller and seed: the unstable drives (both / PZT failed) and the largest pole
radius, the drives where the learning diverges (lifted radius >= 1, on the drives whose loop is stable)
and the largest radius, and the time. The same quantities as ``frdsynth hdd fleet --controller`` without
its simulations (README "Margin on the drives").
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from frdsynth._threads import blas_threads
from frdsynth.hdd.population import generate
from frdsynth.hdd.rro_learning import lifted_radius
from frdsynth.hdd.stability import pole_radius
from frdsynth.io.controller_json import load_controller


def check(path: str, seed: int, drives: int) -> str:
    K = load_controller(path)
    t = time.perf_counter()
    population = generate(drives, seed)
    with blas_threads():
        radius = {v: np.array([pole_radius(K, d, vcm_only=v) for d in population]) for v in (False, True)}
        line = (f"{path} seed {seed}: unstable {int((radius[False] >= 1).sum())} / {int((radius[True] >= 1).sum())} "
                f"of {drives} (largest pole radius {radius[False].max():.5f} / {radius[True].max():.5f})")
        if K.rro_learning is not None:
            lifted = {v: np.array([lifted_radius(K, d, vcm_only=v) for d, r in zip(population, radius[v]) if r < 1])
                      for v in (False, True)}
            line += (f"; learning diverges {int((lifted[False] >= 1).sum())} / {int((lifted[True] >= 1).sum())} "
                     f"(largest lifted radius {lifted[False].max():.4f} / {lifted[True].max():.4f})")
    return line + f"; {time.perf_counter() - t:.0f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controllers", nargs="+", help="controller JSON files")
    ap.add_argument("--seeds", default="1,2", help="population seeds, comma-separated (default 1,2)")
    ap.add_argument("--drives", type=int, default=200, help="drives per seed (default 200)")
    args = ap.parse_args()
    for path in args.controllers:
        for seed in (int(s) for s in args.seeds.split(",")):
            print(check(path, seed, args.drives), flush=True)


if __name__ == "__main__":
    main()
