"""Command groups whose commands are imported only when they run.

``stagelab --help`` lists every command, but a command's module (and what it
imports: scipy.signal, the dual-stage model, the web app, ...) is imported only
when that command is invoked or its own ``--help`` is asked for. The group
holds a placeholder per command carrying the one-line help shown in the
listing; resolving a command name replaces the placeholder by the real command,
built by the module's ``register(app)`` on a scratch Typer app.
"""

from __future__ import annotations

import importlib
from typing import Mapping

import typer
import typer.main
from typer.core import TyperCommand, TyperGroup

__all__ = ["LazyCommand", "lazy_group", "load_command"]


class LazyCommand(TyperCommand):
    """Placeholder of a command not imported yet: its name, module and one-line help."""

    def __init__(self, name: str, module: str, help: str) -> None:
        super().__init__(name, help=help)
        self.module = module


def load_command(name: str, module: str) -> TyperCommand | TyperGroup:
    """The click command ``name`` as ``module.register(app)`` adds it to a Typer app.

    Raises
    ------
    RuntimeError
        If the module registers no command of that name (the command table
        and the module disagree).
    """
    scratch = typer.Typer()
    importlib.import_module(module).register(scratch)
    group = typer.main.get_group(scratch)
    if name not in group.commands:
        raise RuntimeError(f"{module}.register() adds no command {name!r}; it adds {sorted(group.commands)}")
    return group.commands[name]


def lazy_group(commands: Mapping[str, tuple[str, str]], base: type[TyperGroup] = TyperGroup) -> type[TyperGroup]:
    """A group class listing ``commands`` (``{name: (module, one-line help)}``) and importing each on use.

    Pass it as ``typer.Typer(cls=lazy_group(...))``. Commands registered on the
    Typer app itself come first in the listing, then ``commands`` in order. A
    ``base`` with an ``adopt(command)`` method (:class:`stagelab.cli.group.StagelabGroup`)
    adopts each placeholder and each command once it is imported; a group below
    such a root (``stagelab dualstage``) has each command it imports adopted by
    the root of the running command line.
    """

    class LazyGroup(base):
        def __init__(self, **attrs) -> None:
            super().__init__(**attrs)
            for name, (module, text) in commands.items():
                if name not in self.commands:
                    self.commands[name] = LazyCommand(name, module, text)
                    self._adopt(self.commands[name])

        def _adopt(self, command: TyperCommand | TyperGroup, ctx: typer.Context | None = None) -> None:
            owner = self if ctx is None else ctx.find_root().command
            if hasattr(owner, "adopt"):
                owner.adopt(command)

        def resolve_command(self, ctx: typer.Context, args: list[str]):
            cmd = self.commands.get(args[0]) if args else None
            if isinstance(cmd, LazyCommand):
                self.commands[cmd.name] = load_command(cmd.name, cmd.module)
                self._adopt(self.commands[cmd.name], ctx)
            return super().resolve_command(ctx, args)

    return LazyGroup
