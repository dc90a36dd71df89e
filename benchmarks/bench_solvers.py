"""Solver backends side by side on the same conic problems.

Real mode (default): a benchmark preset on the 9 cases, by default ``best`` at p = 12 (|S| bounds, stroke
bound, objective d_p + d_f + RRO: METHOD section 9's prototype design) with 2 H2 steps. (The ``paper``
preset's plain-form K_0 problem is infeasible at N = 300 with both backends, so its H2 steps are
meaningless here.) The plain-form K_0 problem and the phase-aligned H2 problems are assembled once, along
the trajectory of the ``--driver`` backend, and every backend solves each of them in this process.

    python benchmarks/bench_solvers.py --points 300
    python benchmarks/bench_solvers.py --points 3000 --steps 1            # Clarabel: ~3 min an H2 step

Synthetic mode: random problems with the synthesis shape (``tests/_synthetic.py``), to see how
the structured IPM's time per iteration scales with the number of cones and n_theta.

    python benchmarks/bench_solvers.py --synthetic --points 300,1000,3000,10000 --order 12,20,30 --backends ipm
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

from frdsynth.solvers.base import SolverSettings, get_backend


def preset_problems(preset: str, points: int, order: int | None, steps: int | None, driver: str):
    """(label, ConicProblem) for K_0 and the H2 steps of a benchmark preset (``frdsynth.hdd.presets``),
    linearised along ``driver``'s solutions, on the preset's grid of ``points`` (+ low-frequency) points.
    No cutting-plane refinement: every backend sees exactly the same problems."""
    from frdsynth.hdd import params as P
    from frdsynth.hdd.design import oracle
    from frdsynth.hdd.lifting import CHANNELS
    from frdsynth.hdd.presets import get_preset, preset_grid
    from frdsynth.parametrization import INTEGRATOR, Parametrization
    from frdsynth.maps import Reference
    from frdsynth.problem.assemble import DesignData

    pre = get_preset(preset)
    frd, spectra = oracle(preset_grid(points))
    fixed_den = INTEGRATOR if pre.integrator else np.ones(1)
    param = Parametrization(order or pre.order, CHANNELS, P.TS, fixed_den=fixed_den)
    dd = DesignData(frd, pre.spec, param, spectra)
    # the caller sends back the driver's solution of each problem (generator.send)
    sol = yield "K0 (plain Hinf)", dd.problem(None, with_objective=False, with_h2_constraints=False)
    for k in range(pre.iterations if steps is None else steps):
        if not sol.status.ok:
            print(f"{driver} stopped with status '{sol.status.value}': no further linearisation points")
            return
        sol = yield f"H2 step {k + 1}", dd.problem(Reference(param, sol.theta))


def synthetic_problems(points: list[int], orders: list[int]):
    # the generator is the solver tests' (tests/_synthetic.py): not part of the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from _synthetic import random_synthesis_problem

    for p in orders:
        nt = 2 * (p + 1) + p
        for N in points:
            # 9 plants x (Hinf: 4 groups of N) + H2: 5 terms x 9 x N, as in the brief
            yield f"synthetic N={N} n_theta={nt}", random_synthesis_problem(nt, 36 * N, 9 * N, seed=N, h2_terms=5, factored=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", default="300", help="design grid points N (comma list in synthetic mode)")
    ap.add_argument("--preset", default="best", help="benchmark preset (real mode)")
    ap.add_argument("--order", default="12", help="controller order p (comma list in synthetic mode)")
    ap.add_argument("--steps", type=int, default=2, help="H2 steps after K_0 (real mode)")
    ap.add_argument("--backends", default="clarabel,ipm")
    ap.add_argument("--driver", default="ipm", help="backend whose solutions define the linearisation points")
    ap.add_argument("--synthetic", action="store_true")
    ap.add_argument("--verbose", action="store_true", help="per-iteration log of every solve")
    ap.add_argument("--max-iter", type=int, default=200, help="iteration limit (a few suffice to time s/it)")
    args = ap.parse_args()
    backends = args.backends.split(",")
    settings = SolverSettings(verbose=args.verbose, log=print, max_iter=args.max_iter)
    if args.synthetic:
        orders = [int(v) for v in args.order.split(",")]
        problems = synthetic_problems([int(v) for v in args.points.split(",")], orders)
    else:
        problems = preset_problems(args.preset, int(args.points), int(args.order), args.steps, args.driver)
    totals = {b: 0.0 for b in backends}
    print(f"{'problem':32s} {'cones':>8s} {'n_th':>5s} " + " ".join(f"{b + ' s':>12s} {'it':>4s} {'s/it':>7s}" for b in backends)
          + "  ratio  objective rel. diff")
    item = next(problems, None)
    while item is not None:
        label, prob = item
        row, objs, times, driver_sol = [], [], [], None
        for b in backends:
            sol = get_backend(b).solve(prob, settings)
            if b == args.driver:
                driver_sol = sol
            totals[b] += sol.solve_time_s
            times.append(sol.solve_time_s)
            objs.append(sol.objective)
            # seconds per iteration without the one-off setup (the IPM's scaling and layout, Clarabel's constructor)
            per_it = (sol.solve_time_s - (sol.info.setup_time_s or 0.0)) / max(sol.iterations, 1)
            row.append(f"{sol.solve_time_s:12.2f} {sol.iterations:4d} {per_it:7.3f}"
                       + ("" if sol.status.ok else f" [{sol.status.value}]"))
        ratio = f"{times[0] / times[-1]:6.1f}" if len(times) > 1 else "      "
        diff = ""
        if len(objs) > 1 and np.isfinite(objs[0]) and np.isfinite(objs[-1]):
            diff = f"{abs(objs[-1] - objs[0]) / max(abs(objs[0]), 1e-300):.1e}"
        print(f"{label:32s} {prob.n_cones:8d} {prob.n_theta:5d} " + " ".join(row) + f"  {ratio}  {diff}", flush=True)
        try:
            if args.synthetic:
                item = next(problems)
            else:
                item = problems.send(driver_sol or get_backend(args.driver).solve(prob, settings))
        except StopIteration:
            item = None
    print("total solve seconds: " + ", ".join(f"{b} {t:.2f}" for b, t in totals.items()))
    print(f"peak RSS of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GB")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"wall {time.perf_counter() - t0:.1f} s")
