"""Time the benchmark designs (``frdsynth hdd design``) end to end.

    python benchmarks/bench_design.py                  # paper preset, N = 300 (median of 3) and N = 10000
    python benchmarks/bench_design.py --points 300 --repeat 3 --solvers ipm,clarabel
    python benchmarks/bench_design.py --preset best --order 20 --points 10000 --repeat 1

Prints, per run, the synthesis time, each solve's interior-point iterations and seconds, the benchmark
score, and the ratio of each solver's median to the first solver's (same process, same problems).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time

from frdsynth.hdd.design import design


def run(preset, points, order, solver, iterations):
    t0 = time.perf_counter()
    d = design(preset=preset, points=points, order=order, iterations=iterations, solver=solver,
               simulate_result=True)
    wall = time.perf_counter() - t0
    syn = d.timing_s["synthesis"]
    solves = [(r.kind, r.ipm_iterations, r.solve_time_s, r.cones) for r in d.synthesis.history]
    score = d.sim.worst_three_sigma_pct if d.sim is not None else float("nan")
    return syn, wall, solves, score, d.verification.passed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--points", type=int, nargs="*", default=[300, 10000])
    ap.add_argument("--order", type=int, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=3, help="runs at the smallest N (1 at larger N)")
    ap.add_argument("--solvers", default="ipm", help="comma-separated; the first is the baseline of the ratios")
    args = ap.parse_args(argv)
    solvers = args.solvers.split(",")
    smallest = min(args.points)
    for n in args.points:
        medians = {}
        for solver in solvers:
            reps = args.repeat if n == smallest else 1
            times = []
            for k in range(reps):
                syn, wall, solves, score, ok = run(args.preset, n, args.order, solver, args.iterations)
                times.append(syn)
                detail = ", ".join(f"{kind} {it} it {t:.2f} s" for kind, it, t, _ in solves)
                print(f"preset {args.preset} N={n} solver={solver} run {k + 1}/{reps}: synthesis {syn:.2f} s "
                      f"(with verification and simulation {wall:.1f} s); worst 3σ(y_c) {score:.3f} % Tp; "
                      f"verified {ok}; cones {solves[-1][3]}; solves: {detail}", flush=True)
            medians[solver] = statistics.median(times)
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
            print(f"  median synthesis time N={n} {solver}: {medians[solver]:.2f} s (peak RSS so far {rss:.2f} GB)")
        base = medians[solvers[0]]
        for s in solvers[1:]:
            print(f"  ratio {s}/{solvers[0]} at N={n}: {medians[s] / base:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
