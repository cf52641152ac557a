"""Grey-box identification of the dual-stage parameters ([Pechgraber2025] Section 4): the dual-stage adapter.

The paper fits the physical parameters of the stiction-regime model
(Eq. (23): M_r q'' + D q' + K q = W_r f, carts held by stiction) to
step-response measurements (Fig. 6) with MATLAB's ``greyest``; geometry is
fixed from CAD. The fits themselves are generic (:mod:`stagelab.sysid`:
time domain :func:`~stagelab.sysid.timefit.fit_time_domain`, frequency domain
:func:`~stagelab.sysid.freqfit.fit_frequency_domain`, the simulated closed-loop
FRF measurement of Section 5.3 :func:`~stagelab.sysid.closed_loop_frf.simulate_closed_loop_frf`);
this module says what the dual-stage platform brings to them:

- :func:`stiction_model`: the stiction-regime model as a :class:`~stagelab.sysid.model.GreyBoxModel`
  from a stage file (generated code of :mod:`stagelab.dualstage.model._generated`), the
  parameters the paper identifies (:data:`~stagelab.dualstage.params.IDENT_PARAM_NAMES`),
  the identifiable combinations, and the check that the carts stood still;
- :func:`sensor_noise_cov`, :func:`simulate_record`: what the rig would record (the
  interferometer beams, seeded noise), the stand-in for a measurement;
- :func:`identified_stage_toml`: the stage file with the estimates written in.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Mapping

import numpy as np

from stagelab.config import load_stage, toml_writer
from stagelab.dualstage.loader import load
from stagelab.dualstage.model._generated import PARAM_NAMES
from stagelab.dualstage.model.linear import linear_matrices_from_vector
from stagelab.dualstage.params import IDENT_PARAM_NAMES, PARAMETERS, DualStage
from stagelab.errors import StageConfigError
from stagelab.sysid.model import GreyBoxModel, simulate_outputs
from stagelab.sysid.results import MIN_FIT_PERCENT, IdentificationResult

__all__ = [
    "stiction_model",
    "stage_parameters",
    "sensor_noise_cov",
    "sensor_noise_std",
    "simulate_record",
    "identified_stage_toml",
]


def stage_parameters(stage) -> dict[str, float]:
    """The parameter vector of the generated dual-stage code from a stage, by name [SI].

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
        Bundled name, path of a ``kind = "dualstage"`` stage file, or a loaded stage.
    """
    st = load(stage)
    return dict(zip(PARAM_NAMES, (float(v) for v in st.param_vector())))


def _stiction_matrices(p: np.ndarray):
    # [Pechgraber2025] Eq. (23), derived (stagelab.dualstage.model.linear); keeps the dtype (complex step)
    return linear_matrices_from_vector(p, "stiction")


def stiction_model(stage="pechgraber2025", values: Mapping[str, float] | None = None) -> GreyBoxModel:
    """The stiction-regime model of [Pechgraber2025] Eq. (23) as a :class:`GreyBoxModel`.

    Coordinates and outputs ``q_r = [y1, y2, theta]``, inputs ``F_a, F_b, F_c``;
    the matrices come from the SymPy-derived code
    (:func:`stagelab.dualstage.model.linear.linear_matrices_from_vector`), evaluated for
    any parameter vector (also complex, for the complex-step sensitivities).
    Geometry (a, b, c, d, B) and g are fixed by the stage as in the paper (Section 4).

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
    values : mapping, optional
        Parameter values [SI] replacing the stage's.
    """
    vals = stage_parameters(stage)
    for k, v in (values or {}).items():
        if k not in vals:
            raise StageConfigError(f"unknown parameter {k!r}; expected one of {', '.join(PARAM_NAMES)}", k)
        vals[k] = float(v)
    i = {n: PARAM_NAMES.index(n) for n in ("m_p", "y_g", "J_xx", "J_zz")}
    # [Pechgraber2025] Eq. (25), derived: J_xx enters only M33 = J_xx + m_p (y_g^2 + z_g^2), J_zz only
    # J_zz + m_p (x_g^2 + y_g^2) in m1, m2 -- and y_g only there: these sums are what stiction data fix
    combinations = {
        "J_xx + m_p*y_g**2": (lambda p: p[i["J_xx"]] + p[i["m_p"]] * p[i["y_g"]] ** 2, "kg*m**2"),
        "J_zz + m_p*y_g**2": (lambda p: p[i["J_zz"]] + p[i["m_p"]] * p[i["y_g"]] ** 2, "kg*m**2"),
    }
    return GreyBoxModel(
        names=tuple(PARAM_NAMES),
        nominal=np.array([vals[n] for n in PARAM_NAMES]),
        combinations=combinations,
        matrices=_stiction_matrices,
        output_matrix=np.eye(3),
        input_names=("F_a", "F_b", "F_c"),
        output_names=("y1", "y2", "theta"),
        units={n: PARAMETERS[n].unit for n in PARAM_NAMES},
        positive=frozenset(PARAMETERS.positive() & set(PARAM_NAMES)),
        label="[Pechgraber2025] Eq. (23), stiction regime",
        candidates=IDENT_PARAM_NAMES,
        candidates_source="the parameters [Pechgraber2025] Sec. 4 identifies",
        record_check=_carts_check,
        bounds={n: (PARAMETERS[n].lower, PARAMETERS[n].upper) for n in PARAM_NAMES},
    )


def _carts_check(record) -> list[str]:
    """Warn when the recorded carts moved: the stiction-regime model ([Pechgraber2025] Sec. 3.3) holds them."""
    carts = getattr(record, "carts", None)
    if carts is None or not np.any(np.isfinite(carts)):
        return []
    y = np.asarray(record.outputs, dtype=float)
    moved = float(np.nanmax(np.abs(carts - carts[0])))
    y_span = float(np.nanmax(np.abs(y[:, :2]))) if y.shape[1] >= 2 else float(np.nanmax(np.abs(y)))
    if y_span > 0 and moved > 0.01 * y_span:
        return [f"the recorded carts moved by up to {moved:.3g} m ({100 * moved / y_span:.2g} % of the platform motion): "
                "the stiction-regime model ([Pechgraber2025] Sec. 3.3) assumes they stand still"]
    return []


def sensor_noise_cov(stage, noise: float) -> np.ndarray:
    """Covariance of the measured ``[y1, y2, theta]`` for white noise ``noise`` [m] on each beam.

    The three interferometer beams read ``s = C_ifm q_r``
    (:meth:`stagelab.dualstage.params.DualStage.interferometer_matrix`; the beam
    layout is an assumption of the stage file, the paper gives only B_ifm and
    H_ifm, Table 1), so ``q_r = C_ifm^-1 s`` carries ``noise^2 C_ifm^-1 C_ifm^-T``:
    theta is about ``sqrt(2) noise / H_ifm`` and correlated (about 0.7) with y1.
    """
    if not float(noise) >= 0:
        raise StageConfigError(f"expected a non-negative noise level [m] (a standard deviation), got {noise!r}", "noise")
    st = load(stage)
    Ci = np.linalg.inv(st.interferometer_matrix())
    return float(noise) ** 2 * (Ci @ Ci.T)


def sensor_noise_std(stage, noise: float) -> np.ndarray:
    """Standard deviations of the measured ``[y1, y2, theta]`` (see :func:`sensor_noise_cov`) [m, m, rad]."""
    return np.sqrt(np.diag(sensor_noise_cov(stage, noise)))


def simulate_record(
    stage,
    inputs,
    *,
    noise: float = 0.0,
    seed: int = 0,
    values: Mapping[str, float] | None = None,
):
    """What the rig would record for ``inputs``: the stiction model plus seeded sensor noise.

    The stand-in for a measurement (no measured data of [Pechgraber2025] is
    available): the linear stiction-regime model (Eq. (23)) simulated exactly
    (ZOH) from rest, and white Gaussian noise of ``noise`` [m] on each of the
    three interferometer beams, mapped to ``y1, y2, theta`` through the beam
    layout (:func:`sensor_noise_cov`). Valid while the cart forces stay below
    the stiction force (see :mod:`stagelab.dualstage.identify_experiment`).
    The nonlinear closed-loop simulator (:mod:`stagelab.dualstage.sim.simulate`)
    is not used: it runs the platform under position control, whereas Fig. 6
    applies open-loop force steps.

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
    inputs : IORecord
        Uniformly sampled actuator forces.
    noise : float
        Interferometer noise per beam [m] (standard deviation).
    seed : int
    values : mapping, optional
        Parameter values [SI] replacing the stage's (the "true" plant).

    Returns
    -------
    IORecord
        With outputs; the carts are held (stiction), so no cart columns.
    """
    inputs.require_uniform()
    st = load(stage)
    model = stiction_model(st, values)
    y = simulate_outputs(model, inputs.inputs, inputs.dt)
    sig = sensor_noise_std(st, noise)
    if noise > 0:
        L = np.linalg.cholesky(sensor_noise_cov(st, noise))
        y = y + np.random.default_rng(seed).standard_normal(y.shape) @ L.T
    return inputs.with_outputs(
        y,
        source="simulated: [Pechgraber2025] Eq. (23) stiction model, exact ZOH, from rest (not a measurement)",
        stage=st.name,
        noise=f"{noise:.6g} m per interferometer beam (y1: {sig[0]:.3g} m, theta: {sig[2]:.3g} rad), seed {seed}",
    )


def identified_stage_toml(stage, result: IdentificationResult, *, min_fit: float = MIN_FIT_PERCENT) -> str:
    """The stage file with the estimates written in, tagged ``source = "identified"``.

    Each estimated parameter becomes
    ``k1 = {value = "47213.2 N/m", source = "identified", note = "... +- std ..."}``
    in the unit the file wrote it in; everything else, comments included, stays
    as the file has it (:func:`stagelab.config.toml_writer.update`). A document
    without a file (or with ``--set`` overrides) is written whole, without comments.

    Parameters
    ----------
    stage : str, Path or StageDocument
        The stage the fit started from.
    result : IdentificationResult
        A converged fit.
    min_fit : float
        Smallest acceptable fit of every output [%] (:data:`~stagelab.sysid.results.MIN_FIT_PERCENT`).

    Raises
    ------
    FitError
        If the fit did not converge or fits an output below ``min_fit``
        (:meth:`~stagelab.sysid.results.IdentificationResult.require_acceptable`).
    """
    result.require_acceptable(min_fit)
    doc = load_stage(stage)
    changes: dict = {("name",): f"{doc.name}-identified"}
    if "description" in doc.data:
        changes[("description",)] = f"{doc.data['description']}; parameters identified ({result.domain} domain, stagelab)"
    notes = {}
    for est in result.parameters:
        if not est.estimated or est.name not in PARAMETERS:
            continue
        path = (PARAMETERS[est.name].table, PARAMETERS[est.name].field)
        std = f" +- {est.std:.4g} {est.unit}" if est.std is not None else ""
        held = result.conditional.get(est.name, ())
        given = "".join(f"; given the held {h} = {result.value(h):.6g} {result.model.unit(h)} (unidentifiable), "
                        "not determined on its own" for h in held)
        changes[path] = toml_writer.Quantity(est.value, est.unit)
        notes[path] = f"stagelab dualstage identify ({result.domain} domain){std}; initial {est.initial:.6g} {est.unit}{given}"
    if doc.source is not None and not doc.overrides:
        text = Path(doc.source).read_text(encoding="utf-8-sig")
        return toml_writer.update(text, changes, source="identified", notes=notes)
    data = copy.deepcopy(doc.data)
    for path, value in changes.items():
        node = data
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = (toml_writer.tagged(toml_writer.quantity(value.value, value.si_unit), "identified", notes[path])
                          if isinstance(value, toml_writer.Quantity) else value)
    return toml_writer.dumps(data)
