"""The root command group of ``stagelab``: what every command and group shares.

:class:`StagelabGroup` is the Click class of the root Typer app. Built once
per run with every command below it, it gives all of them:

- usage errors (a value of the wrong type, a missing or unknown option, a bad
  choice, an extra argument) as one line in the style of stagelab's own
  errors, ``error: --fc: expected a number, got 'abc'``, exit code 2;
- ``--version`` and ``-V`` on every command and group;
- help text shown as written: brackets such as ``[deg]``, ``[s]`` or
  ``[[platform.points]]`` are escaped, so Rich does not read them as markup;
- a last resort for an exception that is not a :class:`StagelabError`: one
  line naming it and exit code :data:`EXIT_INTERNAL` (set
  ``STAGELAB_TRACEBACK=1`` to see the traceback).

Exit codes: 0 success, 2 invalid input or a failure to read or write a file
(:data:`EXIT_INPUT`), 3 a fit that failed (``dualstage identify``), 70 an
unexpected internal error (:data:`EXIT_INTERNAL`), 130 interrupted by Ctrl+C
(SIGINT), 141 standard output closed by its reader (``| head``, quietly),
143 terminated (SIGTERM). An interrupted or terminated run leaves no
half-written file: what was finished is kept (a sweep resumes from its
finished chunks with ``--resume``).
"""

from __future__ import annotations

import math
import os
import re
import signal
import sys
import warnings
from typing import Any, Iterator, Optional, Sequence

import typer
from rich.markup import escape
from typer.core import TyperGroup

from stagelab.cli import collection
from stagelab.cli.common import EXIT_BROKEN_PIPE, broken_pipe, err_console, error_text, one_line, print_error
from stagelab.errors import StagelabError, StagelabWarning
from stagelab.units import check_plausible

__all__ = ["StagelabGroup", "EXIT_INPUT", "EXIT_INTERNAL", "walk_commands", "usage_message"]

#: Exit code of invalid input: a usage error, a StagelabError, an unreadable or unwritable file.
EXIT_INPUT = 2
#: Exit code of an unexpected internal error (``EX_SOFTWARE`` of sysexits.h).
EXIT_INTERNAL = 70
#: Exit code after Ctrl+C.
EXIT_INTERRUPTED = 130
#: Exit code after SIGTERM (128 + 15).
EXIT_TERMINATED = 143


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl+C so that the run unwinds (temporary files removed)."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated()


def _stdout_discarded() -> bool:
    """Standard output now goes to ``os.devnull`` (where Rich points it when its reader has gone)."""
    try:
        out, null = os.fstat(sys.stdout.fileno()), os.stat(os.devnull)
    except (OSError, ValueError, AttributeError):
        return False
    return (out.st_dev, out.st_ino) == (null.st_dev, null.st_ino)


def _catch_sigterm() -> None:
    """Turn SIGTERM into :class:`_Terminated` (main thread only; elsewhere the default stays)."""
    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
    except (ValueError, OSError, AttributeError):  # not the main thread, or no SIGTERM on this platform
        pass

#: Click's exceptions and core as Typer uses them (recent Typer releases carry their own copy of Click).
_errors = sys.modules[typer.BadParameter.__module__]
_core = sys.modules[_errors.__name__.rsplit(".", 1)[0] + ".core"]
#: typer's coercion module (typer 0.29 and later build a pydantic adapter per parameter), None before
_coercion = sys.modules.get(typer.__name__ + "._coercion")

_VERSION_FLAGS = {"--version", "-V"}


