"""Quantities with units at the edges of stagelab (config files, CLI, plots).

Inside stagelab every number is an SI float. This module turns the strings
engineers write (``"250 kN/mm"``, ``"10 N*s/mm"``, ``"1 g"``, ``"80 %"``) into
SI floats and back. It is the only module that imports pint, and only the
config loader, the CLI and the plots call it. The plain ``"NUMBER UNIT"``
strings of the bundled stage files (``"0.25 m"``, ``"10 N*s/mm"``, ``"10 kHz"``) are
converted with pint's own factors held in :data:`_FACTORS`, so that reading a
stage file does not import pint (about 1.5 s); every other string goes to pint.
"""

from __future__ import annotations

import math
import re
import warnings
from functools import lru_cache
from typing import Any

from stagelab.errors import StageConfigError, StagelabWarning

__all__ = ["parse_quantity", "format_quantity", "to_unit", "engineering_unit", "as_written", "PLAUSIBLE",
           "check_plausible"]


@lru_cache(maxsize=1)
def _registry():
    import pint  # pint takes ~0.7 s to import: loaded when the first unit string is read

    ureg = pint.UnitRegistry(autoconvert_offset_to_baseunit=True)
    # "g" is gram in pint; engineers writing an acceleration mean standard gravity.
    # Both meanings are kept: "1 g" is resolved against the expected dimension.
    ureg.define("percent_ = 0.01 = pct")
    ureg.define("revolution_per_second = revolution / second = rps")
    ureg.define("rev = revolution")
    return ureg


_PERCENT = re.compile(r"^\s*([-+0-9.eE]+)\s*%\s*$")
_NUMBER_UNIT = re.compile(r"^\s*([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S+)\s*$")

#: (unit as written, SI target unit) -> pint's conversion factor, exactly as pint computes it (checked by
#: the tests): ``parse_quantity("X UNIT", target)`` is ``float(X) * factor``, the product pint forms.
_FACTORS = {
    **{(u, u): 1.0 for u in ("m", "s", "kg", "N", "N/m", "N*s/m", "N/A", "N*m/rad", "N*m*s/rad", "kg*m**2", "m/s",
                             "m/s**2", "rad", "Hz", "1/s", "1/s**2", "1/s**3", "rev/(s*m)")},
    ("m/s^2", "m/s**2"): 1.0,
    ("kg*m^2", "kg*m**2"): 1.0,
    ("mm", "m"): 0.001,
    ("um", "m"): 1e-06,
    ("nm", "m"): 1e-09,
    ("ms", "s"): 0.001,
    ("kHz", "Hz"): 1000.0,
    ("mm/s", "m/s"): 0.001,
    ("N*s/mm", "N*s/m"): 1000.0,
    ("kN/mm", "N/m"): 1000000.0,
    ("urad", "rad"): 1e-06,
    ("mm/m", "1"): 0.001,
    ("g", "m/s**2"): 9.80665,
}


#: Plausible magnitudes per SI unit: (quantity kind, |value| above which it is unusual for a precision stage,
#: |value| above which it can only be a mistake: a typo in the exponent, the wrong unit). Above the first
#: limit a value is accepted with a :class:`~stagelab.errors.StagelabWarning`; above the second it is refused.
#: ``docs/index.md`` (Stage files) lists them.
PLAUSIBLE: dict[str, tuple[str, float, float]] = {
    "m": ("length", 10.0, 1e4),
    "kg": ("mass", 1e4, 1e6),
    "s": ("time", 1e4, 1e7),
    "N": ("force", 1e5, 1e8),
    "N/m": ("stiffness", 1e11, 1e14),
    "N*s/m": ("damping", 1e7, 1e10),
    "N*m/rad": ("rotational stiffness", 1e9, 1e12),
    "N*m*s/rad": ("rotational damping", 1e6, 1e9),
    "kg*m**2": ("moment of inertia", 1e4, 1e7),
    "m/s": ("velocity", 10.0, 1e4),
    "m/s**2": ("acceleration", 200.0, 1e5),
    "Hz": ("frequency", 1e6, 1e9),
    "rad": ("angle", 2 * math.pi, 1e4),
    "N/A": ("force constant", 1e3, 1e6),
    "1": ("number", math.inf, 1e9),
    # controller gains: at most omega**n of a loop crossing over at 100 kHz (omega = 6.3e5 rad/s)
    "1/s": ("gain", math.inf, 1e7),
    "1/s**2": ("gain", math.inf, 1e13),
    "1/s**3": ("gain", math.inf, 1e19),
    "rev/(s*m)": ("gain", math.inf, 1e9),
}


