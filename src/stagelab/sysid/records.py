"""Generic parts of sampled input/output records: NaN gaps of the outputs and uniform sampling.

A record's sample times must be uniform for the exact (ZOH) simulation of the
fits; :func:`require_uniform` names the first irregular row. Output samples
may be missing (NaN): :func:`find_gaps` lists the runs per channel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from stagelab.errors import StageConfigError

__all__ = ["Gap", "find_gaps", "sample_time", "is_uniform", "require_uniform"]


@dataclass(frozen=True)
class Gap:
    """A run of NaN samples in one output channel.

    Attributes
    ----------
    channel : str
        Output name (``"y1"``, ...).
    start, stop : int
        First and last data row of the gap (0-based, inclusive).
    t_start, t_stop : float
        Their times [s].
    """

    channel: str
    start: int
    stop: int
    t_start: float
    t_stop: float

    def __str__(self) -> str:
        rows = f"row {self.start}" if self.start == self.stop else f"rows {self.start}-{self.stop}"
        return f"{self.channel}: NaN in data {rows} (t = {self.t_start:.6g} .. {self.t_stop:.6g} s)"


def find_gaps(t: np.ndarray, outputs: np.ndarray | None, names: Sequence[str]) -> tuple[Gap, ...]:
    """The NaN runs of each output channel ``names[j]`` of ``outputs`` (N, n) at the times ``t`` [s]."""
    if outputs is None:
        return ()
    gaps = []
    for j, name in enumerate(names):
        bad = ~np.isfinite(outputs[:, j])
        if not bad.any():
            continue
        idx = np.flatnonzero(bad)
        starts = idx[np.r_[True, np.diff(idx) > 1]]
        stops = idx[np.r_[np.diff(idx) > 1, True]]
        for a, b in zip(starts, stops):
            gaps.append(Gap(name, int(a), int(b), float(t[a]), float(t[b])))
    return tuple(gaps)


def sample_time(t: np.ndarray) -> float:
    """Mean spacing of the sample times ``t`` [s]."""
    return float((t[-1] - t[0]) / (t.size - 1))


def _jitter(t: np.ndarray) -> float:
    """Spacing error that the float64 representation of the times alone can cause [s]
    (absolute time stamps: 1.7e9 s carries 2.4e-7 s, a quarter of a 1 kHz step in 1e3)."""
    return 4.0 * float(np.spacing(np.max(np.abs(t))))


def is_uniform(t: np.ndarray, rtol: float = 1e-4) -> bool:
    """Whether the samples are equally spaced to ``rtol`` of the sample time (or the times' float resolution)."""
    dt = sample_time(t)
    return bool(np.max(np.abs(np.diff(t) - dt)) <= max(rtol * dt, _jitter(t)))


def require_uniform(t: np.ndarray, rtol: float = 1e-4) -> None:
    """Raise naming the first irregular row unless the sampling of ``t`` is uniform.

    Raises
    ------
    StageConfigError
        With the row, its step and the typical sample time.
    """
    dts = np.diff(t)
    typical = float(np.median(dts))
    bad = np.flatnonzero(np.abs(dts - typical) > max(rtol * typical, _jitter(t)))
    if not bad.size and not is_uniform(t, rtol):  # a slow drift of the step
        bad = np.array([int(np.argmax(np.abs(dts - sample_time(t))))])
    if bad.size:
        i = int(bad[0]) + 1
        raise StageConfigError(
            f"non-uniform sampling at data row {i}: step {dts[i - 1]:.6g} s, typical sample time {typical:.6g} s; "
            "resample the record (resample=True, --resample) to use it",
            "t",
        )
