"""Monte Carlo of the repeatability test of [Cho2022] Section 4 (Figs. 27-28).

The test: from the origin, the XY stage visits the 15 points of a calibration
artifact (5 mm pitch, Fig. 27) in a one-way track and a camera records each
point's position; the track is repeated 25 times. The paper reports the
scatter without and with the balancing weight (Fig. 28) and its "sigma level",
the +-1.0 um tolerance divided by the standard deviation: 1.62 sigma -> 5.51
sigma in x and 3.68 sigma -> 3.21 sigma in y.

Simulated test (every number below is an *assumption*, the paper gives none;
all are fields of :class:`RepeatabilitySpec` and can be set in a stage file's
``[repeatability]`` table or on the command line):

- track: ``points`` on a grid of ``columns`` columns at ``pitch`` in x and y,
  row by row, every point approached by a +x move of one pitch (one-way travel
  in x, Fig. 27); the move is a triangular profile at the stage's
  acceleration (time ``sqrt(pitch / a)`` to accelerate and to decelerate);
- the y-stage rows move the travelling mass by the row's y (``moving_mass``);
- friction varying **block to block**: each block's friction coefficient is
  ``mu (1 + mu_block_sigma z_n)``, drawn once per run, and **move to move**:
  multiplied by ``(1 + mu_move_sigma z)`` per block and move (``z`` standard
  normal, coefficients clipped at 0);
- **rail parallelism**: the parallelism error under block 4 varies move to
  move by ``pa_sigma`` (normal) about the stage's own;
- **friction-held residual yaw**: when the platform stops, stiction at the
  blocks holds a random fraction ``h ~ U(hold[0], hold[1])`` of the yaw at the
  end of the deceleration (the rest relaxes elastically);
- **servo positioning scatter**: normal, ``servo_sigma_x`` / ``servo_sigma_y``
  at the encoders;
- the camera point (the artifact) at ``(camera_x, camera_y)`` on the platform;
  the x position is held at the drive line, so a yaw ``theta`` moves the
  camera point by ``dx = theta (camera_y - d)`` and ``dy = -theta camera_x``.

Per point: the deviations of the 25 measurements from their mean; pooled
over points: ``sigma`` (pooled standard deviation, ddof = 1 per point),
``range`` (largest max - min of a point), ``sigma_level = tolerance / sigma``.
The same seed gives the same numbers (one :class:`numpy.random.Generator`).

Per-block friction is represented in the ``newton-euler`` formulation by the
blocks' friction normal loads (``mu_n W_n``); Eq. (10) of the ``cho2022``
formulation has one mu, for which the mean of the blocks' coefficients is used.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from stagelab.config import Reader
from stagelab.errors import StageConfigError
from stagelab.lmstage.design import DesignSpace, balancing_index, stage_with_design
from stagelab.lmstage.motion import require_drive
from stagelab.lmstage.options import Numerics, YawModel
from stagelab.lmstage.pack import Packed, pack
from stagelab.lmstage.params import LMStage
from stagelab.lmstage.simulate import simulate_batch
from stagelab.memory import check_allocation
from stagelab.physics.profiles import Trapezoidal

__all__ = ["RepeatabilitySpec", "RepeatabilityResult", "run_repeatability", "spec_from_table", "check_track_size",
           "PAPER"]

#: [Cho2022] Section 4: sigma levels (tolerance / sigma) without -> with balancing weight.
PAPER = {"tolerance_um": 1.0, "sigma_level_x": (1.62, 5.51), "sigma_level_y": (3.68, 3.21)}


@dataclass(frozen=True)
class RepeatabilitySpec:
    """The simulated repeatability test (defaults: assumptions, module docstring).

    Parameters
    ----------
    points : int
        Points of the track (15, Fig. 27).
    cycles : int
        Repetitions (25).
    columns : int
        Points per row (5 -> 5 x 3 grid), assumed.
    pitch : float
        Point spacing [m] (5 mm, Fig. 27).
    tolerance : float
        Target repeatability [m] (+-1.0 um).
    mu_block_sigma : float
        Relative spread of the blocks' friction coefficients (0.2), assumed.
    mu_move_sigma : float
        Relative move-to-move spread of each block's coefficient (0.1), assumed.
    pa_sigma : float
        Move-to-move spread of the parallelism error [m] (2 um), assumed.
    servo_sigma_x, servo_sigma_y : float
        Servo positioning scatter [m] (0.1 um each: one count of a 0.1 um encoder), assumed.
    hold : tuple of float
        Range of the friction-held fraction of the deceleration yaw ((0, 1)), assumed.
    camera_x, camera_y : float
        Camera point on the platform [m] (platform centre), assumed.
    moving_mass : float
        Travelling mass moved by the y rows [kg] (0), see :mod:`stagelab.lmstage.design`.
    """

    points: int = 15
    cycles: int = 25
    columns: int = 5
    pitch: float = 5e-3
    tolerance: float = 1e-6
    mu_block_sigma: float = 0.2
    mu_move_sigma: float = 0.1
    pa_sigma: float = 2e-6
    servo_sigma_x: float = 0.1e-6
    servo_sigma_y: float = 0.1e-6
    hold: tuple[float, float] = (0.0, 1.0)
    camera_x: float = 0.0
    camera_y: float = 0.0
    moving_mass: float = 0.0

    def __post_init__(self) -> None:
        for name in ("points", "cycles", "columns"):
            if int(getattr(self, name)) < 1:
                raise StageConfigError(f"expected a positive integer, got {getattr(self, name)!r}", f"repeatability.{name}")
        if self.cycles < 2:
            raise StageConfigError("at least 2 cycles are needed for a standard deviation", "repeatability.cycles")
        for name in ("pitch", "tolerance"):
            if not getattr(self, name) > 0:
                raise StageConfigError(f"expected a positive value, got {getattr(self, name)!r}", f"repeatability.{name}")
        for name in ("mu_block_sigma", "mu_move_sigma", "pa_sigma", "servo_sigma_x", "servo_sigma_y", "moving_mass"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise StageConfigError(f"expected a non-negative value, got {v!r}", f"repeatability.{name}")
        lo, hi = self.hold
        if not (0.0 <= lo <= hi <= 1.0):
            raise StageConfigError(f"expected 0 <= lo <= hi <= 1, got {self.hold!r}", "repeatability.hold")

    def track(self) -> np.ndarray:
        """Point positions ``(points, 2)`` relative to the first point [m]."""
        i = np.arange(self.points)
        return np.stack([(i % self.columns) * self.pitch, (i // self.columns) * self.pitch], axis=1)


#: Memory a move of the track holds at once, beyond its blocks' friction draws: random effects, the batch
#: kernel's input row and its results [bytes / 8].
_WORDS_PER_MOVE = 64


def check_track_size(spec: RepeatabilitySpec, n_blocks: int) -> float:
    """Refuse a track of more moves (points x cycles) than the memory can hold, before any work.

    Parameters
    ----------
    spec : RepeatabilitySpec
        The test.
    n_blocks : int
        Guide blocks of the stage (one friction draw per block and move).

    Returns the estimate [bytes]; raises :class:`~stagelab.errors.StageConfigError` keyed to
    ``repeatability.points`` or ``repeatability.cycles``, whichever is the further above its default.
    """
    further = spec.points / RepeatabilitySpec.points >= spec.cycles / RepeatabilitySpec.cycles
    key = "repeatability.points" if further else "repeatability.cycles"
    return check_allocation(spec.points * spec.cycles, 8 * (n_blocks + _WORDS_PER_MOVE),
                            f"the repeatability test ({spec.points:,} points x {spec.cycles:,} cycles)", key,
                            noun="moves")


def spec_from_table(table: Mapping[str, Any] | None, **overrides: Any) -> RepeatabilitySpec:
    """A :class:`RepeatabilitySpec` from a stage file's ``[repeatability]`` table plus overrides (None ignored)."""
    r = Reader(dict(table or {}), "repeatability")
    allowed = {f.name for f in dataclasses.fields(RepeatabilitySpec)}
    r.check_unknown(allowed)
    d = RepeatabilitySpec()
    units = {
        "pitch": "m", "tolerance": "m", "pa_sigma": "m", "servo_sigma_x": "m", "servo_sigma_y": "m",
        "camera_x": "m", "camera_y": "m", "moving_mass": "kg",
        "mu_block_sigma": "1", "mu_move_sigma": "1",
    }
    kw: dict[str, Any] = {}
    for name in ("points", "cycles", "columns"):
        if r.has(name):
            kw[name] = r.integer(name, minimum=1)
    for name, unit in units.items():
        if r.has(name):
            kw[name] = r.quantity(name, unit)
    if r.has("hold"):
        kw["hold"] = tuple(r.quantities("hold", "1", length=2))
    kw.update({k: v for k, v in overrides.items() if v is not None})
    return dataclasses.replace(d, **kw)


