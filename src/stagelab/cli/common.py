"""Shared pieces of the command-line interface.

The CLI only parses arguments, calls the public API and prints or writes
results; these helpers keep the commands uniform: ``--set`` overrides,
``--json PATH`` output (written atomically), rich tables, and errors shown
as one clear line with exit code 2.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import math
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Optional

import typer
from rich.console import Console
from rich.markup import escape

from stagelab.config import open_netcdf, read_text_file
from stagelab.errors import StageConfigError, StagelabError
from stagelab.fileio import atomic_write_bytes, check_target
from stagelab.results import Table as ResultTable

__all__ = [
    "console",
    "SetOption",
    "DualSetOption",
    "JsonOption",
    "PlotOption",
    "write_json",
    "atomic_write_bytes",
    "to_jsonable",
    "print_table",
    "handle_errors",
    "check_output_path",
    "unwritable_reason",
    "check_output_dir",
    "option_error",
    "check_input_file",
    "check_name_length",
    "one_line",
    "print_error",
    "error_text",
    "broken_pipe",
    "EXIT_BROKEN_PIPE",
]

def _console(stderr: bool = False) -> Console:
    # Rich falls back to 80 columns when not writing to a terminal (CI logs,
    # redirected output), which squeezes the reproduction tables; use 160 there
    # unless COLUMNS says otherwise.
    probe = Console(stderr=stderr)
    if probe.is_terminal or "COLUMNS" in os.environ:
        return probe
    return Console(stderr=stderr, width=160)


console = _console()
err_console = _console(stderr=True)

#: Exit code when standard output is closed by its reader (``stagelab ... | head``): 128 + SIGPIPE, what a shell
#: reports for a Unix tool stopped by its closed pipe.
EXIT_BROKEN_PIPE = 141


def broken_pipe() -> None:
    """Exit quietly with :data:`EXIT_BROKEN_PIPE`: the reader of standard output has gone (``| head``).

    Standard output is pointed at ``os.devnull`` first, so the interpreter's last flush at exit fails no more.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no file descriptor (an in-process runner's buffer)
        pass
    raise SystemExit(EXIT_BROKEN_PIPE)


console.on_broken_pipe = broken_pipe  # Rich's own handler exits with 1
err_console.on_broken_pipe = broken_pipe

def _set_option(example: str) -> Any:
    return typer.Option(None, "--set", metavar="KEY=VALUE",
                        help=f"Override a stage-file entry, e.g. --set {example} (repeatable; validated like the file).")


#: ``--set`` of the LM-guide commands (the example is a key of every LM-guide stage).
SetOption = _set_option("platform.mass='97.5 kg'")
#: ``--set`` of the dual-stage commands (the example is a key of the [Pechgraber2025] stage).
DualSetOption = _set_option("flexure.k1='47200 N/m'")
JsonOption = typer.Option(None, "--json", help="Write the numbers to this JSON file.", metavar="PATH")
PlotOption = typer.Option(None, "--plot", help="Write the figure to this path (format from the suffix: .png, .pdf, .svg, ...).",
                          metavar="PATH")


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, Paths and dataclasses to JSON types.

    Non-finite floats become ``None`` (JSON has no NaN).
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(dataclasses.asdict(obj))
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "dtype") and hasattr(obj, "tolist"):  # numpy arrays and scalars (numpy stays unimported here)
        return to_jsonable(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | os.PathLike, payload: Any) -> Path:
    """Write ``payload`` as indented JSON to ``path`` atomically."""
    text = json.dumps(to_jsonable(payload), indent=2, sort_keys=False) + "\n"
    return atomic_write_bytes(path, text.encode("utf-8"))


def print_table(title: str, columns: list[str], rows: list[list[Any]], caption: str | None = None,
                units: dict[str, str] | None = None) -> ResultTable:
    """Print a table for people (units in the headers survive rich markup) and return it for the report.

    Parameters
    ----------
    title : str
        Table title.
    columns : list of str
        Column headers, a unit in brackets where the column holds numbers (``"length [mm]"``),
        or a ``unit`` column giving it row by row.
    rows : list of list
        One value per column.
    caption : str, optional
        Shown below the table.
    units : dict of str, optional
        Column -> unit, for headers that do not state it.
    """
    table = ResultTable.from_lists(title, columns, rows, note=caption or "", units=units)
    console.print(table.rich())
    return table


