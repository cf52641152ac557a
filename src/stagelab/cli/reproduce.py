"""``stagelab reproduce [PAPER]``: paper values beside stagelab's, per table."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from ..reproduce import REGISTRY, run_reproduction
from .common import JsonOption, console, handle_errors, write_json


def reproduce(
    paper: Optional[str] = typer.Argument(
        None, help=f"Which paper to reproduce: {', '.join(REGISTRY)}; all of them when omitted."
    ),
    json_path: Optional[Path] = JsonOption,
    figures: Optional[Path] = typer.Option(None, "--figures", help="Write the reproduced figures (PNG) into DIR.", metavar="DIR"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
) -> None:
    """Reproduce the papers' tables and figures and say how well each one matches."""
    _reproduce(paper, json_path, figures, progress)


@handle_errors
def _reproduce(paper: Optional[str], json_path: Optional[Path], figures: Optional[Path], progress: bool) -> None:
    names = [paper] if paper else list(REGISTRY)
    results = {}
    for name in names:
        start = time.perf_counter()
        rep = run_reproduction(name, figures_dir=figures, progress=progress)
        rep.print(console)
        console.print(f"[dim]{name}: {time.perf_counter() - start:.1f} s[/]")
        results[name] = rep.to_json()
    if json_path is not None:
        write_json(json_path, results[names[0]] if paper else results)
        console.print(f"wrote {json_path}")
