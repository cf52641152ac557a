"""Parameter metadata: one table per stage kind, from which every view is derived.

A :class:`ParameterSpec` says where a physical parameter lives in a stage
file, its SI unit, its admissible range and its default; a
:class:`ParameterTable` holds them in order and derives the mappings that
readers, validators, identification and writers need (key paths, units,
bounds), so that each fact is written once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Iterator

from stagelab.errors import StageConfigError

__all__ = ["ParameterSpec", "ParameterTable"]


@dataclass(frozen=True)
class ParameterSpec:
    """One physical parameter of a stage file.

    One row of a :class:`ParameterTable`: how the parameter is read from a
    stage file, checked and reported.

    Parameters
    ----------
    name : str
        Symbol (``"k1"``), as in the paper's parameter table.
    key : str
        Dotted stage-file key path (``"flexure.k1"``).
    unit : str
        SI unit (``"N/m"``).
    lower, upper : float
        Admissible range [unit]: values below ``lower`` or above ``upper`` are
        rejected; ``-inf``/``inf`` for none.
    positive : bool
        Strictly positive (``value > lower = 0``); otherwise ``lower`` itself is admissible.
    default : float or None
        Value [unit] taken when the stage file leaves the parameter out; None: required.
    provenance : str
        Where the default (or the parameter's usual value) comes from
        (``"paper"``, ``"assumed"``, ...; ``""`` if not stated).

    Raises
    ------
    StageConfigError
        For an empty name, key or unit, ``lower > upper``, or ``positive`` with ``lower != 0``.
    """

    name: str
    key: str
    unit: str
    lower: float = -math.inf
    upper: float = math.inf
    positive: bool = False
    default: float | None = None
    provenance: str = ""

    def __post_init__(self) -> None:
        if not self.name or not self.key or "." not in self.key or not self.unit:
            raise StageConfigError(f"parameter spec needs a name, a dotted key and a unit, received "
                                   f"{self.name!r}, {self.key!r}, {self.unit!r}", self.key or self.name)
        object.__setattr__(self, "lower", float(self.lower))
        object.__setattr__(self, "upper", float(self.upper))
        if self.lower > self.upper:
            raise StageConfigError(f"{self.name}: lower bound {self.lower} above upper bound {self.upper}", self.key)
        if self.positive and self.lower != 0.0:
            raise StageConfigError(f"{self.name}: positive parameters have lower bound 0, received {self.lower}", self.key)

    @property
    def table(self) -> str:
        """Stage-file table of the key (``"flexure"``)."""
        return self.key.rsplit(".", 1)[0]

    @property
    def field(self) -> str:
        """Key inside its table (``"k1"``)."""
        return self.key.rsplit(".", 1)[1]

    @property
    def nonnegative(self) -> bool:
        """Admissible down to and including 0 (``lower == 0``, not strictly positive)."""
        return self.lower == 0.0 and not self.positive

    def check(self, value: float) -> float:
        """``value`` as a float if admissible.

        Raises
        ------
        StageConfigError
            Naming the key, the value received and the range expected.
        """
        v = float(value)
        if not math.isfinite(v):
            raise StageConfigError(f"expected a finite number in {self.unit}, got {value!r}", self.key)
        if self.positive and not v > 0:
            raise StageConfigError(f"expected a positive quantity in {self.unit}, got {v}", self.key)
        if not self.positive and v < self.lower:
            what = "non-negative quantity" if self.lower == 0 else f"quantity >= {self.lower:g}"
            raise StageConfigError(f"expected a {what} in {self.unit}, got {v}", self.key)
        if v > self.upper:
            raise StageConfigError(f"expected a quantity <= {self.upper:g} in {self.unit}, got {v}", self.key)
        return v


class ParameterTable:
    """An ordered, read-only table of :class:`ParameterSpec` with the views derived from it.

    Parameters
    ----------
    specs : iterable of ParameterSpec
        Unique names and keys.

    Raises
    ------
    StageConfigError
        If a name or key repeats.
    """

    def __init__(self, specs: Iterable[ParameterSpec]) -> None:
        self._specs = tuple(specs)
        self._by_name = {s.name: s for s in self._specs}
        if len(self._by_name) != len(self._specs):
            raise StageConfigError(f"parameter names repeat: {[s.name for s in self._specs]}")
        if len({s.key for s in self._specs}) != len(self._specs):
            raise StageConfigError(f"stage-file keys repeat: {[s.key for s in self._specs]}")

    def __iter__(self) -> Iterator[ParameterSpec]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> ParameterSpec:
        try:
            return self._by_name[name]
        except KeyError:
            raise StageConfigError(f"unknown parameter {name!r}; expected one of {', '.join(self.names)}", name) from None

    def __repr__(self) -> str:
        return f"ParameterTable({', '.join(self.names)})"

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in table order."""
        return tuple(s.name for s in self._specs)

    def keys(self) -> dict[str, str]:
        """``{name: dotted stage-file key}``."""
        return {s.name: s.key for s in self._specs}

    def units(self) -> dict[str, str]:
        """``{name: SI unit}``."""
        return {s.name: s.unit for s in self._specs}

    def positive(self) -> frozenset[str]:
        """Names of the strictly positive parameters."""
        return frozenset(s.name for s in self._specs if s.positive)

    def nonnegative(self) -> frozenset[str]:
        """Names of the parameters admissible down to and including 0."""
        return frozenset(s.name for s in self._specs if s.nonnegative)

    def tables(self) -> dict[str, tuple[str, ...]]:
        """``{stage-file table: its fields}`` in table order."""
        out: dict[str, list[str]] = {}
        for s in self._specs:
            out.setdefault(s.table, []).append(s.field)
        return {k: tuple(v) for k, v in out.items()}

    def subset(self, names: Iterable[str]) -> "ParameterTable":
        """The specs of ``names`` (in that order)."""
        return ParameterTable(self[n] for n in names)
