"""Whether the platform follows its motion profile: travelled against commanded distance, friction against drive.

The open-loop drive of [Cho2022] pushes with ``F = m a_ref(t)``; the blocks
resist with ``mu N_n`` (weight share plus the lateral reaction, e.g. of a
parallelism preload, [Cho2022] Eq. (10)). When the friction at rest reaches the
drive force the platform creeps a few micrometres instead of travelling its
profile, and the "converged yaw" of such a run is that of a platform standing
still. :func:`motion` compares the distance travelled at the end of a run with
the commanded one and gives the forces for the message; the severity decides
what the callers do (``stagelab yaw`` refuses a platform that does not follow,
warns about one that lags; sweeps and designs mark or refuse such cells).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from stagelab.errors import SimulationError
from stagelab.lmstage.pack import Packed

__all__ = ["STUCK_FRACTION", "LAG_FRACTION", "Motion", "motion", "commanded_travel", "rest_friction", "require_drive"]

#: Travelled over commanded distance below which the platform does not follow its profile.
STUCK_FRACTION = 0.1
#: Below this (and not below :data:`STUCK_FRACTION`) the platform lags its profile.
LAG_FRACTION = 0.9


@dataclass(frozen=True)
class Motion:
    """Travel of the platform against its profile (floats for one stage, arrays (n,) for a batch).

    Attributes
    ----------
    travelled : float or ndarray
        Distance travelled at time ``t`` [m].
    commanded : float or ndarray
        Distance of the motion profile at ``t`` [m].
    friction : float or ndarray
        Coulomb friction of the blocks at rest, ``mu sum N_n`` with the lateral
        reactions of the starting state [N].
    drive : float or ndarray
        Feed-forward drive force ``m a`` of the acceleration phase [N].
    t : float
        Time of the comparison [s] (end of the run).
    """

    travelled: Any
    commanded: Any
    friction: Any
    drive: Any
    t: float

    @property
    def fraction(self) -> Any:
        """``travelled / commanded`` (1 where nothing is commanded)."""
        c = np.asarray(self.commanded, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(c != 0, np.asarray(self.travelled, dtype=float) / np.where(c != 0, c, 1.0), 1.0)
        return float(out) if out.ndim == 0 else out

    @property
    def stuck(self) -> Any:
        """The platform does not follow its profile (travelled below :data:`STUCK_FRACTION` of it)."""
        out = np.asarray(self.fraction) < STUCK_FRACTION
        return bool(out) if out.ndim == 0 else out

    @property
    def lags(self) -> Any:
        """The platform follows, but lags its profile (below :data:`LAG_FRACTION`)."""
        f = np.asarray(self.fraction)
        out = (f >= STUCK_FRACTION) & (f < LAG_FRACTION)
        return bool(out) if out.ndim == 0 else out

    def row(self, i: int) -> "Motion":
        """The motion of design ``i`` of a batch."""
        pick = [float(np.asarray(v).reshape(-1)[i]) for v in (self.travelled, self.commanded, self.friction, self.drive)]
        return Motion(*pick, t=self.t)

    def message(self) -> str:
        """One line with the numbers: travelled vs commanded, friction vs drive force (one stage)."""
        verb = "does not follow" if self.stuck else ("lags" if self.lags else "follows")
        text = (f"the platform {verb} its profile: it travels {_length(self.travelled)} of the commanded "
                f"{_length(self.commanded)} by t = {self.t:.3g} s ({100 * self.fraction:.3g} %)")
        relation = "exceeds" if self.friction >= self.drive else "below"
        return text + f"; friction at rest {_force(self.friction)} {relation} the drive force m a = {_force(self.drive)}"


    def check(self) -> None:
        """Raise :class:`~stagelab.errors.SimulationError` (the numbers and what to change) if :attr:`stuck`."""
        if self.stuck:
            raise SimulationError(f"{self.message()}; lower mu or the parallelism error, or raise the acceleration")

    @property
    def yaw_label(self) -> str:
        """How a table names the yaw at the end of the acceleration: "converged" only for a platform that follows."""
        if self.stuck or self.lags:
            return "yaw (t = end of acceleration; the platform lags its profile)"
        return "converged yaw (t = end of acceleration)"


def commanded_travel(inputs: Packed, t: float) -> np.ndarray:
    """Distance of each row's trapezoidal profile at time ``t`` [m], shape (n,)."""
    from stagelab.lmstage.model import reference  # numba: the compiled profile; keeps numba off the import path

    return np.array([reference(row, float(t))[2] for row in inputs.params])


def rest_friction(inputs: Packed) -> np.ndarray:
    """Coulomb friction at rest of each row [N], shape (n,), with the lateral reactions of the starting state.

    newton-euler: ``mu sum (W_n + |k_n e_n|)`` (the rail offsets push the blocks
    at rest, [Cho2022] Fig. 15); cho2022: ``mu (m g + |sum k_n e_n|)`` (Eq. (10)).
    """
    used = inputs.block_used()
    mu = inputs.column("mu")
    ke = np.where(used, inputs.block_column("k") * inputs.block_column("e"), 0.0)
    lateral = np.where(inputs.flags["lateral_friction"], 1.0, 0.0)
    ne = mu * np.sum(np.where(used, inputs.block_column("w"), 0.0) + lateral[:, None] * np.abs(ke), axis=1)
    sx = np.where(inputs.block_column("x") >= 0.0, 1.0, -1.0)
    cho = mu * (inputs.column("m") * inputs.column("g") + np.abs(np.sum(sx * ke, axis=1)))
    return np.where(inputs.is_cho2022(), cho, ne)


def motion(inputs: Packed, travelled: np.ndarray, t: float) -> Motion:
    """:class:`Motion` of each row from the distance ``travelled`` at time ``t`` [m], [s]."""
    return Motion(
        travelled=np.asarray(travelled, dtype=float),
        commanded=commanded_travel(inputs, t),
        friction=rest_friction(inputs),
        drive=inputs.column("m") * np.abs(inputs.column("acc")),
        t=float(t),
    )


def require_drive(inputs: Packed, what: str = "the stage") -> None:
    """Refuse, before any simulation, open-loop rows whose friction at rest reaches the drive force ``m a``.

    Such a platform creeps micrometres instead of travelling its profile.

    Raises
    ------
    SimulationError
        With the forces of the first such row.
    """
    friction, drive = rest_friction(inputs), inputs.column("m") * np.abs(inputs.column("acc"))
    bad = np.nonzero(~inputs.flags["servo"] & (friction >= drive))[0]
    if bad.size:
        i = int(bad[0])
        raise SimulationError(f"the platform of {what} cannot follow its profile: friction at rest "
                              f"{_force(friction[i])} exceeds the open-loop drive force m a = {_force(drive[i])}; "
                              "lower mu or the parallelism error, or raise the acceleration")


def _length(v: float) -> str:
    a = abs(v)
    for scale, unit in ((1.0, "m"), (1e-3, "mm"), (1e-6, "um")):
        if a >= scale:
            return f"{v / scale:.3g} {unit}"
    return f"{v * 1e9:.3g} nm"


def _force(v: float) -> str:
    return f"{v / 1e3:.3g} kN" if abs(v) >= 1e3 else f"{v:.3g} N"
