"""Pieces every page of the app shares: error lines, the CLI-command pane, number formatting, jobs.

Nothing here computes a model: the pages call the library and show what it
returns. Errors are shown as the command line shows them (``error: KEY:
MESSAGE``), next to the control whose value caused them.
"""

from __future__ import annotations

import math
import shlex
import tempfile
import threading
import time
import traceback
from html import escape
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import panel as pn

from stagelab.config import bundled_stages, load_stage
from stagelab.errors import StagelabError
from stagelab.fileio import atomic_write_bytes

__all__ = [
    "error_line",
    "fmt",
    "ErrorBoard",
    "ErrorPane",
    "cli_text",
    "cli_number",
    "CommandPane",
    "page_layout",
    "Job",
    "upload_to_file",
    "bundled_of_kind",
    "stage_select",
    "html_table",
    "Debounced",
]


def error_line(exc: BaseException) -> str:
    """The one-line message the CLI prints for ``exc`` (``error: KEY: MESSAGE``).

    A :class:`~stagelab.errors.StagelabError` reads exactly as on the command
    line; any other exception (a failure the library did not foresee) is
    named by its type so that it can be reported.
    """
    if isinstance(exc, StagelabError):
        text = str(exc)
    elif isinstance(exc, OSError):
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        text = f"cannot read or write{where}: {exc.strerror or exc}"
    else:  # as the command line reports a failure it did not foresee
        text = f"internal error ({type(exc).__name__}: {exc}); this is a bug in stagelab, please report it"
    return "error: " + " ".join(text.split())  # one line, as the CLI prints it


def fmt(value: Any) -> str:
    """A number as the CLI tables print it: 4 significant digits, ``-`` for None or non-finite."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else "-"
    return str(value)


class ErrorPane(pn.pane.HTML):
    """One error line, shown verbatim (no Markdown: quotes and brackets stay as the CLI prints them)."""

    def __init__(self, **params: Any) -> None:
        params.setdefault("visible", False)
        params.setdefault("margin", (0, 10))
        params.setdefault("sizing_mode", "stretch_width")
        params.setdefault("css_classes", ["stagelab-error"])
        super().__init__("", **params)
        self.text = ""

    def show(self, line: str) -> None:
        """Show ``line`` (hide the pane if empty)."""
        self.text = line
        self.object = (f'<div style="color:#842029;background:#f8d7da;border:1px solid #f5c2c7;border-radius:4px;'
                       f'padding:3px 8px;font-family:monospace;font-size:12px">{escape(line)}</div>') if line else ""
        self.visible = bool(line)


class ErrorBoard:
    """Error panes, one beside each control and one for the page.

    Parameters
    ----------
    keys : mapping of str to str
        Error key (the ``key`` of a :class:`~stagelab.errors.StageConfigError`,
        e.g. ``"--fo"`` or ``"fo"``) -> name of the control that shows it.
    controls : iterable of str
        Names of the controls that get a pane.
    """

    def __init__(self, keys: Mapping[str, str], controls: Iterable[str]) -> None:
        self.keys = dict(keys)
        self.panes = {name: ErrorPane() for name in controls}
        self.page = ErrorPane()
        self.last: str | None = None

    def control_for(self, exc: BaseException, default: str | None = None) -> str | None:
        """Name of the control an error belongs to (``default`` when its key names none)."""
        key = getattr(exc, "key", None)
        if key is not None:
            if key in self.keys:
                return self.keys[key]
            head = str(key).split(".")[0].split("[")[0]
            if head in self.keys:
                return self.keys[head]
        return default

    def show(self, exc: BaseException, control: str | None = None, folder: str | Path | None = None,
             fallback: str | None = None) -> str:
        """Show ``exc`` beside ``control`` (or the control its key names, else ``fallback``, else on the page).

        ``folder``: the private folder of an uploaded file, left out of the message
        (which then names the file as the user gave it, as the CLI would);
        ``fallback``: the control just changed, for an error whose key names no control.
        Returns the line shown.
        """
        line = error_line(exc)
        if folder is not None:
            line = line.replace(f"{Path(folder)}/", "").replace(str(Path(folder)), "")
        self.clear()
        name = control if control in self.panes else self.control_for(exc, fallback)
        pane = self.panes.get(name, self.page) if name else self.page
        pane.show(line)
        self.last = line
        return line

    def clear(self) -> None:
        """Hide every error pane."""
        for pane in (*self.panes.values(), self.page):
            if pane.visible:
                pane.show("")
        self.last = None

    def beside(self, name: str, widget: Any) -> pn.Column:
        """``widget`` with its error pane below it."""
        return pn.Column(widget, self.panes[name], margin=0)


def cli_text(*commands: Sequence[str], notes: Sequence[str] = ()) -> str:
    """Shell lines (quoted with :func:`shlex.join`) for the equivalent CLI commands, with ``#`` notes."""
    lines = [shlex.join([str(a) for a in cmd]) for cmd in commands]
    lines += [f"# {n}" for n in notes]
    return "\n".join(lines)


