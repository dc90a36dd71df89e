"""Time whole ``frdsynth hdd design`` commands, and how much of each is outside the solver.

    python benchmarks/bench_command.py                                   # paper preset, N = 10000, report
    python benchmarks/bench_command.py --preset best --points 300 --repeat 3
    python benchmarks/bench_command.py --preset paper --points 10000 --no-report --repeat 2

Each run is a fresh process (as a user runs it). Prints per run the wall time, the solver's share (the
IPM solves, from metrics.json) and the rest (data, refinement checks, verification, simulation, report,
start-up), then the medians and the ratio of the rest to the solve time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(preset: str, points: int, report: bool) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        cmd = [sys.executable, "-m", "frdsynth.cli", "hdd", "design", "--preset", preset, "--points", str(points),
               "--out", str(out)] + ([] if report else ["--no-report"])
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()}")
        rec = json.loads((out / "metrics.json").read_text())
    return wall, rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--points", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--no-report", dest="report", action="store_false")
    args = ap.parse_args(argv)
    walls, solves, rests = [], [], []
    for k in range(args.repeat):
        wall, rec = run(args.preset, args.points, args.report)
        t = rec["timing_s"]
        solve = t["solve"]
        rest = wall - solve
        walls.append(wall)
        solves.append(solve)
        rests.append(rest)
        worst = rec["extensions"]["benchmark"].get("worst", {}).get("three_sigma_pct", float("nan"))
        parts = ", ".join(f"{key} {t[key]:.2f} s" for key in ("synthesis", "assemble", "verify", "analysis", "simulate")
                          if key in t)
        print(f"run {k + 1}/{args.repeat}: preset {args.preset} N={args.points} report={args.report}: wall {wall:.1f} s, "
              f"solve {solve:.1f} s, outside the solver {rest:.1f} s ({rest / solve:.0%} of the solve); {parts}; "
              f"status {rec['status']}, worst 3σ(y_c) {worst:.3f} % Tp", flush=True)
    w, s_, r = statistics.median(walls), statistics.median(solves), statistics.median(rests)
    print(f"median of {args.repeat}: wall {w:.1f} s, solve {s_:.1f} s, outside the solver {r:.1f} s = "
          f"{r / s_:.0%} of the solve time (ratio rest/solve {r / s_:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