@dataclass(frozen=True, repr=False)
class RepeatabilityResult:
    """Result of :func:`run_repeatability`.

    Attributes
    ----------
    err_x_um, err_y_um : ndarray, shape (points, cycles)
        Measured position errors [um].
    dev_x_um, dev_y_um : ndarray, shape (points, cycles)
        Deviations from each point's mean [um].
    sigma_point_x_um, sigma_point_y_um, range_point_x_um, range_point_y_um : ndarray, shape (points,)
        Per-point standard deviation (ddof 1) and range [um].
    sigma_x_um, sigma_y_um : float
        Pooled standard deviation [um].
    range_x_um, range_y_um : float
        Largest per-point range [um].
    sigma_level_x, sigma_level_y : float
        Tolerance / sigma ([Cho2022] quotes 1.62 -> 5.51 in x, 3.68 -> 3.21 in y).
    yaw_dec_urad : ndarray, shape (points, cycles)
        Yaw at the end of each approach move [urad].
    balancing : bool
        Whether the balancing weight was on.
    seed : int
    points, cycles : int
    spec : RepeatabilitySpec
    model : YawModel
    balancing_mass_kg : float
        The balancing mass used [kg].
    """

    err_x_um: np.ndarray
    err_y_um: np.ndarray
    dev_x_um: np.ndarray
    dev_y_um: np.ndarray
    sigma_point_x_um: np.ndarray
    sigma_point_y_um: np.ndarray
    range_point_x_um: np.ndarray
    range_point_y_um: np.ndarray
    sigma_x_um: float
    sigma_y_um: float
    range_x_um: float
    range_y_um: float
    sigma_level_x: float
    sigma_level_y: float
    yaw_dec_urad: np.ndarray
    balancing: bool
    seed: int
    points: int
    cycles: int
    spec: RepeatabilitySpec
    model: YawModel = YawModel()
    balancing_mass_kg: float = 0.0

    def __repr__(self) -> str:
        return (f"RepeatabilityResult({self.points} points x {self.cycles} cycles, seed {self.seed}, "
                f"{'with' if self.balancing else 'without'} balancing: sigma x {self.sigma_x_um:.3g} um "
                f"({self.sigma_level_x:.3g} sigma), y {self.sigma_y_um:.3g} um ({self.sigma_level_y:.3g} sigma))")

    @property
    def formulation(self) -> str:
        """Equations of motion (``model.formulation``)."""
        return self.model.formulation

    def to_dataset(self):
        """The measured errors per point and cycle as an xarray Dataset (units in attrs)."""
        import xarray as xr  # xarray is heavy: kept off the import path

        um = {"units": "um"}
        pc = ("point", "cycle")
        return xr.Dataset(
            {
                "err_x": (pc, self.err_x_um, um),
                "err_y": (pc, self.err_y_um, um),
                "dev_x": (pc, self.dev_x_um, um),
                "dev_y": (pc, self.dev_y_um, um),
                "yaw_dec": (pc, self.yaw_dec_urad, {"units": "urad"}),
                "sigma_point_x": ("point", self.sigma_point_x_um, um),
                "sigma_point_y": ("point", self.sigma_point_y_um, um),
            },
            coords={"point": np.arange(self.points), "cycle": np.arange(self.cycles)},
            attrs={"sigma_x_um": self.sigma_x_um, "sigma_y_um": self.sigma_y_um, "sigma_level_x": self.sigma_level_x,
                   "sigma_level_y": self.sigma_level_y, "balancing": int(self.balancing), "seed": self.seed,
                   "formulation": self.formulation, "balancing_mass_kg": self.balancing_mass_kg},
        )

    def plot(self, ax=None):
        """Scatter of the deviations from each point's mean ([Cho2022] Fig. 28); returns the Figure.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into this Axes (default: a new Figure).
        """
        from stagelab.plots.lmstage import repeatability_figure  # plotting is optional: keeps matplotlib off the import path

        return repeatability_figure([self], tolerance_um=self.spec.tolerance * 1e6, axes=None if ax is None else [ax])

    def to_json(self) -> dict[str, Any]:
        """The numbers for ``--json`` (per-point arrays as lists)."""
        return {
            "sigma_x_um": self.sigma_x_um,
            "sigma_y_um": self.sigma_y_um,
            "range_x_um": self.range_x_um,
            "range_y_um": self.range_y_um,
            "sigma_level_x": self.sigma_level_x,
            "sigma_level_y": self.sigma_level_y,
            "seed": self.seed,
            "points": self.points,
            "cycles": self.cycles,
            "balancing": self.balancing,
            "balancing_mass_kg": self.balancing_mass_kg,
            "formulation": self.formulation,
            "per_point": {
                "sigma_x_um": self.sigma_point_x_um.tolist(),
                "sigma_y_um": self.sigma_point_y_um.tolist(),
                "range_x_um": self.range_point_x_um.tolist(),
                "range_y_um": self.range_point_y_um.tolist(),
                "mean_x_um": self.err_x_um.mean(axis=1).tolist(),
                "mean_y_um": self.err_y_um.mean(axis=1).tolist(),
            },
            "mean_abs_yaw_dec_urad": float(np.mean(np.abs(self.yaw_dec_urad))),
            "spec": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self.spec).items()},
            "paper": PAPER,
        }


