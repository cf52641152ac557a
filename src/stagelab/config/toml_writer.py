"""Write stage files (TOML) from nested mappings: one writer for every stage kind.

The writer keeps the keys and their order, writes

- quantities as unit strings with the number in shortest round-trip form
  (``"47213.18734 N/m"``: ``repr`` of the SI float, read back bit for bit),
  see :func:`quantity`;
- provenance tables inline, ``k1 = {value = "47213.2 N/m", source = "identified", note = "..."}``
  (any mapping whose keys are among ``value, source, note`` and include ``value``),
  see :func:`tagged`;
- other mappings as ``[tables]`` and lists of mappings as ``[[arrays.of.tables]]``
  (nested to any depth), with a blank line before each table header;
- booleans, integers, floats (``repr``), strings (escaped) and lists of them inline.

A ``header`` of ``#`` lines can be written at the top.

:func:`update` writes a changed copy of a file that was read instead: its
keys, order, comments and units are kept (tomlkit), only the changed values
are rewritten, each in the unit the file wrote it in and tagged with its new
provenance (``designed``, ``identified``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from stagelab.errors import StageConfigError
from stagelab.units import to_unit

__all__ = ["quantity", "tagged", "dumps", "number_text", "Quantity", "DELETE", "APPEND", "update", "parse", "formatted"]

_TAG_KEYS = frozenset({"value", "source", "note"})
_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r"}


def quantity(value: float, unit: str) -> str:
    """``"<value> <unit>"`` with the SI float in shortest round-trip form (``repr``), e.g. ``"0.012 m"``.

    Parameters
    ----------
    value : float
        The number [unit].
    unit : str
        Its unit (``"N/m"``; ``""`` or ``"1"`` for a plain number, written without a unit).

    Raises
    ------
    StageConfigError
        If ``value`` is not a finite number.
    """
    v = float(value)
    if not math.isfinite(v):
        raise StageConfigError(f"expected a finite number to write in {unit or 'a stage file'}, received {value!r}")
    return repr(v) if unit in ("", "1") else f"{v!r} {unit}"


def tagged(value: Any, source: str, note: str = "") -> dict[str, Any]:
    """A provenance table ``{value = ..., source = ..., note = ...}`` (``note`` left out when empty)."""
    out: dict[str, Any] = {"value": value, "source": str(source)}
    if note:
        out["note"] = str(note)
    return out


def _string(text: str) -> str:
    return '"' + "".join(_ESCAPES.get(c, c) for c in str(text)) + '"'


def _key(k: str) -> str:
    k = str(k)
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return _string(k)


def _is_tag_table(v: Any) -> bool:
    return isinstance(v, Mapping) and "value" in v and set(v) <= _TAG_KEYS


def _is_table_array(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, Mapping) for x in v)


def _value(v: Any, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x, where) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_value(x, where)}" for k, x in v.items()) + "}"
    if hasattr(v, "item"):  # numpy scalars
        return _value(v.item(), where)
    raise StageConfigError(f"cannot write {v!r} to TOML (at {where or 'the top level'}); expected a number, "
                           "string, boolean, list or table", where)


def _table(data: Mapping[str, Any], prefix: str) -> list[str]:
    lines: list[str] = []
    nested: list[tuple[str, Any]] = []
    for k, v in data.items():
        where = f"{prefix}.{k}" if prefix else str(k)
        if (isinstance(v, Mapping) and not _is_tag_table(v)) or _is_table_array(v):
            nested.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v, where)}")
    for k, v in nested:
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, Mapping):
            lines += ["", f"[{name}]", *_table(v, name)]
        else:
            for item in v:
                lines += ["", f"[[{name}]]", *_table(item, name)]
    return lines


def dumps(data: Mapping[str, Any], header: Sequence[str] = ()) -> str:
    """The TOML text of ``data`` (see the module docstring), ``header`` as ``#`` lines at the top.

    Parameters
    ----------
    data : mapping
        Keys to values: numbers, strings, booleans, lists, provenance tables
        (:func:`tagged`), tables (mappings) and arrays of tables (lists of mappings).
    header : sequence of str
        Comment lines written first.

    Returns
    -------
    str
        Ends with a newline.

    Raises
    ------
    StageConfigError
        For a value TOML cannot hold, naming its key.
    """
    lines = [f"# {h}" if h else "#" for h in header]
    body = _table(data, "")
    while body and body[0] == "":
        body.pop(0)
    return "\n".join(lines + body) + "\n"


# ---------------------------------------------------------------------------
# changing a file that was read, keeping what the user wrote
# ---------------------------------------------------------------------------
#: A change that removes its key.
DELETE = object()
#: The last path element of a change that appends a table to an array of tables.
APPEND = "+"

_NUMBER_THEN_UNIT = re.compile(r"^\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*(.*?)\s*$")


@dataclass(frozen=True)
class Quantity:
    """A new value for a stage file: the number [``si_unit``], written in the unit the file used (else ``unit``)."""

    value: float
    si_unit: str
    unit: str = ""


def number_text(value: float) -> str:
    """Shortest round-trip text of ``value`` after removing conversion noise (15 digits): ``4.9999999999999996`` -> ``5``."""
    v = float(value)
    if not math.isfinite(v):
        raise StageConfigError(f"expected a finite number to write, received {value!r}")
    text = repr(float(f"{v:.15g}"))
    return text[:-2] if text.endswith(".0") else text


def _written_unit(old: Any) -> str | None:
    """The unit a stage file wrote a value in (``"17.8 kg"`` -> kg, ``0.8`` -> '' bare), None if not a quantity."""
    if isinstance(old, Mapping) and "value" in old:
        old = old["value"]
    if isinstance(old, bool):
        return None
    if isinstance(old, (int, float)):
        return ""
    m = _NUMBER_THEN_UNIT.match(str(old)) if isinstance(old, str) else None
    return m.group(1) if m else None


def formatted(new: Any, old: Any) -> Any:
    """``new`` as the file writes it: a :class:`Quantity` in the unit of ``old`` (the value it replaces, or None).

    ``old`` ``"17.8 kg"`` gives kg, a bare number gives a bare number; without
    an old value the quantity's own ``unit`` is used. Anything that is not a
    :class:`Quantity` is returned as it is.
    """
    if not isinstance(new, Quantity):
        return new
    unit = _written_unit(old)
    if unit is None:
        unit = new.unit or new.si_unit
    if unit == "":
        return float(number_text(new.value)) if new.si_unit in ("", "1") else number_text(new.value)
    shown = new.value if unit == new.si_unit else to_unit(new.value, new.si_unit, unit)
    return f"{number_text(shown)} {unit}"


def _tomlkit():
    """The tomlkit module, imported on first use: commands that edit no TOML file never load it."""
    import tomlkit  # tomlkit takes ~0.15 s to import: loaded when a file is edited or parsed
    return tomlkit


def _parent(doc: Any, path: Sequence[Any]) -> Any:
    """The table (or array of tables) holding the last key of ``path``; an array appended to is created."""
    node = doc
    try:
        for i, part in enumerate(path[:-1]):
            if path[-1] == APPEND and i == len(path) - 2 and part not in node:
                node[part] = _tomlkit().aot()
            node = node[part]
    except (KeyError, IndexError):
        where = ".".join(map(str, path))
        raise StageConfigError(f"cannot change {where}: the file has no such table", where) from None
    return node


def _set(parent: Any, key: Any, new: Any, source: str, note: str) -> None:
    old = parent[key] if (isinstance(key, int) or key in parent) else None
    value = formatted(new, old)
    if not note and old is not None:  # the provenance the value had, kept in the note
        was = old.get("value") if isinstance(old, Mapping) else old
        note = f"was {was}" + (f" ({old['source']})" if isinstance(old, Mapping) and old.get("source") else "")
    if isinstance(old, Mapping) and "value" in old:
        old["value"] = value
        old["source"] = source
        old["note"] = note
        return
    parent[key] = _inline(tagged(value, source, note))


def _inline(mapping: Mapping[str, Any]) -> Any:
    """``{value = ..., source = ...}`` on one line, as the stage files write provenance."""
    table = _tomlkit().inline_table()
    table.update(mapping)
    return table


def update(text: str, changes: Mapping[tuple, Any], *, source: str, notes: Mapping[tuple, str] | None = None,
           header: Sequence[str] = (), plain: Sequence[tuple] = ()) -> str:
    """A changed copy of the stage-file ``text``: keys, order, comments and units kept.

    Parameters
    ----------
    text : str
        The file as read.
    changes : mapping of path -> value
        A path is a tuple of keys and array indices (``("platform", "point_masses", 0, "mass")``);
        a value is a :class:`Quantity` (written in the unit the file used), any
        TOML value, or :data:`DELETE`. A path ending in :data:`APPEND` appends
        its mapping to that array of tables (created if missing).
    source : str
        Provenance tag of every changed quantity (``"designed"``).
    notes : mapping of path -> str, optional
        The note of a changed value (default: ``"was <old value> (<old source>)"``).
    header : sequence of str
        Comment lines written above the file's own.
    plain : sequence of path
        Changes written as they are, without a provenance table (names, guide models, flags).

    Returns
    -------
    str
    """
    doc = _tomlkit().parse(text)
    notes = notes or {}
    for path, new in changes.items():
        key = path[-1]
        parent = _parent(doc, path)
        if key == APPEND:
            parent.append(_tomlkit().table())
            for k, v in new.items():
                parent[-1][k] = _inline(v) if isinstance(v, Mapping) else v
        elif new is DELETE:
            if key in parent:
                del parent[key]
        elif path in plain or isinstance(new, (bool, str)):
            item = _tomlkit().item(new)
            if key not in ("name", "description"):
                item.comment(source)  # a choice (a guide model, a flag) cannot carry a provenance table
            parent[key] = item
        else:
            _set(parent, key, new, source, notes.get(path, ""))
    body = _tomlkit().dumps(doc)
    lines = [f"# {h}" if h else "#" for h in header]
    return "\n".join(lines + [body]) if lines else body


def parse(text: str) -> dict[str, Any]:
    """The plain data of TOML ``text`` (what a stage loader reads), for checking a written file."""
    return _tomlkit().parse(text).unwrap()
