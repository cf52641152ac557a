"""Metrics of a yaw response ([Cho2022] Sections 3.1.2-3.1.3, Figs. 12 and 14).

- converged yaw: the yaw at the end of the acceleration phase (``t = 0.1 s``);
- settling time: from the acceleration step until the yaw *vibration* stays
  inside the band (0.1 urad, Fig. 12), measured by its envelope:
  :func:`stagelab.signals.settling_time` with ``method="envelope"`` (the
  compiled integrator applies the same definition online);
- yaw-induced position error: x-displacement of block 2 minus block 4
  (Fig. 14), ``e = theta (y_2 - y_4)``;
- Abbe error at a named point: x-displacement of the point relative to the
  measuring point (default the drive line), ``theta (y_point - y_meas)``.
  Points are the blocks, the point masses and the ``[[platform.points]]`` of
  the stage file by name, ``"cm"``, ``"centre"``, ``"drive"``, or an
  ``(x, y)`` pair [m].
"""

from __future__ import annotations

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.lmstage.params import LMStage

__all__ = ["yaw_error", "abbe_error", "point_y", "point_names", "error_blocks"]


def error_blocks(stage: LMStage) -> tuple[str, str]:
    """The two blocks of Fig. 14: ``"2"`` and ``"4"`` if present, else the last block of the first and last rail."""
    names = [b.name for b in stage.blocks]
    if "2" in names and "4" in names:
        return "2", "4"
    rails = list(stage.rails().values())
    return rails[0][-1].name, rails[-1][-1].name


def point_names(stage: LMStage) -> list[str]:
    """Names :func:`point_y` knows: ``cm``, ``centre``, ``drive``, the named points, point masses and blocks."""
    return (
        ["cm", "centre", "drive"]
        + [p.name for p in stage.platform.points]
        + [p.name for p in stage.platform.point_masses]
        + [b.name for b in stage.blocks]
    )


def point_y(stage: LMStage, point) -> float:
    """Lateral (body y) coordinate of a point of the platform [m].

    Parameters
    ----------
    stage : LMStage
        The stage.
    point : str or (float, float)
        ``"cm"`` (centre of mass), ``"centre"`` (geometric centre), ``"drive"``
        (the drive line), the name of a ``[[platform.points]]`` entry, of a point
        mass or of a block; or body coordinates ``(x, y)`` [m].
    """
    if isinstance(point, (tuple, list)):
        if len(point) != 2:
            raise StageConfigError(f"expected a point name or (x, y) in m, got {point!r}", "point")
        return float(point[1])
    if point == "cm":
        return stage.platform.centre_of_mass[1]
    if point == "centre":
        return 0.0
    if point == "drive":
        return stage.drive.offset
    for group in (stage.platform.points, stage.platform.point_masses, stage.blocks):
        for item in group:
            if item.name == point:
                return item.y
    raise StageConfigError(f"unknown point {point!r}; known points: {', '.join(point_names(stage))}", "point")


def yaw_error(stage: LMStage, theta: float | np.ndarray) -> float | np.ndarray:
    """Yaw-induced position error of [Cho2022] Fig. 14 [m].

    x-displacement of block 2 minus that of block 4 for a small yaw ``theta``
    (body point displacement ``dx = theta y``): ``e = theta (y_2 - y_4)``.
    """
    a, b = error_blocks(stage)
    return theta * (point_y(stage, a) - point_y(stage, b))


def abbe_error(stage: LMStage, theta: float | np.ndarray, point, measured_at="drive") -> float | np.ndarray:
    """Abbe error at ``point`` [m]: its x-displacement relative to the measuring point.

    A small yaw ``theta`` [rad] moves a body point (x_b, y_b) by ``dx = theta y_b``
    (sign convention of :mod:`stagelab.lmstage.model`), so a position measured
    at ``measured_at`` (default the drive line, where the drive's encoder acts)
    is off at ``point`` by ``theta (y_point - y_measured_at)``: the Abbe offset
    times the yaw. [Cho2022] Fig. 14's yaw error is the case block 2 vs block 4
    (:func:`yaw_error`).

    Parameters
    ----------
    stage : LMStage
        The stage.
    theta : float or ndarray
        Yaw [rad].
    point, measured_at : str or (float, float)
        Points as in :func:`point_y` (names or body coordinates [m]).

    Returns
    -------
    float or ndarray
        [m]
    """
    return theta * (point_y(stage, point) - point_y(stage, measured_at))
