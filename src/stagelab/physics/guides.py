"""LM guide catalogue, centre of stiffness and the CS <-> k3/k1 relation ([Cho2022]).

The catalogue is data (``stagelab/data/guides.csv``, [Cho2022] Table 1, units
in the header); this module reads it into SI floats.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Sequence

import numpy as np

from stagelab.errors import StageConfigError

__all__ = [
    "GuideModel",
    "catalog",
    "guide",
    "centre_of_stiffness",
    "cs_from_ratio",
    "ratio_from_cs",
]


@dataclass(frozen=True)
class GuideModel:
    """One LM guide model of the catalogue.

    Stiffnesses are those of one block, in SI units; :func:`guide` looks a model
    up by its name.

    Attributes
    ----------
    name : str
        Catalogue name, e.g. ``"HSR20"``.
    horizontal_stiffness : float
        Lateral (horizontal) stiffness of one block [N/m].
    vertical_stiffness : float
        Vertical stiffness of one block [N/m].
    effective_load : float
        Effective load of the stiffness data [N].
    source : str
        Where the numbers come from.
    """

    name: str
    horizontal_stiffness: float
    vertical_stiffness: float
    effective_load: float
    source: str = ""

    def __post_init__(self) -> None:
        for field in ("horizontal_stiffness", "vertical_stiffness", "effective_load"):
            value = getattr(self, field)
            if not (math.isfinite(value) and value > 0):
                raise StageConfigError(f"expected a positive finite value, got {value!r}", f"guides.{self.name}.{field}")


_UNITS = {"[kN/mm]": 1e6, "[kN]": 1e3}


@lru_cache(maxsize=1)
def catalog() -> dict[str, GuideModel]:
    """The LM guide catalogue ([Cho2022] Table 1) by model name, in SI units."""
    text = (resources.files("stagelab") / "data" / "guides.csv").read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    reader = csv.reader(rows)
    header = next(reader)
    scale = []
    for col in header:
        parts = col.split()
        scale.append(_UNITS.get(parts[-1], 1.0) if len(parts) > 1 else 1.0)
    out = {}
    for row in reader:
        name = row[0].strip()
        vals = [float(v) * s for v, s in zip(row[1:4], scale[1:4])]
        out[name] = GuideModel(name, vals[0], vals[1], vals[2], row[4].strip() if len(row) > 4 else "")
    return out


def guide(name: str, key: str = "guide") -> GuideModel:
    """Look up a guide model; the error lists the catalogue.

    Raises
    ------
    StageConfigError
        If ``name`` is not in the catalogue.
    """
    cat = catalog()
    if name not in cat:
        raise StageConfigError(f"unknown guide model {name!r}; the catalogue has {', '.join(cat)}", key)
    return cat[name]


def centre_of_stiffness(x: Sequence[float], y: Sequence[float], k: Sequence[float]) -> tuple[float, float]:
    """Centre of stiffness of a set of blocks, [Cho2022] Eq. (16).

    Parameters
    ----------
    x, y : sequence of float
        Block positions [m].
    k : sequence of float
        Block (horizontal) stiffnesses [N/m]; entries may be arrays over
        designs (then so are ``x_s``, ``y_s``, summed in the same order).

    Returns
    -------
    (x_s, y_s) : tuple of float
        ``(sum x_i k_i / sum k_i, sum y_i k_i / sum k_i)`` [m].
    """
    ksum = sum(k)
    if not np.all(np.asarray(ksum) > 0):
        raise StageConfigError("the centre of stiffness needs at least one block with positive stiffness")
    xs = sum(xi * ki for xi, ki in zip(x, k)) / ksum
    ys = sum(yi * ki for yi, ki in zip(y, k)) / ksum
    return (float(xs), float(ys)) if np.ndim(ksum) == 0 else (xs, ys)


def cs_from_ratio(r: float) -> float:
    """Normalised centre of stiffness CS from r = k3/k1 (two rails at +-w/2).

    With k1 = k2 on the rail at +w/2 and k3 = k4 = r k1 on the rail at -w/2,
    Eq. (16) and Eq. (18) of [Cho2022] give ``CS = (1 - r) / (1 + r)``.
    [Cho2022] Table 6 rounds these values (e.g. r = 0.3 is CS = 54 %, not 60 %).
    """
    if not r >= 0:
        raise StageConfigError(f"k3/k1 must be >= 0, got {r!r}")
    return (1.0 - r) / (1.0 + r)


def ratio_from_cs(cs: float | np.ndarray) -> float | np.ndarray:
    """Stiffness ratio r = k3/k1 giving the normalised centre of stiffness ``cs`` (a float or an array).

    Inverse of :func:`cs_from_ratio`: ``r = (1 - CS) / (1 + CS)``, for -1 < CS <= 1.
    """
    if not np.all((-1.0 < np.asarray(cs)) & (np.asarray(cs) <= 1.0)):
        raise StageConfigError(f"CS must lie in (-1, 1] (a fraction, 0.8 = 80 %), got {cs!r}")
    return (1.0 - cs) / (1.0 + cs)
