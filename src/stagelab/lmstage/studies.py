"""Design studies of [Cho2022] Sections 3-4 on the yaw model: sweep points -> metrics.

This is the adapter between the generic sweep machinery (:mod:`stagelab.sweep`)
and the yaw model (:mod:`stagelab.lmstage.simulate`):

- :func:`sweep_parameters` lists what can be swept on a stage (FO, CM, CS, PA,
  mu, damping, platform width / length / aspect ratio, point masses, guide
  model per rail, profile acceleration and time);
- :func:`apply_point` maps one sweep point onto a validated
  :class:`~stagelab.lmstage.params.LMStage`;
- :func:`evaluate_stages` simulates many stages in compiled batches and
  returns the metrics ``yaw_urad``, ``settling_ms``, ``yaw_error_um`` (and
  ``yaw_dec_urad``, ``peak_urad``);
- :class:`StudyEvaluator` is the picklable, vectorised evaluation function a
  sweep calls on each chunk (in-process or on a Dask worker);
- :func:`run_study` runs a grid or random sweep on a stage and returns the
  xarray Dataset.

Parallelism (PA)
----------------
``pa_model="physical"``: the rail under block 4 is offset laterally by PA
(``LMStage.with_study(pa=...)``), the block spring acts on its true lever arm
(newton-euler: the block's x; cho2022: Eq. (10)'s arm of block 4).
``pa_model="paper"``: as [Cho2022] evidently computed Table 9 -- the extra
force ``k4 PA`` acts with moment arm ``w`` (the rail spacing) instead of its
real lever arm; only defined for ``formulation="cho2022"``.
Default: ``"physical"`` in both formulations, the reading ``stagelab yaw`` uses,
so that a sweep cell equals the single run; the Table 9/10 reproduction asks
for ``"paper"`` explicitly.

Time step
---------
``dt_policy="design"`` (grid default) integrates every design exactly as
``stagelab yaw`` does (:func:`stagelab.lmstage.simulate` with its
defaults): RK4 on the fixed step ladder over the whole profile, then the
step-halving check (rerun at half the step; if the yaw trajectory changes by
1e-4 or more relative to its peak, continue with the halved step, at most 5
checks), so that a sweep cell equals the single run bit for bit. Designs with
the same default step share one compiled batch (a row's result does not
depend on its batch). Without the refinement (``refine=False``) a cell equals
``simulate(check_convergence=False)`` and differs from ``stagelab yaw`` by up
to the 1e-4 relative tolerance where ``stagelab yaw`` refines (undamped guides,
e.g. No.3 with ``damping=0``); the refinement costs about 3-6 times the
acceleration phase alone.
``dt_policy="chunk"`` (random-sweep default) integrates a chunk in one
compiled call with the step set by the guides' lateral and yaw modes
(:func:`mechanical_omega`) rather than by the Jacobian bound of ``stagelab
yaw``, which also resolves the regularised stiction at rest that the motion
leaves within the first step: newton-euler with the open-loop drive by the
yaw model's exact discretisation (``omega_mech dt = 0.4``), otherwise RK4
(``omega_mech dt = 0.15``), without the step-halving check. Against
``stagelab yaw``'s integrator the results agree to about 1e-6 urad in yaw
(exact) or 1e-4 urad (RK4); the settling time to 0.1 ms, except where an
envelope peak sits on the band, where it can jump by half a vibration period
(``benchmarks/bench_sweep.py`` records the check, the tests assert it).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

import stagelab  # stagelab.__version__ read when a study is written, not on import
from stagelab.errors import StageConfigError
from stagelab.lmstage.converge import converge_batch
from stagelab.lmstage.metrics import yaw_error
from stagelab.lmstage.motion import motion
from stagelab.lmstage.options import Numerics, YawModel, check_choice
from stagelab.lmstage.pack import FLAGS, P, Packed, initial_state, pack
from stagelab.lmstage.params import MU_MAX, Block, LMStage, PointMass
from stagelab.lmstage.simulate import BAND, run_kernel, simulate_batch
from stagelab.lmstage.stagefile import load
from stagelab.lmstage.steps import EXACT_DT_MAX, default_steps
from stagelab.lmstage.study_rows import STUDY_KEYS, pack_study
from stagelab.physics.guides import catalog, guide
from stagelab.sweep import Grid, Parameter, RandomDesign, SweepResult, parse_grid_spec, parse_random_spec, run_sweep

__all__ = [
    "METRICS",
    "METRIC_UNITS",
    "SIMPLY_SUPPORTED",
    "DT_POLICIES",
    "sweep_parameters",
    "rail_list",
    "set_guide",
    "apply_point",
    "evaluate_stages",
    "evaluate_rows",
    "study_inputs",
    "StudyEvaluator",
    "make_plan",
    "run_study",
]

#: Metrics a study returns (the sweep variables).
METRICS = ("yaw_urad", "settling_ms", "yaw_error_um", "yaw_dec_urad", "peak_urad", "travel_fraction")
METRIC_UNITS = {
    "yaw_urad": "urad",
    "settling_ms": "ms",
    "yaw_error_um": "um",
    "yaw_dec_urad": "urad",
    "peak_urad": "urad",
    "travel_fraction": "1",
}
METRIC_DOC = {
    "yaw_urad": "yaw at the end of the acceleration phase ('convergence value', [Cho2022] Tables 3-9)",
    "settling_ms": "settling time into the 0.1 urad band from the acceleration step ([Cho2022] Fig. 12, Tables 5, 8, 10)",
    "yaw_error_um": "yaw-induced position error, x of block 2 minus block 4 ([Cho2022] Fig. 14, Table 11)",
    "yaw_dec_urad": "yaw at the end of the deceleration phase ([Cho2022] Fig. 23)",
    "peak_urad": "largest |yaw| within the settling window",
    "travel_fraction": ("distance travelled by the end of the acceleration over the commanded one (below "
                        "0.1: the platform does not follow its profile, its yaw is that of a platform standing still)"),
}
#: RK4 step of the ``chunk`` policy, as ``omega_mech dt`` (:func:`mechanical_omega`).
CHUNK_OMEGA_DT = 0.15
#: Guide choice meaning zero lateral stiffness ([Cho2022] Fig. 22).
SIMPLY_SUPPORTED = "simply_supported"
#: Step policies of a study (module docstring) and the integrator each asks of the accurate numerics.
DT_POLICIES = {"design": "rk4", "chunk": "auto"}


# ---------------------------------------------------------------------------
# what can be swept
# ---------------------------------------------------------------------------
def rail_list(stage: LMStage) -> list[tuple[str, list[Block]]]:
    """The rails of ``stage`` in file order, ``[(name, blocks), ...]`` (``railN_guide`` is the N-th)."""
    return list(stage.rails().items())


def sweep_parameters(stage: LMStage) -> dict[str, Parameter]:
    """The sweepable parameters of ``stage`` by name.

    Fractions (``fo``, ``cm``, ``cs``) are normalised as in [Cho2022]
    Eqs. (13), (17), (18) (0.8 = 80 %); ``railN_guide`` chooses the catalogue
    model of the N-th rail of the file (or ``simply_supported``); ``pmN_mass``,
    ``pmN_x``, ``pmN_y`` are the N-th point mass of the file.
    """
    guides = tuple(catalog()) + (SIMPLY_SUPPORTED,)
    out = [
        Parameter("fo", "1", description="force offset FO, fraction (Eq. 13)", minimum=-1, maximum=1),
        Parameter("cm", "1", description="centre of mass CM, fraction (Eq. 17)", minimum=-1, maximum=1),
        Parameter("cs", "1", description="centre of stiffness CS, fraction (Eq. 18)", minimum=-0.999999, maximum=1),
        Parameter("pa", "m", description="parallelism error PA of the rail under block 4 [m] (Fig. 15)"),
        Parameter("mu", "1", description="friction coefficient", minimum=0, maximum=MU_MAX),
        Parameter("damping", "N*s/m", description="lateral damping of every block [N s/m]", minimum=0),
        Parameter("width", "m", description="platform width w (rails, masses and drive scaled; constant areal density)", minimum=1e-6),
        Parameter("length", "m", description="platform length l (blocks and masses scaled; constant areal density)", minimum=1e-6),
        Parameter("aspect", "1", description="aspect ratio l/w at constant length (sets the width)", minimum=1e-6),
        Parameter("acceleration", "m/s**2", description="profile acceleration", minimum=1e-9),
        Parameter("t_acc", "s", description="acceleration time of the profile", minimum=1e-9),
    ]
    for i, _ in enumerate(rail_list(stage)):
        out.append(Parameter(f"rail{i + 1}_guide", choices=guides, description=f"guide model of rail {i + 1}"))
    for i, _ in enumerate(stage.platform.point_masses):
        out.append(Parameter(f"pm{i + 1}_mass", "kg", description=f"mass of point mass {i + 1}", minimum=0))
        out.append(Parameter(f"pm{i + 1}_x", "m", description=f"x of point mass {i + 1}"))
        out.append(Parameter(f"pm{i + 1}_y", "m", description=f"y of point mass {i + 1}"))
    return {p.name: p for p in out}


def _scale_geometry(stage: LMStage, sx: float, sy: float) -> LMStage:
    """Scale the platform by ``sx`` along x and ``sy`` along y (constant areal density)."""
    pf = stage.platform
    pms = tuple(dataclasses.replace(p, x=p.x * sx, y=p.y * sy) for p in pf.point_masses)
    cmy = None if pf.centre_of_mass_y is None else pf.centre_of_mass_y * sy
    platform = dataclasses.replace(
        pf, length=pf.length * sx, width=pf.width * sy, mass=pf.mass * sx * sy, point_masses=pms, centre_of_mass_y=cmy
    )
    blocks = tuple(dataclasses.replace(b, x=b.x * sx, y=b.y * sy) for b in stage.blocks)
    drive = dataclasses.replace(stage.drive, offset=stage.drive.offset * sy)
    return stage.replace(platform=platform, blocks=blocks, drive=drive)


def set_guide(stage: LMStage, rail_index: int, model: str) -> LMStage:
    """``stage`` with the guide ``model`` (a catalogue name or :data:`SIMPLY_SUPPORTED`) on rail ``rail_index``."""
    rails = rail_list(stage)
    name, blocks = rails[rail_index]
    damping = max((b.damping for b in stage.blocks if b.stiffness > 0), default=0.0)
    new = {}
    for b in blocks:
        if model == SIMPLY_SUPPORTED:
            new[b.name] = dataclasses.replace(b, stiffness=0.0, damping=0.0, simply_supported=True, guide=None)
        else:
            g = guide(model, f"rail{rail_index + 1}_guide")
            new[b.name] = dataclasses.replace(
                b,
                stiffness=g.horizontal_stiffness,
                vertical_stiffness=g.vertical_stiffness,
                damping=b.damping if b.stiffness > 0 else damping,
                simply_supported=False,
                guide=g.name,
            )
    return stage.replace(blocks=tuple(new.get(b.name, b) for b in stage.blocks))


def apply_point(stage: LMStage, values: Mapping[str, Any]) -> LMStage:
    """Map one sweep point onto ``stage``.

    Order: geometry (``length``, ``width``/``aspect``), guide models, point
    masses, profile, then the normalised study parameters through
    :meth:`LMStage.with_study` (``fo``, ``cm``, ``cs``, ``pa``, ``mu``, ``damping``).
    If the stage fixes its centre of mass (``platform.centre_of_mass_y``, as
    ``cho2022-xstage``), a point-mass change moves that CM by its first moment
    (as :mod:`stagelab.lmstage.design` does); a ``--set`` override of the file
    would not.

    Parameters
    ----------
    stage : LMStage
        The base stage.
    values : mapping
        ``{parameter name: value}`` in SI (fractions for fo/cm/cs/aspect).

    Returns
    -------
    LMStage
        A new validated stage.
    """
    _check_names(stage, values)
    return _apply_checked(stage, values)


def _check_names(stage: LMStage, names) -> None:
    """Raise a StageConfigError naming the sweep parameters of ``names`` that ``stage`` does not have."""
    known = sweep_parameters(stage)
    unknown = sorted(set(names) - set(known))
    if unknown:
        raise StageConfigError(f"unknown sweep parameter(s) {unknown}; sweepable: {', '.join(sorted(known))}")


def _apply_checked(stage: LMStage, values: Mapping[str, Any]) -> LMStage:
    """:func:`apply_point` after the names were checked (:func:`_check_names`)."""
    v = {k: (val if isinstance(val, str) else float(val)) for k, val in values.items()}
    st = stage
    if "width" in v and "aspect" in v:
        raise StageConfigError("give either width or aspect, not both")
    if "length" in v:
        st = _scale_geometry(st, v["length"] / st.platform.length, 1.0)
    if "aspect" in v:
        v["width"] = st.platform.length / v["aspect"]
    if "width" in v:
        st = _scale_geometry(st, 1.0, v["width"] / st.platform.width)
    for i in range(len(rail_list(st))):
        key = f"rail{i + 1}_guide"
        if key in v:
            st = set_guide(st, i, str(v[key]))
    pms = list(st.platform.point_masses)
    changed = False
    for i, pm in enumerate(pms):
        ch = {f: v[f"pm{i + 1}_{f}"] for f in ("mass", "x", "y") if f"pm{i + 1}_{f}" in v}
        if ch:
            pms[i] = PointMass(pm.name, ch.get("mass", pm.mass), ch.get("x", pm.x), ch.get("y", pm.y))
            changed = True
    if changed:
        pf = st.platform
        cmy = pf.centre_of_mass_y
        if cmy is not None:
            # an explicit CM (the file's) moves by the first moment of what changed
            first = pf.total_mass * cmy + sum(n.mass * n.y - o.mass * o.y for n, o in zip(pms, pf.point_masses))
            cmy = first / (pf.mass + sum(n.mass for n in pms))
        st = st.replace(platform=dataclasses.replace(pf, point_masses=tuple(pms), centre_of_mass_y=cmy))
    if "acceleration" in v or "t_acc" in v:
        prof = dataclasses.replace(
            st.profile, acceleration=v.get("acceleration", st.profile.acceleration), t_acc=v.get("t_acc", st.profile.t_acc)
        )
        st = st.replace(profile=prof)
    study = {k: v[k] for k in ("fo", "cm", "cs", "pa", "mu", "damping") if k in v}
    if study:
        st = st.with_study(**study)
    return st


# ---------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------
def mechanical_omega(inputs: Packed) -> np.ndarray:
    """Upper bound of the mechanical modes of each parameter row [rad/s].

    ``sqrt(sum k / m + sum k r^2 / I_c) + sum c / m + sum c r^2 / I_c`` (+ the
    servo bandwidth), i.e. the lateral and yaw modes of the guides; unlike the
    Jacobian bound of :func:`~stagelab.lmstage.steps.stable_dt` it leaves out
    the regularised stiction at rest, which is crossed within the first step
    and, being a saturation, cannot make the step unstable.
    """
    used = inputs.block_used()
    k = np.where(used, inputs.block_column("k"), 0.0)
    c = np.where(used, inputs.block_column("c"), 0.0)
    r2 = inputs.block_column("x") ** 2 + inputs.block_column("y") ** 2
    m, ic = inputs.column("m"), inputs.column("ic")
    w = np.sqrt(k.sum(1) / m + (k * r2).sum(1) / ic) + c.sum(1) / m + (c * r2).sum(1) / ic
    return w + np.where(inputs.flags["servo"], inputs.column("wb"), 0.0)


def chunk_dt(inputs: Packed, t_acc: float) -> float:
    """RK4 step of the ``chunk`` policy: ``omega_mech dt <= CHUNK_OMEGA_DT``, ``t_acc`` a multiple of it [s]."""
    dt = CHUNK_OMEGA_DT / float(np.max(mechanical_omega(inputs)))
    return t_acc / math.ceil(t_acc / dt - 1e-9)


#: ``omega_mech dt`` of the exact discretisation in the ``chunk`` policy.
CHUNK_EXACT_OMEGA_DT = 0.4


def _exact_chunk(inputs: Packed, t_end: float, t_conv: float, band: float):
    """The yaw model's ``exact`` discretisation (newton-euler, open loop) on a chunk, step from the guides' modes.

    Same kernel and inputs as ``simulate_batch(method="exact")``, except that the
    step and the number of RK4 sub-steps near a velocity reversal come from
    :func:`mechanical_omega` instead of the Jacobian bound, which includes the
    regularised stiction at rest. Returns ``(yaw, settling_time, peak, final)``,
    or None where a design diverged (the caller then falls back to RK4).
    """
    omega = float(np.max(mechanical_omega(inputs)))
    t_acc = float(inputs.column("tacc")[0])
    dt = min(CHUNK_EXACT_OMEGA_DT / omega, EXACT_DT_MAX)
    dt = t_acc / math.ceil(t_acc / dt - 1e-9)
    i_conv = int(round(t_conv / dt))
    run = run_kernel(inputs, initial_state(inputs), float(dt), int(round(t_end / dt)), "exact", i_conv=i_conv,
                     i_window=i_conv, band=band, omega=omega)
    if not np.all(np.isfinite(run.finals)):
        return None
    return run.metrics[:, 0].copy(), run.metrics[:, 1].copy(), run.metrics[:, 2].copy(), run.finals


def _groups(profiles: Sequence, rows: Packed, method: str, dt_policy: str) -> list[np.ndarray]:
    """Rows that share one compiled batch: the same profile (one time grid) and, for the ``design``
    policy, everything ``simulate_batch`` derives its step from (fastest-mode bound, friction), so that each
    group is integrated exactly as a single ``stagelab yaw`` run of its designs. In order of first row."""
    if dt_policy != "design" or method == "implicit-euler":
        keys = np.stack([rows.column(c) for c in ("acc", "tacc", "tcruise", "tdec", "tdwell")], axis=1)
    else:
        # the step simulate_batch takes for each row alone: rows with equal default steps give bit for bit
        # the results of single runs in one rk4 batch (per-row stiction sub-steps)
        prof = np.array([(p.acceleration, p.t_acc, p.t_cruise, p.t_dec, p.t_dwell) for p in profiles], dtype=float)
        keys = np.column_stack([prof, default_steps(rows, method), rows.column("mu"), rows.column("g"), rows.column("vs")])
    _, first, label = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(label.reshape(-1), kind="stable")  # rows by group, ascending within each
    members = np.split(order, np.cumsum(np.bincount(label.reshape(-1)))[:-1])
    return [members[g] for g in np.argsort(first)]


def _refined(p: Packed, prof, band: float, numerics: Numerics):
    """The step-halving refinement of ``stagelab yaw`` on one group (``simulate`` is built on ``converge_batch``).

    The rows of a group share their default step; rows that do not converge
    get NaN (``stagelab yaw`` would stop). Returns ``(yaw, settling, peak, final)``
    with the yaw at the end of the deceleration in ``final[:, 4]`` and the travel at the end of the
    acceleration in ``final[:, 0]``.
    """
    t_dec_end = prof.t_acc + prof.t_cruise + prof.t_dec
    cb = converge_batch(p, prof.duration, method="rk4", t_conv=prof.t_acc, band=band, t_window=prof.t_acc,
                        tol=numerics.tol, checks=numerics.checks, sample_times=[t_dec_end, prof.t_acc])
    yaw, settling, peak, yaw_dec = (
        np.where(cb.converged, v, np.nan) for v in (cb.yaw, cb.settling_time, cb.peak, cb.samples[:, 0, 4])
    )
    final = np.zeros((p.n, 6))
    final[:, 4] = yaw_dec
    final[:, 0] = cb.samples[:, 1, 0]  # travel at the end of the acceleration
    return yaw, settling, peak, final


def evaluate_stages(
    stages: Sequence[LMStage],
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
    *,
    dt_policy: str = "design",
    band: float = BAND,
    decel: bool = False,
    refine: bool | None = None,
) -> dict[str, np.ndarray]:
    """Simulate many stages in compiled batches and return their metrics.

    Parameters
    ----------
    stages : sequence of LMStage
        The designs (any profiles; designs are grouped by profile and step).
    model : YawModel or str, optional
        Equations of motion and parallelism reading (module docstring).
    numerics : Numerics or str, optional
        Integrator scheme (``numerics.integrator`` of the policy's default).
    dt_policy : {"design", "chunk"}
        Step per design (equal to ``stagelab yaw``) or one step per batch.
    band : float
        Settling band [rad].
    decel : bool
        Also simulate through the deceleration (``yaw_dec_urad``); otherwise
        only the acceleration phase is simulated and ``yaw_dec_urad`` is NaN
        (with ``refine`` the whole profile is simulated anyway and
        ``yaw_dec_urad`` is always filled).
    refine : bool, optional
        Repeat the step-halving refinement of ``stagelab yaw``
        (:func:`~stagelab.lmstage.converge_batch`), so that every design's numbers equal
        ``stagelab yaw``'s bit for bit. Default: on for ``dt_policy="design"``
        (numerics ``accurate``; ``cho2022`` numerics have a fixed step), off for
        ``"chunk"``. It simulates the whole profile twice (step and half step),
        about 3-6 times the cost of the acceleration phase alone.

    Returns
    -------
    dict of str to ndarray
        :data:`METRICS`, one value per stage (units in the names).
    """
    model, numerics = YawModel.coerce(model), Numerics.coerce(numerics)
    if not stages:
        return {m: np.full(0, np.nan) for m in METRICS}
    arms = np.array([yaw_error(s, 1.0) for s in stages])
    return evaluate_rows(pack(list(stages), model, numerics), [s.profile for s in stages], arms, numerics,
                         dt_policy=dt_policy, band=band, decel=decel, refine=refine)


def evaluate_rows(rows: Packed, profiles: Sequence, arms: np.ndarray, numerics: Numerics, *, dt_policy: str = "design",
                  band: float = BAND, decel: bool = False, refine: bool | None = None) -> dict[str, np.ndarray]:
    """:func:`evaluate_stages` on kernel inputs: ``rows``, each row's profile and yaw-error arm.

    ``profiles[i]`` is the :class:`~stagelab.physics.profiles.Trapezoidal` of row
    ``i``; ``arms[i]`` the yaw error per unit yaw [m/rad] (``yaw_error(stage, 1.0)``).
    """
    method = numerics.integrator(DT_POLICIES[check_choice(dt_policy, tuple(DT_POLICIES), "dt_policy")])
    n = rows.n
    out = {m: np.full(n, np.nan) for m in METRICS}
    if refine is None:
        refine = dt_policy == "design"
    refine = bool(refine) and method == "rk4"  # the step-halving check of simulate() is for numerics="accurate"
    yaw_rad = np.full(n, np.nan)
    for idx in _groups(profiles, rows, method, dt_policy):
        prof = profiles[idx[0]]
        p = rows.take(idx)
        t_end = prof.t_acc + prof.t_cruise + prof.t_dec if decel else prof.t_acc
        res, whole_profile, x_at_acc = None, decel, not decel
        if dt_policy == "chunk" and method == "auto" and p.open_loop():
            res = _exact_chunk(p, t_end, prof.t_acc, band)
        if res is None and refine:
            res, whole_profile, x_at_acc = _refined(p, prof, band, numerics), True, True
        if res is None:
            m, dt = method, None
            if dt_policy == "chunk" and method == "auto":
                m, dt = "rk4", chunk_dt(p, prof.t_acc)
            b = simulate_batch(p, t_end, dt=dt, method=m, t_conv=prof.t_acc, band=band, t_window=prof.t_acc)
            res = (b.yaw, b.settling_time, b.peak, b.final)
        yaw, settling, peak, final = res
        out["travel_fraction"][idx] = _travel_fraction(p, final[:, 0] if x_at_acc else None, prof.t_acc)
        out["yaw_urad"][idx] = yaw * 1e6
        out["settling_ms"][idx] = settling * 1e3
        out["peak_urad"][idx] = peak * 1e6
        if whole_profile:
            out["yaw_dec_urad"][idx] = final[:, 4] * 1e6
        yaw_rad[idx] = yaw
    out["yaw_error_um"] = yaw_rad * arms * 1e6  # from the yaw in rad, as stagelab yaw ([Cho2022] Fig. 14)
    return out


def _travel_fraction(p: Packed, x_acc: np.ndarray | None, t_acc: float) -> np.ndarray:
    """Travel over commanded distance at the end of the acceleration (:mod:`stagelab.lmstage.motion`).

    Where the run went on past the acceleration without recording it (``x_acc``
    None), the open-loop drive's estimate ``1 - friction / drive`` (0 when the
    friction at rest reaches ``m a``) stands in; servo rows are NaN there.
    """
    if x_acc is not None:
        return motion(p, x_acc, t_acc).fraction
    m = motion(p, np.zeros(p.n), t_acc)
    estimate = np.clip(1.0 - m.friction / np.where(m.drive > 0, m.drive, np.inf), 0.0, 1.0)
    return np.where(p.flags["servo"], np.nan, estimate)


@dataclass(frozen=True)
class StudyEvaluator:
    """Picklable, vectorised evaluation function of a sweep on one stage.

    It holds only the stage, the options and the fixed values, so that a Dask
    worker can rebuild the kernel inputs of any chunk of design points.

    Parameters
    ----------
    stage : LMStage
        The base stage.
    model : YawModel
        Equations of motion and parallelism reading.
    numerics : Numerics
        Integrator scheme.
    fixed : tuple of (str, value)
        Study parameters held fixed for every point (e.g. ``(("fo", 0.8),)``).
    dt_policy : str
        ``"design"`` or ``"chunk"`` (module docstring).
    decel : bool
        Simulate the deceleration as well (``yaw_dec_urad``).
    refine : bool, optional
        The step-halving refinement of ``stagelab yaw`` (:func:`evaluate_stages`;
        default: on for ``dt_policy="design"``).
    """

    stage: LMStage
    model: YawModel = YawModel()
    numerics: Numerics = Numerics()
    fixed: tuple = ()
    dt_policy: str = "design"
    decel: bool = False
    refine: bool | None = None

    def fingerprint(self) -> str:
        """Identifies the evaluation for ``--resume``."""
        return json.dumps(
            {
                "stage": repr(self.stage),
                "model": repr(self.model),
                "numerics": repr(self.numerics),
                "fixed": [list(f) for f in self.fixed],
                "dt_policy": self.dt_policy,
                "decel": self.decel,
                "refine": self.refine,
            },
            default=str,
        )

    def __call__(self, points: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        rows, profiles, arms = study_inputs(self.stage, points, self.fixed, self.model, self.numerics)
        return evaluate_rows(rows, profiles, arms, self.numerics, dt_policy=self.dt_policy, decel=self.decel,
                             refine=self.refine)


def study_inputs(stage: LMStage, points: Mapping[str, np.ndarray], fixed: Sequence[tuple[str, Any]] = (),
                 model: YawModel | None = None, numerics: Numerics | None = None) -> tuple[Packed, list, np.ndarray]:
    """Kernel inputs, profiles and yaw-error arms of a chunk of sweep points (:func:`evaluate_rows`).

    Equal to packing ``apply_point(stage, fixed | point)`` for every point, bit
    for bit, without a stage per point: the points are grouped by their values
    of the parameters other than :data:`~stagelab.lmstage.study_rows.STUDY_KEYS`
    (geometry, guides, point masses, profile), one stage is built per group,
    and the study parameters are mapped onto its rows a whole group at a time
    (:func:`~stagelab.lmstage.study_rows.pack_study`).
    """
    n = len(next(iter(points.values()))) if points else 1
    fixed = dict(fixed)
    _check_names(stage, [*fixed, *points])  # once per chunk, not per design
    columns = {k: np.full(n, v, dtype=object if isinstance(v, str) else float) for k, v in fixed.items()}
    columns.update({k: np.asarray(v) for k, v in points.items()})
    study = {k: v.astype(float) for k, v in columns.items() if k in STUDY_KEYS}
    other = [k for k in columns if k not in STUDY_KEYS]
    groups: dict[tuple, list[int]] = {(): list(range(n))}
    if other:
        keys = list(zip(*(columns[k].tolist() for k in other)))
        groups = {}
        for i, key in enumerate(keys):
            groups.setdefault(key, []).append(i)
    params, flags = np.zeros((n, P.SIZE)), np.zeros(n, dtype=FLAGS)
    profiles: list = [None] * n
    arms = np.zeros(n)
    for key, idx in groups.items():
        rep = _apply_checked(stage, dict(zip(other, key))) if other else stage
        part = pack_study(rep, {k: v[idx] for k, v in study.items()}, model, numerics)
        params[idx], flags[idx] = part.params, part.flags
        arms[idx] = yaw_error(rep, 1.0)
        for i in idx:
            profiles[i] = rep.profile
    return Packed(params, flags), profiles, arms


def make_plan(
    specs: Sequence[str], parameters: Mapping[str, Parameter], random: int | None = None, seed: int = 0
) -> Grid | RandomDesign:
    """A :class:`~stagelab.sweep.Grid` from ``--grid`` specs, or a seeded random design of ``random`` points."""
    if not specs:
        raise StageConfigError("a sweep needs at least one --grid NAME=VALUES", "--grid")
    if random is not None:
        return RandomDesign(tuple(parse_random_spec(s, parameters) for s in specs), int(random), int(seed))
    return Grid(tuple(parse_grid_spec(s, parameters) for s in specs))


def _study_attrs(st: LMStage, model: YawModel, numerics: Numerics, policy: str, refine: bool | None, fixed: dict,
                 overrides: Sequence[str]) -> dict[str, Any]:
    """Attributes of a study's Dataset: what was swept on which stage, and how."""
    return {
        "stage": st.name,
        "formulation": model.formulation,
        "numerics": numerics.scheme,
        "pa_model": model.pa_model,
        "dt_policy": policy,
        "step_refinement": int(bool(refine if refine is not None else policy == "design") and numerics.scheme == "accurate"),
        "fixed": json.dumps(fixed, default=str),
        "overrides": json.dumps(list(overrides)),
        "source": "[Cho2022] yaw model, stagelab.lmstage",
        "stagelab_version": stagelab.__version__,
    }


