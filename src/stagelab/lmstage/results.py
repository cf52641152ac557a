"""Result objects of the yaw model: one run, a batch, a refined batch (a study is a :class:`stagelab.sweep.SweepResult`).

Each is frozen, has a short ``repr``, ``.to_dataset()`` (an
:class:`xarray.Dataset` with the SI units in the attributes) and, where there
is a figure for it, ``.plot()`` (drawn by :mod:`stagelab.plots`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from stagelab.lmstage.motion import Motion
from stagelab.lmstage.options import Numerics, YawModel

if TYPE_CHECKING:  # type hints only
    from stagelab.lmstage.params import LMStage

__all__ = ["YawResult", "BatchResult", "ConvergedBatch"]


def _fmt(value: float, scale: float, unit: str) -> str:
    return f"{value * scale:.4g} {unit}" if math.isfinite(value) else f"nan {unit}"


@dataclass(frozen=True, repr=False)
class YawResult:
    """Yaw response of one stage (:func:`stagelab.lmstage.simulate`).

    Attributes
    ----------
    stage : LMStage
        The simulated stage (after study parameters).
    model : YawModel
        Equations of motion and parallelism reading.
    numerics : Numerics
        How it was integrated.
    t : ndarray
        Time [s].
    x, y, theta : ndarray
        Travel, lateral displacement [m] and yaw [rad] (for ``cho2022`` x, y are the pole).
    yaw : float
        Yaw at the end of the acceleration phase [rad].
    settling_time : float
        Time from the acceleration step until the yaw vibration stays within ``band`` [s] (NaN: not settled).
    band : float
        Settling band [rad].
    t_conv : float
        Time at which ``yaw`` is read [s].
    dt : float
        Time step [s].
    convergence : dict
        Step-halving check: ``{"dt_half": ..., "yaw_change": ..., "settling_change_s": ..., "converged": bool}``
        (of the integration: a platform that stands still converges too, see ``motion``).
    motion : Motion, optional
        Travelled against commanded distance at ``t_conv`` and friction against
        drive force (:mod:`stagelab.lmstage.motion`): ``motion.stuck`` when the
        platform does not follow its profile, ``motion.lags`` when it lags it.
    """

    stage: "LMStage"
    model: YawModel
    numerics: Numerics
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    yaw: float
    settling_time: float
    band: float
    t_conv: float
    dt: float
    convergence: dict = field(default_factory=dict)
    motion: Motion | None = None

    @property
    def follows_profile(self) -> bool:
        """Whether the platform travelled at least :data:`~stagelab.lmstage.motion.STUCK_FRACTION` of its profile."""
        return self.motion is None or not self.motion.stuck

    @property
    def formulation(self) -> str:
        """Equations of motion (``model.formulation``)."""
        return self.model.formulation

    @property
    def yaw_urad(self) -> float:
        """Converged yaw [urad]."""
        return self.yaw * 1e6

    def __repr__(self) -> str:
        moving = "" if self.motion is None or not (self.motion.stuck or self.motion.lags) else f"; {self.motion.message()}"
        return (f"YawResult({self.stage.name!r}, {self.model.formulation}, {self.numerics.scheme}: yaw "
                f"{_fmt(self.yaw, 1e6, 'urad')}, settling {_fmt(self.settling_time, 1e3, 'ms')}, {self.t.size} samples{moving})")

    def to_dataset(self):
        """The time series as an xarray Dataset (SI units in attrs)."""
        import xarray as xr  # xarray is heavy: kept off the import path

        return xr.Dataset(
            {
                "x": ("time", self.x, {"units": "m"}),
                "y": ("time", self.y, {"units": "m"}),
                "theta": ("time", self.theta, {"units": "rad"}),
            },
            coords={"time": ("time", self.t, {"units": "s"})},
            attrs={
                "stage": self.stage.name,
                "formulation": self.model.formulation,
                "numerics": self.numerics.scheme,
                "yaw_rad": self.yaw,
                "settling_time_s": self.settling_time,
            },
        )

    def plot(self, ax=None):
        """Yaw against time with the settling band ([Cho2022] Figs. 10/12); returns the Figure.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into this Axes (default: a new Figure).
        """
        from stagelab.plots.lmstage import yaw_response_figure  # plotting is optional: keeps matplotlib off the import path

        return yaw_response_figure(self, ax=ax)


@dataclass(frozen=True, repr=False)
class BatchResult:
    """Result of :func:`stagelab.lmstage.simulate.simulate_batch`.

    Attributes
    ----------
    yaw : ndarray, shape (n,)
        Yaw at the end of the acceleration phase [rad] ("convergence value").
    settling_time : ndarray, shape (n,)
        Time from the acceleration step until the yaw vibration stays inside
        the band [s]; NaN if it does not within the window.
    peak : ndarray, shape (n,)
        Largest |yaw| within the settling window [rad].
    final : ndarray, shape (n, 6)
        Final states.
    t : ndarray or None
        Recorded times [s].
    states : ndarray or None, shape (n, nt, 6)
        Recorded states (x, x', y, y', theta, theta').
    dt : float
        Time step [s].
    method : str
        ``"rk4"``, ``"exact"`` or ``"implicit-euler"``.
    """

    yaw: np.ndarray
    settling_time: np.ndarray
    peak: np.ndarray
    final: np.ndarray
    t: np.ndarray | None
    states: np.ndarray | None
    dt: float
    method: str

    def __repr__(self) -> str:
        rec = "" if self.states is None else f", {self.states.shape[1]} samples"
        return f"BatchResult({self.yaw.size} designs, {self.method}, dt {self.dt:g} s{rec})"

    def to_dataset(self):
        """Metrics per design (and the recorded states, if any) as an xarray Dataset (SI units in attrs)."""
        import xarray as xr  # xarray is heavy: kept off the import path

        data = {
            "yaw": ("design", self.yaw, {"units": "rad"}),
            "settling_time": ("design", self.settling_time, {"units": "s"}),
            "peak": ("design", self.peak, {"units": "rad"}),
            "final": (("design", "state"), self.final),
        }
        coords: dict[str, Any] = {"design": np.arange(self.yaw.size), "state": list(_STATES)}
        if self.states is not None:
            data["states"] = (("design", "time", "state"), self.states)
            coords["time"] = ("time", self.t, {"units": "s"})
        return xr.Dataset(data, coords=coords, attrs={"method": self.method, "dt_s": self.dt})


_STATES = ("x", "vx", "y", "vy", "theta", "omega")


@dataclass(frozen=True, repr=False)
class ConvergedBatch:
    """Result of :func:`stagelab.lmstage.converge_batch`: each design at the coarsest step that passed the step-halving check.

    Attributes
    ----------
    yaw, settling_time, peak : ndarray, shape (n,)
        As :class:`BatchResult` [rad], [s], [rad], at step ``dt``.
    dt : ndarray, shape (n,)
        Step of each design's result [s].
    dt_half : ndarray, shape (n,)
        Step of its last check run (``dt / 2``) [s].
    change : ndarray, shape (n,)
        ``max |theta_half - theta| / max |theta|`` over the whole run at the last check.
    settling_half : ndarray, shape (n,)
        Settling time of the last check run [s].
    converged : ndarray of bool, shape (n,)
        ``change < tol``; where False, the values are those of the last (finest)
        pair of runs and :func:`stagelab.lmstage.simulate` would raise.
    final : ndarray, shape (n, 6)
        Final states.
    samples : ndarray, shape (n, len(sample_times), 6)
        States at ``sample_times`` (nearest step, clipped to the run).
    t, states : tuple of ndarray or None
        ``keep_states=True``: each design's time grid and recorded states (every step).
    method : str
        Integrator (as :attr:`BatchResult.method`).
    """

    yaw: np.ndarray
    settling_time: np.ndarray
    peak: np.ndarray
    dt: np.ndarray
    dt_half: np.ndarray
    change: np.ndarray
    settling_half: np.ndarray
    converged: np.ndarray
    final: np.ndarray
    samples: np.ndarray
    t: tuple | None
    states: tuple | None
    method: str

    def __repr__(self) -> str:
        return f"ConvergedBatch({self.yaw.size} designs, {self.method}, {int(np.sum(self.converged))} converged)"

    def to_dataset(self):
        """Metrics and steps per design as an xarray Dataset (SI units in attrs)."""
        import xarray as xr  # xarray is heavy: kept off the import path

        d = "design"
        return xr.Dataset(
            {
                "yaw": (d, self.yaw, {"units": "rad"}),
                "settling_time": (d, self.settling_time, {"units": "s"}),
                "peak": (d, self.peak, {"units": "rad"}),
                "dt": (d, self.dt, {"units": "s"}),
                "dt_half": (d, self.dt_half, {"units": "s"}),
                "change": (d, self.change, {"units": "1"}),
                "settling_half": (d, self.settling_half, {"units": "s"}),
                "converged": (d, self.converged),
                "final": ((d, "state"), self.final),
            },
            coords={d: np.arange(self.yaw.size), "state": list(_STATES)},
            attrs={"method": self.method},
        )
