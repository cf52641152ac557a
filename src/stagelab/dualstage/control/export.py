"""The dual-stage controller as a document for a real-time target ([Pechgraber2025] Eqs. (27)-(33))."""

from __future__ import annotations

from stagelab.control.export import controller_document
from stagelab.dualstage.control.controller import DualStageControl

__all__ = ["export_document"]


def export_document(ctrl: DualStageControl, fs: float | None = None, *, delay: bool = False) -> dict:
    """Everything a real-time target needs, as a :func:`stagelab.control.controller_document`.

    Channels ``yaw``, ``pitch``, ``translation`` (discrete SOS); matrices
    ``U_inv_stiction``, ``U_inv_sliding`` (``nu = U^-1 q_r``) and
    ``force_stiction``, ``force_sliding`` (``f_r^e = W_r^-1 U^-T f_dec``);
    scalars: coarse-stage gain, spindle pitch, cross-fade time; the
    cross-fade schedule in ``meta``.
    """
    fs = ctrl.fs if fs is None else float(fs)
    disc = ctrl.discretize(fs, delay=delay)
    chk = ctrl.blend_check()
    return controller_document(
        dict(zip(ctrl.channels, disc)),
        fs,
        matrices={
            "U_inv_stiction": ctrl.stiction.U_inv,
            "U_inv_sliding": ctrl.sliding.U_inv,
            "force_stiction": ctrl.stiction.force_transform,
            "force_sliding": ctrl.sliding.force_transform,
        },
        scalars={
            "coarse_kp_rev_per_s_per_m": ctrl.coarse.kp,
            "spindle_pitch_m": ctrl.coarse.pitch,
            "crossfade_T_s": ctrl.crossfade.T,
            "coarse_ff_ratio": ctrl.coarse.ff_gain,
        },
        meta={
            "stage": ctrl.stage,
            "source": "[Pechgraber2025] Eqs. (27)-(33)" + (f", {ctrl.spec.reference}" if ctrl.spec.reference else ""),
            "channels": list(ctrl.channels),
            "coordinates": ["y1 [m]", "y2 [m]", "theta [rad]"],
            "actuators": ["F_a [N]", "F_b [N]", "F_c [N]"],
            "signal_flow": "nu = U_inv(w) q_r; e = nu_ref - nu; f_dec[i] = C_i(e[i]); f = force(w) f_dec; "
                           "X(w) = (1 - w) X_stiction + w X_sliding",
            "crossfade": ctrl.crossfade.schedule(),
            "coarse_stage": "omega [rev/s] = ff_gain (y1_ref' + y2_ref') / (2 p) + kp * gap_error [m] (Eq. (30))",
            "delay_samples": int(delay),
            "blend_min_singular_value": {"measurement": chk.min_sv_measurement, "force": chk.min_sv_force},
            "controller": {"name": ctrl.spec.name, "description": ctrl.spec.description,
                           "fixed_transforms": ctrl.fixed},
            "provenance": dict(ctrl.spec.provenance),
        },
        crossfade_T=ctrl.crossfade.T,
    )
