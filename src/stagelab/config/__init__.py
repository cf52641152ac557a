"""Stage files: TOML documents -> validated SI parameters.

A stage file is a TOML document with a top-level ``kind`` (``"lmstage"`` or
``"dualstage"``) that tells which system reads it. Quantities are strings
with units (``"250 kN/mm"``) or bare SI numbers, optionally with provenance::

    k1 = {value = "250 kN/mm", source = "paper", note = "Table 1"}

Bundled stages live in ``stagelab/data/stages/NAME.toml`` and are addressed
by ``NAME``. Overrides (``--set dotted.key=VALUE`` on the CLI) are applied to
the document before validation, so they are validated like the file itself.

Every error is a :class:`~stagelab.errors.StageConfigError` naming the key
path, the value received and what was expected, raised before any work.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Sequence

from stagelab.errors import StageConfigError
from stagelab.units import expected_text, parse_quantity

__all__ = [
    "PROVENANCE",
    "StageDocument",
    "Reader",
    "bundled_stages",
    "load_stage",
    "apply_overrides",
    "stage_text",
]

#: Allowed provenance tags of a quantity.
PROVENANCE = ("paper", "assumed", "calibrated", "identified", "derived", "override")

_MISSING = object()
_KEY_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def bundled_stages() -> dict[str, Path]:
    """Return the bundled stage files by name.

    Returns
    -------
    dict of str to Path
        ``{"cho2022-no1": Path(...), ...}``, sorted by name.
    """
    root = resources.files("stagelab") / "data" / "stages"
    out = {}
    if not root.is_dir():
        return out
    for entry in root.iterdir():
        if entry.name.endswith(".toml"):
            out[entry.name[: -len(".toml")]] = Path(str(entry))
    return dict(sorted(out.items()))


def stage_text(name: str) -> str:
    """Return the text of a bundled stage file (to copy as a template)."""
    return _resolve(name).read_text(encoding="utf-8")


def _resolve(stage: str | Path) -> Path:
    bundled = bundled_stages()
    text = str(stage)
    if isinstance(stage, str) and text in bundled:
        return bundled[text]
    path = Path(stage)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise StageConfigError(f"stage file {str(path)!r} does not exist")
        return path
    names = ", ".join(bundled) or "(none)"
    raise StageConfigError(f"unknown stage {text!r}; bundled: {names}; or give the path of a .toml file")


@dataclass(frozen=True)
class StageDocument:
    """A parsed (not yet validated) stage file.

    Attributes
    ----------
    name : str
        The stage name (bundled name, the file's ``name`` key, or its stem).
    kind : str
        Which system reads it: ``"lmstage"`` or ``"dualstage"``.
    data : dict
        The TOML content after overrides.
    source : Path or None
        Where it was read from.
    overrides : tuple of str
        The ``dotted.key=VALUE`` overrides applied.
    """

    name: str
    kind: str
    data: dict
    source: Path | None = None
    overrides: tuple[str, ...] = ()

    def reader(self) -> "Reader":
        """A :class:`Reader` on the document root."""
        return Reader(self.data)

    def require_kind(self, kind: str) -> None:
        """Raise if this document is not of ``kind``."""
        if self.kind != kind:
            raise StageConfigError(
                f"stage {self.name!r} is of kind {self.kind!r}, but a {kind!r} stage is needed here",
                "kind",
            )


def load_stage(stage: str | Path | StageDocument, overrides: Sequence[str] = ()) -> StageDocument:
    """Read a bundled stage by name, or a TOML file by path, and apply overrides.

    Parameters
    ----------
    stage : str, Path or StageDocument
        Bundled stage name (see :func:`bundled_stages`) or path of a TOML file.
    overrides : sequence of str
        ``"dotted.key=VALUE"`` strings; VALUE is read as TOML (``3``, ``"5 um"``,
        ``true``) and, failing that, as a plain string (``5 um``).

    Returns
    -------
    StageDocument
    """
    if isinstance(stage, StageDocument):
        if not overrides:
            return stage
        data = apply_overrides(stage.data, overrides)
        return StageDocument(stage.name, stage.kind, data, stage.source, stage.overrides + tuple(overrides))
    path = _resolve(stage)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise StageConfigError(f"{path} is not valid TOML: {exc}") from None
    data = apply_overrides(data, overrides)
    kind = data.get("kind")
    if not isinstance(kind, str) or kind not in ("lmstage", "dualstage"):
        raise StageConfigError(f"expected 'lmstage' or 'dualstage', got {kind!r}", "kind")
    name = str(stage) if str(stage) in bundled_stages() else str(data.get("name") or path.stem)
    return StageDocument(name=name, kind=kind, data=data, source=path, overrides=tuple(overrides))


def _split_key(key: str) -> list[str | int]:
    parts: list[str | int] = []
    pos = 0
    for m in _KEY_PART.finditer(key):
        gap = key[pos : m.start()].strip(".")
        if gap:
            raise StageConfigError(f"cannot read the key path {key!r}", key)
        parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    if not parts:
        raise StageConfigError(f"empty key path in {key!r}")
    return [int(p) if isinstance(p, str) and p.isdigit() else p for p in parts]


def _parse_override_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def apply_overrides(data: dict, overrides: Iterable[str]) -> dict:
    """Return a deep copy of ``data`` with ``dotted.key=VALUE`` overrides applied.

    The key must name an existing table (new leaf keys are allowed, so that an
    optional entry can be set); list elements are addressed as ``blocks[3].k``
    or ``blocks.3.k``.
    """
    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise StageConfigError(f"override {item!r} is not of the form dotted.key=VALUE")
        key, _, raw = item.partition("=")
        key = key.strip()
        parts = _split_key(key)
        node: Any = out
        walked = ""
        for part in parts[:-1]:
            walked = f"{walked}[{part}]" if isinstance(part, int) else (f"{walked}.{part}" if walked else part)
            try:
                node = node[part]
            except (KeyError, IndexError, TypeError):
                raise StageConfigError(f"override {item!r}: there is no {walked!r} in the stage", key) from None
        last = parts[-1]
        value = _parse_override_value(raw)
        if isinstance(node, list):
            if not isinstance(last, int) or not -len(node) <= last < len(node):
                raise StageConfigError(f"override {item!r}: index {last!r} outside the list of {len(node)}", key)
            node[last] = value
        elif isinstance(node, dict):
            old = node.get(last)
            if isinstance(old, dict) and isinstance(old.get("value", _MISSING), (str, int, float)):
                # The new value is no longer what the file's tag says: tag it "override"
                # and keep the file's value and tag in the note.
                was = f"{old['value']!r}" + (f" [{old['source']}]" if old.get("source") else "")
                node[last] = {"value": value, "source": "override", "note": f"set by override {item.strip()!r} (the stage file: {was})"}
            else:
                node[last] = value
        else:
            raise StageConfigError(f"override {item!r}: {walked!r} is a value, not a table", key)
    return out


class Reader:
    """Key-path-aware, validating access to a (part of a) stage document.

    Parameters
    ----------
    data : dict
        The table to read.
    path : str
        Dotted key path of ``data`` in the document (for error messages).
    """

    def __init__(self, data: dict, path: str = "") -> None:
        if not isinstance(data, dict):
            raise StageConfigError(f"expected a table, got {type(data).__name__} {data!r}", path or None)
        self.data = data
        self.path = path

    # -- helpers --------------------------------------------------------
    def key(self, key: str) -> str:
        """The full dotted path of ``key``."""
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        return key in self.data

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        """The raw value of ``key`` (provenance tables unwrapped)."""
        if key not in self.data:
            if default is _MISSING:
                raise StageConfigError("missing required key", self.key(key))
            return default
        value = self.data[key]
        if isinstance(value, dict) and "value" in value:
            self._check_provenance(key, value)
            return value["value"]
        return value

    def _check_provenance(self, key: str, table: dict) -> None:
        extra = set(table) - {"value", "source", "note"}
        if extra:
            raise StageConfigError(
                f"unknown field(s) {sorted(extra)} in a quantity table; expected value, source, note", self.key(key)
            )
        src = table.get("source")
        if src is not None and src not in PROVENANCE:
            raise StageConfigError(f"source {src!r} is not one of {', '.join(PROVENANCE)}", self.key(key) + ".source")

    def provenance(self, key: str) -> str | None:
        """The provenance tag of ``key`` (``paper``, ``assumed``, ...), or None."""
        value = self.data.get(key)
        if isinstance(value, dict) and "value" in value:
            return value.get("source")
        return None

    def note(self, key: str) -> str | None:
        """The note attached to ``key``, or None."""
        value = self.data.get(key)
        if isinstance(value, dict) and "value" in value:
            return value.get("note")
        return None

    # -- typed access ---------------------------------------------------
    def quantity(
        self,
        key: str,
        unit: str,
        default: Any = _MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
    ) -> float:
        """Read ``key`` as a quantity in SI ``unit`` and check its range.

        Parameters
        ----------
        key : str
            Key in this table.
        unit : str
            SI unit of the result (``"m"``, ``"N/m"``, ``"1"`` ...).
        default : float, optional
            Returned (unchecked) when the key is absent; without it the key is required.
        positive, nonnegative : bool
            Require > 0 or >= 0.
        minimum, maximum : float, optional
            Inclusive bounds [SI].
        """
        if key not in self.data and default is not _MISSING:
            return default
        raw = self.raw(key)
        value = parse_quantity(raw, unit, self.key(key))
        shown = f"{raw!r}" if not isinstance(raw, (int, float)) else f"{raw}"
        what = expected_text(unit)[2:]  # "quantity in N/m" or "number"
        suffix = "" if what == "number" else f" {unit}"
        if positive and not value > 0:
            raise StageConfigError(f"expected a positive {what}, got {shown}", self.key(key))
        if nonnegative and not value >= 0:
            raise StageConfigError(f"expected a non-negative {what}, got {shown}", self.key(key))
        if minimum is not None and value < minimum:
            raise StageConfigError(f"expected at least {minimum:g}{suffix}, got {shown}", self.key(key))
        if maximum is not None and value > maximum:
            raise StageConfigError(f"expected at most {maximum:g}{suffix}, got {shown}", self.key(key))
        return value

    def number(self, key: str, default: Any = _MISSING, **bounds: Any) -> float:
        """Read ``key`` as a dimensionless number (``"80 %"`` allowed)."""
        return self.quantity(key, "1", default, **bounds)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        """Read ``key`` as an integer."""
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise StageConfigError(f"expected an integer, got {value!r}", self.key(key))
        if minimum is not None and value < minimum:
            raise StageConfigError(f"expected an integer >= {minimum}, got {value}", self.key(key))
        return value

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str] | None = None) -> str:
        """Read ``key`` as a string, optionally one of ``choices``."""
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise StageConfigError(f"expected a string, got {value!r}", self.key(key))
        if choices is not None and value not in choices:
            raise StageConfigError(f"expected one of {', '.join(map(repr, choices))}, got {value!r}", self.key(key))
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        """Read ``key`` as a boolean."""
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        if not isinstance(value, bool):
            raise StageConfigError(f"expected true or false, got {value!r}", self.key(key))
        return value

    def sub(self, key: str, default: Any = _MISSING) -> "Reader":
        """A :class:`Reader` on the sub-table ``key`` (empty table if absent and ``default={}``)."""
        if key not in self.data:
            if default is _MISSING:
                raise StageConfigError("missing required table", self.key(key))
            return Reader(dict(default), self.key(key))
        value = self.data[key]
        if not isinstance(value, dict):
            raise StageConfigError(f"expected a table, got {value!r}", self.key(key))
        return Reader(value, self.key(key))

    def items(self, key: str, default: Any = _MISSING) -> list["Reader"]:
        """Readers on each table of the array of tables ``key``."""
        if key not in self.data:
            if default is _MISSING:
                raise StageConfigError("missing required array of tables", self.key(key))
            return [Reader(d, f"{self.key(key)}[{i}]") for i, d in enumerate(default)]
        value = self.data[key]
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise StageConfigError(f"expected an array of tables ([[{key}]]), got {value!r}", self.key(key))
        return [Reader(d, f"{self.key(key)}[{i}]") for i, d in enumerate(value)]

    def quantities(self, key: str, unit: str, default: Any = _MISSING, *, length: int | None = None) -> list[float]:
        """Read ``key`` as a list of quantities in ``unit``."""
        if key not in self.data and default is not _MISSING:
            return list(default)
        value = self.raw(key)
        if not isinstance(value, list):
            raise StageConfigError(f"expected a list of quantities in {unit}, got {value!r}", self.key(key))
        if length is not None and len(value) != length:
            raise StageConfigError(f"expected {length} values, got {len(value)}", self.key(key))
        return [parse_quantity(v, unit, f"{self.key(key)}[{i}]") for i, v in enumerate(value)]

    def check_unknown(self, allowed: Iterable[str]) -> None:
        """Raise if the table has keys other than ``allowed`` (typos are errors)."""
        allowed = set(allowed)
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            raise StageConfigError(
                f"unknown key(s) {', '.join(map(repr, unknown))}; expected any of {', '.join(sorted(allowed))}",
                self.key(unknown[0]),
            )


def finite(value: float, key: str) -> float:
    """Raise :class:`StageConfigError` unless ``value`` is finite."""
    if not math.isfinite(value):
        raise StageConfigError(f"expected a finite number, got {value!r}", key)
    return value
