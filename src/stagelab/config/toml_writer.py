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

Comments of a file that was read are not kept (TOML readers drop them); a
``header`` of ``#`` lines can be written at the top.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from stagelab.errors import StageConfigError

__all__ = ["quantity", "tagged", "dumps"]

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
