"""The discrete controller of the simulated loop, as the kernel takes it ([Pechgraber2025] Table 1, Fig. 7).

:func:`control_setup` discretises the decoupled controller at the sample
rate and stacks the stiction and sliding transforms; :func:`preload_sos_states`
sets the integrators to hold the gravity torque at the start.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.spec import ControllerSpec, stage_controller
from stagelab.errors import SimulationError

__all__ = ["ControlSetup", "control_setup", "preload_sos_states"]

_IDENTITY_SOS = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])


@dataclass(frozen=True, eq=False)
class ControlSetup:
    """Discrete controller and transforms as the kernel takes them.

    Attributes
    ----------
    sos : ndarray, (3, nsec, 6)
        Discrete SOS per decoupled channel (yaw, pitch, translation).
    Tin : ndarray, (2, 3, 3)
        ``U^-1`` of the stiction [0] and sliding [1] regime.
    Tout : ndarray, (2, 3, 3)
        ``W_r^-1 U^-T`` of both regimes.
    U_st, D_dec_st, K_dec_st : ndarray
        Stiction modal matrix and decoupled damping/stiffness (for the Fig. 10 steps).
    coarse_gain : float
        P_cp [rev/(s m)].
    info : dict
        Provenance (controller name, crossover, ...).
    fs : float
        Controller sample rate [Hz].
    crossfade_T : float
        Cross-fade time T of Eq. (28) [s].
    ff_gain : float
        Gain on the Eq. (30) spindle feed-forward [-].
    """

    sos: np.ndarray
    Tin: np.ndarray
    Tout: np.ndarray
    U_st: np.ndarray
    D_dec_st: np.ndarray
    K_dec_st: np.ndarray
    coarse_gain: float
    info: dict = field(default_factory=dict)
    fs: float = 10_000.0
    crossfade_T: float = 1.0
    ff_gain: float = 1.0


def control_setup(stage, fs: float | None = None, *, delay: bool = False, controller: ControllerSpec | None = None,
                  coarse_gain: float | None = None, controllers=None) -> ControlSetup:
    """A controller discretised at ``fs``, with both regimes' transforms
    (:func:`stagelab.dualstage.control.controller.build_control`).

    Parameters
    ----------
    stage : DualStage, str, Path or StageDocument
        The plant (see :func:`stagelab.dualstage.load`).
    fs : float, optional
        Controller sample rate [Hz]; the controller's own if None.
    delay : bool
        One-sample computation delay.
    controller : ControllerSpec, optional
        The controller; the stage's own ``[controller]`` table
        (:func:`~stagelab.dualstage.control.spec.stage_controller`) if None.
    coarse_gain : float, optional
        P_cp [rev/(s m)] instead of the controller's.
    controllers : sequence of 3 Controller, optional
        Channel controllers (yaw, pitch, translation) instead of the controller's.
    """
    spec = controller if controller is not None else stage_controller(stage)
    ctrl = build_control(stage, spec, controllers=controllers)
    fs = ctrl.fs if fs is None else float(fs)
    dcs = ctrl.discretize(fs, delay=delay)
    nsec = max(d.sos.shape[0] for d in dcs)
    sos = np.tile(_IDENTITY_SOS, (3, nsec, 1))
    for i, d in enumerate(dcs):
        sos[i, : d.sos.shape[0]] = d.sos
    Tin = np.stack([ctrl.stiction.U_inv, ctrl.sliding.U_inv])
    Tout = np.stack([ctrl.stiction.force_transform, ctrl.sliding.force_transform])
    label = spec.description or spec.name or "custom"
    return ControlSetup(
        sos=np.ascontiguousarray(sos), Tin=np.ascontiguousarray(Tin), Tout=np.ascontiguousarray(Tout),
        U_st=ctrl.stiction.U, D_dec_st=ctrl.stiction.D_prime, K_dec_st=ctrl.stiction.K_dec,
        coarse_gain=float(ctrl.coarse.kp if coarse_gain is None else coarse_gain),
        info={"controller": label if controllers is None else "custom", "fs": fs, "delay": delay},
        fs=fs, crossfade_T=ctrl.crossfade.T, ff_gain=ctrl.coarse.ff_gain,
    )


def preload_sos_states(sos: np.ndarray, y_out: float) -> np.ndarray:
    """TDF-II states of a discrete cascade holding the constant output ``y_out`` at zero input.

    The integrator section (denominator with a pole at z = 1) carries the
    output; sections before it are at rest; sections after it pass the
    constant with their DC gain. This preloads the PID integrator with the
    gravity torque so that the simulation starts in equilibrium.

    Raises
    ------
    SimulationError
        If the cascade has no integrator but ``y_out != 0``.
    """
    sos = np.asarray(sos, dtype=float)
    zi = np.zeros((sos.shape[0], 2))
    if y_out == 0.0:
        return zi
    den1 = 1.0 + sos[:, 4] + sos[:, 5]
    idx = np.nonzero(np.abs(den1) < 1e-12)[0]
    if idx.size == 0:
        raise SimulationError("cannot preload a controller without an integrator for a constant force; "
                              "use a controller with integral action")
    i0 = int(idx[0])
    gains = [(sos[i, :3].sum() / (1.0 + sos[i, 4] + sos[i, 5])) for i in range(i0 + 1, sos.shape[0])]
    y = y_out / float(np.prod(gains)) if gains else y_out
    a1, a2 = sos[i0, 4], sos[i0, 5]
    zi[i0] = [y, -a2 * y]
    x = y
    for i in range(i0 + 1, sos.shape[0]):
        b0, b1, b2, _, a1, a2 = sos[i]
        g = (b0 + b1 + b2) / (1.0 + a1 + a2)
        yo = g * x
        zi[i] = [yo - b0 * x, b2 * x - a2 * yo]
        x = yo
    return zi
