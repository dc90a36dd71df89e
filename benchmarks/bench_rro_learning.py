"""RRO learning on the benchmark: the figures of the README's learning table and what they cost.

    python benchmarks/bench_rro_learning.py                       # design the 'learning' preset first
    python benchmarks/bench_rro_learning.py --controller C.json   # a feedback controller of yours
    python benchmarks/bench_rro_learning.py --rho-max 0.99 --repeat 3

Prints per case 3 sigma(y_c) without and with learning, the worst case, max |y_cp|, the largest
convergence factor and lifted radius, and the medians of the learning design, its verification and the
9-case simulation with and without learning (the simulation without learning is the baseline of the
same process: the ratio is what the learning costs the simulator).
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import numpy as np

from frdsynth.hdd.design import design
from frdsynth.hdd.rro_learning import DEFAULT_RHO_MAX, design_learning, learning_checks
from frdsynth.hdd.simulate import simulate
from frdsynth.io.controller_json import load_controller


def _timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", help="feedback controller JSON (default: design the 'learning' preset)")
    ap.add_argument("--preset", default="learning")
    ap.add_argument("--rho-max", type=float, default=DEFAULT_RHO_MAX)
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    if a.controller:
        K = replace(load_controller(a.controller), rro_learning=None)
    else:
        t0 = time.perf_counter()
        d = design(preset=a.preset, simulate_result=False)
        print(f"feedback design ({a.preset}): {time.perf_counter() - t0:.1f} s, verified {d.verification.passed}")
        K = d.controller
    ld, t_design = _timed(lambda: design_learning(K, rho_max=a.rho_max), a.repeat)
    KL = ld.controller(K)
    checks, t_check = _timed(lambda: learning_checks(KL), a.repeat)
    s0, t_s0 = _timed(lambda: simulate(K), a.repeat)
    s1, t_s1 = _timed(lambda: simulate(KL), a.repeat)
    print(f"harmonics learned: {ld.law.harmonics.size} of {len(ld.choices)}, rho_max {a.rho_max}")
    for c in checks:
        print(f"  {c.status.word:<5s} {c.name}: {c.detail}")
    print(f"{'case':>4} {'3σ without':>11} {'3σ with':>8} {'max|y_cp|':>9}")
    for r0, r1 in zip(s0.cases, s1.cases):
        print(f"{r0.case.number:>4} {r0.three_sigma_pct:>11.3f} {r1.three_sigma_pct:>8.3f} {r1.max_abs_ycp_nm:>9.2f}")
    print(f"worst: {s0.worst_three_sigma_pct:.3f} -> {s1.worst_three_sigma_pct:.4f} % Tp, max|y_cp| "
          f"{s1.worst_max_abs_ycp_nm:.2f} nm")
    print(f"median of {a.repeat}: learning design {t_design:.2f} s, its verification {t_check:.2f} s, "
          f"simulation without {t_s0:.2f} s, with {t_s1:.2f} s (ratio {t_s1 / t_s0:.2f})")
    assert np.isfinite(s1.worst_three_sigma_pct)


if __name__ == "__main__":
    main()
