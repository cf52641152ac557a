"""Benchmark: start-up of the command line, first run (empty kernel cache) against the warm run.

Each round runs, in one sequence and as separate processes: a command into
its own empty ``STAGELAB_CACHE_DIR`` (it compiles the kernels it uses), the
same command again (warm: it loads them from that cache), and the reference
``python -c "import numpy, scipy.linalg"``. For every process the CPU time
(user + system, from ``resource.getrusage(RUSAGE_CHILDREN)``) and the wall
time are recorded; the ratios are taken within each round (first / warm,
warm / reference), since this is what carries over between machines and
loads.

Commands: ``yaw`` (``stagelab yaw cho2022-no4 --fo 0.8``) and ``dual``
(``stagelab dualstage simulate pechgraber2025 --static 1s``).

Usage::

    python benchmarks/bench_startup.py [--rounds 3] [--commands yaw dual] [--json PATH]

Writes ``{"rounds": [...], "summary": {command: {"first_over_warm": [...],
"warm_over_reference": [...], "median_first_over_warm", "median_warm_cpu_s", ...}}}``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from stagelab.fileio import atomic_write_text

COMMANDS = {
    "yaw": ["stagelab", "yaw", "cho2022-no4", "--fo", "0.8"],
    "dual": ["stagelab", "dualstage", "simulate", "pechgraber2025", "--static", "1s"],
}
REFERENCE = [sys.executable, "-c", "import numpy, scipy.linalg"]


def _timed(argv: list[str], env: dict[str, str]) -> dict[str, float]:
    """Run ``argv`` to the end; its CPU (user + system) [s], wall [s] and exit code."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    rc = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if rc != 0:
        sys.exit(f"{' '.join(argv)} exited with {rc}: run it by hand to see why")
    return {"cpu_s": cpu, "wall_s": wall}


def _round(names: list[str]) -> dict[str, dict[str, float]]:
    """One round: for each command a first run into an empty cache and a warm run; then the reference."""
    out = {}
    cache = tempfile.mkdtemp(prefix="stagelab-startup-")
    try:
        env = dict(os.environ, STAGELAB_CACHE_DIR=cache)
        for name in names:
            out[name] = {"first": _timed(COMMANDS[name], env), "warm": _timed(COMMANDS[name], env)}
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    out["reference"] = _timed(REFERENCE, dict(os.environ))
    return out


def _summary(rounds: list[dict], names: list[str]) -> dict[str, dict]:
    """Per command: the within-round ratios (CPU) and their medians."""
    summary = {}
    for name in names:
        first = [r[name]["first"]["cpu_s"] for r in rounds]
        warm = [r[name]["warm"]["cpu_s"] for r in rounds]
        ref = [r["reference"]["cpu_s"] for r in rounds]
        fw = [f / w for f, w in zip(first, warm)]
        wr = [w / r for w, r in zip(warm, ref)]
        summary[name] = {"first_over_warm": fw, "warm_over_reference": wr,
                         "median_first_over_warm": statistics.median(fw),
                         "median_warm_over_reference": statistics.median(wr),
                         "median_first_cpu_s": statistics.median(first),
                         "median_warm_cpu_s": statistics.median(warm),
                         "median_reference_cpu_s": statistics.median(ref)}
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="rounds in one sequence")
    ap.add_argument("--commands", nargs="+", choices=sorted(COMMANDS), default=["yaw", "dual"])
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error(f"--rounds must be at least 1; got {args.rounds}")
    if shutil.which("stagelab") is None:
        sys.exit("the stagelab command is not on PATH: install the package first (pip install .)")
    load0 = os.getloadavg()[0]
    rounds = [_round(args.commands) for _ in range(args.rounds)]
    out = {"rounds": rounds, "summary": _summary(rounds, args.commands),
           "load_average_1min": [load0, os.getloadavg()[0]],
           "bytecode": not sys.dont_write_bytecode, "python": platform.python_version(),
           "machine": platform.machine(),
           "note": "CPU = user + system of each process; ratios within each round; first = empty STAGELAB_CACHE_DIR"}
    print(json.dumps(out["summary"], indent=2))
    if args.json:
        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
