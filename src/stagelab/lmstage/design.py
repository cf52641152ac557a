"""Balancing-weight and guide design of an offset-driven stage ([Cho2022] Section 4, Table 11).

Problem
-------
Given a stage, find

- the balancing mass ``m_b`` in ``[0, budget]`` and its lateral position
  ``y_b`` in the mounting region (continuous; :func:`scipy.optimize.minimize`
  / :func:`scipy.optimize.minimize_scalar`), and
- the guide model of every rail among the allowed ones, ``simply_supported``
  included (discrete; enumerated),

that minimise the **worst-case yaw-induced error** ``max |e|`` with
``e = theta (y_2 - y_4)`` ([Cho2022] Fig. 14) over

- the acceleration phase (yaw at its end, the "convergence value") and the
  deceleration phase (yaw at its end, [Cho2022] Fig. 23),
- the stroke of anything that moves on the platform (the x-stage carries a
  y-stage whose travel moves the centre of mass between 60 and 71 %,
  [Cho2022] Section 4), sampled at ``n_stroke`` positions including both ends,

with the given parallelism error applied to the rail under block 4.

Mass model
----------
The stage as given (plate, point masses, and an explicit ``centre_of_mass_y``
if the file has one) is the reference. Changing the balancing mass from
``m_b0`` at ``y_b0`` to ``m_b`` at ``y_b`` and moving the travelling mass
``m_t`` by ``s`` changes the first moment by ``m_b y_b - m_b0 y_b0 + m_t s``;
the new centre of mass is that first moment over the new total mass, and the
yaw inertia follows from the plate and the point masses. The travelling mass
is part of the stage as given (at mid-stroke when ``stroke`` is symmetric);
if it is one of the file's point masses (``moving=NAME``) that point mass is
moved, otherwise only its first moment is.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from scipy import optimize

from stagelab import progress
from stagelab.config import Reader, StageDocument
from stagelab.errors import ModelError, StageConfigError
from stagelab.fileio import atomic_write_text
from stagelab.lmstage.metrics import yaw_error
from stagelab.lmstage.motion import require_drive
from stagelab.lmstage.options import Numerics, YawModel
from stagelab.lmstage.pack import pack
from stagelab.lmstage.params import LMStage, PointMass
from stagelab.lmstage.stagefile import stage_as_edit, stage_to_toml
from stagelab.lmstage.studies import SIMPLY_SUPPORTED, evaluate_stages, rail_list, set_guide
from stagelab.physics.guides import catalog

__all__ = [
    "DesignSpace",
    "DesignResult",
    "balancing_index",
    "stage_with_design",
    "worst_case_error",
    "optimise",
    "write_design",
    "space_from_table",
    "check_space",
]


@dataclass(frozen=True)
class DesignSpace:
    """What the design may change, and the conditions it must hold under.

    Lengths are in the platform frame of [Cho2022] Fig. 2, measured from the
    platform's geometric centre.

    Parameters
    ----------
    budget : float
        Largest balancing mass [kg].
    region_y : tuple of float
        Lateral range where the balancing mass may be mounted [m] (equal
        bounds fix its position).
    region_x : float
        Its x position [m] (affects the inertia only).
    guides : tuple of tuple of str
        Allowed guide models per rail (file order); ``simply_supported`` allowed.
    moving_mass : float
        Mass that travels on the platform [kg] (the y-stage; 0: none).
    stroke : tuple of float
        Its lateral travel relative to its position in the stage as given [m].
    moving : str, optional
        Name of the point mass that travels (None: only its first moment moves).
    n_stroke : int
        Stroke positions sampled (ends included).
    pa : float, optional
        Parallelism error of the rail under block 4 [m] (None: the stage's own).
    balancing : str, optional
        Name of the balancing point mass (default: the first whose name contains
        "balanc"; added if the stage has none).
    """

    budget: float
    region_y: tuple[float, float]
    region_x: float = 0.0
    guides: tuple[tuple[str, ...], ...] = ()
    moving_mass: float = 0.0
    stroke: tuple[float, float] = (0.0, 0.0)
    moving: str | None = None
    n_stroke: int = 3
    pa: float | None = None
    balancing: str | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.budget) and self.budget >= 0):
            raise StageConfigError(f"expected a non-negative balancing budget in kg, got {self.budget!r}", "--budget")
        lo, hi = self.region_y
        if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
            raise StageConfigError(f"expected a mounting region LO <= HI [m], got {self.region_y!r}", "--region-y")
        if not self.moving_mass >= 0:
            raise StageConfigError(f"expected a non-negative moving mass, got {self.moving_mass!r}", "--moving-mass")
        if not self.stroke[1] >= self.stroke[0]:
            raise StageConfigError(f"expected a stroke LO <= HI [m], got {self.stroke!r}", "--stroke")
        if self.n_stroke < 1:
            raise StageConfigError(f"expected n_stroke >= 1, got {self.n_stroke}", "--n-stroke")
        for i, models in enumerate(self.guides):
            if not models:
                raise StageConfigError(f"rail {i + 1} has no allowed guide model", "--guides")

    def stroke_positions(self) -> np.ndarray:
        """Sampled stroke offsets [m]."""
        lo, hi = self.stroke
        if self.moving_mass == 0 or hi == lo:
            return np.array([0.0])
        return np.linspace(lo, hi, max(self.n_stroke, 2))


def balancing_index(stage: LMStage, name: str | None = None) -> int | None:
    """Index of the balancing point mass (by ``name``, else the first named like "balanc...")."""
    for i, pm in enumerate(stage.platform.point_masses):
        if (name is not None and pm.name == name) or (name is None and "balanc" in pm.name.lower()):
            return i
    if name is not None:
        names = [p.name for p in stage.platform.point_masses]
        raise StageConfigError(f"no point mass named {name!r}; the stage has {names}", "--balancing")
    return None


def stage_with_design(
    stage: LMStage,
    space: DesignSpace,
    mass: float,
    y: float,
    guides: Sequence[str] | None = None,
    stroke: float = 0.0,
) -> LMStage:
    """The stage with balancing mass ``mass`` [kg] at ``y`` [m], ``guides`` per rail and the travelling mass at ``stroke`` [m]."""
    st = stage
    pf = st.platform
    m0 = pf.total_mass
    # first moment of the stage as given (explicit CM if the file has one)
    first = m0 * pf.centre_of_mass[1]
    pms = list(pf.point_masses)
    ib = balancing_index(st, space.balancing)
    if ib is None:
        pms.append(PointMass(space.balancing or "balancing weight", 0.0, space.region_x, y))
        ib = len(pms) - 1
    old = pms[ib]
    pms[ib] = PointMass(old.name, float(mass), space.region_x if ib == len(pf.point_masses) else old.x, float(y))
    first += mass * y - old.mass * old.y
    total = m0 + mass - old.mass
    if space.moving_mass > 0 and stroke != 0.0:
        first += space.moving_mass * stroke
        if space.moving is not None:
            im = next((i for i, p in enumerate(pms) if p.name == space.moving), None)
            if im is None:
                raise StageConfigError(f"no point mass named {space.moving!r} to move", "--moving")
            p = pms[im]
            pms[im] = PointMass(p.name, p.mass, p.x, p.y + stroke)
    cmy = first / total
    virtual = space.moving_mass > 0 and space.moving is None and stroke != 0.0
    # the point masses carry the CM exactly unless the file fixes it or a virtual mass travels
    cm_explicit = cmy if (pf.centre_of_mass_y is not None or virtual) else None
    if abs(cmy) > pf.width / 2:
        raise ModelError(f"the centre of mass y = {cmy:g} m would leave the platform (width {pf.width:g} m)")
    st = st.replace(platform=dataclasses.replace(pf, point_masses=tuple(pms), centre_of_mass_y=cm_explicit))
    if guides is not None:
        for i, g in enumerate(guides):
            current = rail_list(st)[i][1]
            if g == SIMPLY_SUPPORTED and all(b.simply_supported for b in current):
                continue
            if g != SIMPLY_SUPPORTED and all(b.guide == g and not b.simply_supported for b in current):
                continue
            st = set_guide(st, i, g)
    if space.pa is not None:
        st = st.with_study(pa=space.pa)
    return st


def _errors(stages: Sequence[LMStage], model: YawModel, numerics: Numerics,
            refine: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Yaw-induced error at the end of acceleration and of deceleration [m] per stage.

    ``refine``: integrate as ``stagelab yaw`` does, step-halving refinement
    included (:func:`stagelab.lmstage.studies.evaluate_stages`), so that the
    reported figures equal ``stagelab yaw`` on the written file; the search
    itself runs without it (the default step, within the 1e-4 relative
    tolerance of that check).
    """
    res = evaluate_stages(stages, model, numerics, decel=True, refine=refine)
    acc = np.array([float(yaw_error(s, t * 1e-6)) for s, t in zip(stages, res["yaw_urad"])])
    dec = np.array([float(yaw_error(s, t * 1e-6)) for s, t in zip(stages, res["yaw_dec_urad"])])
    return acc, dec


def worst_case_error(
    stage: LMStage,
    space: DesignSpace,
    mass: float,
    y: float,
    guides: Sequence[str] | None = None,
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
    *,
    refine: bool = True,
) -> dict[str, Any]:
    """Worst-case yaw-induced error of one design over acceleration, deceleration and stroke.

    ``model``, ``numerics``: as :func:`stagelab.lmstage.simulate` (objects or their string forms).
    ``refine``: as ``stagelab yaw`` (step-halving refinement, see :func:`_errors`).

    Returns
    -------
    dict
        ``worst`` [m], ``acc`` and ``dec`` [m] per stroke position, ``stroke`` [m],
        ``worst_stroke`` [m], ``worst_phase`` (``"acceleration"``/``"deceleration"``),
        ``cm`` per stroke position (fraction).
    """
    model, numerics = YawModel.coerce(model), Numerics.coerce(numerics)
    strokes = space.stroke_positions()
    stages = [stage_with_design(stage, space, mass, y, guides, s) for s in strokes]
    acc, dec = _errors(stages, model, numerics, refine)
    both = np.stack([np.abs(acc), np.abs(dec)])
    k = int(np.argmax(both.max(axis=0)))
    phase = "acceleration" if both[0, k] >= both[1, k] else "deceleration"
    return {
        "worst": float(both.max()),
        "acc": acc,
        "dec": dec,
        "stroke": strokes,
        "worst_stroke": float(strokes[k]),
        "worst_phase": phase,
        "cm": np.array([s.cm for s in stages]),
        "stages": stages,
    }


@dataclass(frozen=True, repr=False)
class DesignResult:
    """Optimum of :func:`optimise`.

    Attributes
    ----------
    stage : LMStage
        The optimised stage with the travelling mass at its worst-case stroke position.
    balancing_mass : float
        [kg]
    balancing_y : float
        [m]
    guides : tuple of str
        Guide model per rail.
    yaw_error : float
        Worst-case yaw-induced error of the optimum [m].
    baseline_yaw_error : float
        The same for the stage as given (its balancing mass and guides) [m].
    worst_phase : str
        Where the optimum's worst case occurs.
    worst_stroke : float
        Stroke position of the worst case [m].
    cm_range : tuple of float
        CM over the stroke (fractions).
    candidates : list of dict
        Best result per guide combination, as found by the search (default
        step, without the step-halving refinement; within its 1e-4 relative
        tolerance of the refined figures of ``yaw_error`` and ``baseline_yaw_error``).
    model : YawModel
    numerics : Numerics
    """

    stage: LMStage
    balancing_mass: float
    balancing_y: float
    guides: tuple[str, ...]
    yaw_error: float
    baseline_yaw_error: float
    worst_phase: str
    worst_stroke: float
    cm_range: tuple[float, float]
    candidates: list = field(default_factory=list)
    model: YawModel = field(default_factory=YawModel)
    numerics: Numerics = field(default_factory=Numerics)
    baseline: dict = field(default_factory=dict)

    @property
    def formulation(self) -> str:
        """Equations of motion (``model.formulation``)."""
        return self.model.formulation

    def __repr__(self) -> str:
        return (f"DesignResult({self.stage.name!r}, {self.model.formulation}: balancing {self.balancing_mass:.4g} kg at "
                f"y = {self.balancing_y:.4g} m, guides {', '.join(self.guides)}, worst-case yaw error "
                f"{self.yaw_error * 1e6:.4g} um (as given {self.baseline_yaw_error * 1e6:.4g} um))")

    def to_dataset(self):
        """The best design of every guide combination as an xarray Dataset (optimum and baseline in attrs)."""
        import xarray as xr  # xarray is heavy: kept off the import path

        feasible = [c for c in self.candidates if c.get("feasible")]
        d = "candidate"
        return xr.Dataset(
            {
                "balancing_mass": (d, [c["balancing_mass_kg"] for c in feasible], {"units": "kg"}),
                "balancing_y": (d, [c["balancing_y_m"] for c in feasible], {"units": "m"}),
                "yaw_error": (d, [c["yaw_error_um"] for c in feasible], {"units": "um"}),
            },
            coords={d: [", ".join(c["guides"]) for c in feasible]},
            attrs={"stage": self.stage.name, "formulation": self.model.formulation, "numerics": self.numerics.scheme,
                   "balancing_mass_kg": self.balancing_mass, "balancing_y_m": self.balancing_y,
                   "guides": ", ".join(self.guides), "yaw_error_um": self.yaw_error * 1e6,
                   "baseline_yaw_error_um": self.baseline_yaw_error * 1e6, "worst_phase": self.worst_phase,
                   "worst_stroke_m": self.worst_stroke},
        )

    def plot(self, ax=None):
        """Worst-case yaw error of the best design of every guide combination; returns the Figure.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into; a new Figure when None.
        """
        from stagelab.plots.lmstage import design_figure  # plotting is optional: keeps matplotlib off the import path

        return design_figure(self, ax=ax)

    def table11_row(self) -> dict[str, Any]:
        """The optimum as a [Cho2022] Table 11 row (length, width, l/w, balancing weight, FO, yaw error)."""
        pf = self.stage.platform
        return {
            "axis": "x",
            "length_mm": pf.length * 1e3,
            "width_mm": pf.width * 1e3,
            "l_w": pf.length / pf.width,
            "balancing_weight_kg": self.balancing_mass,
            "fo_pct": self.stage.fo * 100,
            "yaw_error_um": self.yaw_error * 1e6,
        }


def _current(stage: LMStage, space: DesignSpace) -> tuple[float, float, tuple[str, ...]]:
    ib = balancing_index(stage, space.balancing)
    if ib is None:
        m, y = 0.0, 0.5 * (space.region_y[0] + space.region_y[1])
    else:
        pm = stage.platform.point_masses[ib]
        m, y = pm.mass, pm.y
    guides = []
    for _, blocks in rail_list(stage):
        if all(b.simply_supported for b in blocks):
            guides.append(SIMPLY_SUPPORTED)
        else:
            guides.append(blocks[0].guide or "stiffness")
    return m, y, tuple(guides)


def optimise(
    stage: LMStage,
    space: DesignSpace,
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
    *,
    n_grid: int = 9,
    maxiter: int = 60,
) -> DesignResult:
    """Minimise the worst-case yaw-induced error (module docstring).

    For every allowed guide combination: a coarse grid over the balancing mass
    (``n_grid`` values in ``[0, budget]``, times 3 positions if the region is
    an interval), evaluated in one batch, then a bounded local refinement
    from the best grid point (:func:`scipy.optimize.minimize_scalar` for the
    mass alone, Nelder-Mead with bounds for mass and position).

    Returns
    -------
    DesignResult
    """
    model, numerics = YawModel.coerce(model), Numerics.coerce(numerics)
    m0, y0, g0 = _current(stage, space)
    require_drive(pack(stage, model, numerics), f"{stage.name} as given")
    base = worst_case_error(stage, space, m0, y0, None, model, numerics)
    rails = rail_list(stage)
    allowed = space.guides or tuple((g,) for g in g0)
    if len(allowed) != len(rails):
        raise StageConfigError(f"guides for {len(allowed)} rail(s) given, the stage has {len(rails)}", "--guides")
    lo, hi = space.region_y
    free_y = hi > lo
    masses = np.linspace(0.0, space.budget, max(n_grid, 2)) if space.budget > 0 else np.array([0.0])
    ys = np.linspace(lo, hi, 3) if free_y else np.array([lo])
    strokes = space.stroke_positions()
    candidates = []
    for combo in itertools.product(*allowed):
        try:
            probe = stage_with_design(stage, space, 0.0, lo, combo, 0.0)
        except StageConfigError as exc:  # e.g. no yaw stiffness left
            candidates.append({"guides": list(combo), "feasible": False, "reason": str(exc)})
            progress.tick(kind="combination")
            continue
        del probe
        pts = [(m, y) for m in masses for y in ys]
        stages = [stage_with_design(stage, space, m, y, combo, s) for m, y in pts for s in strokes]
        acc, dec = _errors(stages, model, numerics, refine=False)
        worst = np.maximum(np.abs(acc), np.abs(dec)).reshape(len(pts), len(strokes)).max(axis=1)
        j = int(np.argmin(worst))
        best_m, best_y, best_val = float(pts[j][0]), float(pts[j][1]), float(worst[j])

        def objective(v, combo=combo):
            m = float(np.clip(v[0], 0.0, space.budget))
            y = float(np.clip(v[1], lo, hi)) if free_y else lo
            return worst_case_error(stage, space, m, y, combo, model, numerics, refine=False)["worst"]

        if space.budget > 0:
            dm = space.budget / (len(masses) - 1) if len(masses) > 1 else space.budget
            if not free_y:
                a, b = max(0.0, best_m - dm), min(space.budget, best_m + dm)
                r = optimize.minimize_scalar(lambda m: objective([m]), bounds=(a, b), method="bounded",
                                             options={"xatol": 1e-4 * max(space.budget, 1e-9), "maxiter": maxiter})
                if r.fun < best_val:
                    best_m, best_val = float(r.x), float(r.fun)
            else:
                r = optimize.minimize(objective, x0=[best_m, best_y], method="Nelder-Mead",
                                      bounds=[(0.0, space.budget), (lo, hi)],
                                      options={"maxiter": maxiter, "xatol": 1e-4 * space.budget, "fatol": 1e-12})
                if r.fun < best_val:
                    best_m, best_y, best_val = float(r.x[0]), float(r.x[1]), float(r.fun)
        candidates.append({"guides": list(combo), "feasible": True, "balancing_mass_kg": best_m,
                           "balancing_y_m": best_y, "yaw_error_um": best_val * 1e6})
        progress.tick(kind="combination")
    feasible = [c for c in candidates if c.get("feasible")]
    if not feasible:
        raise ModelError("no allowed guide combination gives a stage with yaw stiffness")
    best = min(feasible, key=lambda c: c["yaw_error_um"])
    combo = tuple(best["guides"])
    final = worst_case_error(stage, space, best["balancing_mass_kg"], best["balancing_y_m"], combo,
                             model, numerics)
    worst_stage = stage_with_design(stage, space, best["balancing_mass_kg"], best["balancing_y_m"], combo, final["worst_stroke"])
    return DesignResult(
        stage=worst_stage,
        balancing_mass=best["balancing_mass_kg"],
        balancing_y=best["balancing_y_m"],
        guides=combo,
        yaw_error=final["worst"],
        baseline_yaw_error=base["worst"],
        worst_phase=final["worst_phase"],
        worst_stroke=final["worst_stroke"],
        cm_range=(float(final["cm"].min()), float(final["cm"].max())),
        candidates=candidates,
        model=model,
        numerics=numerics,
        baseline={
            "balancing_mass_kg": m0,
            "balancing_y_m": y0,
            "guides": list(g0),
            "yaw_error_um": base["worst"] * 1e6,
            "worst_phase": base["worst_phase"],
            "worst_stroke_m": base["worst_stroke"],
            "cm_range": [float(base["cm"].min()), float(base["cm"].max())],
            "acc_um": (base["acc"] * 1e6).tolist(),
            "dec_um": (base["dec"] * 1e6).tolist(),
        },
    )


def write_design(result: DesignResult, path: str | Path, source: str = "", document: StageDocument | None = None) -> Path:
    """Write the optimised stage (travelling mass at the worst-case stroke position) as a stage TOML, atomically.

    With the ``document`` the design started from, the file is that document
    with the designed values written in (:func:`stagelab.lmstage.stagefile.stage_as_edit`:
    its keys, comments, units and provenance kept, new values tagged
    ``designed``); otherwise, or if such an edit cannot express the design,
    the whole stage is written by :func:`stagelab.lmstage.stagefile.stage_to_toml`.
    """
    st = result.stage
    row = result.table11_row()
    name = f"{st.name}-design" if not st.name.endswith("-design") else st.name
    st = dataclasses.replace(
        st,
        name=name,
        description=(f"stagelab design of {source or result.stage.name}: balancing weight {result.balancing_mass:.4g} kg at "
                     f"y = {result.balancing_y * 1e3:.4g} mm, guides {', '.join(result.guides)}; worst-case yaw error "
                     f"{row['yaw_error_um']:.4g} um ({result.formulation})"),
    )
    header = [
        f"Written by `stagelab design` ([Cho2022] Section 4, Table 11 analysis), formulation {result.formulation}, numerics {result.numerics}.",
        f"Worst case over acceleration, deceleration and the stroke: {row['yaw_error_um']:.6g} um in the {result.worst_phase} phase,",
        f"with the travelling mass at stroke offset {result.worst_stroke * 1e3:.6g} mm (where this file places it).",
        f"`stagelab yaw` on this file gives the acceleration-phase error at that position"
        + (" (= the worst case)." if result.worst_phase == "acceleration" else "; the worst case is in the deceleration phase."),
        f"CM over the stroke: {result.cm_range[0] * 100:.4g} % .. {result.cm_range[1] * 100:.4g} %.",
    ]
    header.append('Values the design changed are tagged source = "designed"; everything else is the input file.')
    text = None
    if document is not None:
        text = stage_as_edit(document, result.stage, source="designed", header=header, name=name,
                             description=st.description)
    return atomic_write_text(path, text if text is not None else stage_to_toml(st, header[:-1]))


def space_from_table(stage: LMStage, table: Mapping[str, Any] | None = None, *,
                     written: Mapping[str, str] | None = None, **overrides: Any) -> DesignSpace:
    """A :class:`DesignSpace` from a stage file's ``[design]`` table plus overrides (None ignored).

    The space is checked against the platform before any work
    (:func:`check_space`); ``written`` holds the overrides as the user wrote
    them (``{"region_y": "3 m:4 m"}``, named ``--region-y`` in messages).

    Keys (quantities with units): ``budget`` (kg), ``region_y = [lo, hi]`` (m),
    ``region_x`` (m), ``guides = {rail1 = [...], rail2 = [...]}``,
    ``moving_mass`` (kg), ``stroke = [lo, hi]`` (m), ``moving`` (point-mass name),
    ``n_stroke``, ``pa`` (m), ``balancing`` (point-mass name).

    Defaults (assumptions of this tool, not of the paper): budget twice the
    current balancing mass (20 kg if there is none); the mounting position of
    the current balancing weight (from the drive line to the platform edge if
    there is none); every catalogue model and ``simply_supported`` for every
    rail; no travelling mass; the stage's own parallelism.
    """
    r = Reader(dict(table or {}), "design")
    r.check_unknown(("budget", "region_y", "region_x", "guides", "moving_mass", "stroke", "moving", "n_stroke", "pa", "balancing"))
    balancing = overrides.get("balancing") or (r.string("balancing") if r.has("balancing") else None)
    ib = balancing_index(stage, balancing)
    pm = stage.platform.point_masses[ib] if ib is not None else None
    w2 = stage.platform.width / 2
    d = stage.drive.offset
    kw: dict[str, Any] = {"balancing": balancing}
    kw["budget"] = r.quantity("budget", "kg", (2 * pm.mass if pm is not None and pm.mass > 0 else 20.0), nonnegative=True)
    if r.has("region_y"):
        kw["region_y"] = tuple(r.quantities("region_y", "m", length=2))
    else:
        kw["region_y"] = (pm.y, pm.y) if pm is not None else (min(d, math.copysign(w2, d)), max(d, math.copysign(w2, d)))
    kw["region_x"] = r.quantity("region_x", "m", pm.x if pm is not None else 0.0)
    rails = rail_list(stage)
    allowed = tuple(catalog()) + (SIMPLY_SUPPORTED,)
    if r.has("guides"):
        g = r.sub("guides")
        g.check_unknown([f"rail{i + 1}" for i in range(len(rails))])
        kw["guides"] = tuple(
            tuple(_check_guides(g.raw(f"rail{i + 1}"), allowed, g.key(f"rail{i + 1}"))) if g.has(f"rail{i + 1}") else allowed
            for i in range(len(rails))
        )
    else:
        kw["guides"] = tuple(allowed for _ in rails)
    kw["moving_mass"] = r.quantity("moving_mass", "kg", 0.0, nonnegative=True)
    kw["stroke"] = tuple(r.quantities("stroke", "m", length=2)) if r.has("stroke") else (0.0, 0.0)
    kw["moving"] = r.string("moving") if r.has("moving") else None
    kw["n_stroke"] = r.integer("n_stroke", 3, minimum=1)
    kw["pa"] = r.quantity("pa", "m") if r.has("pa") else None
    given = {k: (f"design.{k}", repr(r.raw(k))) for k in ("region_y", "region_x", "moving_mass", "stroke", "moving")
             if r.has(k)}
    for k, v in overrides.items():
        if v is not None:
            kw[k] = v
            given[k] = ("--" + k.replace("_", "-"), repr((written or {}).get(k, v)))
    if "guides" in overrides and overrides["guides"] is not None:
        kw["guides"] = tuple(tuple(_check_guides(list(g), allowed, "--guides")) for g in overrides["guides"])
    space = DesignSpace(**kw)
    check_space(stage, space, given)
    return space


def check_space(stage: LMStage, space: DesignSpace, given: Mapping[str, tuple[str, str]] | None = None) -> None:
    """Refuse, before any work, a design space the platform cannot hold or that leaves an entry without effect.

    The mounting region must lie on the platform (``|y| <= w/2``, ``|x| <= l/2``);
    a stroke needs a travelling mass and the reverse; ``moving`` needs both and
    must name a point mass that stays on the platform over the stroke.

    Parameters
    ----------
    stage : LMStage
    space : DesignSpace
    given : mapping of str to (str, str), optional
        Field -> (option or key as given, value as written), for the messages.

    Raises
    ------
    StageConfigError
        Keyed by the option or stage-file key, quoting the value as written.
    """
    given = dict(given or {})

    def where(name: str, value: Any) -> tuple[str, str]:
        return given.get(name, (f"design.{name}", repr(value)))

    pf = stage.platform
    w2, l2 = pf.width / 2, pf.length / 2
    if min(space.region_y) < -w2 * (1 + 1e-12) or max(space.region_y) > w2 * (1 + 1e-12):
        key, text = where("region_y", space.region_y)
        raise StageConfigError(f"{text} lies outside the platform: the balancing mass must sit within "
                               f"-{w2:g} m <= y <= {w2:g} m (platform width {pf.width:g} m)", key)
    if abs(space.region_x) > l2 * (1 + 1e-12):
        key, text = where("region_x", space.region_x)
        raise StageConfigError(f"{text} lies outside the platform: the balancing mass must sit within "
                               f"-{l2:g} m <= x <= {l2:g} m (platform length {pf.length:g} m)", key)
    has_stroke, has_mass = space.stroke != (0.0, 0.0), space.moving_mass > 0
    if "stroke" in given and has_stroke and not has_mass:
        key, text = where("stroke", space.stroke)
        raise StageConfigError(f"{text} has no effect without a travelling mass: give --moving-mass "
                               "(or design.moving_mass) as well", key)
    if "moving_mass" in given and has_mass and not has_stroke:
        key, text = where("moving_mass", space.moving_mass)
        raise StageConfigError(f"{text} has no effect without its travel: give --stroke LO:HI "
                               "(or design.stroke) as well", key)
    if has_stroke and has_mass:
        _check_stroke(stage, space, where("stroke", space.stroke))
    if space.moving is not None:
        _check_moving(stage, space, where("moving", space.moving), where("stroke", space.stroke))


def _check_stroke(stage: LMStage, space: DesignSpace, stroke: tuple[str, str]) -> None:
    """The travel fits on the platform (offsets and span within its width) and keeps the stage's CM on it."""
    pf = stage.platform
    lo, hi = space.stroke
    if max(abs(lo), abs(hi), hi - lo) > pf.width * (1 + 1e-12):
        raise StageConfigError(f"{stroke[1]} does not fit on the platform: a mass on it travels at most its width "
                               f"{pf.width:g} m (offsets within -{pf.width:g} m..{pf.width:g} m)", stroke[0])
    total = pf.total_mass
    for end in (lo, hi):
        cmy = (total * pf.centre_of_mass[1] + space.moving_mass * end) / total
        if abs(cmy) > pf.width / 2:
            raise StageConfigError(f"{stroke[1]} moves the centre of mass to y = {cmy:g} m, off the platform "
                                   f"(|y| <= {pf.width / 2:g} m)", stroke[0])


def _check_moving(stage: LMStage, space: DesignSpace, moving: tuple[str, str], stroke: tuple[str, str]) -> None:
    """The travelling point mass exists, has a mass and a stroke to travel, and stays on the platform."""
    names = [p.name for p in stage.platform.point_masses]
    if space.moving not in names:
        raise StageConfigError(f"{moving[1]}: no point mass of that name; the stage has {names}", moving[0])
    if not (space.moving_mass > 0 and space.stroke != (0.0, 0.0)):
        raise StageConfigError(f"{moving[1]} has no effect without --moving-mass and --stroke", moving[0])
    y = stage.platform.point_masses[names.index(space.moving)].y
    w2 = stage.platform.width / 2
    for end in space.stroke:
        if abs(y + end) > w2 * (1 + 1e-12):
            raise StageConfigError(f"{stroke[1]} moves {space.moving!r} from y = {y:g} m to y = {y + end:g} m, "
                                   f"outside the platform (|y| <= {w2:g} m)", stroke[0])


def _check_guides(values: Any, allowed: Sequence[str], key: str) -> list[str]:
    if isinstance(values, str):
        values = [v.strip() for v in values.split(",")]
    if not isinstance(values, list) or not values:
        raise StageConfigError(f"expected a list of guide models, got {values!r}", key)
    for v in values:
        if v not in allowed:
            raise StageConfigError(f"unknown guide model {v!r}; choose from {', '.join(allowed)}", key)
    return list(values)
