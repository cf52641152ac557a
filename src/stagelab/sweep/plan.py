"""Sweep plans: a :class:`Grid` (Cartesian product of axes), a seeded :class:`RandomDesign` or given
:class:`Samples`, cut into chunks."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.sweep.spec import Axis, RandomRange

__all__ = ["Grid", "RandomDesign", "Samples", "Plan", "chunk_slices"]


@dataclass(frozen=True)
class Grid:
    """The Cartesian product of axes (C order: the last axis varies fastest).

    Parameters
    ----------
    axes : tuple of Axis
        One per swept parameter, names unique.
    """

    axes: tuple[Axis, ...]

    def __post_init__(self) -> None:
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise StageConfigError(f"a parameter is swept twice: {names}", "--grid")

    @property
    def dims(self) -> tuple[str, ...]:
        """Dimension names."""
        return tuple(a.name for a in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        """Number of points."""
        return math.prod(self.shape)  # Python integers: no int64 overflow for a huge grid

    def points(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """The points with flat indices ``start:stop`` as 1-D arrays per parameter."""
        stop = self.size if stop is None else stop
        flat = np.arange(start, stop, dtype=np.int64)
        if not self.axes:
            return {}
        idx = np.unravel_index(flat, self.shape)
        return {a.name: a.array()[i] for a, i in zip(self.axes, idx)}

    def describe(self) -> dict[str, Any]:
        """A JSON-able description (fingerprint, attrs)."""
        return {"kind": "grid", "axes": [{"name": a.name, "unit": a.unit, "values": list(a.values)} for a in self.axes]}

    def coords(self) -> dict[str, Any]:
        """Dataset coordinates."""
        return {a.name: (a.name, a.array(), {"units": a.unit} if a.unit else {}) for a in self.axes}

    def result_shape(self) -> tuple[int, ...]:
        """Shape of each metric variable."""
        return self.shape


@dataclass(frozen=True)
class RandomDesign:
    """``n`` seeded random designs along one ``design`` dimension.

    The points are drawn once, in parameter order, from
    ``numpy.random.default_rng(seed)``: the same seed gives the same designs,
    independent of the chunking.
    """

    ranges: tuple[RandomRange, ...]
    n: int
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n < 1:
            raise StageConfigError(f"a random sweep needs at least one design, got {self.n}", "--random")
        names = [r.name for r in self.ranges]
        if len(set(names)) != len(names):
            raise StageConfigError(f"a parameter is drawn twice: {names}", "--grid")

    @property
    def dims(self) -> tuple[str, ...]:
        return ("design",)

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.n,)

    @property
    def size(self) -> int:
        return self.n

    def _all(self) -> dict[str, np.ndarray]:
        cached = getattr(self, "_cache", None)
        if cached is None:
            rng = np.random.default_rng(self.seed)
            cached = {r.name: r.draw(rng, self.n) for r in self.ranges}
            object.__setattr__(self, "_cache", cached)
        return cached

    def points(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        stop = self.n if stop is None else stop
        return {k: v[start:stop] for k, v in self._all().items()}

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "random",
            "n": self.n,
            "seed": self.seed,
            "ranges": [
                {"name": r.name, "unit": r.unit, "low": r.low, "high": r.high, "choices": list(r.choices) if r.choices else None}
                for r in self.ranges
            ],
        }

    def coords(self) -> dict[str, Any]:
        out: dict[str, Any] = {"design": ("design", np.arange(self.n))}
        for r in self.ranges:
            out[r.name] = ("design", self._all()[r.name], {"units": r.unit} if r.unit else {})
        return out

    def result_shape(self) -> tuple[int, ...]:
        return (self.n,)

    def __getstate__(self):  # do not ship the cache to workers
        state = dict(self.__dict__)
        state.pop("_cache", None)
        return state

    def __setstate__(self, state):
        for k, v in state.items():
            object.__setattr__(self, k, v)


@dataclass(frozen=True, eq=False)
class Samples:
    """Points the caller has drawn, along one dimension (``sample`` by default).

    Parameters
    ----------
    values : mapping of str to 1-D array
        One array per parameter, all of the same length [SI].
    dim : str
        Name of the dimension.
    units : mapping of str to str
        SI unit per parameter (dataset attributes).
    info : mapping
        How the points were drawn (seed, distribution, ...): part of the
        plan's description and so of the sweep's fingerprint.
    """

    values: Mapping[str, np.ndarray]
    dim: str = "sample"
    units: Mapping[str, str] = field(default_factory=dict)
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        arrays = {k: np.asarray(v) for k, v in self.values.items()}
        sizes = {v.shape for v in arrays.values()}
        if not arrays or len(sizes) != 1 or len(next(iter(sizes))) != 1 or next(iter(sizes))[0] < 1:
            raise StageConfigError(f"expected 1-D arrays of one length >= 1, received shapes {sorted(sizes)}",
                                   "samples")
        object.__setattr__(self, "values", arrays)

    @property
    def dims(self) -> tuple[str, ...]:
        return (self.dim,)

    @property
    def size(self) -> int:
        return int(next(iter(self.values.values())).shape[0])

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.size,)

    def points(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        return {k: v[start:stop] for k, v in self.values.items()}

    def describe(self) -> dict[str, Any]:
        digest = hashlib.sha256(b"".join(np.ascontiguousarray(v).tobytes() for v in self.values.values()))
        return {"kind": "samples", "dim": self.dim, "n": self.size, "names": list(self.values),
                "info": dict(self.info), "sha256": digest.hexdigest()}

    def coords(self) -> dict[str, Any]:
        out: dict[str, Any] = {self.dim: (self.dim, np.arange(self.size))}
        for k, v in self.values.items():
            out[k] = (self.dim, v, {"units": self.units[k]} if self.units.get(k) else {})
        return out

    def result_shape(self) -> tuple[int, ...]:
        return (self.size,)


Plan = Grid | RandomDesign | Samples


def chunk_slices(size: int, chunk_size: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` cutting ``range(size)`` into chunks."""
    if chunk_size < 1:
        raise StageConfigError(f"chunk size must be >= 1, got {chunk_size}", "--chunk-size")
    return [(s, min(s + chunk_size, size)) for s in range(0, size, chunk_size)]
