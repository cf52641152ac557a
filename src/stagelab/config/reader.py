"""Validating, key-path-aware access to a parsed stage document.

A quantity is written as a string with units or a bare SI number, optionally
with provenance::

    k1 = {value = "250 kN/mm", source = "paper", note = "Table 1"}

Every error is a :class:`~stagelab.errors.StageConfigError` naming the key
path, the value received and what was expected.
"""

from __future__ import annotations

import difflib
from typing import Any, Iterable, Sequence

from stagelab.errors import StageConfigError
from stagelab.units import as_written, expected_text, parse_quantity

__all__ = ["PROVENANCE", "Reader"]

#: Allowed provenance tags of a quantity.
PROVENANCE = ("paper", "assumed", "calibrated", "identified", "designed", "derived", "override")

_MISSING = object()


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
        shown = as_written(raw)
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
            raise StageConfigError(f"expected an integer, got {as_written(value)}", self.key(key))
        if minimum is not None and value < minimum:
            raise StageConfigError(f"expected an integer >= {minimum}, got {value}", self.key(key))
        return value

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str] | None = None) -> str:
        """Read ``key`` as a string, optionally one of ``choices``."""
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise StageConfigError(f"expected a string, got {as_written(value)}", self.key(key))
        if choices is not None and value not in choices:
            raise StageConfigError(f"expected one of {', '.join(map(repr, choices))}, got {as_written(value)}", self.key(key))
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        """Read ``key`` as a boolean."""
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        if not isinstance(value, bool):
            raise StageConfigError(f"expected true or false, got {as_written(value)}", self.key(key))
        return value

    def sub(self, key: str, default: Any = _MISSING) -> "Reader":
        """A :class:`Reader` on the sub-table ``key`` (empty table if absent and ``default={}``)."""
        if key not in self.data:
            if default is _MISSING:
                raise StageConfigError("missing required table", self.key(key))
            return Reader(dict(default), self.key(key))
        value = self.data[key]
        if not isinstance(value, dict):
            raise StageConfigError(f"expected a table, got {as_written(value)}", self.key(key))
        return Reader(value, self.key(key))

    def items(self, key: str, default: Any = _MISSING) -> list["Reader"]:
        """Readers on each table of the array of tables ``key``."""
        if key not in self.data:
            if default is _MISSING:
                raise StageConfigError("missing required array of tables", self.key(key))
            return [Reader(d, f"{self.key(key)}[{i}]") for i, d in enumerate(default)]
        value = self.data[key]
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise StageConfigError(f"expected an array of tables ([[{key}]]), got {as_written(value)}", self.key(key))
        return [Reader(d, f"{self.key(key)}[{i}]") for i, d in enumerate(value)]

    def quantities(self, key: str, unit: str, default: Any = _MISSING, *, length: int | None = None) -> list[float]:
        """Read ``key`` as a list of quantities in ``unit``."""
        if key not in self.data and default is not _MISSING:
            return list(default)
        value = self.raw(key)
        if not isinstance(value, list):
            raise StageConfigError(f"expected a list of quantities in {unit}, got {as_written(value)}", self.key(key))
        if length is not None and len(value) != length:
            raise StageConfigError(f"expected {length} values, got {len(value)}", self.key(key))
        return [parse_quantity(v, unit, f"{self.key(key)}[{i}]") for i, v in enumerate(value)]

    def check_unknown(self, allowed: Iterable[str]) -> None:
        """Raise if the table has keys other than ``allowed`` (typos are errors, the nearest allowed key suggested)."""
        allowed = set(allowed)
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            close = difflib.get_close_matches(str(unknown[0]), sorted(allowed), n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise StageConfigError(
                f"unknown key(s) {', '.join(map(repr, unknown))}{hint}; expected any of {', '.join(sorted(allowed))}",
                self.key(unknown[0]),
            )