def cli_number(value: float) -> str:
    """A number for a command line: short (``0.7``, ``4e+04``) where that reads back exactly, else in full."""
    short = f"{float(value):g}"
    return short if float(short) == float(value) else repr(float(value))


class CommandPane:
    """A text pane showing the CLI command(s) that repeat what is on screen."""

    def __init__(self) -> None:
        self.pane = pn.pane.Markdown("", sizing_mode="stretch_width", css_classes=["stagelab-cli"], margin=(0, 10))
        self.text = ""

    def set(self, text: str) -> None:
        """Show ``text`` (shell lines) as a code block."""
        self.text = text
        self.pane.object = f"**Equivalent command line**\n\n```bash\n{text}\n```"


def page_layout(controls: pn.Column, results: pn.Column, cli: CommandPane, title: str) -> pn.Column:
    """A page as every page lays it out: ``controls`` beside ``results``, the command pane beneath."""
    return pn.Column(pn.Row(controls, results, sizing_mode="stretch_width"), cli.pane, sizing_mode="stretch_width",
                     name=title)


def html_table(rows: Sequence[Sequence[Any]], header: Sequence[str], keys: Sequence[str | None] | None = None,
               key_column: int = 1) -> str:
    """An HTML table; cell values are formatted with :func:`fmt`.

    ``keys[i]`` tags the cell ``key_column`` of row ``i`` with ``data-key`` so
    that a test or a script can read it.
    """

    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = []
    for i, row in enumerate(rows):
        key = keys[i] if keys is not None and i < len(keys) else None
        cells = []
        for j, v in enumerate(row):
            attr = f' data-key="{escape(key)}"' if key and j == key_column else ""
            cells.append(f"<td{attr}>{escape(fmt(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return (
        '<table class="stagelab-table" style="border-collapse:collapse;font-size:13px">'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
        "<style>.stagelab-table td,.stagelab-table th{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right}"
        ".stagelab-table td:first-child,.stagelab-table th:first-child{text-align:left}</style>"
    )


def _in_server() -> bool:
    doc = pn.state.curdoc
    return doc is not None and getattr(doc, "session_context", None) is not None


class Debounced:
    """``func`` run once the controls have been still for ``delay_ms`` (at once without a server).

    For what follows the numbers (figures, maps): a burst of changes updates
    the numbers each time and these once, after the last change.

    Parameters
    ----------
    func : callable
        What to run (on the page's event loop).
    delay_ms : int
        Quiet time after the last call [ms].
    """

    def __init__(self, func: Callable[[], None], delay_ms: int = 300) -> None:
        self.func = func
        self.delay_ms = int(delay_ms)
        self._doc = None
        self._handle = None

    def __call__(self) -> None:
        if not _in_server():
            self.func()
            return
        self._doc = pn.state.curdoc
        self.cancel()
        self._handle = self._doc.add_timeout_callback(self._run, self.delay_ms)

    def cancel(self) -> None:
        """Drop the pending run, if any."""
        if self._handle is not None and self._doc is not None:
            try:
                self._doc.remove_timeout_callback(self._handle)
            except ValueError:  # it ran already
                pass
        self._handle = None

    def _run(self) -> None:
        self._handle = None
        self.func()


