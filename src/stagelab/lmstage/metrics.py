"""Metrics of a yaw response ([Cho2022] Sections 3.1.2-3.1.3, Figs. 12 and 14).

- converged yaw: the yaw at the end of the acceleration phase (``t = 0.1 s``);
- settling time: from the acceleration step until the yaw *vibration* stays
  inside the band (0.1 urad, Fig. 12), measured by its envelope:
  :func:`stagelab.signals.settling_time` with ``method="envelope"``;
  :func:`window_settling` applies the same definition to the yaw the
  integrators record over the settling window, each extremum refined by the
  parabola through its three samples;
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
from stagelab.signals import settling_from_extrema

__all__ = ["yaw_error", "abbe_error", "point_y", "point_names", "error_blocks", "window_settling"]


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


def _refined_extrema(yaw: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, value [rad] and time [s] of every extremum of the rows of ``yaw``, in order (row by row).

    An extremum is a sample where the first difference changes sign; its value
    and time are those of the parabola through it and its two neighbours (the
    sample itself where the three lie on a line).
    """
    y0, y1, y2 = yaw[:, :-2], yaw[:, 1:-1], yaw[:, 2:]
    rows, i = np.nonzero((y1 - y0) * (y2 - y1) < 0.0)  # the extremum is sample i + 1
    a, b, c = y0[rows, i], y1[rows, i], y2[rows, i]
    den = a - 2.0 * b + c
    flat = den == 0.0
    off = 0.5 * (a - c) / np.where(flat, 1.0, den)
    value = np.where(flat, b, b - 0.25 * (a - c) * off)
    time = np.where(flat, (i + 1) * dt, (i + 1 + off) * dt)
    return rows, value, time


def window_settling(yaw: np.ndarray, dt: float, band: float, *, unsettled_nan: bool = True) -> np.ndarray:
    """Settling time of the yaw vibration of each row by its envelope [s], shape (n,) ([Cho2022] Fig. 12).

    The envelope definition of :func:`stagelab.signals.settling_from_extrema`, on
    the extrema of each row refined by the parabola through their three samples.

    Parameters
    ----------
    yaw : ndarray, shape (n, W + 1)
        Yaw of each row at the steps 0..W of the settling window [rad].
    dt : float
        Time step [s]; times are counted from step 0.
    band : float
        Settling band [rad].
    unsettled_nan : bool
        NaN where the last amplitude in the window is above the band (the window
        ends inside the run); else such a row keeps its last settling before it.

    Returns
    -------
    ndarray
        0 where the vibration never leaves the band.
    """
    rows, value, time = _refined_extrema(yaw, dt)
    return settling_from_extrema(rows, value, time, yaw.shape[0], band, unsettled_nan=unsettled_nan)[0]