def _pooled(dev: np.ndarray) -> float:
    n = dev.shape[1]
    return float(np.sqrt(np.sum(dev**2) / (dev.shape[0] * (n - 1))))


def _varied_rows(row_stage: Mapping[float, LMStage], track: np.ndarray, spec: RepeatabilitySpec, prof: Trapezoidal,
                 model: YawModel, numerics: Numerics, pa_move: np.ndarray, mu_block: np.ndarray,
                 mu_move: np.ndarray) -> Packed:
    """Kernel inputs of every move: the row's stage with its parallelism and friction draws.

    Per-block friction is the blocks' friction normal loads ``mu_n W_n``
    (newton-euler); the ``cho2022`` formulation has one mu, the mean of the
    blocks' coefficients.
    """
    parts = []
    for i in range(spec.points):
        base = row_stage[float(track[i, 1])]
        pa0 = -min((b.rail_offset for b in base.blocks), default=0.0)
        for c in range(spec.cycles):
            st = base.with_study(pa=pa0 + pa_move[i, c]) if len(base.rails()) == 2 else base
            p = pack(st, model, numerics, prof)
            f = mu_block * mu_move[i, c]
            if model.formulation == "newton-euler":
                p.block_column("w")[0, : f.size] *= f
            else:
                p.column("mu")[0] *= float(np.mean(f))
            parts.append(p)
    return Packed.concat(parts)