def option_error(exc: StageConfigError, option: str, given: Optional[str] = None) -> StageConfigError:
    """``exc`` keyed to the command-line ``option``, echoing the value as the user typed it.

    A message ending in ``got -5000`` (the value in SI) ends in ``got -5 N*s/mm``
    (``given``) instead; other messages get ``(given as ...)`` appended.
    """
    message = exc.message
    if given is not None and given.strip() not in message:
        message, n = re.subn(r"\bgot [^,;()']+$", lambda _m: f"got {given.strip()}", message)
        if not n:
            message += f" (given as {given.strip()!r})"
    return StageConfigError(message, option)


#: Longest file name and path the file systems stagelab runs on accept [bytes] (NAME_MAX, PATH_MAX of Linux).
NAME_MAX, PATH_MAX = 255, 4096


def check_name_length(path: Optional[Path], option: str) -> None:
    """Raise a StageConfigError naming ``option`` for a path longer than the file system takes (``stat`` would fail)."""
    text = "" if path is None else str(path)
    longest = max((len(part.encode("utf-8", "surrogateescape")) for part in Path(text).parts), default=0)
    if longest > NAME_MAX or len(text.encode("utf-8", "surrogateescape")) > PATH_MAX:
        raise StageConfigError(f"the path is too long ({len(text)} characters, a name of {longest}); a file name "
                               f"has at most {NAME_MAX} bytes and a path {PATH_MAX}", option)


def check_input_file(path: Optional[Path], option: str, what: str = "file") -> None:
    """Fail before any computation if the input ``path`` cannot be read: missing, a directory, empty,
    binary, not UTF-8 (text files) or not netCDF (``.nc``).

    Raises
    ------
    StageConfigError
        Naming the option and what is wrong with the file.
    """
    if path is None:
        return
    check_name_length(path, option)
    p = Path(path)
    try:
        if p.suffix.lower() in (".nc", ".nc4", ".netcdf", ".h5"):
            open_netcdf(p, what).close()
        elif not read_text_file(p, what).strip():
            raise StageConfigError(f"{str(p)!r} is empty; expected a {what}")
    except StageConfigError as exc:
        raise StageConfigError(exc.message, option) from None


def check_output_path(path: Optional[Path], option: str) -> None:
    """Fail before any computation if ``path`` (a ``--json``/``--plot`` target) cannot be a file we write.

    Raises
    ------
    StageConfigError
        Naming the option: the path is a directory, or its nearest existing
        parent is not a writable directory.
    """
    if path is None:
        return
    check_name_length(path, option)
    p = Path(path)
    if p.is_dir():
        raise StageConfigError(f"cannot write {str(p)!r}: it is a directory; expected the path of a file", option)
    try:
        check_target(p)
    except StageConfigError as exc:
        raise StageConfigError(exc.message, option) from None
    problem = unwritable_reason(p.parent if str(p.parent) else Path("."))
    if problem:
        raise StageConfigError(f"cannot write {str(p)!r}: {problem}", option)


def check_output_dir(path: Optional[Path], option: str, *, holds: str = "the files") -> None:
    """Fail before any computation if ``path`` (``--html DIR``, ``--figures DIR``) cannot be a directory we write into.

    ``path`` must be a directory or not exist yet (it is created), under a
    writable parent, and not look like a file name (``report.html``).

    Raises
    ------
    StageConfigError
        Naming the option and what is wrong.
    """
    if path is None:
        return
    check_name_length(path, option)
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise StageConfigError(f"{str(d)!r} is a file; expected a directory for {holds}", option)
    if not d.exists() and d.suffix.lower() in (".html", ".htm", ".png", ".pdf", ".svg", ".json"):
        raise StageConfigError(f"expected a directory for {holds}, got the file name {str(d)!r} "
                               f"(give a directory such as {str(d.with_suffix(''))!r})", option)
    problem = unwritable_reason(d)
    if problem:
        raise StageConfigError(f"cannot write into {str(d)!r}: {problem}", option)


