"""The output tail of every command: ``--json`` -> ``--plot`` -> ``--html``.

A command checks its output paths before it computes anything, and hands
its results to :func:`emit` at the end::

    from stagelab.cli.emit import Report, check_outputs, emit

    def yaw(..., json_path=JsonOption, plot_path=PlotOption, html_dir=HtmlOption) -> None:
        started = time.time()
        check_outputs(json_path=json_path, plot_path=plot_path)   # before the run
        ...                                                       # compute, print
        emit(payload, json_path=json_path, plot_path=plot_path, html_dir=html_dir,
             figure=lambda: yaw_response_figure(res),
             report=Report(f"Yaw of {name}", stages=[doc], results=[("Yaw", payload)],
                           errata_keys=["cho2022"], started=started))

:func:`emit` writes the JSON atomically, draws the figure once (only when
``--plot`` or ``--html`` asks for it), saves it through
:func:`stagelab.fileio.atomic_save_figure`, and writes the HTML report
through :func:`stagelab.report.write_report`, printing ``wrote PATH`` for
each file.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence, Union

from stagelab.cli.common import check_output_path, console, write_json
from stagelab.errors import StageConfigError
from stagelab.fileio import atomic_save_figure
import stagelab.report  # its modules load when a report is written (stagelab.report is lazy)

__all__ = ["Report", "check_outputs", "check_plot_path", "emit", "save_figure", "write_html"]

#: A figure, or a function drawing it (called only when a file needs it).
FigureSource = Union[Any, Callable[[], Any], None]


@dataclasses.dataclass(frozen=True)
class Report:
    """What the ``--html`` report of a command shows.

    Parameters
    ----------
    title : str
        Report title.
    results, stages, figures, errata_keys, reproductions, seeds, started, command
        As :func:`stagelab.report.write_report`; ``figures`` are shown after
        the command's own figure (the one given to :func:`emit`), ``command``
        defaults to the command line of this process.
    """

    title: str
    results: Sequence[Any] = ()
    stages: Sequence[Any] = ()
    figures: Sequence[Any] = ()
    errata_keys: Sequence[str] = ()
    reproductions: Sequence[Any] = ()
    seeds: Any = None
    started: Optional[float] = None
    command: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.title, str) or not self.title.strip():
            raise StageConfigError(f"expected a non-empty report title, received {self.title!r}", "title")
        for name in ("results", "stages", "figures", "errata_keys", "reproductions"):
            object.__setattr__(self, name, tuple(getattr(self, name)))


def check_plot_path(path: Optional[Path], option: str = "--plot") -> None:
    """Fail before any computation if ``path`` is not a figure file matplotlib can write.

    The suffix names the format (``.png``, ``.pdf``, ``.svg``, ...); no
    suffix means PNG. The path must also be writable
    (:func:`stagelab.cli.common.check_output_path`).

    Raises
    ------
    StageConfigError
        Naming the option, the suffix received and the formats expected.
    """
    if path is None:
        return
    check_output_path(path, option)
    suffix = Path(path).suffix.lstrip(".").lower()
    if not suffix:
        return
    from matplotlib.backend_bases import FigureCanvasBase  # matplotlib only once a figure is asked for

    supported = FigureCanvasBase.get_supported_filetypes()
    if suffix not in supported:
        raise StageConfigError(
            f"cannot write a figure as {str(path)!r}: expected a file ending in "
            f"{', '.join('.' + s for s in sorted(supported))}, received '.{suffix}'", option)


def check_outputs(
    *,
    json_path: Optional[Path] = None,
    plot_path: Optional[Path] = None,
    files: Mapping[str, Optional[Path]] | None = None,
    suffixes: Mapping[str, Sequence[str]] | None = None,
    inputs: Mapping[str, Any] | None = None,
) -> None:
    """Check every output path of a command before it computes anything.

    Parameters
    ----------
    json_path : Path, optional
        The ``--json`` file (ending in ``.json``).
    plot_path : Path, optional
        The ``--plot`` figure (its suffix must name a figure format).
    files : mapping of option -> Path, optional
        Further files the command writes (``{"--stage-out": path}``).
    suffixes : mapping of option -> suffixes, optional
        The suffixes allowed for an option of ``files`` (``{"--out": (".nc",)}``).
    inputs : mapping of option or argument -> path or name, optional
        What the command reads (``{"STAGE": stage}``): no output may be one of
        these files (a bundled stage name is not a file and is skipped).

    Raises
    ------
    StageConfigError
        Naming the option whose path cannot be written.
    """
    check_output_path(json_path, "--json")
    _check_suffix(json_path, "--json", (".json",))
    check_plot_path(plot_path, "--plot")
    outputs = {"--json": json_path, "--plot": plot_path, **(files or {})}
    for option, path in (files or {}).items():
        check_output_path(path, option)
        _check_suffix(path, option, (suffixes or {}).get(option, ()))
    _check_distinct(outputs, inputs or {})


def _check_suffix(path: Optional[Path], option: str, allowed: Sequence[str]) -> None:
    if path is None or not allowed or Path(path).suffix.lower() in allowed:
        return
    raise StageConfigError(
        f"expected a file ending in {' or '.join(allowed)}, got {str(path)!r}", option)


def _check_distinct(outputs: Mapping[str, Optional[Path]], inputs: Mapping[str, Any]) -> None:
    """No two outputs are one file, and no output is an input file of the command."""
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        if path is None:
            continue
        where = Path(path).resolve()
        if where in seen:
            raise StageConfigError(f"{str(path)!r} is also the file of {seen[where]}; give each output its own file",
                                   option)
        seen[where] = option
        for name, source in inputs.items():
            if source is not None and Path(str(source)).is_file() and Path(str(source)).resolve() == where:
                raise StageConfigError(
                    f"{str(path)!r} is the input {name}; writing it would replace what the command reads", option)


def save_figure(fig: Any, path: Path, *, dpi: int = 120) -> Path:
    """Save ``fig`` to ``path`` atomically (format from the suffix) and say so."""
    written = atomic_save_figure(fig, path, dpi=dpi)
    console.print(f"wrote {path}")
    return written


def write_html(html_dir: Optional[Path], report: Report, figures: Sequence[Any] = ()) -> Optional[Path]:
    """Write ``DIR/index.html`` when ``--html DIR`` was given; do nothing otherwise.

    Parameters
    ----------
    html_dir : Path or None
        The value of ``--html``.
    report : Report
        What the report shows.
    figures : sequence
        Figures shown before ``report.figures``.

    Returns
    -------
    Path or None
        The written ``index.html``, or None without ``--html``.
    """
    if html_dir is None:
        return None
    path = stagelab.report.write_report(
        html_dir,
        title=report.title,
        reproductions=report.reproductions,
        results=report.results,
        stages=report.stages,
        figures=[*figures, *report.figures],
        errata_keys=report.errata_keys,
        command=report.command,
        seeds=report.seeds,
        started=report.started,
    )
    console.print(f"wrote {path}")
    return path


def emit(
    payload: Any = None,
    *,
    json_path: Optional[Path] = None,
    plot_path: Optional[Path] = None,
    html_dir: Optional[Path] = None,
    figure: FigureSource = None,
    report: Optional[Report] = None,
    dpi: int = 120,
    plots: Mapping[Path, FigureSource] | None = None,
) -> Any:
    """Write a command's outputs: JSON, then figure(s), then the HTML report.

    Parameters
    ----------
    payload : JSON-able
        The numbers of the run, written to ``json_path`` (atomically, NaN as null).
    json_path, plot_path, html_dir : Path, optional
        The values of ``--json``, ``--plot`` and ``--html``.
    figure : Figure or callable returning a Figure (or None), optional
        The command's figure, drawn only when ``plot_path`` or ``html_dir``
        is given, saved to ``plot_path`` and embedded in the report.
    report : Report, optional
        The report's content; required for ``html_dir`` to write anything.
    dpi : int
        Resolution of the saved figures [dots per inch].
    plots : mapping of Path -> figure source, optional
        Further figure files (drawn and saved whatever ``plot_path`` is).

    Returns
    -------
    Figure or None
        The command's figure when it was drawn.
    """
    if json_path is not None:
        write_json(json_path, payload)
        console.print(f"wrote {json_path}")
    fig = None
    if figure is not None and (plot_path is not None or (html_dir is not None and report is not None)):
        fig = _draw(figure)
    if plot_path is not None and fig is not None:
        save_figure(fig, plot_path, dpi=dpi)
    for path, source in (plots or {}).items():
        extra = _draw(source)
        if extra is not None:
            save_figure(extra, path, dpi=dpi)
    if report is not None:
        write_html(html_dir, report, [fig] if fig is not None else [])
    return fig


def _draw(source: FigureSource) -> Any:
    """The figure of ``source``: called if it is a function, else taken as it is."""
    return source() if callable(source) else source