def walk_commands(command: Any, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    """Every command and group under ``command`` (itself first), with its path of names."""
    yield path, command
    for name, sub in getattr(command, "commands", {}).items():
        yield from walk_commands(sub, (*path, name))


def _escape(text: Optional[str]) -> Optional[str]:
    return None if text is None else escape(text)


def _is_option(param: Any) -> bool:
    return getattr(param, "param_type_name", "") == "option"


def _prepare(command: Any, version: Any) -> None:
    """Escape the help texts of ``command`` and its parameters; give it the ``version`` option; refuse empty values.

    Every parameter, the help option included, gets :class:`_PlainValues` as its coercion. A command
    is prepared once: adopted again, it keeps its help escaped once and each check wrapped once.
    """
    if getattr(command, "_stagelab_prepared", False):
        return
    command._stagelab_prepared = True
    for attr in ("help", "epilog", "short_help"):
        if isinstance(getattr(command, attr, None), str):
            setattr(command, attr, escape(getattr(command, attr)))
    for param in command.params:
        if param is not version and isinstance(getattr(param, "help", None), str):
            param.help = escape(param.help)
        _refuse_empty(param)
        _refuse_repeated_flag(param)
        _defer_coercion(param)
        _flag_without_metavar(param)
    if version is not None and version not in command.params:
        command.params.append(version)
    if not hasattr(command, "commands"):  # a command, not a group: its callback is the command's own work
        _collect_from_its_start(command)
    help_option = command.get_help_option

    def get_help_option(ctx: Any) -> Any:
        option = help_option(ctx)
        if option is not None:
            _defer_coercion(option)
            _flag_without_metavar(option)
        return option

    command.get_help_option = get_help_option


def _collect_from_its_start(command: Any) -> None:
    """Resume garbage collection as ``command`` starts its work (:func:`stagelab.cli.collection.resume`)."""
    invoke = command.invoke

    def invoke_collecting(ctx: Any) -> Any:
        collection.resume()
        return invoke(ctx)

    command.invoke = invoke_collecting


def _refuse_empty(param: Any) -> None:
    """Make ``param`` refuse an empty (or blank) value typed on the command line, and a number that can only be wrong.

    ``--html ''`` would otherwise be the current directory and ``--point ''``
    a point named ''; no option or argument of stagelab takes an empty value.
    A number option (``--fc``, ``--fo``) takes finite numbers of plausible
    magnitude (:func:`stagelab.units.check_plausible`), never ``nan``, ``inf`` or ``1e300``.
    """
    if getattr(param, "is_flag", False) or getattr(param, "count", False) or getattr(param, "_refuses_empty", False):
        return
    process = param.process_value
    number = getattr(getattr(param, "type_descriptor", None), "annotation", None) is float

    def process_value(ctx: Any, value: Any) -> Any:
        given = value if isinstance(value, (tuple, list)) else (value,)
        typed = ctx.get_parameter_source(param.name) == _core.ParameterSource.COMMANDLINE
        if typed and _is_option(param) and not param.multiple:
            _refuse_repeated(ctx, param)
        if typed and any(isinstance(v, str) and not v.strip() for v in given):
            raise _errors.BadParameter("expected a value, got an empty string", ctx=ctx, param=param)
        out = process(ctx, value)
        numbers = (out if isinstance(out, (tuple, list)) else (out,)) if typed and number else ()
        for v, raw in zip(numbers, given):
            if isinstance(v, float) and not math.isfinite(v):
                raise _errors.BadParameter("expected a finite number", ctx=ctx, param=param)
            try:
                check_plausible(v, "1", given=raw)
            except StagelabError as exc:
                raise _errors.BadParameter(str(exc), ctx=ctx, param=param) from None
        return out

    param.process_value = process_value
    param._refuses_empty = True


class _PlainValues:
    """Typer's coercion of one parameter, built when a value needs it.

    Typer checks every value through a pydantic adapter, and importing pydantic
    costs a command a third of a second. A value that is already of the
    parameter's plain type (``str``, ``int``, ``float``, ``bool``: a typed string,
    a default, a flag) or absent passes as it is, as the adapter would pass it.
    A number typed in the plainest spelling (:data:`_TYPED_NUMBER`: digits, a
    point with digits after it, an exponent) to an ``int`` or ``float``
    parameter without bounds is read as the adapter reads it (``int(text)``,
    ``float(text)``). Any other value goes to typer's own coercion, built on
    first use, with its own messages.
    """

    _PLAIN = (str, int, float, bool)

    def __init__(self, descriptor: Any) -> None:
        self._descriptor = descriptor
        self._typer: Any = None

    def coerce(self, value: Any, param: Any, ctx: Any) -> Any:
        annotation = getattr(self._descriptor, "annotation", None)
        if value is None:
            return () if param.multiple or param.nargs == -1 else None
        if annotation in self._PLAIN and param.nargs == 1 and not param.multiple:
            if type(value) is annotation:
                return value
            number = self._typed_number(value, annotation)
            if number is not None:
                return number
        if self._typer is None:
            self._typer = _coercion.build_runtime_param(self._descriptor)
        return self._typer.coerce(value, param=param, ctx=ctx)

    def _typed_number(self, value: Any, annotation: Any) -> int | float | None:
        """``value`` read as ``annotation`` if it is a plainly spelt finite number and the parameter has no bounds."""
        pattern = _TYPED_NUMBER.get(annotation)
        info = getattr(self._descriptor, "parameter_info", None)
        bounded = getattr(info, "min", None) is not None or getattr(info, "max", None) is not None \
            or bool(getattr(info, "clamp", False)) or getattr(info, "parser", None) is not None
        if pattern is None or bounded or type(value) is not str or not pattern.fullmatch(value):
            return None
        number = annotation(value)
        return number if math.isfinite(number) else None


#: Numbers as typed, in the spelling that Python and typer's pydantic adapter read alike, per parameter type.
_TYPED_NUMBER = {int: re.compile(r"[+-]?[1-9][0-9]{0,17}|0"), float: re.compile(r"[+-]?[0-9]+(\.[0-9]+)?([eE][+-]?[0-9]{1,3})?")}


def _defer_coercion(param: Any) -> None:
    """Give ``param`` :class:`_PlainValues` when typer builds its coercion lazily (``_runtime_param`` still None)."""
    descriptor = getattr(param, "type_descriptor", None)
    if _coercion is not None and descriptor is not None and getattr(param, "_runtime_param", False) is None \
            and getattr(descriptor, "file_annotation", None) is None and not getattr(descriptor, "is_choice", False):
        param._runtime_param = _PlainValues(descriptor)


#: The command line being run (set by :meth:`StagelabGroup.main`), to find an option typed twice.
_ARGS: list[str] = []


def _option_words() -> list[str]:
    """The words of the command line before a ``--`` (after it every word is a value)."""
    return _ARGS[:_ARGS.index("--")] if "--" in _ARGS else _ARGS


def _refuse_repeated(ctx: Any, param: Any) -> None:
    """Refuse an option that takes one value typed more than once (Click would keep the last one silently)."""
    words = _option_words()
    values = [v for v in (_option_value(words, i, param.opts) for i in range(len(words))) if v is not None]
    if len(values) > 1:
        shown = ", ".join(repr(v) for v in values)
        raise _errors.BadParameter(f"given {len(values)} times ({shown}); give it once", ctx=ctx, param=param)


def _refuse_repeated_flag(param: Any) -> None:
    """Make a flag (``--quiet``, ``--progress/--no-progress``) refuse being typed more than once, in any spelling."""
    if not (_is_option(param) and getattr(param, "is_flag", False)) or param.is_eager or getattr(param, "count", False) \
            or getattr(param, "_refuses_repeats", False):
        return
    process = param.process_value
    spellings = (*param.opts, *param.secondary_opts)

    def process_value(ctx: Any, value: Any) -> Any:
        if ctx.get_parameter_source(param.name) == _core.ParameterSource.COMMANDLINE:
            typed = [w for w in _option_words() if w in spellings]
            if len(typed) > 1:
                once = " or ".join(o for o in spellings if o.startswith("--")) if param.secondary_opts else "it"
                raise _errors.BadParameter(f"given {len(typed)} times ({', '.join(map(repr, typed))}); give {once} once",
                                           ctx=ctx, param=param)
        return process(ctx, value)

    param.process_value = process_value
    param._refuses_repeats = True


def _no_type_shown(ctx: Any) -> None:
    return None


def _flag_without_metavar(param: Any) -> None:
    """Show a flag (``--version``, ``--help``, ``--progress/--no-progress``) in the help with no type column.

    Typer 0.29 prints the type of every option there, ``<bool>`` for a flag,
    which takes no value; earlier releases, and Click, print none.
    """
    if _is_option(param) and getattr(param, "is_flag", False) and param.metavar is None:
        param.display_type_rich = _no_type_shown


def _option_value(words: Sequence[str], i: int, opts: Sequence[str]) -> Optional[str]:
    """The value typed to one of ``opts`` at ``words[i]`` (``--fc 80`` or ``--fc=80``), or None."""
    word = words[i]
    if word in opts and i + 1 < len(words) and (i == 0 or words[i - 1] not in opts):
        return words[i + 1]
    return next((word[len(o) + 1:] for o in opts if o.startswith("--") and word.startswith(o + "=")), None)


class _RunWarnings:
    """The :class:`StagelabWarning` of one run, shown as ``warning:`` lines once it has run.

    A run that fails on its input shows only its one error line; other
    warnings go where Python sends them.
    """

    def __enter__(self) -> "_RunWarnings":
        self.messages: list[str] = []
        self._show = warnings.showwarning
        self._filters = warnings.catch_warnings()
        self._filters.__enter__()
        warnings.simplefilter("always", StagelabWarning)

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, StagelabWarning):
                text = one_line(str(message))
                if text not in self.messages:
                    self.messages.append(text)
            else:
                self._show(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        return self

    def __exit__(self, *exc: Any) -> None:
        warnings.showwarning = self._show
        self._filters.__exit__(*exc)

    def flush(self) -> None:
        """Print the warnings collected (once each)."""
        for text in self.messages:
            err_console.print(f"[yellow]warning:[/] {escape(text)}", soft_wrap=True, highlight=False)
        self.messages = []


def _param_name(param: Any) -> Optional[str]:
    """How the user writes ``param``: its long option (``--fc``) or its argument name (``STAGE``)."""
    if param is None:
        return None
    if _is_option(param):
        longs = [o for o in param.opts if o.startswith("--")]
        return (longs or list(param.opts))[0]
    return (param.metavar or param.name or "argument").upper()


#: Typer's words for a value of the wrong type -> what stagelab says.
_EXPECTED = {
    "valid number": "a number",
    "valid float": "a number",
    "valid integer": "an integer",
    "valid boolean": "true or false",
}


def _bad_value(exc: Any, args: Sequence[str]) -> str:
    """The message of a bad value: ``expected a number, got 'abc'`` where the type is known."""
    message = " ".join(exc.message.split()).rstrip(".")
    raw = _raw_value(args, getattr(exc.param, "opts", ()))
    low = message.lower()
    for words, expected in _EXPECTED.items():
        if words in low and raw is not None:
            return f"expected {expected}, got {raw!r}"
    bound = re.fullmatch(r"input should be (greater|less) than( or equal to)? (\S+)", low)
    if bound and raw is not None:
        kind = "an integer" if getattr(getattr(exc.param, "type_descriptor", None), "annotation", None) is int else "a number"
        op = {"greater": ">", "less": "<"}[bound.group(1)] + ("=" if bound.group(2) else "")
        return f"expected {kind} {op} {bound.group(3)}, got {raw!r}"
    message = message[:1].lower() + message[1:]
    if raw is not None and repr(raw) not in message and raw not in message:
        message += f" (got {raw!r})"
    return message


def _raw_value(args: Sequence[str], opts: Sequence[str]) -> Optional[str]:
    """The text given to one of ``opts`` on the command line ``args`` (the last one if repeated), or None."""
    for i in range(len(args) - 1, -1, -1):
        word = args[i]
        for opt in opts:
            if word == opt and i + 1 < len(args):
                return args[i + 1]
            if opt.startswith("--") and word.startswith(opt + "="):
                return word[len(opt) + 1:]
    return None


def usage_message(exc: Any, args: Sequence[str] = ()) -> str:
    """One line for a usage error: ``--fc: expected a number, got 'abc' (see stagelab dualstage tune --help)``.

    Parameters
    ----------
    exc : click.UsageError
        The error Typer raised while parsing.
    args : sequence of str
        The command line, to echo a bad value as it was typed.
    """
    ctx = getattr(exc, "ctx", None)
    where = f" (see {ctx.command_path} --help)" if ctx is not None else ""
    param = getattr(exc, "param", None)
    if isinstance(exc, _errors.MissingParameter):
        what = "option" if _is_option(param) else "argument"
        return f"{_param_name(param) or 'argument'}: missing (a required {what}){where}"
    if isinstance(exc, _errors.BadParameter):
        name = _param_name(param) or (exc.param_hint if isinstance(exc.param_hint, str) else None)
        text = _bad_value(exc, args)
        return f"{name}: {text}{where}" if name else f"{text}{where}"
    if isinstance(exc, _errors.NoSuchOption):
        dashed = _dashed_argument(exc.option_name, ctx, args)
        if dashed:
            return f"{dashed}{where}"
        hint = f"; did you mean {', '.join(exc.possibilities)}?" if exc.possibilities else ""
        return f"{exc.option_name}: no such option{hint}{where}"
    text = " ".join(exc.message.split()).rstrip(".")
    if isinstance(exc, _errors.BadOptionUsage):
        text = "expects a value, none given" if "requires an argument" in text else text[:1].lower() + text[1:]
        return f"{exc.option_name}: {text}{where}"
    extra = re.fullmatch(r"Got unexpected extra arguments?(?:\(s\))? \((.*)\)", text)
    if extra:
        words = extra.group(1).split()
        text = f"unexpected extra argument{'s' if len(words) > 1 else ''} {', '.join(map(repr, words))}"
    return f"{text[:1].lower() + text[1:]}{where}"


def _dashed_argument(option: str, ctx: Any, args: Sequence[str]) -> Optional[str]:
    """The message for a positional value starting with '-' (``-1``) that Click read as an option, or None."""
    word = next((a for a in args if a.startswith(option) and re.fullmatch(r"-\.?\d\S*", a)), None)
    if ctx is None or word is None:
        return None
    names = [_param_name(p) for p in ctx.command.params if not _is_option(p)]
    if not names:
        return None
    return (f"{'/'.join(names)}: {word!r} starts with '-' and was read as an option; to pass it as "
            f"{names[0]}, put -- before it ({ctx.command_path} -- {word})")


def _fail(message: str, code: int) -> None:
    print_error(message)
    sys.exit(code)


def _unexpected(exc: BaseException) -> None:
    """The last resort: one line naming the exception, exit code 70 (traceback with STAGELAB_TRACEBACK=1)."""
    if os.environ.get("STAGELAB_TRACEBACK"):
        raise exc
    if isinstance(exc, MemoryError):
        _fail("out of memory; make the problem smaller (fewer grid cells, samples or designs)", EXIT_INPUT)
    text = " ".join(str(exc).split()) or "no message"
    _fail(f"internal error ({type(exc).__name__}: {text}); this is a bug in stagelab, please report it "
          "(STAGELAB_TRACEBACK=1 shows the traceback)", EXIT_INTERNAL)


class StagelabGroup(TyperGroup):
    """Click group of the ``stagelab`` root app (see the module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._version = next((p for p in self.params if _VERSION_FLAGS & set(getattr(p, "opts", ()))), None)
        self.adopt(self)

    def adopt(self, command: Any) -> None:
        """Give ``command`` and everything under it what the group's commands share (help as written, ``--version``).

        Commands imported after the group was built (:mod:`stagelab.cli.lazy`) are adopted when they are added.
        """
        for _path, sub in walk_commands(command):
            _prepare(sub, self._version)

    def main(self, args: Optional[Sequence[str]] = None, prog_name: Optional[str] = None,
             complete_var: Optional[str] = None, standalone_mode: bool = True, windows_expand_args: bool = True,
             **extra: Any) -> Any:
        """Run the command line; every failure ends in one ``error:`` line and its exit code."""
        args = list(sys.argv[1:] if args is None else args)
        _ARGS[:] = args
        if standalone_mode:
            _catch_sigterm()
        with _RunWarnings() as run:
            try:
                return self._run(run, args, prog_name, standalone_mode, extra)
            except SystemExit as exc:
                if exc.code == 1 and _stdout_discarded():  # Rich's own broken-pipe exit (help text into | head)
                    raise SystemExit(EXIT_BROKEN_PIPE) from None
                if exc.code not in (EXIT_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_BROKEN_PIPE):
                    run.flush()
                raise

    def _run(self, run: _RunWarnings, args: list, prog_name: Optional[str], standalone_mode: bool, extra: dict) -> Any:
        """:meth:`main` inside its warnings collector: every failure ends in one ``error:`` line and its exit code."""
        try:
            with self.make_context(prog_name or "stagelab", list(args), **extra) as ctx:
                rv = self.invoke(ctx)
                if not standalone_mode:
                    run.flush()
                    return rv
                ctx.exit()
        except typer.Exit as exc:
            if standalone_mode:
                sys.exit(exc.exit_code)
            if exc.exit_code != EXIT_INPUT:
                run.flush()
            return exc.exit_code
        except (EOFError, KeyboardInterrupt, typer.Abort) as exc:
            stopped = "terminated (SIGTERM)" if isinstance(exc, _Terminated) else "interrupted"
            kept = getattr(exc, "note", "") or "no file is left half-written"
            _fail(f"{stopped}; {kept}", EXIT_TERMINATED if isinstance(exc, _Terminated) else EXIT_INTERRUPTED)
        except BrokenPipeError:  # standard output closed by its reader (| head): quietly, as Unix tools
            broken_pipe()
        except _errors.NoArgsIsHelpError:
            sys.exit(EXIT_INPUT)  # the help was printed while the error was made
        except _errors.UsageError as exc:
            if not standalone_mode:
                raise
            _fail(usage_message(exc, args), EXIT_INPUT)
        except _errors.ClickException as exc:
            if not standalone_mode:
                raise
            _fail(exc.format_message(), EXIT_INPUT)
        except StagelabError as exc:
            _fail(error_text(exc), EXIT_INPUT)
        except Exception as exc:  # the last resort: never a traceback
            _unexpected(exc)
        return None
