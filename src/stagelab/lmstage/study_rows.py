"""Kernel inputs of a whole chunk of study points at once, without a stage object per point.

:func:`pack_study` gives the rows that ``pack([stage.with_study(**point) for
point in points])`` gives, bit for bit, for the normalised study parameters
of [Cho2022] (:data:`STUDY_KEYS`: FO, CM, CS, PA, mu, damping): it packs
``stage`` once and changes, for every point at once, the columns those
parameters set (drive line, centre of mass with its inverse mass matrix and
block loads, lower-rail stiffness, damping and offsets, centre of
stiffness). :mod:`stagelab.lmstage.studies` maps the other sweep parameters
(geometry, guides, point masses, profile) per distinct value and this per chunk.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.lmstage.options import Numerics, YawModel
from stagelab.lmstage.pack import B_C, B_E, B_K, B_SIZE, B_W, P_BLK0, P_D, P_MINV, P_MU, P_YC, P_YP0, Packed, inverse_mass, pack
from stagelab.lmstage.params import LMStage, check_study, cs_damping, cs_stiffness, pa_fractions
from stagelab.physics.guides import centre_of_stiffness

__all__ = ["STUDY_KEYS", "pack_study"]

#: The study parameters of :meth:`LMStage.with_study`, mapped a chunk at a time by :func:`pack_study`.
STUDY_KEYS = ("fo", "cm", "cs", "pa", "mu", "damping")


def _columns(study: Mapping[str, np.ndarray]) -> tuple[dict[str, np.ndarray], int]:
    """The study columns as float arrays of one length, checked as :meth:`LMStage.with_study` checks a point."""
    unknown = sorted(set(study) - set(STUDY_KEYS))
    if unknown:
        raise StageConfigError(f"pack_study maps only {', '.join(STUDY_KEYS)}; got {unknown}", unknown[0])
    cols = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in study.items()}
    sizes = {c.size for c in cols.values()}
    if len(sizes) > 1:
        raise StageConfigError(f"study columns of different lengths {sorted(sizes)}", "study")
    for k, c in cols.items():  # each accepted range is an interval: a non-finite value or the extremes decide
        bad = c[~np.isfinite(c)]
        probes = bad[:1] if bad.size else (c.min(), c.max()) if c.size else ()
        for value in probes:
            check_study(**{key: (float(value) if key == k else None) for key in STUDY_KEYS})
    return cols, sizes.pop() if sizes else 1


def pack_study(
    stage: LMStage,
    study: Mapping[str, np.ndarray],
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
) -> Packed:
    """Kernel inputs of ``stage.with_study(**point)`` for every point of ``study``, one row each.

    Parameters
    ----------
    stage : LMStage
        The stage the points change (its profile is every row's).
    study : mapping of str to array
        Columns of :data:`STUDY_KEYS` (fractions for fo/cm/cs, PA [m], mu [-],
        damping [N s/m]), one entry per point; any subset of the keys.
    model, numerics
        As :func:`stagelab.lmstage.pack.pack`.

    Returns
    -------
    Packed
        Equal to ``pack([stage.with_study(**point) ...], model, numerics)``.
    """
    cols, n = _columns(study)
    base = pack(stage, model, numerics)
    scale = Numerics.coerce(numerics).damping_scale
    params = np.repeat(base.params, n, axis=0)
    w2 = stage.platform.width / 2
    if "fo" in cols:
        params[:, P_D] = cols["fo"] * w2
    if "mu" in cols:
        params[:, P_MU] = cols["mu"]
    blocks = stage.blocks
    if "cm" in cols:
        yc = cols["cm"] * w2
        params[:, P_YC] = yc
        xc = stage.platform.centre_of_mass[0]
        params[:, P_MINV : P_MINV + 9] = inverse_mass(stage.mass, xc, yc, stage.platform.inertia).reshape(n, 9)
        params[:, P_BLK0 + B_W : P_BLK0 + B_SIZE * len(blocks) : B_SIZE] = stage.vertical_loads(yc)
    k = [np.full(n, b.stiffness) for b in blocks]
    c = [np.full(n, b.damping) for b in blocks]
    if "cs" in cols or "pa" in cols:
        upper, lower = stage.study_rails()
        index = {b.name: i for i, b in enumerate(blocks)}
        if "cs" in cols:
            kl, r = cs_stiffness(upper, cols["cs"])
            for b in lower:
                k[index[b.name]] = kl
                c[index[b.name]] = np.where(r > 0, cs_damping(b, upper), 0.0)
        if "pa" in cols:
            for b, frac in zip(lower, pa_fractions(lower)):
                params[:, P_BLK0 + B_SIZE * index[b.name] + B_E] = -cols["pa"] * frac
    if "damping" in cols:
        c = [np.where(kb > 0, cols["damping"], cb) for kb, cb in zip(k, c)]
    for i in range(len(blocks)):
        params[:, P_BLK0 + B_SIZE * i + B_K] = k[i]
        params[:, P_BLK0 + B_SIZE * i + B_C] = c[i] * scale
    if "cs" in cols:
        params[:, P_YP0] = centre_of_stiffness([b.x for b in blocks], [b.y for b in blocks], k)[1]
    return Packed(params, np.repeat(base.flags, n))
