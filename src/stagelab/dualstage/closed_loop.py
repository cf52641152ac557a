"""The dual-stage closed loop as python-control objects, and the sensitivity functions of its channels.

:func:`closed_loop` interconnects the reduced plant of one regime
([Pechgraber2025] Eqs. (23)-(25)) with the controller of Fig. 7, applied with
its own transforms (``nu = T_m q_r``, ``f_r^e = T_f f_dec``, Eq. (27);
:class:`~stagelab.dualstage.control.loops.FixedController`) and the channel controllers
``C_pos`` (Eq. (33))::

    e = r - (q_r + n),   F = T_f diag(C_i) T_m e,   M q_r'' + D q_r' + K q_r = W (F + d)

into one labelled continuous ``control.StateSpace`` with inputs
``r_y1, r_y2, r_theta`` (references), ``d_Fa, d_Fb, d_Fc`` (force
disturbances at the actuators) and ``n_y1, n_y2, n_theta`` (measurement
noise), and outputs ``y1, y2, theta``, ``e_y1, e_y2, e_theta`` (the control
errors) and ``F_a, F_b, F_c`` (the controller's forces).

:func:`sensitivities` gives per channel the loop ``L_i`` (as the loop table
evaluates it), ``S_i = 1 / (1 + L_i)`` and ``T_i = L_i / (1 + L_i)``, as
frequency-response arrays with their peaks and as python-control systems
(:meth:`Sensitivities.systems`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from stagelab.control import loop_margins
from stagelab.dualstage.control.controller import DualStageControl, build_control
from stagelab.dualstage.control.loops import FixedController
from stagelab.dualstage.control.spec import stage_controller
from stagelab.dualstage.loader import load
from stagelab.dualstage.model.linear import linear_model
from stagelab.errors import StageConfigError

__all__ = ["REFERENCES", "DISTURBANCES", "NOISES", "ERRORS", "FORCES", "closed_loop", "Sensitivities",
           "sensitivities"]

_COORDS = ("y1", "y2", "theta")
#: Reference inputs of :func:`closed_loop` [m, m, rad].
REFERENCES = tuple(f"r_{c}" for c in _COORDS)
#: Force disturbances at the actuators [N].
DISTURBANCES = ("d_Fa", "d_Fb", "d_Fc")
#: Measurement noise of the coordinates [m, m, rad].
NOISES = tuple(f"n_{c}" for c in _COORDS)
#: Control errors ``r - (q_r + n)`` [m, m, rad].
ERRORS = tuple(f"e_{c}" for c in _COORDS)
#: Actuator forces of the controller [N].
FORCES = ("F_a", "F_b", "F_c")
_REGIMES = ("stiction", "sliding")


def _setup(stage, controller, regime: str):
    if regime not in _REGIMES:
        raise StageConfigError(f"expected regime 'stiction' or 'sliding', received {regime!r}", key="regime")
    st = load(stage)
    ctrl = build_control(st, stage_controller(st)) if controller is None else controller
    if not isinstance(ctrl, (DualStageControl, FixedController)):
        raise StageConfigError(f"expected a DualStageControl, received {type(ctrl).__name__}", key="controller")
    fixed = ctrl if isinstance(ctrl, FixedController) else FixedController.of(ctrl)
    if fixed.fs is not None:
        raise StageConfigError("expected a continuous controller (FixedController without fs)", key="controller")
    return st, fixed, linear_model(st, regime)


def closed_loop(stage="pechgraber2025", controller: DualStageControl | None = None, regime: str = "stiction"):
    """The closed loop of Fig. 7 in one regime as a labelled python-control system.

    Parameters
    ----------
    stage : str, Path or DualStage
        The plant.
    controller : DualStageControl or FixedController, optional
        Applied with its own transforms; default Table 1's decoupled on ``stage``.
    regime : {"stiction", "sliding"}
        Friction regime of the plant (and of the controller's transforms).

    Returns
    -------
    control.StateSpace
        Continuous; inputs :data:`REFERENCES` + :data:`DISTURBANCES` + :data:`NOISES`, outputs
        ``y1, y2, theta`` + :data:`ERRORS` + :data:`FORCES`.
    """
    import control  # python-control is heavy: kept off the import path

    st, fixed, model = _setup(stage, controller, regime)
    Tm, Tf = fixed.transforms[regime]
    P = control.ss(*model.state_matrices(), inputs=["u_a", "u_b", "u_c"], outputs=list(_COORDS), name="plant")
    chans = [control.ss(*m) for m in fixed.ss]
    Kd = control.append(*chans)
    K = control.ss(Kd.A, Kd.B @ Tm, Tf @ Kd.C, Tf @ Kd.D @ Tm, inputs=list(ERRORS), outputs=list(FORCES),
                   name="controller")  # [Pechgraber2025] Fig. 7: F = T_f diag(C_i) T_m e
    eye = np.eye(3)
    err = _gain(control, np.hstack([eye, -eye, -eye]), [*REFERENCES, *_COORDS, *NOISES], ERRORS, "error")
    act = _gain(control, np.hstack([eye, eye]), [*FORCES, *DISTURBANCES], ("u_a", "u_b", "u_c"), "actuators")
    sys = control.interconnect([P, K, err, act], inplist=[*REFERENCES, *DISTURBANCES, *NOISES],
                               outlist=[*_COORDS, *ERRORS, *FORCES], name=f"{st.name}_{regime}_closed_loop")
    return control.ss(sys.A, sys.B, sys.C, sys.D, inputs=[*REFERENCES, *DISTURBANCES, *NOISES],
                      outputs=[*_COORDS, *ERRORS, *FORCES], name=sys.name)


def _gain(control, D: np.ndarray, inputs, outputs, name: str):
    """A static, labelled python-control block ``y = D u`` (summing junctions of the loop)."""
    return control.ss(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D,
                      inputs=list(inputs), outputs=list(outputs), name=name)


@dataclass(frozen=True, eq=False)
class Sensitivities:
    """Loop, sensitivity and complementary sensitivity of each channel (one loop at a time).

    Attributes
    ----------
    stage, regime : str
    channels : tuple of str
        Yaw, pitch, translation.
    f_hz : ndarray, shape (nf,)
        Frequencies [Hz].
    L, S, T : ndarray, shape (3, nf)
        ``L_i = C_i P_ii``, ``S_i = 1 / (1 + L_i)``, ``T_i = L_i / (1 + L_i)`` [-].
    peaks : dict
        ``{channel: {"Ms", "Ms_hz", "Mt", "Mt_hz", "crossover_hz", "phase_margin_deg", "modulus_margin"}}``;
        ``Ms = 1 / modulus margin`` (refined by the margin search), ``Mt`` refined on the loop.
    controller : FixedController
    plant : ModalDecoupling or TransformedPlant
        The plant in the controller's coordinates (:meth:`FixedController.plant`).
    """

    stage: str
    regime: str
    channels: tuple
    f_hz: np.ndarray
    L: np.ndarray
    S: np.ndarray
    T: np.ndarray
    peaks: dict
    controller: FixedController
    plant: object

    def systems(self) -> dict:
        """``{channel: {"L", "S", "T"}}`` as python-control ``StateSpace`` (continuous)."""
        import control  # python-control is heavy: kept off the import path

        out = {}
        for i, ch in enumerate(self.channels):
            a, b, c = self.plant.channel_ss(i)
            L = control.ss(*self.controller.ss[i]) * control.ss(a, b, c, np.zeros((1, 1)))
            out[ch] = {"L": L, "S": control.feedback(control.ss([], [], [], [[1.0]]), L), "T": control.feedback(L, 1)}
        return out

    def to_json(self) -> dict:
        """The peaks per channel (floats, None where not finite)."""
        return {ch: {k: (float(v) if math.isfinite(v) else None) for k, v in p.items()} for ch, p in self.peaks.items()}

    def plot(self, ax=None):
        """:func:`stagelab.plots.robustness.sensitivity_figure` of these; returns the Figure."""
        from stagelab.plots.robustness import sensitivity_figure  # plotting is optional: keeps matplotlib off the import path

        return sensitivity_figure(self, axes=ax)


def _peak_t(loop, f: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """Largest ``|T|`` on the grid, refined between its neighbours [-], [Hz]."""
    k = int(np.argmax(np.abs(T)))
    lo, hi = math.log(f[max(k - 1, 0)]), math.log(f[min(k + 1, f.size - 1)])
    if hi <= lo:
        return float(abs(T[k])), float(f[k])

    def neg(x: float) -> float:
        L = complex(loop(np.array([math.exp(x)]))[0])
        return -abs(L / (1.0 + L))

    r = optimize.minimize_scalar(neg, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    if -r.fun > abs(T[k]):
        return float(-r.fun), float(math.exp(r.x))
    return float(abs(T[k])), float(f[k])


def sensitivities(stage="pechgraber2025", controller: DualStageControl | None = None, regime: str = "stiction",
                  f_hz=None) -> Sensitivities:
    """Per channel ``L``, ``S``, ``T`` of the controller (own transforms) on ``stage``, with their peaks.

    Parameters
    ----------
    stage, controller, regime :
        As :func:`closed_loop`.
    f_hz : array-like, optional
        Frequencies [Hz] (default 4000 points, 0.1-5000 Hz, log-spaced).
    """
    st, fixed, model = _setup(stage, controller, regime)
    plant = fixed.plant(model)
    f = np.geomspace(0.1, 5000.0, 4000) if f_hz is None else np.asarray(f_hz, dtype=float)
    L = np.array([fixed.loop(plant, i)(f) for i in range(len(fixed.channels))])
    S = 1.0 / (1.0 + L)
    T = L / (1.0 + L)
    peaks = {}
    for i, ch in enumerate(fixed.channels):
        m = loop_margins(fixed.loop(plant, i), f_min=0.1, f_max=5000.0, n=4000)
        mt, mt_hz = _peak_t(fixed.loop(plant, i), f, T[i])
        peaks[ch] = {"Ms": 1.0 / m.modulus_margin, "Ms_hz": m.peak_sensitivity_hz, "Mt": mt, "Mt_hz": mt_hz,
                     "crossover_hz": m.crossover_hz, "phase_margin_deg": m.phase_margin_deg,
                     "modulus_margin": m.modulus_margin}
    return Sensitivities(st.name, regime, tuple(fixed.channels), f, L, S, T, peaks, fixed, plant)
