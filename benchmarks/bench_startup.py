"""Benchmark: start-up of the command line, first run (empty kernel cache) against the warm run.

It measures the package as a user runs it: the ``stagelab`` script of an
environment (``bin/stagelab``; ``Scripts\\stagelab.exe`` on Windows), by
default the one beside ``sys.executable`` (run this file with the Python of
the environment to measure), else the one given as ``--stagelab PATH``. Not
whatever ``stagelab`` comes first on PATH, which may be a wrapper (a pyenv
shim is a shell script that costs a few tenths of a second per call). Before
the rounds it prints, and records, the script, the Python that script starts,
the package directory that Python imports (``stagelab.__file__``, with the
environment as it is, PYTHONPATH included) and whether that copy is installed
(in that interpreter's site-packages) or a source tree (an editable install,
a PYTHONPATH).

Each round runs, in one sequence and as separate processes: a command into
its own empty cache (``STAGELAB_CACHE_DIR`` and ``NUMBA_CACHE_DIR``; it compiles the kernels it uses), the
same command again (warm: it loads them from that cache), and the reference
``python -c "import numpy, scipy.linalg"`` with the script's Python. For every
process the CPU time (user + system, from ``resource.getrusage(RUSAGE_CHILDREN)``)
and the wall time are recorded; the ratios are taken within each round
(first / warm, warm / reference), since this is what carries over between
machines and loads.

Commands: ``yaw`` (``stagelab yaw cho2022-no4 --fo 0.8``) and ``dual``
(``stagelab dualstage simulate pechgraber2025 --static 1s``).

Usage::

    python -m venv --system-site-packages /tmp/env && /tmp/env/bin/pip install --no-deps .
    /tmp/env/bin/python benchmarks/bench_startup.py [--rounds 3] [--commands yaw dual] [--json PATH]
    python benchmarks/bench_startup.py --stagelab /tmp/env/bin/stagelab

Writes ``{"rounds": [...], "summary": {command: {"first_over_warm": [...],
"warm_over_reference": [...], "median_first_over_warm", "median_warm_cpu_s", ...}},
"stagelab": {"script", "python", "package", "copy"}, ...}``, ``copy`` being
``"installed"`` or ``"source tree"``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from stagelab.fileio import atomic_write_text

#: The arguments of each command, after the script.
COMMANDS = {
    "yaw": ["yaw", "cho2022-no4", "--fo", "0.8"],
    "dual": ["dualstage", "simulate", "pechgraber2025", "--static", "1s"],
}
#: The reference, after the script's Python.
REFERENCE = ["-c", "import numpy, scipy.linalg"]
#: Run by the script's Python: the directory it imports stagelab from, and whether that is in its site-packages.
_PROBE = ("import json, os, sysconfig, stagelab\n"
          "pkg = os.path.dirname(os.path.realpath(stagelab.__file__))\n"
          "site = {os.path.realpath(sysconfig.get_paths()[k]) for k in ('purelib', 'platlib')}\n"
          "print(json.dumps({'package': pkg, 'installed': os.path.dirname(pkg) in site}))")
#: pip's first lines of a script whose Python has a long path: ``#!/bin/sh``, then ``'''exec' "PYTHON" "$0" "$@"``.
_SH_EXEC = re.compile(r"""'''exec' "?([^" ]+)"?""")


def default_script() -> Path:
    """The ``stagelab`` script beside ``sys.executable`` (of the environment this benchmark runs in)."""
    here = Path(sys.executable).parent
    return next((p for p in (here / "stagelab", here / "stagelab.exe") if p.is_file()), here / "stagelab")


def script_python(script: Path) -> str:
    """The Python a console script starts, read from its first lines (``python.exe`` beside a ``.exe``)."""
    if script.suffix.lower() == ".exe":
        return str(script.with_name("python.exe"))
    with open(script, "rb") as f:
        head = f.read(1024).decode("utf-8", "replace").splitlines() or [""]
    words = head[0][2:].split() if head[0].startswith("#!") else []
    if words and Path(words[0]).name.startswith("python"):
        return words[0]
    wrapped = _SH_EXEC.match(head[1]) if len(head) > 1 and words == ["/bin/sh"] else None
    if wrapped:
        return wrapped.group(1)
    sys.exit(f"{script} does not start a Python of its own (first line {head[0]!r}: a wrapper such as a pyenv "
             "shim); give --stagelab the bin/stagelab of an environment")


def describe(script: Path) -> dict[str, str]:
    """The script, its Python, the package directory that Python imports and whether that copy is installed."""
    python = script_python(script)
    probe = subprocess.run([python, "-c", _PROBE], capture_output=True, text=True)
    if probe.returncode != 0:
        sys.exit(f"{python} (the Python of {script}) cannot import stagelab: {probe.stderr.strip()}")
    found = json.loads(probe.stdout.strip().splitlines()[-1])
    return {"script": str(script), "python": python, "package": found["package"],
            "copy": "installed" if found["installed"] else "source tree"}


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


def _round(names: list[str], measured: dict[str, str]) -> dict[str, dict[str, float]]:
    """One round: for each command a first run into an empty cache and a warm run; then the reference."""
    out = {}
    cache = tempfile.mkdtemp(prefix="stagelab-startup-")
    try:
        env = dict(os.environ, STAGELAB_CACHE_DIR=cache, NUMBA_CACHE_DIR=cache)  # NUMBA_CACHE_DIR, if set, would win
        for name in names:
            argv = [measured["script"], *COMMANDS[name]]
            out[name] = {"first": _timed(argv, env), "warm": _timed(argv, env)}
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    out["reference"] = _timed([measured["python"], *REFERENCE], dict(os.environ))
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
    ap.add_argument("--stagelab", type=Path, default=None, metavar="PATH",
                    help=f"the stagelab script to measure (default: the one beside this Python, {default_script()})")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error(f"--rounds must be at least 1; got {args.rounds}")
    script = (args.stagelab or default_script()).absolute()
    if not script.is_file():
        where = "" if args.stagelab else f" (beside {sys.executable}; run this file with the environment's Python)"
        sys.exit(f"no stagelab script at {script}{where}: install the package (pip install .) or give --stagelab PATH")
    measured = describe(script)
    print(f"measuring {measured['script']} (Python {measured['python']}): package {measured['package']}, "
          f"{measured['copy']}", file=sys.stderr, flush=True)
    load0 = os.getloadavg()[0]
    rounds = [_round(args.commands, measured) for _ in range(args.rounds)]
    out = {"rounds": rounds, "summary": _summary(rounds, args.commands), "stagelab": measured,
           "load_average_1min": [load0, os.getloadavg()[0]],
           "bytecode": not sys.dont_write_bytecode, "python": platform.python_version(),
           "machine": platform.machine(),
           "note": "CPU = user + system of each process; ratios within each round; first = empty STAGELAB_CACHE_DIR and NUMBA_CACHE_DIR"}
    print(json.dumps(out["summary"], indent=2))
    if args.json:
        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
