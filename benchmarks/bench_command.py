"""Time whole frdsynth commands as a user runs them, against a baseline revision in the same invocation.

    python benchmarks/bench_command.py                           # every figure of the speed table, 3 runs each
    python benchmarks/bench_command.py --baseline b342114        # ... and the same on that revision
    python benchmarks/bench_command.py --only paper300,startup --repeat 5
    python benchmarks/bench_command.py --only paper10000 --repeat 1 --baseline HEAD~5

Each figure is the median of ``--repeat`` fresh processes. With ``--baseline REF`` the revision REF is
checked out into a temporary git worktree (its ``src`` first on PYTHONPATH, this checkout's interpreter
and installed dependencies), every figure is measured on both, interleaved run by run so that both see the
same machine, and the ratio new/baseline is printed. The figures:

* ``startup``: ``frdsynth --version`` and ``frdsynth --help`` (whole process);
* ``paper300``: ``hdd design --preset paper`` at N = 300: the synthesis time recorded in metrics.json
  (``timing_s.synthesis``: the solves, the assembly and the refinement) and the whole command;
* ``paper10000``: the same at N = 10000 (whole command, its peak memory, and the share of the time spent
  outside the solver);
* ``best``: ``hdd design`` (the default preset): the design time (``timing_s.synthesis``);
* ``simulate``: ``hdd simulate`` of the example controllers, 9 cases (whole process).

Before the first figure that solves, each revision runs one untimed design (the paper preset at N = 3000,
whose large problems take the parallel kernels and its small ones the serial): numba compiles the
solver's kernels into the revision's own cache on its first run (~10 s serial, ~35 s parallel). Without
it, the baseline's fresh worktree paid that compilation in its first timed run while this checkout's
cache was warm (the table's paper N = 10000 baseline before 2026-12-21's re-measurement: one run each).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ("startup", "paper300", "best", "simulate", "paper10000")


def _env(src: Path | None) -> dict:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _cli(args: list[str], src: Path | None, out: Path | None = None) -> tuple[float, float, dict | None]:
    """(wall time s, peak RSS of the child in MB, metrics.json or None) of ``python -m frdsynth.cli args``."""
    cmd = [sys.executable, "-m", "frdsynth.cli", *args]
    with tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True, env=_env(src),
                                cwd=tempfile.gettempdir())
        # this child's own peak RSS (RUSAGE_CHILDREN is the largest of every child waited for so far)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        code = proc.returncode = os.waitstatus_to_exitcode(status)
        if code != 0:
            err.seek(0)
            sys.exit(f"{' '.join(cmd)} failed ({code}): {err.read().strip()[-500:]}")
    rss = usage.ru_maxrss / 1024
    rec = json.loads((out / "metrics.json").read_text()) if out is not None and (out / "metrics.json").exists() else None
    return wall, rss, rec


def _design(args: list[str], src: Path | None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        wall, rss, rec = _cli(["-q", "hdd", "design", *args, "--no-report", "--population", "0", "--out", str(out)]
                              if _takes_population(src) else ["-q", "hdd", "design", *args, "--no-report", "--out",
                                                              str(out)], src, out)
    t = rec["timing_s"]
    return {"wall": wall, "rss_mb": rss, "synthesis": t["synthesis"], "solve": t["solve"],
            "outside_solver": wall - t["solve"],
            "worst": rec["extensions"]["benchmark"].get("worst", {}).get("three_sigma_pct"), "status": rec["status"]}


_POP: dict = {}


def _takes_population(src: Path | None) -> bool:
    """Whether the revision's ``hdd design`` has ``--population`` (its check is not part of the design)."""
    if src not in _POP:
        proc = subprocess.run([sys.executable, "-m", "frdsynth.cli", "hdd", "design", "--help"], capture_output=True,
                              text=True, env=_env(src))
        _POP[src] = "--population" in proc.stdout
    return _POP[src]


SOLVES = ("paper300", "best", "paper10000")
WARM_UP = ["--preset", "paper", "--points", "3000"]


def warm_up(src: Path | None) -> float:
    """One untimed design (``WARM_UP``) that fills the revision's numba cache; its wall time, s."""
    return _design(WARM_UP, src)["wall"]


def measure(figure: str, src: Path | None) -> dict:
    """One run of ``figure`` on the revision whose ``src`` is given (None: this checkout)."""
    if figure == "startup":
        return {"version": _cli(["--version"], src)[0], "help": _cli(["--help"], src)[0]}
    if figure == "paper300":
        return _design(["--preset", "paper"], src)
    if figure == "paper10000":
        return _design(["--preset", "paper", "--points", "10000"], src)
    if figure == "best":
        return _design([], src)
    if figure == "simulate":
        return {"wall": _cli(["-q", "hdd", "simulate"], src)[0]}
    raise SystemExit(f"unknown figure {figure!r}; choose from {', '.join(FIGURES)}")


def _worktree(ref: str) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix="frdsynth-baseline-"))
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tmp / "tree"), ref], check=True,
                   capture_output=True)
    return tmp / "tree"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(FIGURES), help=f"comma-separated, of {', '.join(FIGURES)}")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", default=None, help="a git revision measured beside this checkout")
    args = ap.parse_args(argv)
    figures = [f for f in args.only.split(",") if f]
    base = _worktree(args.baseline) if args.baseline else None
    sources = {"new": None} | ({"baseline": base / "src"} if base else {})
    try:
        if any(f in SOLVES for f in figures):
            for name, src in sources.items():
                print(f"warm-up {name} (numba's first compilation, not timed): {warm_up(src):.3g} s", flush=True)
        for figure in figures:
            runs: dict[str, list[dict]] = {k: [] for k in sources}
            for r in range(args.repeat):
                for name, src in sources.items():  # interleaved: both see the same machine
                    m = measure(figure, src)
                    runs[name].append(m)
                    print(f"{figure} {name} run {r + 1}/{args.repeat}: "
                          + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in m.items()),
                          flush=True)
            keys = [k for k, v in runs["new"][0].items() if isinstance(v, float)]
            for k in keys:
                med = {name: statistics.median(m[k] for m in rs) for name, rs in runs.items()}
                line = f"  {figure} {k}: median of {args.repeat} {med['new']:.3g}"
                if "baseline" in med:
                    line += f", baseline {args.baseline} {med['baseline']:.3g}, ratio {med['new'] / med['baseline']:.2f}"
                print(line, flush=True)
    finally:
        if base is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