def run_study(
    stage: str | LMStage,
    grid: Sequence[str],
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
    *,
    fixed: Mapping[str, Any] | None = None,
    random: int | None = None,
    seed: int = 0,
    metrics: Sequence[str] = ("yaw_urad", "settling_ms", "yaw_error_um"),
    dt_policy: str | None = None,
    refine: bool | None = None,
    overrides: Sequence[str] = (),
    out=None,
    scheduler=None,
    resume: bool = False,
    progress: bool = True,
    chunk_size: int | None = None,
) -> SweepResult:
    """Sweep ``stage`` over ``grid``.

    Parameters
    ----------
    stage : str or LMStage
        Bundled stage name, path of a stage file, or a loaded stage.
    grid : sequence of str
        ``NAME=VALUES`` specs (:func:`stagelab.sweep.parse_grid_spec`).
    model, numerics
        As :func:`stagelab.lmstage.simulate` (objects or their string forms).
    fixed : mapping, optional
        Study parameters held fixed (e.g. ``{"fo": 0.8}``), SI / fractions.
    random : int, optional
        Draw this many random designs (seeded by ``seed``) instead of a grid.
    metrics : sequence of str
        Any of :data:`METRICS`; ``travel_fraction`` is always added (it marks
        the cells whose platform does not follow its profile, below
        :data:`~stagelab.lmstage.motion.STUCK_FRACTION`).
    dt_policy, refine
        See :class:`StudyEvaluator` (``dt_policy`` default: ``"design"`` for a
        grid, ``"chunk"`` for a random sweep).
    overrides : sequence of str
        ``--set`` overrides of the stage file.
    out, scheduler, resume, progress, chunk_size
        See :func:`stagelab.sweep.run_sweep`.

    Returns
    -------
    SweepResult
        The metrics as a Dataset (``.to_dataset()``, attributes say how they
        were computed) and the sweep's chunk counts (``.stats``).
    """
    model, numerics = YawModel.coerce(model), Numerics.coerce(numerics)
    st = load(stage, overrides)
    metrics = list(metrics)
    bad = [m for m in metrics if m not in METRICS]
    if bad:
        raise StageConfigError(f"unknown metric(s) {bad}; available: {', '.join(METRICS)}", "--metric")
    if "travel_fraction" not in metrics:  # every sweep marks the cells whose platform does not follow its profile
        metrics.append("travel_fraction")
    params = sweep_parameters(st)
    fixed = dict(fixed or {})
    for k in fixed:
        if k not in params:
            raise StageConfigError(f"unknown study parameter {k!r}; sweepable: {', '.join(sorted(params))}", k)
    plan = make_plan(grid, params, random, seed)
    swept = set(plan.dims) if isinstance(plan, Grid) else {r.name for r in plan.ranges}
    fixed = {k: v for k, v in fixed.items() if k not in swept}
    if dt_policy is not None:
        check_choice(dt_policy, tuple(DT_POLICIES), "dt_policy")
    if refine and dt_policy == "chunk":
        raise StageConfigError("the step-halving refinement needs dt_policy='design' (the step of stagelab yaw)", "--refine")
    # an explicit refine=True makes a random sweep integrate every design as stagelab yaw does, too
    policy = dt_policy or ("chunk" if random is not None and not refine else "design")
    evaluator = StudyEvaluator(st, model, numerics, tuple(sorted(fixed.items())), policy, decel="yaw_dec_urad" in metrics,
                               refine=refine)
    metric_attrs = {m: {"units": METRIC_UNITS[m], "long_name": METRIC_DOC[m]} for m in metrics}
    return run_sweep(
        evaluator,
        plan,
        metrics,
        chunk_size=chunk_size,
        scheduler=scheduler,
        out=out,
        resume=resume,
        progress=progress,
        attrs=_study_attrs(st, model, numerics, policy, refine, fixed, overrides),
        metric_attrs=metric_attrs,
    )
