"""Where the per-drive worst 3 sigma(y_c) comes from: the sampled position, and the ripple between the
samples that a design on the sampled position alone does not see.

    python benchmarks/bench_intersample.py [--drives 0,1,2,192,108,146] [--seed 1] [--order 30]
                                           [--points 300] [--iterations 5] [--intersample 1,10]
                                           [--steps 192:1,2,3,5] [--controller FILE]

For each drive of the benchmark population (``--seed``) and each ``--intersample`` n, one per-drive design
with the fleet's design task (:func:`frdsynth.fleet.tasks.hdd_design`, the ``best`` spec at ``--order`` /
``--points`` / ``--iterations``, the objective on the position at n instants a period: 1 the sampled
position alone, 10 the fleet preset's), then four figures in % Tp:

- pred y_d and pred y_c: the H2 predictions of 3 sigma of the *sampled* position y_d = y_c(k TS) and of
  the continuous y_c (:func:`frdsynth.hdd.analyze.analyze`: d_p, d_f and the RRO line spectrum; y_c from
  the 20 fast instants' exact responses);
- sampled: 3 sigma(y_d) of the benchmark's time-domain simulation on that drive;
- y_c: the benchmark's score, 3 sigma(y_c) of the continuous position at the fast rate (TS/20).

y_c - sampled is the ripple between the samples. ``--steps DRIVE:K,...`` designs that drive on the sampled
objective with K H2 steps each (the stopping rule off) to show how the steps move the two.
``--controller FILE``: sampled and y_c for a given controller on the 9 benchmark cases.

Nothing here is a test; the designs take ~3 s each on the 2-core machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time


def _sampled_pct(case_result) -> float:
    """3 sigma(y_d) of a simulated case in % Tp."""
    from frdsynth.hdd import params as P

    return case_result.three_sigma_yd_nm / (P.TRACK_PITCH * 1e9) * 100


def _figures(controller, drive):
    from frdsynth.hdd.analyze import analyze
    from frdsynth.hdd.simulate import simulate

    a = analyze(controller, cases=[drive])[0]
    s = simulate(controller, cases=[drive]).cases[0]
    p = a.predicted_three_sigma
    predicted = (p.total, p.y_c) if p is not None else (float("nan"), float("nan"))
    return predicted, _sampled_pct(s), s.three_sigma_pct


def _design(root, drive, order, points, iterations, intersample=1):
    """The fleet's per-drive design task on ``drive``: (controller or None, status)."""
    from frdsynth.fleet.tasks import HddFleetPreset, hdd_design
    from frdsynth.io.controller_json import load_controller

    settings = HddFleetPreset(order=order, points=points, iterations=iterations, intersample=intersample).as_dict()
    out = f"{drive.id}-o{order}-p{points}-i{iterations}-x{intersample}"
    inputs = {"strategy": "per-drive", "cluster": drive.id, "out": out, "design_members": [drive.to_dict()],
              "members": [drive.to_dict()], "settings": settings, "split": False}
    r = hdd_design(root, inputs)
    if r["controller"] is None:
        return None, r["status"]
    return load_controller(f"{root}/{r['controller']}"), r["status"]


def _design_steps(drive, order, points, steps):
    """The same design as the task's, with ``steps`` H2 steps all taken (no stopping rule)."""
    from frdsynth.hdd import params as P
    from frdsynth.hdd.disturbances import disturbance_spectra
    from frdsynth.hdd.lifting import CHANNELS
    from frdsynth.hdd.population import drive_frd
    from frdsynth.hdd.presets import get_preset, preset_grid
    from frdsynth.parametrization import Parametrization
    from frdsynth.pipeline import PlantSource, design

    omega = preset_grid(points)
    src = PlantSource("hdd-fleet", drive.id, drive_frd([drive], omega), model=lambda om: drive_frd([drive], om))
    d = design(src, get_preset("best").spec, Parametrization(order, CHANNELS, P.TS),
               spectra=lambda om: disturbance_spectra(om, [drive]), design_omega=omega, iterations=steps,
               solver="ipm", rel_tol=0.0)
    return d.controller, d.synthesis.history[-1].objective


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", default="0,1,2,192,108,146,8,141,9,89,19")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--order", type=int, default=30)
    ap.add_argument("--points", type=int, default=300)
    ap.add_argument("--iterations", type=int, default=5)
    ap.add_argument("--intersample", default="1,10")
    ap.add_argument("--steps", default="192:1,2,3,5")
    ap.add_argument("--controller", default=None)
    args = ap.parse_args()

    from frdsynth.hdd.population import generate

    indices = [int(x) for x in args.drives.split(",") if x]
    step_drive, step_list = None, []
    if args.steps:
        head, _, tail = args.steps.partition(":")
        step_drive, step_list = int(head), [int(x) for x in tail.split(",") if x]
    inters = [int(x) for x in args.intersample.split(",") if x]
    pop = generate(max(indices + ([step_drive] if step_drive is not None else [])) + 1, args.seed)
    print(f"per-drive designs: best spec, order {args.order}, {args.points} points, {args.iterations} H2 steps; "
          f"population seed {args.seed}; 3 sigma in % Tp")
    print(f"{'drive':>10} {'n':>3} {'status':>10} {'pred y_d':>8} {'sampled':>8} {'pred y_c':>8} {'y_c':>7} "
          f"{'ripple':>7} {'time s':>7}")
    with tempfile.TemporaryDirectory() as root:
        rows = {n: [] for n in inters}
        for i in indices:
            d = pop[i]
            for n in inters:
                t0 = time.perf_counter()
                K, status = _design(root, d, args.order, args.points, args.iterations, n)
                dt = time.perf_counter() - t0
                if K is None:
                    print(f"{d.id:>10} {n:3d} {status:>10}")
                    continue
                (pd, pc), s, y = _figures(K, d)
                rows[n].append((pd, s, pc, y))
                print(f"{d.id:>10} {n:3d} {status:>10} {pd:8.3f} {s:8.3f} {pc:8.3f} {y:7.3f} {y - s:7.3f} {dt:7.1f}",
                      flush=True)
        for n, rs in rows.items():
            if rs:
                print(f"intersample {n}: y_c {min(r[3] for r in rs):.3f}-{max(r[3] for r in rs):.3f} (mean "
                      f"{sum(r[3] for r in rs) / len(rs):.3f}); sampled {min(r[1] for r in rs):.3f}-"
                      f"{max(r[1] for r in rs):.3f}; predictions within {max(abs(r[1] - r[0]) for r in rs):.3f} "
                      f"(y_d) and {max(abs(r[3] - r[2]) for r in rs):.3f} (y_c) of the simulation")
        if step_drive is not None and step_list:
            d = pop[step_drive]
            print(f"\n{d.id}, the same design with K H2 steps (every step taken):")
            print(f"{'steps':>6} {'predicted':>9} {'sampled':>8} {'y_c':>7}")
            for k in step_list:
                K, objective = _design_steps(d, args.order, args.points, k)
                (p, _), s, y = _figures(K, d)
                print(f"{k:6d} {p:9.3f} {s:8.3f} {y:7.3f}  (objective {objective:.4f})", flush=True)
    if args.controller:
        from frdsynth.hdd.simulate import simulate
        from frdsynth.io.controller_json import load_controller

        K = load_controller(args.controller)
        print(f"\n{args.controller} on the 9 benchmark cases:")
        print(f"{'case':>6} {'sampled':>8} {'y_c':>7}")
        for c in simulate(K).cases:
            print(f"{c.case.name:>6} {_sampled_pct(c):8.3f} {c.three_sigma_pct:7.3f}")


if __name__ == "__main__":
    main()
