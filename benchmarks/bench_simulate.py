"""Time the full 9-case benchmark evaluation of the example controllers.

Run: ``python benchmarks/bench_simulate.py``. Prints the cold first run (model setup and the 14 noise
streams included), the median of 7 warm runs (controller-independent disturbances cached), and the ratio
against a baseline in the same process: the same slow closed loop (with its 40 intra-sample outputs)
stepped one sample at a time by the plain recursion, timed on one case over 0.02 s and extrapolated to
9 cases x 1.1 s.
"""

from __future__ import annotations

import statistics
import time

import numpy as np


def main() -> None:
    from frdsynth.hdd import CASES, example_controller, simulate
    from frdsynth.hdd import params as P
    from frdsynth.hdd.disturbances import builtin_rro, dp_signal
    from frdsynth.hdd.lti import simulate_reference
    from frdsynth.hdd.simulate import vcm_df_response
    from frdsynth.hdd.stability import slow_closed_loop

    ctrl = example_controller()
    t0 = time.perf_counter()
    simulate(ctrl)
    cold = time.perf_counter() - t0
    runs = []
    for _ in range(7):
        t0 = time.perf_counter()
        sim = simulate(ctrl)
        runs.append(time.perf_counter() - t0)
    med = statistics.median(runs)

    # baseline: the same closed loop stepped one slow sample at a time (plain recursion)
    case = CASES[0]
    loop = slow_closed_loop(ctrl, case)
    n_fast = int(round(0.02 / P.TS_FAST)) + 1
    k = np.arange((n_fast - 1) // P.MR_P + 1)
    r = builtin_rro()[k % P.SECTORS] - vcm_df_response(case.temperature)[k * P.MR_P] - dp_signal()[k * P.MR_P]
    C = np.vstack([loop.C_yc, loop.C_ycp])
    D = np.vstack([loop.D_yc, loop.D_ycp])
    t0 = time.perf_counter()
    simulate_reference(loop.A, loop.B, C, D, r[:, None])
    base = (time.perf_counter() - t0) * (P.N_FAST / n_fast) * len(CASES)

    print(f"worst 3σ(y_c) = {sim.worst_three_sigma_pct:.4f} % Tp, max|y_cp| = {sim.worst_max_abs_ycp_nm:.3f} nm")
    print(f"cold first run (setup + disturbances): {cold:.3f} s")
    print(f"median of {len(runs)} warm runs, 9 cases: {med:.3f} s")
    print(f"baseline (plain per-step recursion, extrapolated): {base:.2f} s; speed-up {base / med:.1f}x")


if __name__ == "__main__":
    main()
