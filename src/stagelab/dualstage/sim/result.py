"""Result of one dual-stage simulation run: :class:`SimulationResult` and :func:`summary`.

The run keeps its time series as named arrays over ``t`` with units and long
names, and its provenance in ``attrs`` (seed, stage, mode, disturbance set,
settings, timings). :meth:`SimulationResult.to_dataset` gives the
:class:`xarray.Dataset` (the layout written to netCDF), :meth:`~SimulationResult.plot`
the figure of its trajectory kind, :func:`summary` the scalar figures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from stagelab.dualstage.sim.metrics import relative_step_error
from stagelab.errors import StageConfigError
from stagelab.signals import highpass, rms

__all__ = ["SimulationResult", "summary"]


def _frozen(mapping: Mapping) -> Mapping:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True, eq=False, repr=False)
class SimulationResult:
    """Time series of one closed-loop (or open-loop) run.

    Attributes
    ----------
    data : mapping of str to ndarray
        Variables over ``t`` (``t`` [s] included), in dataset order: true and
        measured coordinates, forces, pusher, gap, friction, references, the
        regime blend, the measurement phase and the errors of Eqs. (34)-(35).
    meta : mapping of str to dict
        Per variable its attributes (``units``, ``long_name``).
    attrs : mapping
        Provenance and settings (the dataset's ``attrs``).
    """

    data: Mapping[str, np.ndarray]
    meta: Mapping[str, Mapping[str, str]]
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if "t" not in self.data:
            raise StageConfigError("a simulation result needs the time axis 't'", key="t")
        n = self.data["t"].shape[0]
        for name, v in self.data.items():
            if v.shape[0] != n:
                raise StageConfigError(f"expected {n} samples for {name!r}, received {v.shape[0]}", key=name)
        object.__setattr__(self, "data", _frozen(self.data))
        object.__setattr__(self, "meta", _frozen({k: _frozen(v) for k, v in self.meta.items()}))
        object.__setattr__(self, "attrs", _frozen(self.attrs))

    @property
    def t(self) -> np.ndarray:
        """Sample times [s]."""
        return self.data["t"]

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the variables over ``t`` (without ``t``)."""
        return tuple(k for k in self.data if k != "t")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def __contains__(self, name: object) -> bool:
        return name in self.data

    def __repr__(self) -> str:
        t = self.t
        span = float(t[-1] - t[0]) if t.size else 0.0
        a = self.attrs
        return (f"<SimulationResult {a.get('trajectory', '?')}, {a.get('mode', '?')} mode, stage "
                f"{a.get('stage', '?')}: {t.size} samples over {span:.6g} s, {len(self.names)} variables, "
                f"seed {a.get('seed', '?')}>")

    def summary(self, hp_fc: float = 0.5) -> dict:
        """Scalar figures of the run (see :func:`summary`)."""
        return summary(self, hp_fc)

    def to_dataset(self):
        """The run as an :class:`xarray.Dataset` over ``t`` (units and long names as variable attributes)."""
        import xarray as xr  # xarray is heavy and only needed for datasets: kept off the import path

        data_vars = {k: ("t", v, dict(self.meta.get(k, {}))) for k, v in self.data.items() if k != "t"}
        ds = xr.Dataset(data_vars, coords={"t": ("t", self.t, dict(self.meta.get("t", {})))})
        ds.attrs.update(self.attrs)
        return ds

    def plot(self, ax=None):
        """The figure of this run's trajectory: Fig. 10 (steps), the static hold, or Fig. 11 (traverse).

        Parameters
        ----------
        ax : matplotlib Axes or array of Axes, optional
            Draw into these (one axes for a static hold, 2 for steps, 4 for a
            traverse) instead of a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        # plotting is optional: keeps matplotlib off the import path
        from stagelab.plots import dualstage as pdp

        ds = self.to_dataset()
        kind = self.attrs.get("trajectory")
        if kind == "steps":
            return pdp.steps_figure(ds, axes=ax)
        if kind == "static":
            return pdp.static_hold_figure(ds, ax=ax)
        if self.attrs.get("mode") == "spindle":
            return pdp.traverse_figure(ds, spindle=ds, axes=ax)  # the SD run in both error panels, labelled SD
        return pdp.traverse_figure(ds, axes=ax)


def summary(run: "SimulationResult | Any", hp_fc: float = 0.5) -> dict:
    """Scalar results of a run (SI): the figures the CLI and the reproduction print.

    Keys: ``eps_m_rms`` (Eq. (35) as printed, measured pose, measurement phase),
    ``eps_m_abs_rms`` (max_x |Delta y_m|), ``eps_m_true_rms`` (true pose),
    ``peak_abs`` (max |Delta y_m| in the phase), ``steps``, ``wall_s``, ``seed``;
    spindle mode adds ``trend`` (max |eps_m| over the run) and ``hp_rms`` (eps_m
    high-passed at ``hp_fc`` [Hz]); steps add ``step_error_rel`` (per channel) and
    ``step_error_rel_max`` (Fig. 10's "< 2.5 %").

    Parameters
    ----------
    run : SimulationResult or xarray.Dataset
        A run, or its dataset (e.g. read back from netCDF).
    hp_fc : float
        High-pass corner of the spindle-drive figure [Hz].
    """
    if isinstance(run, SimulationResult):
        cols, attrs = run.data, run.attrs
    else:
        cols, attrs = {k: run[k].values for k in (*run.data_vars, "t")}, run.attrs
    m = cols["measuring"].astype(bool)
    out = {
        "eps_m_rms": float(rms(cols["eps_m"][m])),
        "eps_m_abs_rms": float(rms(cols["eps_m_abs"][m])),
        "eps_m_true_rms": float(rms(cols["eps_m_true"][m])),
        "peak_abs": float(np.max(cols["eps_m_abs"][m])),
        "steps": int(attrs.get("steps", cols["t"].size)),
        "wall_s": float(attrs.get("wall_s", float("nan"))),
        "seed": int(attrs.get("seed", 0)),
        "mode": attrs.get("mode", ""),
        "trajectory": attrs.get("trajectory", ""),
    }
    if attrs.get("mode") == "spindle":
        t = cols["t"]
        e = cols["eps_m"]
        out["trend"] = float(np.max(np.abs(e)))
        out["hp_rms"] = float(rms(highpass(e, 1.0 / (t[1] - t[0]), hp_fc)[m]))
    if "nu_yaw" in cols:
        names = ("yaw", "pitch", "translation")
        nu = np.column_stack([cols[f"nu_{n}"] for n in names])
        ref = np.column_stack([cols[f"nu_{n}_ref"] for n in names])
        step = float(np.max(np.abs(ref)))
        rel = relative_step_error(nu, ref, step_size=step)
        out["step_error_rel"] = dict(zip(names, rel.tolist()))
        out["step_error_rel_max"] = float(np.max(rel))
    return out
