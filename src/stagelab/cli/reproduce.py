"""``stagelab reproduce [PAPER]``: paper values beside stagelab's, per table."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from stagelab.config import bundled_stages
from stagelab.reproduce import REGISTRY, run_reproduction
from stagelab.cli.common import JsonOption, check_output_dir, console, handle_errors
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.progress_option import QuietOption
from stagelab.cli.report_option import HtmlOption


def reproduce(
    paper: Optional[str] = typer.Argument(
        None, help=f"Which paper to reproduce: {', '.join(REGISTRY)}; all of them when omitted."
    ),
    json_path: Optional[Path] = JsonOption,
    figures: Optional[Path] = typer.Option(None, "--figures", help="Write the reproduced figures (PNG) into DIR.", metavar="DIR"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    html_dir: Optional[Path] = HtmlOption,
    quiet: bool = QuietOption,
) -> None:
    """Reproduce the papers' tables and figures and say how well each one matches."""
    _reproduce(paper, json_path, figures, progress, html_dir)


@handle_errors
def _reproduce(
    paper: Optional[str],
    json_path: Optional[Path],
    figures: Optional[Path],
    progress: bool,
    html_dir: Optional[Path] = None,
) -> None:
    check_outputs(json_path=json_path)
    check_output_dir(figures, "--figures", holds="the figures")
    names = [paper] if paper else list(REGISTRY)
    results = {}
    reproductions = []
    started = time.time()
    # The report embeds the figures, so with --html they are drawn even without
    # --figures (into DIR/figures, beside the self-contained index.html).
    figures_dir = figures if figures is not None or html_dir is None else Path(html_dir) / "figures"
    if figures_dir is not None:
        Path(figures_dir).mkdir(parents=True, exist_ok=True)
    for name in names:
        start = time.perf_counter()
        rep = run_reproduction(name, figures_dir=figures_dir, progress=progress)
        rep.print(console)
        console.print(f"[dim]{name}: {time.perf_counter() - start:.1f} s[/]")
        results[name] = rep.to_json()
        reproductions.append(rep)
    emit(results[names[0]] if paper else results, json_path=json_path, html_dir=html_dir,
         report=Report("stagelab reproduction of " + ", ".join(f"[{n}]" for n in names),
                       reproductions=reproductions, stages=_paper_stages(names), started=started))


def _paper_stages(papers: list[str]) -> list[str]:
    """The bundled stages of ``papers`` (those whose name starts with the paper key)."""
    return [name for name in bundled_stages() if any(name.startswith(p) for p in papers)]


def register(root: typer.Typer) -> None:
    """Add ``reproduce`` to the root ``stagelab`` app."""
    root.command("reproduce")(reproduce)
