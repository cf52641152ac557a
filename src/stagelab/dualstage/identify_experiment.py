"""Experiment design for the identification: the force-step sequences of [Pechgraber2025] Fig. 6.

Section 4 excites the platform with "various input steps on f_a^e", one
generalised force at a time (the arrows of Fig. 6), with "the input forces
[...] chosen to keep the forces on the linear carts below their stiction
force", so that the stiction-regime model (Eq. (23)) holds and friction stays
out of the fit. :func:`step_experiment` builds such a sequence:

- for each generalised force ``f_q,j`` (on y1 [N], y2 [N], theta [N m]) in
  turn: ``+A_j``, ``0``, ``-A_j``, ``0``, each held ``step_duration``; the
  actuator forces are ``F = W_r^-1 f_q`` (Eq. (24));
- the amplitudes ``A_j`` keep the peak flexure force on each cart,
  ``|k1 (y_i - y_ci) + d1 (y_i' - y_ci')|`` (the force the friction has to
  hold, Eq. (20)), below ``safety * r_s`` over the whole simulated sequence,
  and every actuator force below ``F_max`` (both from the stage file; r_s and
  F_max are assumptions of the bundled stage, the paper gives neither).

The result is an input-only :class:`~stagelab.dualstage.iodata.IORecord`, written
as CSV (``t [s],F_a [N],F_b [N],F_c [N]``) that an engineer can play on a rig.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.dualstage.identify import stiction_model
from stagelab.dualstage.loader import load
from stagelab.dualstage.iodata import IORecord
from stagelab.sysid.model import simulate_states

__all__ = ["StepExperiment", "step_experiment", "cart_forces"]


@dataclass(frozen=True, eq=False)
class StepExperiment:
    """A designed step sequence and the numbers behind it.

    Attributes
    ----------
    record : IORecord
        Input-only record (t, F_a, F_b, F_c) [s, N].
    amplitudes : ndarray, shape (3,)
        Step amplitude of each generalised force [N, N, N m].
    peak_cart_force : float
        Largest flexure force on a cart over the sequence (simulated) [N].
    stiction_force : float
        r_s of the stage [N].
    peak_actuator_force : float
        Largest |F_a|, |F_b|, |F_c| [N].
    F_max : float
        Actuator force limit [N].
    info : dict
        Settings and provenance for JSON.
    """

    record: IORecord
    amplitudes: np.ndarray
    peak_cart_force: float
    stiction_force: float
    peak_actuator_force: float
    F_max: float
    info: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Numbers for machines."""
        return {
            "amplitudes": {"f_y1_N": float(self.amplitudes[0]), "f_y2_N": float(self.amplitudes[1]), "f_theta_Nm": float(self.amplitudes[2])},
            "peak_cart_force_N": self.peak_cart_force,
            "stiction_force_N": self.stiction_force,
            "peak_actuator_force_N": self.peak_actuator_force,
            "F_max_N": self.F_max,
            "n_samples": self.record.n_samples,
            "dt_s": self.record.dt,
            "duration_s": float(self.record.t[-1] - self.record.t[0]),
            **self.info,
        }


def cart_forces(stage, u: np.ndarray, dt: float, values=None) -> np.ndarray:
    """Flexure force on each cart, ``k1 y_i + d1 y_i'`` (carts held), for inputs ``u`` [N] (N, 2).

    [Pechgraber2025] Eq. (20): the cart equations carry ``k1 (y_i - y_ci) + d1 (y_i' - y_ci')``;
    in the stiction regime the friction must balance it.
    """
    model = stiction_model(stage, values)
    p = model.nominal
    k1 = p[model.index("k1")]
    d1 = p[model.index("d1")]
    X = simulate_states(model, u, dt, p)
    return k1 * X[:, [0, 1]] + d1 * X[:, [3, 4]]