class Job:
    """A long computation run off the server's event loop, with a progress indicator.

    ``start(work, done, failed)`` runs ``work()`` in a thread and then, on the
    event loop of the page, ``done(result)`` or ``failed(exception)``; a result
    of None says that the work was dropped for a newer change. Without
    a server (unit tests) everything runs at once in the caller's thread.
    """

    def __init__(self, label: str) -> None:
        self.progress = pn.indicators.Progress(active=False, value=-1, visible=False, width=200, margin=(8, 10))
        self.status = pn.pane.Markdown("", margin=(0, 10))
        self.label = label
        self.running = False
        self.elapsed_s: float | None = None
        self._thread: threading.Thread | None = None
        self._pending: tuple | None = None

    @property
    def panel(self) -> pn.Row:
        """Progress bar and status text."""
        return pn.Row(self.progress, self.status, margin=0)

    def _begin(self) -> None:
        self.running = True
        self.progress.visible = True
        self.progress.active = True
        self.status.object = f"{self.label} ..."

    def _end(self, started: float, ok: bool, dropped: bool = False) -> None:
        self.running = False
        self.elapsed_s = time.perf_counter() - started
        self.progress.active = False
        self.progress.visible = False
        outcome = "dropped for a newer change" if dropped else "done" if ok else "failed"
        self.status.object = f"{self.label}: {outcome} in {self.elapsed_s:.1f} s"

    def request(self, work: Callable[[], Any], done: Callable[[Any], None],
                failed: Callable[[BaseException], None]) -> None:
        """:meth:`start` now, or once the running computation ends (only the latest request is kept).

        For results that follow the controls (maps, tables): a burst of changes
        runs at most two computations, the last one with the latest values.
        """
        if self.running:
            self._pending = (work, done, failed)
            return
        self.start(work, done, failed)

    def start(self, work: Callable[[], Any], done: Callable[[Any], None], failed: Callable[[BaseException], None]) -> None:
        """Run ``work`` (see the class docstring); a second start while running is ignored."""
        if self.running:
            return
        self._begin()
        started = time.perf_counter()

        def finish(result: Any = None, exc: BaseException | None = None) -> None:
            try:
                if exc is None:
                    done(result)
                else:
                    failed(exc)
            except Exception as inner:  # the page must survive its own display code
                failed(inner)
            finally:
                self._end(started, exc is None, exc is None and result is None)
                pending, self._pending = self._pending, None
                if pending is not None:
                    self.start(*pending)

        if not _in_server():
            try:
                result = work()
            except Exception as exc:
                finish(exc=exc)
            else:
                finish(result)
            return
        doc = pn.state.curdoc

        def post(callback: Callable[[], None]) -> None:
            try:
                doc.add_next_tick_callback(callback)
            except Exception:  # the browser session has closed meanwhile: nobody to show the result to
                pass

        def target() -> None:
            try:
                result = work()
            except Exception as exc:  # shown in the page; the server keeps running
                traceback.print_exc()
                post(lambda exc=exc: finish(exc=exc))
            else:
                post(lambda: finish(result))

        self._thread = threading.Thread(target=target, name=f"stagelab-app-{self.label}", daemon=True)
        self._thread.start()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the thread of the last start (tests)."""
        if self._thread is not None:
            self._thread.join(timeout)

    def hide_progress(self) -> "Job":
        """Show only the status text, no bar (computations that follow the controls)."""
        self.progress.width = 60
        return self


def bundled_of_kind(kind: str) -> list[str]:
    """Names of the bundled stages of ``kind`` (``"lmstage"``, ``"dualstage"``)."""
    return [name for name in bundled_stages() if load_stage(name).kind == kind]


def stage_select(kind: str, first: str | None) -> pn.widgets.Select:
    """The ``stage`` control of a page: the bundled stages of ``kind``, starting at ``first`` (default the first)."""
    names = bundled_of_kind(kind)
    first = first or names[0]
    return pn.widgets.Select(name="stage", options=names if first in names else [first, *names], value=first,
                             width=200)


def upload_to_file(data: bytes, filename: str, folder: str | None = None) -> Path:
    """Write an uploaded file under a private temporary folder, keeping its name (and so its suffix).

    The library reads files by path; the name is kept because the stage name and
    the format (``.csv``, ``.nc``, ``.toml``) come from it.
    """
    name = Path(filename or "upload").name or "upload"
    where = Path(folder) if folder else Path(tempfile.mkdtemp(prefix="stagelab-app-"))
    return atomic_write_bytes(where / name, data)