def run_repeatability(
    stage: LMStage,
    spec: RepeatabilitySpec | None = None,
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
    *,
    seed: int = 0,
    balancing: bool = True,
    balancing_name: str | None = None,
) -> RepeatabilityResult:
    """Simulate the repeatability test (module docstring).

    Parameters
    ----------
    stage : LMStage
        The stage as built (with its balancing weight, if any).
    spec : RepeatabilitySpec, optional
        The test and its random effects (defaults: assumptions).
    seed : int
        Seed of the one random generator; the same seed gives the same numbers.
    balancing : bool
        ``False`` removes the balancing point mass (mass 0; an explicit centre
        of mass is moved accordingly, as in :func:`stagelab.lmstage.design.stage_with_design`).
    balancing_name : str, optional
        Name of the balancing point mass (default: named like "balanc...").
    model, numerics : YawModel, Numerics or str, optional
        Yaw model options (as :func:`stagelab.lmstage.simulate`).

    Returns
    -------
    RepeatabilityResult
    """
    model, numerics = YawModel.coerce(model), Numerics.coerce(numerics)
    spec = spec or RepeatabilitySpec()
    check_track_size(spec, len(stage.blocks))
    rng = np.random.default_rng(seed)
    ib = balancing_index(stage, balancing_name)
    m_b = stage.platform.point_masses[ib].mass if ib is not None else 0.0
    y_b = stage.platform.point_masses[ib].y if ib is not None else 0.0
    space = DesignSpace(budget=max(m_b, 0.0), region_y=(y_b, y_b), moving_mass=spec.moving_mass,
                        stroke=(0.0, 0.0), balancing=balancing_name)
    mass_used = m_b if balancing else 0.0
    track = spec.track()
    rows = np.unique(track[:, 1])
    row_stage = {float(r): stage_with_design(stage, space, mass_used, y_b, None, float(r)) for r in rows}

    a = stage.profile.acceleration
    t_move = math.sqrt(spec.pitch / a)
    prof = Trapezoidal(a, t_move, 0.0, t_move, 0.0)
    n_blocks = len(stage.blocks)
    # random effects, drawn in a fixed order
    mu_block = np.clip(1.0 + spec.mu_block_sigma * rng.standard_normal(n_blocks), 0.0, None)
    mu_move = np.clip(1.0 + spec.mu_move_sigma * rng.standard_normal((spec.points, spec.cycles, n_blocks)), 0.0, None)
    pa_move = spec.pa_sigma * rng.standard_normal((spec.points, spec.cycles))
    hold = rng.uniform(spec.hold[0], spec.hold[1], (spec.points, spec.cycles))
    servo_x = spec.servo_sigma_x * rng.standard_normal((spec.points, spec.cycles))
    servo_y = spec.servo_sigma_y * rng.standard_normal((spec.points, spec.cycles))

    params = _varied_rows(row_stage, track, spec, prof, model, numerics, pa_move, mu_block, mu_move)
    require_drive(params, f"{stage.name} on the repeatability track")
    res = simulate_batch(params, 2 * t_move, method=numerics.integrator("auto"), t_conv=t_move, t_window=t_move)
    theta = res.final[:, 4].reshape(spec.points, spec.cycles)
    d = stage.drive.offset
    theta_rest = hold * theta
    err_x = servo_x + theta_rest * (spec.camera_y - d)
    err_y = servo_y - theta_rest * spec.camera_x
    ex, ey = err_x * 1e6, err_y * 1e6
    dx = ex - ex.mean(axis=1, keepdims=True)
    dy = ey - ey.mean(axis=1, keepdims=True)
    sx, sy = _pooled(dx), _pooled(dy)
    tol = spec.tolerance * 1e6
    return RepeatabilityResult(
        err_x_um=ex,
        err_y_um=ey,
        dev_x_um=dx,
        dev_y_um=dy,
        sigma_point_x_um=ex.std(axis=1, ddof=1),
        sigma_point_y_um=ey.std(axis=1, ddof=1),
        range_point_x_um=ex.max(axis=1) - ex.min(axis=1),
        range_point_y_um=ey.max(axis=1) - ey.min(axis=1),
        sigma_x_um=sx,
        sigma_y_um=sy,
        range_x_um=float((ex.max(axis=1) - ex.min(axis=1)).max()),
        range_y_um=float((ey.max(axis=1) - ey.min(axis=1)).max()),
        sigma_level_x=tol / sx if sx > 0 else math.inf,
        sigma_level_y=tol / sy if sy > 0 else math.inf,
        yaw_dec_urad=theta * 1e6,
        balancing=balancing,
        seed=int(seed),
        points=spec.points,
        cycles=spec.cycles,
        spec=spec,
        model=model,
        balancing_mass_kg=mass_used,
    )