def _short(x: float) -> str:
    """``1e6`` for 1e+06, ``6.28`` for 2 pi: a limit as a person writes it."""
    return f"{x:.3g}".replace("e+0", "e").replace("e+", "e")


def check_plausible(value: float, unit: str, key: str = "", given: Any = None) -> float:
    """``value`` [unit] if its magnitude is plausible (see :data:`PLAUSIBLE`); warn if unusual.

    Parameters
    ----------
    value : float
        The value in SI ``unit``.
    unit : str
        Its SI unit; units not in :data:`PLAUSIBLE` are not checked.
    key : str
        Dotted key path or option, for messages.
    given : object, optional
        The value as the user wrote it (echoed in messages); default ``value``.

    Raises
    ------
    StageConfigError
        Naming the key, the value as written and the range allowed, if ``|value|`` exceeds the refusal limit.
    """
    limits = PLAUSIBLE.get("1" if unit in ("", "dimensionless") else unit)
    if limits is None:
        return value
    kind, unusual, impossible = limits
    shown = as_written(value if given is None else given)
    suffix = "" if kind == "number" else f" {unit}"
    if abs(value) > impossible:
        raise StageConfigError(f"expected a {kind} of magnitude at most {_short(impossible)}{suffix} (a larger one can "
                               f"only be a mistake: check the exponent and the unit), got {shown}", key or None)
    if abs(value) > unusual:
        where = f"{key} = " if key else ""
        warnings.warn(StagelabWarning(f"{where}{shown} is an unusually large {kind} for a stage (above "
                                      f"{_short(unusual)}{suffix}); check the unit"), stacklevel=3)
    return value


def _is_acceleration(ureg, unit: str) -> bool:
    try:
        return ureg.Quantity(1.0, unit).dimensionality == ureg.Quantity(1.0, "m/s**2").dimensionality
    except Exception:  # pragma: no cover - unit strings are ours
        return False


