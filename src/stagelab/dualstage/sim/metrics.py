"""Measurement-error metrics of the dual-stage platform, [Pechgraber2025] section 6.2.

The platform pose ``(y1, y2, theta)`` (crossbar positions at +-B/2 and the
pitch about the body x-axis) maps onto the lateral error of a point ``x`` of
the inspection line, Eq. (34)::

    Delta y_m(x, t) = (y1 + y2)/2 + h_i tan(theta) + x tan(psi) - y_d,
    psi = atan((y1 - y2)/B),

and its worst case over the inspection width ``w_i``, Eq. (35)::

    eps_m(t) = max_x Delta y_m(x, t),   x in [-w_i/2, w_i/2].

Eq. (35) as printed takes the *signed* maximum: a negative translation error
partly hides behind a yaw. stagelab reports it as printed (``eps_m``) and as
the worst absolute error ``max_x |Delta y_m|`` (``eps_m_abs``); see
docs/errata.md, [Pechgraber2025] "Simulation and measurement error".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.signals import rms

__all__ = [
    "InspectionArea",
    "PAPER_INSPECTION",
    "delta_y_m",
    "eps_m",
    "eps_m_abs",
    "eps_m_pair",
    "MeasurementError",
    "measurement_error",
    "relative_step_error",
]


@dataclass(frozen=True)
class InspectionArea:
    """Inspection geometry of [Pechgraber2025] section 6.2.

    The measurement error eps_m is evaluated over this area only.

    Parameters
    ----------
    w_i : float
        Inspection width along x [m] (paper: 0.6 m).
    h_i : float
        Effective standoff height of the measurement systems [m] (paper: 0.55 m).
    B : float
        Distance of the crossbar points carrying y1 and y2 [m] (Table 1: 562 mm).
    """

    w_i: float = 0.6
    h_i: float = 0.55
    B: float = 0.562

    def __post_init__(self) -> None:
        for name in ("w_i", "h_i", "B"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise StageConfigError(f"expected a positive length [m], received {getattr(self, name)!r}", key=name)
            object.__setattr__(self, name, v)


#: The paper's inspection area (w_i = 0.6 m, h_i = 0.55 m, B = 562 mm).
PAPER_INSPECTION = InspectionArea()


def _pose(y1, y2, theta):
    y1 = np.asarray(y1, dtype=float)
    y2 = np.asarray(y2, dtype=float)
    theta = np.asarray(theta, dtype=float)
    return np.broadcast_arrays(y1, y2, theta)


def delta_y_m(x, y1, y2, theta, y_d, area: InspectionArea = PAPER_INSPECTION) -> np.ndarray:
    """Lateral measurement error at ``x``, [Pechgraber2025] Eq. (34) [m].

    Parameters
    ----------
    x : float or array_like
        Position on the inspection line [m] (broadcast against the pose).
    y1, y2 : array_like
        Crossbar positions [m].
    theta : array_like
        Pitch about the body x-axis [rad].
    y_d : array_like
        Desired position [m].
    area : InspectionArea
        ``h_i`` and ``B``.
    """
    y1, y2, theta = _pose(y1, y2, theta)
    psi = np.arctan((y1 - y2) / area.B)
    return (0.5 * (y1 + y2) + area.h_i * np.tan(theta) + np.asarray(x, float) * np.tan(psi)) - np.asarray(y_d, float)


def _parts(y1, y2, theta, y_d, area):
    y1, y2, theta = _pose(y1, y2, theta)
    base = 0.5 * (y1 + y2) + area.h_i * np.tan(theta) - np.asarray(y_d, float)
    lever = 0.5 * area.w_i * np.abs((y1 - y2) / area.B)  # |tan(atan(u))| = |u|
    return base, lever


def eps_m(y1, y2, theta, y_d, area: InspectionArea = PAPER_INSPECTION) -> np.ndarray:
    """Worst-case error as printed: signed ``max_x Delta y_m``, Eq. (35) [m].

    Delta y_m is linear in x, so the maximum over ``[-w_i/2, w_i/2]`` is
    ``base + (w_i/2) |tan psi|`` with ``base`` the error at x = 0.
    """
    base, lever = _parts(y1, y2, theta, y_d, area)
    return base + lever  # [Pechgraber2025] Eq. (35)


def eps_m_abs(y1, y2, theta, y_d, area: InspectionArea = PAPER_INSPECTION) -> np.ndarray:
    """Worst-case absolute error ``max_x |Delta y_m|`` = ``|base| + (w_i/2)|tan psi|`` [m]."""
    base, lever = _parts(y1, y2, theta, y_d, area)
    return np.abs(base) + lever


def eps_m_pair(y1, y2, theta, y_d, area: InspectionArea = PAPER_INSPECTION) -> tuple[np.ndarray, np.ndarray]:
    """``(eps_m, eps_m_abs)`` in one pass (Eq. (35) as printed and with |.|) [m]."""
    base, lever = _parts(y1, y2, theta, y_d, area)
    return base + lever, np.abs(base) + lever


@dataclass(frozen=True)
class MeasurementError:
    """Measurement-error summary over a phase of a run.

    Attributes
    ----------
    eps_m_rms : float
        rms of the signed Eq. (35) error [m].
    eps_m_abs_rms : float
        rms of ``max_x |Delta y_m|`` [m].
    peak_abs : float
        max over the phase of ``max_x |Delta y_m|`` [m].
    n_samples : int
        Samples in the phase.
    """

    eps_m_rms: float
    eps_m_abs_rms: float
    peak_abs: float
    n_samples: int


def measurement_error(y1, y2, theta, y_d, mask=None, area: InspectionArea = PAPER_INSPECTION) -> MeasurementError:
    """rms and peak of Eqs. (34)-(35) over the samples selected by ``mask``.

    Parameters
    ----------
    y1, y2, theta, y_d : array_like, shape (N,)
        Pose [m, m, rad] and desired position [m].
    mask : array_like of bool, optional
        The measurement phase (constant velocity); all samples if omitted.
    """
    e = np.asarray(eps_m(y1, y2, theta, y_d, area))
    a = np.asarray(eps_m_abs(y1, y2, theta, y_d, area))
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != e.shape:
            raise StageConfigError(f"mask has shape {m.shape}, signals have {e.shape}", key="mask")
        if not m.any():
            raise StageConfigError("the mask selects no samples (empty measurement phase)", key="mask")
        e, a = e[m], a[m]
    return MeasurementError(eps_m_rms=float(rms(e)), eps_m_abs_rms=float(rms(a)), peak_abs=float(np.max(a)), n_samples=int(e.size))


def relative_step_error(nu, nu_ref, step_size=None) -> np.ndarray:
    """Motion error of decoupled coordinates relative to the step size (Fig. 10).

    Parameters
    ----------
    nu : array_like, shape (N, n)
        Decoupled coordinates [m sqrt(kg)] (any consistent unit).
    nu_ref : array_like, shape (N, n)
        Their references.
    step_size : float or array_like, shape (n,), optional
        Step size per coordinate; ``max_t |nu_ref|`` per coordinate if omitted.

    Returns
    -------
    ndarray, shape (n,)
        ``max_t |nu - nu_ref| / step_size`` per coordinate (the paper's
        "less than 2.5 % of the position end-value" is ``max(...) < 0.025``).
    """
    nu = np.atleast_2d(np.asarray(nu, dtype=float))
    ref = np.atleast_2d(np.asarray(nu_ref, dtype=float))
    if nu.shape != ref.shape:
        raise StageConfigError(f"nu has shape {nu.shape}, nu_ref has {ref.shape}", key="nu_ref")
    if step_size is None:
        step = np.max(np.abs(ref), axis=0)
    else:
        step = np.broadcast_to(np.abs(np.asarray(step_size, dtype=float)), (nu.shape[1],))
    if np.any(step == 0):
        raise StageConfigError("a coordinate has zero step size; pass step_size explicitly", key="step_size")
    return np.max(np.abs(nu - ref), axis=0) / step
