"""Sweep parameters and the grid / random specifications engineers type (``cs=0:1:0.2``, ``pa=0:20um``).

See :mod:`stagelab.sweep` for the syntax.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.units import parse_quantity

__all__ = ["Parameter", "Axis", "RandomRange", "parse_grid_spec", "parse_random_spec"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\[\]-]*$")


@dataclass(frozen=True)
class Parameter:
    """A sweepable parameter.

    Parameters
    ----------
    name : str
        Name used in grid specs and as the dimension name (``"cm"``).
    unit : str
        SI unit of its values for :func:`stagelab.units.parse_quantity`
        (``"1"`` for fractions, ``"m"``, ``"kg"`` ...); ignored for categorical ones.
    choices : tuple of str, optional
        Allowed values of a categorical parameter (``None``: numeric).
    description : str
        One line for people (shown in help and error messages).
    minimum, maximum : float, optional
        Inclusive bounds of a numeric parameter [SI].
    """

    name: str
    unit: str = "1"
    choices: tuple[str, ...] | None = None
    description: str = ""
    minimum: float | None = None
    maximum: float | None = None

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise StageConfigError(f"parameter name {self.name!r} is not a valid identifier")
        if self.choices is not None and len(self.choices) == 0:
            raise StageConfigError(f"categorical parameter {self.name!r} needs at least one choice")

    @property
    def categorical(self) -> bool:
        """Whether the parameter takes string choices."""
        return self.choices is not None


@dataclass(frozen=True)
class Axis:
    """One swept dimension of a :class:`Grid`.

    Parameters
    ----------
    name : str
        Parameter name (the dimension name in the Dataset).
    values : tuple of float or tuple of str
        The values along the axis, SI floats or category names.
    unit : str
        SI unit of the values (``""`` for categorical).
    """

    name: str
    values: tuple
    unit: str = "1"

    def __post_init__(self) -> None:
        if len(self.values) == 0:
            raise StageConfigError(f"grid axis {self.name!r} has no values")
        if len(set(self.values)) != len(self.values):
            raise StageConfigError(f"grid axis {self.name!r} repeats a value: {list(self.values)}")

    @property
    def categorical(self) -> bool:
        """Whether the values are category names."""
        return isinstance(self.values[0], str)

    def array(self) -> np.ndarray:
        """The values as an array (float64 or str)."""
        return np.array(self.values, dtype=str if self.categorical else np.float64)


def _lookup(name: str, parameters: Mapping[str, Parameter], spec: str) -> Parameter:
    if name not in parameters:
        known = ", ".join(sorted(parameters)) or "(none)"
        raise StageConfigError(f"unknown sweep parameter {name!r} in {spec!r}; sweepable: {known}", "--grid")
    return parameters[name]


def _split_spec(spec: str) -> tuple[str, str]:
    if not isinstance(spec, str) or "=" not in spec:
        raise StageConfigError(f"grid spec {spec!r} is not of the form NAME=VALUES (e.g. cm=0,0.2,0.4)", "--grid")
    name, _, body = spec.partition("=")
    name, body = name.strip().lower(), body.strip()
    if not name:
        raise StageConfigError(f"grid spec {spec!r} has no parameter name before '='", "--grid")
    if not body:
        raise StageConfigError(f"grid spec {spec!r} has no values after '='", "--grid")
    return name, body


def _value(text: str, param: Parameter, spec: str) -> float:
    text = text.strip()
    if not text:
        raise StageConfigError(f"grid spec {spec!r} has an empty value", "--grid")
    try:
        try:
            value = float(text)  # a bare number is SI
        except ValueError:
            # unit conversion leaves float noise (10 um -> 9.999999999999999e-06); 15 significant
            # digits give the value the engineer typed, so that ds.sel(pa=10e-6) finds it
            value = float(f"{parse_quantity(text, param.unit, '--grid'):.15g}")
        if not math.isfinite(value):
            raise StageConfigError(f"expected a finite number, got {text!r}", "--grid")
    except StageConfigError as exc:
        raise StageConfigError(
            f"grid spec {spec!r}: cannot read {text!r} as a value of {param.name} ({_unit_words(param.unit)}; {exc.message})",
            "--grid",
        ) from None
    if param.minimum is not None and value < param.minimum - 1e-12 * max(1.0, abs(param.minimum)):
        raise StageConfigError(f"grid spec {spec!r}: {text!r} is below the minimum {param.minimum:g}{_unit_suffix(param.unit)} of {param.name}", "--grid")
    if param.maximum is not None and value > param.maximum + 1e-12 * max(1.0, abs(param.maximum)):
        raise StageConfigError(f"grid spec {spec!r}: {text!r} is above the maximum {param.maximum:g}{_unit_suffix(param.unit)} of {param.name}", "--grid")
    return value


def _unit_words(unit: str) -> str:
    return "a dimensionless number" if unit in ("1", "") else f"a quantity in {unit}"


def _unit_suffix(unit: str) -> str:
    return "" if unit in ("1", "") else f" {unit}"


def _choices(body: str, param: Parameter, spec: str) -> tuple[str, ...]:
    values = tuple(v.strip() for v in body.split(","))
    for v in values:
        if not v:
            raise StageConfigError(f"grid spec {spec!r} has an empty choice", "--grid")
        if v not in param.choices:
            raise StageConfigError(
                f"grid spec {spec!r}: {v!r} is not a choice of {param.name}; choose from {', '.join(param.choices)}",
                "--grid",
            )
    return values


def _inclusive_range(start: float, stop: float, step: float, spec: str) -> tuple[float, ...]:
    if step == 0 or not math.isfinite(step):
        raise StageConfigError(f"grid spec {spec!r}: the step must be non-zero", "--grid")
    span = (stop - start) / step
    if span < -1e-9:
        raise StageConfigError(
            f"grid spec {spec!r} is an empty range (from {start:g} to {stop:g} in steps of {step:g})", "--grid"
        )
    n = int(math.floor(span + 1e-9)) + 1
    if n > 10_000_000:
        raise StageConfigError(f"grid spec {spec!r} has {n} values; that is too many for one axis", "--grid")
    # start + i*step, rounded to kill float noise (0.1*3 -> 0.30000000000000004)
    vals = [start + i * step for i in range(n)]
    scale = max(abs(start), abs(stop), abs(step))
    digits = 12 - int(math.floor(math.log10(scale))) if scale > 0 else 12
    return tuple(float(round(v, digits)) for v in vals)


def parse_grid_spec(spec: str, parameters: Mapping[str, Parameter]) -> Axis:
    """Parse one ``NAME=VALUES`` grid specification into an :class:`Axis`.

    Parameters
    ----------
    spec : str
        ``"cm=0,0.2,0.4"`` (list), ``"cs=0:1:0.2"`` (inclusive range
        start:stop:step), ``"pa=0:20um:5um"`` (units; bare numbers are SI),
        ``"rail2=HSR20,simply_supported"`` (categorical).
    parameters : mapping of str to Parameter
        The sweepable parameters.

    Returns
    -------
    Axis

    Raises
    ------
    StageConfigError
        Naming the spec: unknown parameter, unreadable value (``cm=abc``),
        empty range, zero step, repeated value, value out of bounds.
    """
    name, body = _split_spec(spec)
    param = _lookup(name, parameters, spec)
    if param.categorical:
        return Axis(param.name, _choices(body, param, spec), "")
    if ":" in body:
        parts = body.split(":")
        if len(parts) != 3:
            raise StageConfigError(
                f"grid spec {spec!r}: a range is start:stop:step (inclusive), got {len(parts)} part(s)", "--grid"
            )
        start, stop, step = (_value(p, param, spec) if i < 2 else _step(p, param, spec) for i, p in enumerate(parts))
        values = _inclusive_range(start, stop, step, spec)
        for v in values:  # bounds of the generated values
            _check_bounds(v, param, spec)
    else:
        values = tuple(_value(p, param, spec) for p in body.split(","))
    try:
        return Axis(param.name, values, param.unit)
    except StageConfigError as exc:
        raise StageConfigError(f"grid spec {spec!r}: {exc.message}", "--grid") from None


def _step(text: str, param: Parameter, spec: str) -> float:
    bare = Parameter(param.name, param.unit, None, param.description)  # steps are not bounded
    return _value(text, bare, spec)


def _check_bounds(value: float, param: Parameter, spec: str) -> None:
    tol = 1e-12
    if param.minimum is not None and value < param.minimum - tol:
        raise StageConfigError(f"grid spec {spec!r}: {value:g} is below the minimum {param.minimum:g} of {param.name}", "--grid")
    if param.maximum is not None and value > param.maximum + tol:
        raise StageConfigError(f"grid spec {spec!r}: {value:g} is above the maximum {param.maximum:g} of {param.name}", "--grid")


@dataclass(frozen=True)
class RandomRange:
    """The distribution of one parameter of a :class:`RandomDesign`.

    Values are drawn with the sweep's seeded generator, so the same seed gives
    the same designs.

    Parameters
    ----------
    name : str
        Parameter name.
    low, high : float, optional
        Bounds of a uniform distribution [SI] (continuous parameter).
    choices : tuple, optional
        Values drawn with equal probability (numbers or category names).
    unit : str
        SI unit.
    """

    name: str
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None
    unit: str = "1"

    def __post_init__(self) -> None:
        if self.choices is None:
            if self.low is None or self.high is None or not self.high >= self.low:
                raise StageConfigError(f"random range of {self.name!r} needs low <= high, got {self.low}..{self.high}", "--grid")
        elif len(self.choices) == 0:
            raise StageConfigError(f"random range of {self.name!r} has no choices", "--grid")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Draw ``n`` values."""
        if self.choices is None:
            return rng.uniform(self.low, self.high, n)
        idx = rng.integers(0, len(self.choices), n)
        arr = np.array(self.choices, dtype=str if isinstance(self.choices[0], str) else np.float64)
        return arr[idx]


def parse_random_spec(spec: str, parameters: Mapping[str, Parameter]) -> RandomRange:
    """Parse a ``NAME=...`` spec for a random design.

    ``cm=0:1`` is uniform on [0, 1]; ``cm=0,0.5,1`` and ``cs=0:1:0.2`` draw
    among the listed or generated values; categorical parameters draw among
    their listed choices.
    """
    name, body = _split_spec(spec)
    param = _lookup(name, parameters, spec)
    if param.categorical:
        return RandomRange(param.name, choices=_choices(body, param, spec), unit="")
    parts = body.split(":")
    if ":" in body and len(parts) == 2:
        low, high = (_value(p, param, spec) for p in parts)
        if not high >= low:
            raise StageConfigError(f"grid spec {spec!r} is an empty range ({low:g} > {high:g})", "--grid")
        return RandomRange(param.name, low=low, high=high, unit=param.unit)
    axis = parse_grid_spec(spec, parameters)
    return RandomRange(param.name, choices=axis.values, unit=param.unit)