def unwritable_reason(directory: Path) -> Optional[str]:
    """Why no file can be created in ``directory`` (or where it would be created), or None if one can.

    The nearest existing ancestor is probed by creating and removing a file:
    ``os.access`` says yes to root on read-only file systems such as /proc.
    """
    parent = Path(directory)
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return f"{str(parent)!r} is not a directory"
    try:
        fd, probe = tempfile.mkstemp(prefix=".stagelab-probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"{str(parent)!r} is not writable ({exc.strerror})"
    return None


#: Longest run of characters without a space that a message echoes whole; longer ones are cut (a pasted blob).
_LONGEST_WORD = 80
_LONG_WORD = re.compile(r"[^\s'\"]{%d,}" % (_LONGEST_WORD + 1))


def one_line(message: str) -> str:
    """``message`` on one line: line breaks become spaces and a value of over 80 characters is cut.

    A cut value keeps its first 40 characters and says how long it was
    (``'xxxx...' (5000 characters)``), so that a pasted blob cannot bury the
    key and the expectation of the message.
    """
    flat = " ".join(str(message).split())
    return _LONG_WORD.sub(lambda m: f"{m.group(0)[:40]}... ({len(m.group(0))} characters)", flat)


def print_error(message: str) -> None:
    """Print ``error: MESSAGE`` as one line on stderr (rich markup in the message shown as written)."""
    # escape: messages quote pint dimensions ("[length]") and key paths ("blocks[3]") that rich would otherwise
    # read as markup and drop; soft_wrap: one line, never wrapped
    err_console.print(f"[bold red]error:[/] {escape(one_line(message))}", soft_wrap=True, highlight=False)


#: Keys of the API's errors -> the option the command line writes them with, where the names differ.
_CLI_KEYS = {"overrides": "--set", "phase_margin": "--pm"}


def _option_of(key: str) -> Optional[str]:
    """The option of the running command that sets the API parameter ``key`` (``fs`` -> ``--fs``), or None."""
    ctx = _click_context()
    if ctx is None or "." in key or "[" in key or key == "stage":
        return None  # a stage-file key (dotted) or the stage: named as they are
    wanted = _CLI_KEYS.get(key, f"--{key.replace('_', '-')}")
    for param in ctx.command.params:
        opts = getattr(param, "opts", ())
        if getattr(param, "param_type_name", "") == "option" and wanted in opts:
            return wanted
    return None


def _click_context() -> Any:
    """The Click context of the command being run (of the Click Typer uses: recent releases carry their own), or None."""
    package = sys.modules[typer.BadParameter.__module__].__name__.rsplit(".", 1)[0]
    return importlib.import_module(f"{package}.globals").get_current_context(silent=True)


def error_text(exc: StagelabError) -> str:
    """The message of ``exc`` as the command line shows it: keyed to the option the user typed (``fs`` -> ``--fs``)."""
    key = getattr(exc, "key", None)
    if isinstance(exc, StageConfigError) and key:
        option = _option_of(key) or (_CLI_KEYS["overrides"] if key == "overrides" else None)
        if option is not None:
            return f"{option}: {exc.message}"
    return str(exc)


def handle_errors(func: Callable) -> Callable:
    """Decorator: show stagelab errors (and failures to write outputs) as one line and exit with code 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except BrokenPipeError:  # standard output closed by its reader: no error line, as Unix tools
            broken_pipe()
        except OSError as exc:  # writing --json / --plot / --figures: say which file, no traceback
            where = f" {exc.filename!r}" if exc.filename else ""
            print_error(f"cannot write{where}: {exc.strerror or exc}")
            raise typer.Exit(code=2) from None
        except StagelabError as exc:
            print_error(error_text(exc))
            raise typer.Exit(code=2) from None

    return wrapper


def optional_path(value: Optional[Path]) -> Optional[Path]:
    """Normalise an optional path argument."""
    return Path(value) if value is not None else None