def step_experiment(
    stage="pechgraber2025",
    *,
    dt: float = 1e-3,
    step_duration: float = 2.0,
    lead: float = 0.5,
    safety: float = 0.5,
    amplitudes: np.ndarray | None = None,
) -> StepExperiment:
    """Design the Fig. 6 step sequence for a stage ([Pechgraber2025] Section 4).

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
    dt : float
        Sample time of the sequence [s].
    step_duration : float
        How long each level is held [s] (long enough for the slowest mode to ring down).
    lead : float
        Rest at the start [s].
    safety : float
        Fraction of the stiction force r_s the peak cart force may reach (0 < safety < 1).
    amplitudes : array of 3 floats, optional
        Generalised-force amplitudes [N, N, N m]; default: the largest that respect
        ``safety * r_s`` on the carts and F_max on the actuators.

    Returns
    -------
    StepExperiment

    Raises
    ------
    StageConfigError
        If the given amplitudes exceed the limits, or settings are out of range.
    """
    if not 0 < safety < 1:
        raise StageConfigError(f"safety must lie in (0, 1), got {safety}", "safety")
    if not dt > 0:
        raise StageConfigError(f"expected a positive sample time [s], got {dt}", "dt")
    if not step_duration > 10 * dt:
        raise StageConfigError(f"expected a step longer than 10 samples ({10 * dt:g} s), got {step_duration} s", "step_duration")
    if not lead >= 0:
        raise StageConfigError(f"expected a non-negative lead time [s], got {lead}", "lead")
    st = load(stage)
    r_s = float(st.friction.r_s)
    F_max = float(st.F_max)
    model = stiction_model(st)
    W = np.asarray(model.matrices(model.nominal)[3], dtype=float)
    Wi = np.linalg.inv(W)
    n_step = int(round(step_duration / dt))
    n_lead = int(round(lead / dt))
    levels = (1.0, 0.0, -1.0, 0.0)

    def sequence(amp: np.ndarray) -> np.ndarray:
        segs = [np.zeros((n_lead, 3))]
        for j in range(3):
            for lv in levels:
                fq = np.zeros(3)
                fq[j] = lv * amp[j]
                segs.append(np.tile(Wi @ fq, (n_step, 1)))
        segs.append(np.zeros((1, 3)))
        return np.vstack(segs)

    given = amplitudes is not None
    if given:
        amp = np.asarray(amplitudes, dtype=float)
        if amp.shape != (3,) or np.any(~np.isfinite(amp)) or np.any(amp <= 0):
            raise StageConfigError(f"amplitudes must be 3 positive numbers [N, N, N m], got {amplitudes!r}", "amplitudes")
    else:
        # unit steps of each generalised force: peak cart force per unit amplitude
        amp = np.empty(3)
        for j in range(3):
            fq = np.zeros(3)
            fq[j] = 1.0
            u = np.tile(Wi @ fq, (n_step, 1))
            peak = np.max(np.abs(cart_forces(st, u, dt)))
            a_cart = safety * r_s / peak  # ringing of earlier steps is checked on the whole sequence below
            a_act = F_max / np.max(np.abs(Wi @ fq))
            amp[j] = min(a_cart, a_act)
    u = sequence(amp)
    peak_cart = float(np.max(np.abs(cart_forces(st, u, dt))))
    if not given and peak_cart > safety * r_s:  # residual ringing adds up: scale down
        amp *= safety * r_s / peak_cart
        u = sequence(amp)
        peak_cart = float(np.max(np.abs(cart_forces(st, u, dt))))
    peak_act = float(np.max(np.abs(u)))
    if given and peak_cart > safety * r_s:
        raise StageConfigError(
            f"the amplitudes {amp.tolist()} drive the carts to {peak_cart:.3g} N, above {safety:g} x r_s = {safety * r_s:.3g} N: "
            "the carts would leave the stiction regime",
            "amplitudes",
        )
    if peak_act > F_max:
        raise StageConfigError(f"the amplitudes need {peak_act:.3g} N, above the actuator limit F_max = {F_max:.3g} N", "amplitudes")
    t = dt * np.arange(u.shape[0])
    meta = {
        "source": "stagelab dualstage experiment: force steps of [Pechgraber2025] Fig. 6, one generalised force at a time",
        "stage": st.name,
        "amplitudes": f"f_y1 = {amp[0]:.4g} N, f_y2 = {amp[1]:.4g} N, f_theta = {amp[2]:.4g} N m",
        "peak_cart_force": f"{peak_cart:.4g} N <= {safety:g} x r_s = {safety * r_s:.4g} N (r_s = {r_s:g} N, {st.source('friction.r_s')})",
    }
    rec = IORecord(t, u, metadata=meta)
    info = {
        "stage": st.name,
        "safety": safety,
        "step_duration_s": step_duration,
        "lead_s": lead,
        "r_s_source": st.source("friction.r_s"),
        "F_max_source": st.source("F_max"),
        "sequence": "for f_y1, f_y2, f_theta in turn: +A, 0, -A, 0",
    }
    return StepExperiment(rec, amp, peak_cart, r_s, peak_act, F_max, info)
