"""Package namespaces whose public names are imported on first use (PEP 562).

A package ``__init__`` states its public names twice, as it would if it
imported them eagerly: in ``__all__``, and as ``from stagelab.x.y import name``
statements, here under ``if TYPE_CHECKING:`` (type checkers, editors and the
API pages read them there). :func:`lazy_exports` turns those statements into
the package's ``__getattr__`` and ``__dir__``::

    if TYPE_CHECKING:
        from stagelab.control.pid import PID

    __all__ = ["PID"]
    __getattr__, __dir__ = lazy_exports(__name__, __all__)

so that ``import stagelab.control`` runs none of its modules,
``from stagelab.control import PID`` imports :mod:`stagelab.control.pid`
alone, and ``dir(stagelab.control)`` (tab completion) lists every public
name before any is loaded. A name, once loaded, is an ordinary attribute of
the package.
"""

from __future__ import annotations

import ast
import importlib
import sys
from typing import Callable, Sequence

__all__ = ["lazy_exports", "deferred_imports"]


def deferred_imports(package: str) -> dict[str, tuple[str, str]]:
    """``{name: (module, attribute)}`` of the ``from ... import`` statements under ``if TYPE_CHECKING:``.

    Parameters
    ----------
    package : str
        Dotted name of an imported package (``"stagelab.control"``).

    Raises
    ------
    ImportError
        If the package's source cannot be read (an install without ``.py`` files).
    """
    module = sys.modules[package]
    source = module.__spec__.loader.get_source(package)
    if source is None:
        raise ImportError(f"{package} names its exports in its source, and its loader returns none", name=package)
    table = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom):
                    table.update({alias.asname or alias.name: (stmt.module, alias.name) for alias in stmt.names})
    return table


def lazy_exports(package: str, names: Sequence[str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``, exporting ``names`` (its ``__all__``) on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : sequence of str
        Its public names, each imported under its ``if TYPE_CHECKING:``.

    Returns
    -------
    tuple of callable
        ``__getattr__(name)``: imports the module a public name comes from,
        keeps the name on the package and returns it (``AttributeError`` for
        any other name, so that ``from package import submodule`` still
        imports the submodule); ``__dir__()``: the public names and whatever
        the package holds already.
    """
    public = frozenset(names)
    table: dict[str, tuple[str, str]] = {}

    def __getattr__(name: str) -> object:
        if name not in public:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        if not table:
            table.update(deferred_imports(package))
        if name not in table:
            raise ImportError(f"{package} lists {name!r} in __all__ but imports it under no TYPE_CHECKING", name=package)
        source, attr = table[name]
        value = getattr(importlib.import_module(source), attr)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(public | set(vars(sys.modules[package])))

    return __getattr__, __dir__