def as_written(value: Any) -> str:
    """``value`` as a stage file or a command line writes it, for error messages.

    Strings are quoted (``'-5 N*s/mm'``), booleans are ``true``/``false`` as in
    TOML, numbers are shown as given (``-5``, ``nan``), anything else by its repr.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return f"{value}"
    return repr(value)


def expected_text(unit: str) -> str:
    """``"a quantity in N/m"``, or ``"a number"`` for a dimensionless ``unit`` (error messages)."""
    return "a number" if unit in ("1", "", "dimensionless") else f"a quantity in {unit}"


def parse_quantity(value: Any, unit: str, key: str = "") -> float:
    """Convert a number or a unit string to an SI float in ``unit``.

    Parameters
    ----------
    value : float, int or str
        A bare number (taken to be in ``unit`` already, i.e. SI) or a string
        such as ``"250 kN/mm"``, ``"10 N*s/mm"``, ``"1 g"`` or ``"80 %"``.
    unit : str
        The SI target unit, e.g. ``"N/m"``, ``"kg"``, ``"m/s**2"``; ``"1"`` for
        a dimensionless number (then ``"80 %"`` gives 0.8).
    key : str, optional
        Dotted key path used in error messages.

    Returns
    -------
    float
        The value in ``unit`` [SI].

    Raises
    ------
    StageConfigError
        If the value is not a number or a quantity string, has an unknown
        unit, the wrong dimension, is not finite or is beyond any plausible
        value of its kind (:func:`check_plausible`; an unusual one warns).
    """
    if isinstance(value, bool):
        raise StageConfigError(f"expected {expected_text(unit)}, got the boolean {as_written(value)}", key)
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        text = value.strip()
        if not text:
            raise StageConfigError(f"expected {expected_text(unit)}, got an empty string", key)
        m = _PERCENT.match(text)
        plain = _NUMBER_UNIT.match(text)
        if m and unit in ("1", "", "dimensionless"):
            out = float(m.group(1)) / 100.0
        elif plain and (plain.group(2), unit) in _FACTORS:
            out = float(plain.group(1)) * _FACTORS[plain.group(2), unit]
        else:
            out = _parse_with_pint(text, unit, key)
    else:
        raise StageConfigError(
            f"expected a number or a string with units (e.g. '1.5 {unit}'), got {type(value).__name__} {value!r}",
            key,
        )
    if not math.isfinite(out):
        raise StageConfigError(f"expected a finite {expected_text(unit)[2:]}, got {as_written(value)}", key)
    return check_plausible(out, unit, key, value)


def _parse_with_pint(text: str, unit: str, key: str) -> float:
    import pint  # pint takes ~0.7 s to import: loaded when the first unit string is read

    ureg = _registry()
    target = "dimensionless" if unit in ("1", "") else unit
    try:
        # A lone "g" (or "<number> g") asked for as an acceleration is standard gravity.
        if _is_acceleration(ureg, target):
            text = re.sub(r"(?<![A-Za-z_])g(?![A-Za-z_])", "standard_gravity", text)
        q = ureg.Quantity(text)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError) as exc:
        raise StageConfigError(f"unknown unit in {text!r} ({exc}); expected a quantity in {unit}", key) from None
    except Exception as exc:  # tokenizer errors and the like
        raise StageConfigError(f"cannot read {text!r} as a quantity ({exc}); expected e.g. '1.5 {unit}'", key) from None
    if not isinstance(q, ureg.Quantity):  # a bare number in a string
        return float(q)
    try:
        return float(q.to(target).magnitude)
    except pint.errors.DimensionalityError:
        raise StageConfigError(
            f"{text!r} has dimension {q.dimensionality}, expected a quantity in {unit}", key
        ) from None


def to_unit(value: float, si_unit: str, unit: str) -> float:
    """Convert an SI float ``value`` in ``si_unit`` to ``unit`` (for output)."""
    ureg = _registry()
    return float(ureg.Quantity(value, si_unit).to(unit).magnitude)


def format_quantity(value: float, si_unit: str, unit: str | None = None, precision: int = 4) -> str:
    """Format an SI float for people, optionally converted to ``unit``.

    Examples
    --------
    >>> format_quantity(2.5e8, "N/m", "kN/mm")
    '250 kN/mm'
    """
    shown = value if unit is None else to_unit(value, si_unit, unit)
    return f"{shown:.{precision}g} {unit or si_unit}"


#: SI units shown with a prefix for people, and the prefixes offered (largest first).
_PREFIXED = {"m": (("m", 1.0), ("mm", 1e-3), ("µm", 1e-6), ("nm", 1e-9)),
             "s": (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)),
             "rad": (("rad", 1.0), ("mrad", 1e-3), ("µrad", 1e-6))}


def engineering_unit(values: Any, si_unit: str) -> tuple[float, str]:
    """The unit to show ``values`` [si_unit] in, and the factor to multiply them by.

    The prefix puts the largest magnitude between 1 and 1000 where the unit
    has prefixes here (lengths, times, angles); other units are kept.

    Examples
    --------
    >>> engineering_unit([0.0, 5e-6, 1e-5], "m")
    (1000000.0, 'µm')
    """
    choices = _PREFIXED.get(si_unit)
    finite = [abs(float(v)) for v in (values if hasattr(values, "__iter__") else [values])
              if isinstance(v, (int, float)) or hasattr(v, "dtype")]
    finite = [v for v in finite if math.isfinite(v) and v > 0]
    if not choices or not finite:
        return 1.0, si_unit
    top = max(finite)
    for unit, factor in choices:
        if top >= factor * (1 - 1e-12):
            return 1.0 / factor, unit
    unit, factor = choices[-1]
    return 1.0 / factor, unit
