"""Robustness of a fixed dual-stage controller to parameter uncertainty ([Pechgraber2025] Secs. 5.2-6.3).

:func:`robustness` draws plants around a stage (seeded
:class:`numpy.random.Generator`: the same seed gives the same plants), keeps
the controller FIXED (its own decoupling transforms and gains,
:class:`~stagelab.dualstage.control.loops.FixedController`) and evaluates for every plant

- per regime (stiction, sliding) and channel (yaw, pitch, translation) the
  margins of the channel loop (crossover, phase, gain and modulus margin);
- per regime the MIMO closed-loop stability with the full coupled plant;
- optionally the 10 kHz closed-loop traverse at one velocity and its
  measurement error eps_m (Eq. (35), RMS over the measurement phase).

The plants are evaluated in chunks by :func:`stagelab.sweep.run_sweep`,
in-process or on a Dask cluster (``scheduler=``), with the same numbers
either way. :class:`RobustnessResult` holds the Dataset over ``sample``
(``.to_dataset()``), the JSON summary (``.summary()``) and the figure
(``.plot()``).

Uncertainties are relative: ``Uncertainty("m_p", 0.1)`` draws
``m_p = m_p,nominal (1 + 0.1 u)`` with ``u`` uniform on [-1, 1], or with
``distribution="normal"`` ``u`` standard normal truncated to [-3, 3] (``rel``
is then the relative standard deviation).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from stagelab.config import StageDocument, load_stage
from stagelab.dualstage.control.controller import DualStageControl, build_control
from stagelab.dualstage.control.loops import FixedController
from stagelab.dualstage.control.spec import stage_controller
from stagelab.dualstage.control.modal import MODE_NAMES
from stagelab.dualstage.loader import load
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.params import PARAMETERS, DualStage
from stagelab.dualstage.sim.controller_setup import ControlSetup, control_setup
from stagelab.dualstage.sim.disturbances import DisturbanceSet
from stagelab.dualstage.sim.batch import simulate_batch
from stagelab.dualstage.sim.settings import SimSettings
from stagelab.dualstage.sim.simulate import load_disturbances
from stagelab.dualstage.sim.trajectories import traverse
from stagelab.errors import StageConfigError
from stagelab.sweep import Samples, SweepStats, check_scheduler_address, run_sweep, scheduler_address
from stagelab.units import parse_quantity

__all__ = ["DISTRIBUTIONS", "REGIMES", "MARGINS", "Uncertainty", "parse_uncertainty", "draw_plants",
           "PlantEvaluator", "RobustnessResult", "robustness", "summarize"]

#: Distributions of the relative deviation.
DISTRIBUTIONS = ("uniform", "normal")
#: Friction regimes evaluated.
REGIMES = ("stiction", "sliding")
#: Margins per regime and channel, with their units.
MARGINS = {"crossover_hz": "Hz", "phase_margin_deg": "deg", "gain_margin_db": "dB", "modulus_margin": "1"}
_TRUNCATE = 3.0  # normal draws beyond this many standard deviations are drawn again


@dataclass(frozen=True)
class Uncertainty:
    """Relative uncertainty of one dual-stage parameter.

    Parameters
    ----------
    name : str
        Parameter name of :data:`stagelab.dualstage.params.PARAMETERS` (``m_p``, ``k1``, ...).
    rel : float
        Half-width of the uniform band, or the standard deviation of the normal
        distribution, relative to the nominal value [-].
    """

    name: str
    rel: float

    def __post_init__(self) -> None:
        if self.name not in PARAMETERS.names:
            raise StageConfigError(f"unknown parameter {self.name!r}; expected one of "
                                   f"{', '.join(PARAMETERS.names)}", key="--uncertainty")
        rel = float(self.rel)
        if not (math.isfinite(rel) and rel > 0):
            raise StageConfigError(f"{self.name}: expected a relative uncertainty > 0, received {self.rel!r}",
                                   key="--uncertainty")
        object.__setattr__(self, "rel", rel)

    def check(self, distribution: str) -> None:
        """Raise unless every drawn value keeps the sign of the nominal one (``rel < 1``, or ``< 1/3`` for normal)."""
        limit = 1.0 if distribution == "uniform" else 1.0 / _TRUNCATE
        if self.rel >= limit:
            raise StageConfigError(
                f"{self.name}={self.rel:g}: a {distribution} relative uncertainty must be below {limit:.4g} "
                f"(the parameter would reach zero)", key="--uncertainty")


def parse_uncertainty(spec: str) -> Uncertainty:
    """``"KEY=REL"`` (``"m_p=10%"``, ``"k1=0.2"``) as an :class:`Uncertainty`."""
    name, sep, rel = str(spec).partition("=")
    if not sep or not name.strip() or not rel.strip():
        raise StageConfigError(f"expected KEY=REL (e.g. m_p=10%), received {spec!r}", key="--uncertainty")
    return Uncertainty(name.strip(), parse_quantity(rel.strip(), "1", key="--uncertainty"))


def _check_distribution(distribution: str) -> str:
    if distribution not in DISTRIBUTIONS:
        raise StageConfigError(f"expected a distribution {' or '.join(DISTRIBUTIONS)}, received {distribution!r}",
                               key="--distribution")
    return distribution


def _deviations(rng: np.random.Generator, n: int, distribution: str) -> np.ndarray:
    """``n`` draws of ``u``: uniform on [-1, 1] or standard normal truncated to [-3, 3] (redrawn)."""
    if distribution == "uniform":
        return rng.uniform(-1.0, 1.0, n)
    u = rng.standard_normal(n)
    bad = np.abs(u) > _TRUNCATE
    while np.any(bad):
        u[bad] = rng.standard_normal(int(bad.sum()))
        bad = np.abs(u) > _TRUNCATE
    return u


def draw_plants(stage: DualStage, uncertainties: Sequence[Uncertainty], n: int, seed: int,
                distribution: str = "uniform") -> Samples:
    """The uncertain parameters of ``n`` plants, drawn in the order given from ``default_rng(seed)``.

    Returns
    -------
    stagelab.sweep.Samples
        One array per parameter (absolute values [SI]) along ``sample``.
    """
    rng = np.random.default_rng(int(seed))
    values = {u.name: getattr(stage, u.name) * (1.0 + u.rel * _deviations(rng, int(n), distribution))
              for u in uncertainties}
    info = {"seed": int(seed), "distribution": distribution, "rel": {u.name: u.rel for u in uncertainties},
            "nominal": {u.name: getattr(stage, u.name) for u in uncertainties}}
    return Samples(values, "sample", units={u.name: PARAMETERS[u.name].unit for u in uncertainties}, info=info)


def _metric_names(simulate: bool) -> list[str]:
    names = [f"{m}.{reg}.{ch}" for m in MARGINS for reg in REGIMES for ch in MODE_NAMES]
    names += [f"mimo_stable.{reg}" for reg in REGIMES]
    return names + (["eps_m_rms_um"] if simulate else [])


@dataclass(frozen=True, eq=False)
class PlantEvaluator:
    """Margins (and optionally eps_m) of one fixed controller on given plants; picklable, for :func:`run_sweep`.

    Attributes
    ----------
    stage : DualStage
        The nominal plant; each point replaces its uncertain parameters.
    controller : FixedController
        The controller, frozen.
    f_range : (float, float)
        Starting frequency range of the margin search [Hz].
    n : int
        Grid points of the margin search.
    velocity : float or None
        Traverse velocity [m/s] of the closed-loop run for eps_m; None: no simulation.
    control : ControlSetup or None
        The discrete controller of the simulation (the nominal transforms, fixed).
    disturbances : DisturbanceSet or None
        Disturbances of the simulation.
    seed : int
        Seed of the simulation's random disturbances (the same for every plant).
    """

    stage: DualStage
    controller: FixedController
    f_range: tuple = (0.1, 5000.0)
    n: int = 4000
    velocity: float | None = None
    control: ControlSetup | None = None
    disturbances: DisturbanceSet | None = None
    seed: int = 0

    def fingerprint(self) -> str:
        return (f"PlantEvaluator({self.stage!r}, fs={self.controller.fs}, sos={[s.tolist() for s in self.controller.sos]}, "
                f"T={[[t.tolist() for t in v] for v in self.controller.transforms.values()]}, f={self.f_range}, "
                f"n={self.n}, v={self.velocity}, seed={self.seed})")

    def plant(self, point: Mapping[str, float]) -> DualStage:
        """The stage with the point's parameters."""
        return self.stage.replace(**{k: float(v) for k, v in point.items()})

    def margins(self, st: DualStage) -> dict[str, float]:
        """Flat margins ``{"phase_margin_deg.stiction.yaw": ..., "mimo_stable.stiction": 1.0, ...}`` of one plant."""
        out: dict[str, float] = {}
        for reg in REGIMES:
            margins, _, mimo = self.controller.analyze(self.controller.plant(linear_model(st, reg)),
                                                       f_range=self.f_range, n=self.n, siso=False)
            for ch, m in margins.items():
                for key in MARGINS:
                    out[f"{key}.{reg}.{ch}"] = float(getattr(m, key))
            out[f"mimo_stable.{reg}"] = float(mimo)
        return out

    def eps_m_rms_um(self, stages: Sequence[DualStage]) -> np.ndarray:
        """RMS of eps_m (Eq. (35)) over the traverse's measurement phase per plant [um]; NaN where a run stops.

        The plants run in one compiled call (:func:`~stagelab.dualstage.sim.batch.simulate_batch`),
        each under the same fixed controller and disturbance seed.
        """
        batch = simulate_batch(list(stages), traverse(self.velocity), seeds=self.seed, control=self.control,
                               disturbances=self.disturbances, settings=SimSettings(), errors="mark")
        return np.array([float(run.summary()["eps_m_rms"]) * 1e6 if code == 0 else math.nan
                         for run, code in zip(batch.runs, batch.status)])

    def __call__(self, points: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        n = len(next(iter(points.values())))
        stages = [self.plant({k: v[j] for k, v in points.items()}) for j in range(n)]
        rows = [self.margins(st) for st in stages]
        out = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        if self.velocity is not None:
            out["eps_m_rms_um"] = self.eps_m_rms_um(stages)
        return out


def _stats(x: np.ndarray, keys: Sequence[str]) -> dict[str, float | None]:
    """Named statistics of the finite values of ``x`` (``None`` where there are none)."""
    x = np.asarray(x, dtype=float)
    finite = x[np.isfinite(x)]
    funcs = {"min": np.min, "p05": lambda a: np.percentile(a, 5), "median": np.median,
             "p95": lambda a: np.percentile(a, 95), "max": np.max}
    return {k: (float(funcs[k](finite)) if finite.size else None) for k in keys}


def summarize(ds) -> dict[str, Any]:
    """The JSON summary of a robustness Dataset.

    ``{samples, stable_fraction, margins: {regime: {channel: {phase_margin_deg: {min, p05, median},
    crossover_hz: {...}, gain_margin_db: {...}, modulus_margin: {...}}}}, eps_m_rms_um: {min, median, p95, max}
    or None, failed_simulations}``.
    """
    margins: dict[str, Any] = {}
    for reg in ds["regime"].values.tolist():
        margins[reg] = {ch: {m: _stats(ds[m].sel(regime=reg, channel=ch).values, ("min", "p05", "median"))
                             for m in MARGINS} for ch in ds["channel"].values.tolist()}
    out = {"samples": int(ds.sizes["sample"]), "stable_fraction": float(ds["stable"].values.mean()),
           "margins": margins, "eps_m_rms_um": None}
    if "eps_m_rms_um" in ds:
        eps = ds["eps_m_rms_um"].values
        out["eps_m_rms_um"] = _stats(eps, ("min", "median", "p95", "max"))
        out["failed_simulations"] = int(np.sum(~np.isfinite(eps)))
    return out


def _restructure(flat, plan: Samples, attrs: Mapping[str, Any]):
    """The sweep's flat metrics as variables over (sample, regime, channel)."""
    import xarray as xr  # xarray is heavy: kept off the import path

    def grid(key: str) -> np.ndarray:
        return np.stack([np.stack([flat[f"{key}.{reg}.{ch}"].values for ch in MODE_NAMES], axis=-1)
                         for reg in REGIMES], axis=1)

    dims3 = ("sample", "regime", "channel")
    data = {m: (dims3, grid(m), {"units": u}) for m, u in MARGINS.items()}
    mimo = np.stack([flat[f"mimo_stable.{reg}"].values for reg in REGIMES], axis=1) > 0.5
    data["mimo_stable"] = (("sample", "regime"), mimo.astype(np.int8),
                           {"long_name": "closed loop stable with the full coupled plant"})
    data["stable"] = (("sample",), mimo.all(axis=1).astype(np.int8), {"long_name": "MIMO stable in every regime"})
    if "eps_m_rms_um" in flat:
        data["eps_m_rms_um"] = (("sample",), flat["eps_m_rms_um"].values,
                                {"units": "um", "long_name": "RMS of eps_m (Eq. (35)), measurement phase"})
    coords = {"sample": np.arange(plan.size), "regime": list(REGIMES), "channel": list(MODE_NAMES)}
    for name, values in plan.values.items():
        coords[name] = ("sample", values, {"units": plan.units.get(name, "")})
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update(flat.attrs)
    ds.attrs.update(attrs)
    return ds


@dataclass(frozen=True, eq=False, repr=False)
class RobustnessResult:
    """Margins, stability (and eps_m) of a fixed controller over drawn plants.

    Attributes
    ----------
    dataset : xarray.Dataset
        Over ``sample`` (and ``regime``, ``channel``): the margins, ``mimo_stable``,
        ``stable``, optionally ``eps_m_rms_um``; the drawn parameters as coordinates.
    stats : SweepStats
        Chunks, backend, seconds of the run.
    uncertainties : tuple of Uncertainty
        What was drawn.
    """

    dataset: Any
    stats: SweepStats
    uncertainties: tuple = field(default_factory=tuple)

    def to_dataset(self):
        """The results as an :class:`xarray.Dataset` over ``sample``."""
        return self.dataset

    def summary(self) -> dict[str, Any]:
        """:func:`summarize` of the dataset, with the run's timing."""
        out = summarize(self.dataset)
        out["uncertainty"] = {u.name: u.rel for u in self.uncertainties}
        out["distribution"] = str(self.dataset.attrs.get("distribution", ""))
        out["seed"] = int(self.dataset.attrs.get("seed", 0))
        out["seconds"] = self.stats.seconds
        out["samples_per_second"] = out["samples"] / self.stats.seconds if self.stats.seconds > 0 else None
        out["backend"] = self.stats.backend
        return out

    def plot(self, ax=None):
        """Margin histograms, phase margin against each uncertain parameter and the eps_m spread; the Figure.

        Parameters
        ----------
        ax : array-like of matplotlib Axes, optional
            Draw into these (see :func:`stagelab.plots.robustness.robustness_figure`).
        """
        from stagelab.plots.robustness import robustness_figure  # plotting is optional: keeps matplotlib off the import path

        return robustness_figure(self.dataset, axes=ax)

    def __repr__(self) -> str:
        s = summarize(self.dataset)
        worst = min((v["phase_margin_deg"]["min"] for reg in s["margins"].values() for v in reg.values()
                     if v["phase_margin_deg"]["min"] is not None), default=math.nan)
        unc = ", ".join(f"{u.name} ±{100 * u.rel:g} %" for u in self.uncertainties)
        eps = "" if s["eps_m_rms_um"] is None else f", eps_m rms median {s['eps_m_rms_um']['median']:.3g} um"
        return (f"<RobustnessResult {s['samples']} samples ({unc}): {100 * s['stable_fraction']:.1f} % stable, "
                f"worst PM {worst:.1f} deg{eps}; {self.stats.backend}, {self.stats.seconds:.1f} s>")


def _controller(ctrl, nominal: DualStage) -> DualStageControl:
    if ctrl is None:
        return build_control(nominal, stage_controller(nominal))
    if not isinstance(ctrl, DualStageControl):
        raise StageConfigError(f"expected a DualStageControl, received {type(ctrl).__name__}", key="controller")
    return ctrl


def robustness(
    stage="pechgraber2025",
    controller: DualStageControl | None = None,
    *,
    uncertainty: Sequence[Uncertainty | str],
    samples: int,
    seed: int = 0,
    distribution: str = "uniform",
    simulate_velocity: float | None = None,
    scheduler: Any = None,
    chunk_size: int | None = None,
    discrete: bool = False,
    fs: float | None = None,
    delay: bool = False,
    n: int = 4000,
    progress: bool = True,
) -> RobustnessResult:
    """Draw plants around ``stage`` and evaluate the fixed ``controller`` on each.

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
        The nominal stage (its ``[disturbances]`` are those of the simulation).
    controller : DualStageControl, optional
        The controller with its own transforms; default Table 1's decoupled on the nominal stage.
    uncertainty : sequence of Uncertainty or "KEY=REL"
        The uncertain parameters (names of :data:`~stagelab.dualstage.params.PARAMETERS`).
    samples : int
        Number of plants (>= 1).
    seed : int
        Seed of the draws (and of the simulation's disturbances).
    distribution : {"uniform", "normal"}
        Distribution of the relative deviation (see the module docstring).
    simulate_velocity : float, optional
        Also run the 10 kHz closed-loop traverse at this velocity [m/s] for eps_m.
    scheduler : str or dask.distributed.Client, optional
        Dask scheduler address or client; in-process without one.
    chunk_size : int, optional
        Plants per chunk (default: about 1/16 of the samples).
    discrete, fs, delay :
        Sampled-data loops at ``fs`` [Hz] (ZOH plant, Tustin controller; the controller's own fs if None),
        optional one-sample delay.
    n : int
        Grid points of each margin search.
    progress : bool
        Progress bar for runs over a second.

    Returns
    -------
    RobustnessResult
    """
    uncs = tuple(u if isinstance(u, Uncertainty) else parse_uncertainty(u) for u in uncertainty)
    _check_inputs(uncs, samples, distribution, simulate_velocity, scheduler)
    doc = stage if isinstance(stage, StageDocument) else None if isinstance(stage, DualStage) else load_stage(stage)
    nominal = load(stage if doc is None else doc)
    for u in uncs:
        if getattr(nominal, u.name) == 0.0:
            raise StageConfigError(f"{u.name} has the nominal value 0 in {nominal.name}; a relative uncertainty "
                                   "does not change it", key="--uncertainty")
    ctrl = _controller(controller, nominal)
    plan = draw_plants(nominal, uncs, int(samples), int(seed), distribution)
    control = dset = None
    if simulate_velocity is not None:
        control = control_setup(nominal, controllers=ctrl.controllers, coarse_gain=ctrl.coarse.kp)
        dset = load_disturbances(doc)
    evaluator = PlantEvaluator(nominal, FixedController.of(ctrl, discrete=discrete, fs=fs, delay=delay), n=int(n),
                               velocity=simulate_velocity, control=control, disturbances=dset, seed=int(seed))
    t0 = time.perf_counter()
    run = run_sweep(evaluator, plan, _metric_names(simulate_velocity is not None), chunk_size=chunk_size,
                    scheduler=scheduler, progress=progress)
    attrs = {"title": "[Pechgraber2025] fixed-controller robustness", "stage": nominal.name,
             "controller": ctrl.stage, "distribution": distribution, "seed": int(seed),
             "uncertainty": ", ".join(f"{u.name}={u.rel:g}" for u in uncs), "discrete": int(discrete),
             "fs_hz": float(fs) if discrete else 0.0, "simulate_velocity_m_s": simulate_velocity or 0.0}
    ds = _restructure(run.dataset, plan, attrs)
    run.stats.seconds = time.perf_counter() - t0
    return RobustnessResult(ds, run.stats, uncs)


def _check_inputs(uncs, samples, distribution, velocity, scheduler) -> None:
    """Every input checked before any work."""
    if not uncs:
        raise StageConfigError("expected at least one --uncertainty KEY=REL", key="--uncertainty")
    names = [u.name for u in uncs]
    if len(set(names)) != len(names):
        raise StageConfigError(f"a parameter is given twice: {names}", key="--uncertainty")
    _check_distribution(distribution)
    for u in uncs:
        u.check(distribution)
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise StageConfigError(f"expected at least 1 sample, received {samples!r}", key="--samples")
    if velocity is not None and not (math.isfinite(velocity) and velocity > 0):
        raise StageConfigError(f"expected a positive traverse velocity, received {velocity!r}", key="--simulate")
    address = scheduler_address(scheduler) if scheduler is None or isinstance(scheduler, str) else None
    if address is not None:
        check_scheduler_address(address)
