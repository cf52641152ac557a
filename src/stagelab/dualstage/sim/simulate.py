"""Closed-loop simulation of the dual-stage platform at 10 kHz, [Pechgraber2025] sections 5.2-6.3.

The digital twin of Fig. 7: the discrete controller (Table 1: PID + 14
notches per decoupled channel, Tustin with pre-warped notches, from
:mod:`stagelab.dualstage.control.controller`) at its sample rate around the
continuous nonlinear 5-coordinate plant (Eq. (21), generated code of
:mod:`stagelab.dualstage.model.equations`), integrated with fixed-step RK4 substeps,
inputs held between samples. Dynamic LuGre friction on the carts, the coarse
stage (stepper as a velocity source, Eq. (30) feed-forward plus P gap
control), three Lorentz actuators with a force limit, three interferometers
and the proximity sensor with geometry and noise, the regime cross-fade of
Eq. (28) on the schedule of section 6.3, the integrators preloaded for the
gravity torque, optional structural modes. The hot loop is
:func:`stagelab.dualstage.sim._kernel.run_chunk` (numba, cached on disk).

:func:`simulate` returns an :class:`xarray.Dataset` over time ``t`` with the
true and measured coordinates, forces, pusher, gap, friction, references, the
regime blend, and the measurement errors of Eqs. (34)-(35); ``attrs`` hold the
seed, stage, mode, disturbance set (with provenance) and settings.
Saturation, divergence (an unstable loop) and non-finite states raise
:class:`~stagelab.errors.SimulationError`; nothing returns silent NaN.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from stagelab.errors import SimulationError, StageConfigError
from stagelab.linear.discretize import zoh
from stagelab.dualstage.sim import trajectories as _traj
from stagelab.dualstage.sim.disturbances import DisturbanceSet, Realization, default_disturbances, from_stage_document
from stagelab.dualstage.sim.metrics import InspectionArea, eps_m_pair

__all__ = [
    "StructuralMode",
    "MODE_240HZ_ASSUMED",
    "SimSettings",
    "ControlSetup",
    "control_setup",
    "simulate",
    "load_disturbances",
    "preload_sos_states",
    "summary",
    "LinearClosedLoop",
    "linear_closed_loop",
]

_IDENTITY_SOS = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])


@dataclass(frozen=True)
class StructuralMode:
    """A structural mode beyond the rigid body (in the loop: actuators -> sensors).

    ``eta'' + 2 zeta w eta' + w^2 eta = sum_j b_j F_j + sum_i g_i d_i``; beam j
    reads ``+ c_j eta``.

    Parameters
    ----------
    f_hz : float
        Natural frequency [Hz].
    zeta : float
        Damping ratio [-].
    b : 3 floats
        Participation per actuator F_a, F_b, F_c [1/kg] (eta in metres at the beams).
    c : 3 floats
        Participation per interferometer beam [-].
    g : 5 floats
        Participation of the generalised disturbance forces [1/kg].
    source : str
        Provenance (``assumed`` for the default).
    """

    f_hz: float
    zeta: float
    b: tuple = (0.02, 0.02, 0.02)
    c: tuple = (1.0, 1.0, 1.0)
    g: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    source: str = "assumed"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.f_hz) and self.f_hz > 0):
            raise StageConfigError(f"expected a positive frequency [Hz], received {self.f_hz!r}", key="structural_modes.f_hz")
        if not (math.isfinite(self.zeta) and self.zeta > 0):
            raise StageConfigError(f"expected a positive damping ratio, received {self.zeta!r}", key="structural_modes.zeta")
        for name, n in (("b", 3), ("c", 3), ("g", 5)):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise StageConfigError(f"expected {n} finite numbers, received {getattr(self, name)!r}",
                                       key=f"structural_modes.{name}")
            object.__setattr__(self, name, v)

    def row(self) -> np.ndarray:
        """Kernel row ``[f, zeta, b(3), c(3), g(5)]``."""
        return np.array([self.f_hz, self.zeta, *self.b, *self.c, *self.g], dtype=float)


#: The 240 Hz mode the paper sees in Fig. 8 / Fig. 12 ("structural modes beyond 240 Hz").
#: Frequency from the paper; damping and participation are assumptions (about 1/6 of the
#: rigid-body compliance 1/m_p per actuator, 2 % damping), sized so that the 245 Hz notch of
#: Table 1 has something to suppress.
MODE_240HZ_ASSUMED = StructuralMode(240.0, 0.02, (0.02, 0.02, 0.02), (1.0, 1.0, 1.0), source="assumed")


@dataclass(frozen=True)
class SimSettings:
    """Numerical and structural settings of :func:`simulate`.

    Parameters
    ----------
    fs : float
        Controller sample rate [Hz] (paper: 10 kHz).
    n_sub : int or None
        RK4 substeps per sample; None chooses from the stiffest rate (LuGre
        bristles at the top speed, ``sigma0 v_max / r_c``) so that
        ``|lambda| h <= 1``: 1 at 10 mm/s, 5 at 100 mm/s.
    plant : {"nonlinear", "linear"}
        Eq. (21) from the generated code, or the linear ``linear_regime`` model.
    linear_regime : {"stiction", "full"}
        For ``plant="linear"``: the 3-coordinate stiction model (carts held) or
        the 5-coordinate linearisation (carts free).
    friction : bool
        Dynamic LuGre on the carts (nonlinear plant or linear "full").
    sensor_geometry : {"exact", "linear"}
        Beam readings from the rotated body points or the linear matrix.
    force_limit : float or None
        Actuator force limit [N]; the stage's ``F_max`` if None.
    saturation : {"raise", "clip"}
        What to do when a commanded force exceeds the limit.
    error_limit, theta_limit : float
        Tracking errors [m], [rad] beyond which the loop counts as diverged.
    gap_limit : float
        Actuator stroke: largest |gap - gap_ref| [m] (assumed 2 mm).
    coarse_gain : float or None
        P_cp [rev/(s m)]; Table 1's 1.35e3 if None.
    coarse : bool
        Gap control on (otherwise the spindle runs on Eq. (30) feed-forward alone).
    delay : bool
        One-sample computation delay in the controller.
    structural_modes : tuple of StructuralMode
        Modes beyond the rigid body (default: the paper's 240 Hz mode, assumed shape).
    feedback : bool
        Close the loop (False: forces = feed-forward only, for tests).
    chunk : int
        Samples per kernel call (progress granularity).
    record_every : int
        Keep every n-th sample in the result.
    contact_stiffness, contact_damping : float
        Pusher-platform contact in the spindle-drive mode [N/m], [N s/m] (assumed).
    spindle_current : float
        Current on each actuator that presses the platform on the pusher in the
        spindle-drive mode [A] (paper: -0.8 A).
    """

    fs: float = 10_000.0
    n_sub: int | None = None
    plant: str = "nonlinear"
    linear_regime: str = "stiction"
    friction: bool = True
    sensor_geometry: str = "exact"
    force_limit: float | None = None
    saturation: str = "raise"
    error_limit: float = 1e-3
    theta_limit: float = 1e-2
    gap_limit: float = 2e-3
    coarse_gain: float | None = None
    coarse: bool = True
    delay: bool = False
    structural_modes: tuple = (MODE_240HZ_ASSUMED,)
    feedback: bool = True
    chunk: int = 50_000
    record_every: int = 1
    contact_stiffness: float = 2e6
    contact_damping: float = 2e3
    spindle_current: float = -0.8

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fs) and self.fs > 0):
            raise StageConfigError(f"expected a positive sample rate [Hz], received {self.fs!r}", key="fs")
        if self.n_sub is not None and (int(self.n_sub) != self.n_sub or self.n_sub < 1):
            raise StageConfigError(f"expected a positive integer, received {self.n_sub!r}", key="n_sub")
        for key, choices in (("plant", ("nonlinear", "linear")), ("linear_regime", ("stiction", "full")),
                             ("sensor_geometry", ("exact", "linear")), ("saturation", ("raise", "clip"))):
            if getattr(self, key) not in choices:
                raise StageConfigError(f"expected one of {', '.join(choices)}, received {getattr(self, key)!r}", key=key)
        for key in ("error_limit", "theta_limit", "gap_limit", "contact_stiffness", "contact_damping"):
            if not getattr(self, key) > 0:
                raise StageConfigError(f"expected a positive value, received {getattr(self, key)!r}", key=key)
        if int(self.chunk) < 1 or int(self.record_every) < 1:
            raise StageConfigError("chunk and record_every must be >= 1", key="chunk")
        object.__setattr__(self, "structural_modes", tuple(self.structural_modes))

    def to_attrs(self) -> str:
        """Settings as a JSON string (for Dataset attrs)."""
        d = asdict(self)
        d["structural_modes"] = [asdict(m) for m in self.structural_modes]
        return json.dumps(d)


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
    """

    sos: np.ndarray
    Tin: np.ndarray
    Tout: np.ndarray
    U_st: np.ndarray
    D_dec_st: np.ndarray
    K_dec_st: np.ndarray
    coarse_gain: float
    info: dict = field(default_factory=dict)


def control_setup(stage, fs: float = 10_000.0, *, delay: bool = False, controller=None,
                  coarse_gain: float | None = None, controllers=None) -> ControlSetup:
    """Table 1's controller (or ``controller``, or one per channel in ``controllers``) discretised at ``fs``,
    with both regimes' transforms.

    Uses :func:`stagelab.dualstage.control.controller.build_control`.
    """
    from stagelab.dualstage.control.controller import build_control

    ctrl = build_control(stage, controller=controller, controllers=controllers, coarse_kp=coarse_gain)
    dcs = ctrl.discretize(fs, delay=delay)
    nsec = max(d.sos.shape[0] for d in dcs)
    sos = np.tile(_IDENTITY_SOS, (3, nsec, 1))
    for i, d in enumerate(dcs):
        sos[i, : d.sos.shape[0]] = d.sos
    Tin = np.stack([ctrl.stiction.U_inv, ctrl.sliding.U_inv])
    Tout = np.stack([ctrl.stiction.force_transform, ctrl.sliding.force_transform])
    return ControlSetup(
        sos=np.ascontiguousarray(sos), Tin=np.ascontiguousarray(Tin), Tout=np.ascontiguousarray(Tout),
        U_st=ctrl.stiction.U, D_dec_st=ctrl.stiction.D_prime, K_dec_st=ctrl.stiction.K_dec,
        coarse_gain=float(ctrl.coarse.kp),
        info={"controller": "Table 1 (PID + 14 notches)" if controller is None and controllers is None else "custom", "fs": fs, "delay": delay},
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


def load_disturbances(stage_doc=None) -> DisturbanceSet:
    """The stage file's ``[disturbances]`` (calibrated) or the built-in default set."""
    if stage_doc is not None:
        ds = from_stage_document(stage_doc)
        if ds is not None:
            return ds
    from stagelab.dualstage.sim._calibration import CALIBRATED

    return default_disturbances(CALIBRATED)


def _resolve_stage(stage):
    from stagelab.config import load_stage
    from stagelab.dualstage.params import DualStage

    if isinstance(stage, DualStage):
        return stage, None
    doc = load_stage(stage if stage is not None else "pechgraber2025")
    return DualStage.from_document(doc), doc


def _auto_nsub(traj, st, fs) -> int:
    vmax = float(np.max(np.abs(traj.v_d))) if traj.n else 0.0
    fr = st.friction
    a = fr.sigma0 * max(vmax, 1e-3) / max(fr.r_c, 1e-9)  # bristle rate sigma0 |v| / g(v)
    # classical RK4 is stable for real eigenvalues |lambda h| < 2.78 and accurate for |lambda h| <~ 1
    return int(max(1, math.ceil(a / fs / 1.0)))


def simulate(
    stage="pechgraber2025",
    trajectory: _traj.Trajectory | None = None,
    *,
    mode: str = "dual",
    disturbances: DisturbanceSet | None | bool = None,
    seed: int = 0,
    settings: SimSettings = SimSettings(),
    control: ControlSetup | None = None,
    area: InspectionArea | None = None,
    progress: bool = False,
    x0: np.ndarray | None = None,
    open_loop_forces: np.ndarray | None = None,
    add_preload: bool = True,
):
    """Run the sampled-data closed loop of Fig. 7 and return the time series.

    Parameters
    ----------
    stage : str, Path or DualStage
        Stage (bundled name, file, or parameters).
    trajectory : Trajectory
        Reference (:func:`~stagelab.dualstage.sim.trajectories.traverse`, ``steps``,
        ``static``); a 1 s static hold if None.
    mode : {"dual", "spindle"}
        Dual stage (the controller positions the platform), or spindle drive
        alone: the platform pressed on the pusher by a constant actuator
        current (paper: -0.8 A), the spindle running on the Eq. (30) feed-forward.
    disturbances : DisturbanceSet, None or False
        None: the stage file's calibrated ``[disturbances]`` (or the built-in
        calibrated default); False: none at all.
    seed : int
        Seed of every random draw (same seed, same result).
    settings : SimSettings
        Numerics and structure.
    control : ControlSetup, optional
        Controller and transforms; :func:`control_setup` of the stage if None.
    area : InspectionArea, optional
        Inspection width/height for Eqs. (34)-(35); the paper's with the stage's B.
    progress : bool
        Show a rich progress bar (chunks of ``settings.chunk`` samples).
    x0 : ndarray, optional
        Initial plant state override (advanced use).
    open_loop_forces : ndarray, shape (N, 3), optional
        Open loop: these actuator forces F_a, F_b, F_c [N] (one row per
        controller sample, held) instead of the controller (e.g. the force steps
        of Fig. 6); the coarse stage follows only the trajectory's Eq. (30)
        feed-forward (at rest for a static trajectory).
    add_preload : bool
        Open loop: add the gravity preload (the forces holding q = 0) to
        ``open_loop_forces``, so that zero input is the equilibrium.

    Returns
    -------
    xarray.Dataset
        Dimension ``t`` [s]; see module docstring.

    Raises
    ------
    SimulationError
        Actuator saturation (with ``saturation="raise"``), divergence / an
        unstable loop, non-finite state, or the actuator stroke exceeded.
    """
    import xarray as xr

    from stagelab.dualstage.sim import _kernel
    from stagelab.dualstage.model.linear import linear_model
    from stagelab.dualstage.model.equations import gravity_preload

    if mode not in ("dual", "spindle"):
        raise StageConfigError(f"expected mode 'dual' or 'spindle', received {mode!r}", key="mode")
    st, doc = _resolve_stage(stage)
    fs = settings.fs
    traj = trajectory if trajectory is not None else _traj.static(1.0, fs=fs)
    if abs(traj.fs - fs) > 1e-9 * fs:
        raise StageConfigError(f"trajectory sampled at {traj.fs} Hz, settings.fs = {fs} Hz", key="trajectory.fs")
    if disturbances is None:
        dset = load_disturbances(doc)
    elif disturbances is False:
        dset = DisturbanceSet((), label="none")
    else:
        dset = disturbances
    area = area if area is not None else InspectionArea(B=st.B)
    ctl = control if control is not None else control_setup(st, fs, delay=settings.delay,
                                                             coarse_gain=settings.coarse_gain)
    n = traj.n
    p = st.param_vector()
    nsub = int(settings.n_sub) if settings.n_sub is not None else _auto_nsub(traj, st, fs)

    # ------------------------------------------------------------ plant arrays
    lin = np.zeros((21, 5))
    W5_0 = np.zeros((5, 5))
    from stagelab.dualstage.model.equations import input_matrix, potential_gradient

    W5_0[:] = input_matrix(p, np.zeros(5))
    Wr = np.ascontiguousarray(W5_0[np.ix_([0, 2, 4], [0, 1, 2])])
    friction_on = settings.friction
    if settings.plant == "linear":
        if settings.linear_regime == "stiction":
            lm = linear_model(st, "stiction")
            Minv = np.eye(5)
            D5 = np.zeros((5, 5))
            K5 = np.zeros((5, 5))
            W5 = np.zeros((5, 5))
            idx = [0, 2, 4]
            Minv[np.ix_(idx, idx)] = np.linalg.inv(lm.M)
            D5[np.ix_(idx, idx)] = lm.D
            K5[np.ix_(idx, idx)] = lm.K
            W5[np.ix_(idx, [0, 1, 2])] = lm.W
            friction_on = False  # carts held: no friction state
        else:
            lm = linear_model(st, "full", inputs="all")
            Minv, D5, K5, W5 = np.linalg.inv(lm.M), lm.D, lm.K, lm.W
        g0 = potential_gradient(p, np.zeros(5))
        lin[0:5], lin[5:10], lin[10:15], lin[15:20], lin[20] = Minv, D5, K5, W5, g0
    # ------------------------------------------------------------ references and preload
    q_ref = np.ascontiguousarray(traj.q_ref)
    F_ff = np.zeros((1, 3))
    if traj.f_ff_dec is not None and np.any(traj.f_ff_dec):
        F_ff = np.ascontiguousarray(traj.f_ff_dec @ ctl.Tout[0].T)  # steps run in the stiction regime
    f0, _ = gravity_preload(p)
    F0 = np.asarray(f0, dtype=float)
    if settings.plant == "linear" and settings.linear_regime == "stiction":
        F0 = np.linalg.solve(Wr, lin[10:15][np.ix_([0, 2, 4], [0, 2, 4])] @ q_ref[0] + g0[[0, 2, 4]])
    g_start = float(traj.gamma[0])
    Tout0 = (1 - g_start) * ctl.Tout[0] + g_start * ctl.Tout[1]
    open_loop = open_loop_forces is not None
    if open_loop:
        if mode != "dual":
            raise StageConfigError("open_loop_forces apply to the dual-stage mode", key="mode")
        fol = np.asarray(open_loop_forces, dtype=float)
        if fol.shape != (n, 3) or not np.all(np.isfinite(fol)):
            raise StageConfigError(f"expected finite forces of shape ({n}, 3), received {fol.shape}",
                                   key="open_loop_forces")
        F_ff = np.ascontiguousarray(fol + (F0[None, :] if add_preload else 0.0))
    mode_flag = 1.0 if mode == "spindle" else 0.0
    if mode == "spindle":
        F_const = np.full(3, settings.spindle_current * st.k_a)
        F_ff = F_const[None, :].copy()
    fdec0 = np.linalg.solve(Tout0, F0 - F_ff[0]) if mode == "dual" else np.zeros(3)
    zi = np.zeros((3, ctl.sos.shape[1], 2))
    if settings.feedback and mode == "dual" and not open_loop:
        for c in range(3):
            zi[c] = preload_sos_states(ctl.sos[c], float(fdec0[c]))
    nm = len(settings.structural_modes)
    nx = 13 + 2 * nm
    x = np.zeros(nx)
    x[0], x[1], x[2], x[3], x[4] = q_ref[0, 0], q_ref[0, 0], q_ref[0, 1], q_ref[0, 1], q_ref[0, 2]
    x[12] = 0.5 * (q_ref[0, 0] + q_ref[0, 1])
    modes = np.zeros((max(nm, 1), 13))
    for i, m in enumerate(settings.structural_modes):
        modes[i] = m.row()
    # contact geometry (spindle mode): body (x, z) of the actuator points (Eq. (16)) and the preload offset
    ctc = np.zeros((3, 3))
    ctc[:, 0] = [st.a / 2, 0.0, -st.a / 2]
    ctc[:, 1] = [st.c, st.b + st.c, st.c]
    if mode == "spindle":
        # the pusher points sit where the contact force balances the pull and gravity at rest
        Fc0 = F0 - F_ff[0]
        ctc[:, 2] = Fc0 / settings.contact_stiffness
    # ------------------------------------------------------------ disturbances
    real: Realization = dset.realize(n, fs, seed, speed=traj.v_d, pitch=st.pitch)
    if mode == "spindle":
        # seat the platform on the pusher: its actuator points where the pusher points are at s(0)
        lp = _kernel._lead(x[12], st.pitch, real.lead_poly, real.lead_harm, np.zeros(3))
        pu = x[12] + lp[0] + ctc[:, 0] * lp[1] - ctc[:, 1] * lp[2]
        q_r = np.linalg.solve(Wr.T, pu)
        x[0], x[2], x[4] = q_r
        x[1], x[3] = q_r[0], q_r[1]
    if x0 is not None:
        x[:] = np.asarray(x0, dtype=float)
    omega_ff = np.ascontiguousarray((traj.qd_ref[:, 0] + traj.qd_ref[:, 1]) / (2.0 * st.pitch))  # Eq. (30), rev/s
    # ------------------------------------------------------------ parameters
    prm = np.zeros(_kernel.N_PRM)
    fr = st.friction
    prm[_kernel.P_NONLIN] = 1.0 if settings.plant == "nonlinear" else 0.0
    prm[_kernel.P_FRIC] = 1.0 if friction_on else 0.0
    prm[_kernel.P_RC], prm[_kernel.P_RS], prm[_kernel.P_RV], prm[_kernel.P_V0] = fr.r_c, fr.r_s, fr.r_v, fr.v0
    prm[_kernel.P_SIG0], prm[_kernel.P_SIG1] = fr.sigma0, fr.sigma1
    prm[_kernel.P_PITCH] = st.pitch
    prm[_kernel.P_MODE] = mode_flag
    prm[_kernel.P_KSTOP] = settings.contact_stiffness
    prm[_kernel.P_DSTOP] = settings.contact_damping
    prm[_kernel.P_FS] = fs
    prm[_kernel.P_NSUB] = nsub
    prm[_kernel.P_FMAX] = st.F_max if settings.force_limit is None else settings.force_limit
    prm[_kernel.P_PCP] = ctl.coarse_gain
    prm[_kernel.P_GAPREF] = 0.0
    prm[_kernel.P_COARSE] = 1.0 if settings.coarse else 0.0
    prm[_kernel.P_ELIM] = settings.error_limit
    prm[_kernel.P_THLIM] = settings.theta_limit
    prm[_kernel.P_GAPLIM] = settings.gap_limit
    prm[_kernel.P_SATPOL] = 0.0 if settings.saturation == "raise" else 1.0
    prm[_kernel.P_SEXACT] = 1.0 if settings.sensor_geometry == "exact" else 0.0
    prm[_kernel.P_B] = st.B
    prm[_kernel.P_NM] = nm
    prm[_kernel.P_CTRL] = 1.0 if (settings.feedback and mode == "dual" and not open_loop) else 0.0
    beams = np.ascontiguousarray(st.interferometer_beams())
    Sinv = np.ascontiguousarray(np.linalg.inv(st.interferometer_matrix()))
    gam = np.ascontiguousarray(traj.gamma)
    rec = int(settings.record_every)
    n_rec = (n + rec - 1) // rec
    out = np.empty((n_rec, _kernel.N_OUT))
    chunk = max(int(settings.chunk) // rec * rec, rec)
    t_start = time.perf_counter()
    c_start = time.process_time()
    bar = None
    if progress:
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        bar = Progress(TextColumn("simulate"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"), TimeRemainingColumn(),
                       transient=True)
        bar.start()
        task = bar.add_task("sim", total=n)
    try:
        k = 0
        while k < n:
            k1 = min(n, k + chunk)
            status, kk = _kernel.run_chunk(
                k, k1, x, zi, prm, p, lin, Wr, ctc, beams, Sinv, ctl.sos, ctl.Tin, ctl.Tout,
                q_ref, F_ff, omega_ff, gam, real.dgen, real.nact, real.nifm, real.nops,
                real.spindle, real.sp_part, real.lead_poly, real.lead_harm, modes, out[k // rec:], rec)
            if status != 0:
                _raise(status, kk, fs, out, k, rec, prm)
            k = k1
            if bar is not None:
                bar.update(task, completed=k)
    finally:
        if bar is not None:
            bar.stop()
    wall = time.perf_counter() - t_start
    cpu = time.process_time() - c_start
    if not np.all(np.isfinite(out)):
        raise SimulationError("the simulation produced non-finite values")
    # ------------------------------------------------------------ dataset
    sl = slice(None, None, rec)
    t = traj.t[sl]
    cols = {name: out[:, i] for i, name in enumerate(_kernel.OUT_NAMES)}
    y_d = traj.y_d[sl]
    e_true, ea_true = eps_m_pair(cols["y1"], cols["y2"], cols["theta"], y_d, area)
    e_meas, ea_meas = eps_m_pair(cols["y1_meas"], cols["y2_meas"], cols["theta_meas"], y_d, area)
    units = {"y1": "m", "yc1": "m", "y2": "m", "yc2": "m", "theta": "rad", "y1_meas": "m", "y2_meas": "m",
             "theta_meas": "rad", "F_a": "N", "F_b": "N", "F_c": "N", "y_pusher": "m", "gap_meas": "m",
             "F_r1": "N", "F_r2": "N"}
    data_vars: dict[str, Any] = {k: ("t", v, {"units": units[k]}) for k, v in cols.items()}
    data_vars.update({
        "y1_ref": ("t", traj.q_ref[sl, 0], {"units": "m"}),
        "y2_ref": ("t", traj.q_ref[sl, 1], {"units": "m"}),
        "theta_ref": ("t", traj.q_ref[sl, 2], {"units": "rad"}),
        "y_ref": ("t", y_d, {"units": "m"}),
        "v_ref": ("t", traj.v_d[sl], {"units": "m/s"}),
        "gamma": ("t", traj.gamma[sl], {"units": "1", "long_name": "regime blend, 0 stiction, 1 sliding (Eq. (28))"}),
        "measuring": ("t", traj.measuring[sl].astype(np.int8), {"long_name": "measurement phase"}),
        "eps_m": ("t", e_meas, {"units": "m", "long_name": "Eq. (35) as printed (signed max) from the measured pose"}),
        "eps_m_abs": ("t", ea_meas, {"units": "m", "long_name": "max_x |Delta y_m| from the measured pose"}),
        "eps_m_true": ("t", e_true, {"units": "m", "long_name": "Eq. (35) as printed, true pose"}),
        "eps_m_abs_true": ("t", ea_true, {"units": "m", "long_name": "max_x |Delta y_m|, true pose"}),
    })
    if traj.nu_ref is not None:
        qm = np.column_stack([cols["y1_meas"], cols["y2_meas"], cols["theta_meas"]])
        nu = qm @ ctl.Tin[0].T
        for i, name in enumerate(("yaw", "pitch", "translation")):
            data_vars[f"nu_{name}"] = ("t", nu[:, i], {"units": "m kg^0.5"})
            data_vars[f"nu_{name}_ref"] = ("t", traj.nu_ref[sl, i], {"units": "m kg^0.5"})
    ds = xr.Dataset(data_vars, coords={"t": ("t", t, {"units": "s"})})
    ds.attrs.update({
        "title": f"[Pechgraber2025] {'open-loop' if open_loop else 'closed-loop'} simulation ({mode} mode, {traj.kind})",
        "open_loop": int(open_loop),
        "stage": st.name,
        "mode": mode,
        "trajectory": traj.kind,
        "trajectory_info": json.dumps(traj.info),
        "seed": int(seed),
        "disturbances": dset.label,
        "disturbance_sources": json.dumps(dset.sources()),
        "disturbance_summary": json.dumps(dset.summary(), default=float),
        "settings": settings.to_attrs(),
        "n_sub": nsub,
        "steps": int(n),
        "wall_s": float(wall),
        "cpu_s": float(cpu),
        "controller": json.dumps(ctl.info),
        "inspection": json.dumps({"w_i": area.w_i, "h_i": area.h_i, "B": area.B}),
        "note": "disturbance magnitudes are calibrated to the paper's figures (matched, not predicted)",
    })
    return ds


_STATUS = {
    1: "actuator saturation",
    2: "tracking error beyond the limit (unstable or diverging loop)",
    3: "non-finite state",
    4: "actuator stroke exceeded (pusher-platform gap beyond the limit)",
    5: "contact lost in the spindle-drive mode (the platform lifts off the pusher)",
}


def _raise(status, k, fs, out, k0, rec, prm):
    t = k / fs
    detail = f"; force limit {prm[14]:g} N" if status == 1 else ""
    hint = {
        1: " (raise the force limit, slow the move, or use saturation='clip')",
        2: " (check the controller gains and the plant; the closed loop is not stable)",
        3: "",
        4: " (the coarse stage does not follow: check the P_cp gain and the Eq. (30) feed-forward)",
        5: " (raise the pressing current settings.spindle_current or reduce the lead error)",
    }[status]
    raise SimulationError(f"{_STATUS[status]} at t = {t:.4f} s (sample {k}){detail}{hint}")


# ---------------------------------------------------------------- exact discrete reference
def _sos_statespace(sos: np.ndarray):
    """(A, B, C, D) of a discrete SOS cascade in the kernel's transposed direct form II.

    Per section: ``y = b0 u + s0``, ``s0' = (b1 - a1 b0) u - a1 s0 + s1``,
    ``s1' = (b2 - a2 b0) u - a2 s0``; sections in series.
    """
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for b0, b1, b2, _, a1, a2 in sos:
        As = np.array([[-a1, 1.0], [-a2, 0.0]])
        Bs = np.array([[b1 - a1 * b0], [b2 - a2 * b0]])
        Cs = np.array([[1.0, 0.0]])
        Ds = np.array([[b0]])
        n = A.shape[0]
        # series: u -> (A, B, C, D) -> (As, Bs, Cs, Ds)
        A = np.block([[A, np.zeros((n, 2))], [Bs @ C, As]])
        B = np.vstack([B, Bs @ D])
        C = np.hstack([Ds @ C, Cs])
        D = Ds @ D
    return A, B, C, D


@dataclass(frozen=True, eq=False)
class LinearClosedLoop:
    """Exact discrete-time closed loop of the linear stiction model with the discrete controller.

    The plant ``M q'' + D q' + K q = W F`` (stiction regime, Eq. (23)) is
    sampled exactly with a zero-order hold (``expm`` of the augmented matrix);
    the controller is the same SOS cascade per decoupled channel, in the
    stiction transforms (gamma = 0), sensors linear and ideal except for
    additive beam noise. Deviation variables around the gravity equilibrium.

    ``X[k+1] = A X[k] + B w[k]``, ``z[k] = C X[k] + D w[k]`` with
    ``w = [q_ref (3), beam noise (3), actuator force (3)]`` and
    ``z = [q (3), F (3)]`` (F the applied forces: feedback + feed-forward/noise input).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    def simulate(self, w: np.ndarray) -> np.ndarray:
        """Outputs ``z[k]`` (N, 6) for inputs ``w[k]`` (N, 9), zero initial state."""
        w = np.asarray(w, dtype=float)
        X = np.zeros(self.A.shape[0])
        z = np.empty((w.shape[0], self.C.shape[0]))
        for k in range(w.shape[0]):
            z[k] = self.C @ X + self.D @ w[k]
            X = self.A @ X + self.B @ w[k]
        return z

    def output_covariance(self, input_cov: np.ndarray) -> np.ndarray:
        """Stationary covariance of ``z`` for white inputs with covariance ``input_cov`` (9x9).

        ``P = sum_k A^k Q A^kT`` (the discrete Lyapunov equation ``P = A P A^T + Q``)
        by Smith's doubling, ``P <- P + A P A^T``, ``A <- A^2``, until ``A^(2^i)``
        vanishes. scipy's ``solve_discrete_lyapunov`` (bilinear method) is not
        used: with the notch and integrator poles at |z| > 0.998 it is off by up
        to 7 % on some realisations of the same loop.
        """
        Q = self.B @ input_cov @ self.B.T
        P = Q.copy()
        Ak = self.A.copy()
        for _ in range(64):
            P = P + Ak @ P @ Ak.T
            Ak = Ak @ Ak
            if np.max(np.abs(Ak)) < 1e-300 ** 0.5:
                break
        return self.C @ P @ self.C.T + self.D @ input_cov @ self.D.T

    def is_stable(self) -> bool:
        """All closed-loop eigenvalues inside the unit circle."""
        return bool(np.max(np.abs(np.linalg.eigvals(self.A))) < 1.0)


def linear_closed_loop(stage="pechgraber2025", control: ControlSetup | None = None, fs: float = 10_000.0) -> LinearClosedLoop:
    """Build :class:`LinearClosedLoop` for ``stage`` (Table 1 controller unless ``control``)."""
    from stagelab.dualstage.model.linear import linear_model

    st, _ = _resolve_stage(stage)
    ctl = control if control is not None else control_setup(st, fs)
    lm = linear_model(st, "stiction")
    A_c, B_c, _, _ = lm.state_matrices()
    dt = 1.0 / fs
    Ad, Bd = zoh(A_c, B_c, dt)
    Cq = np.hstack([np.eye(3), np.zeros((3, 3))])
    Sinv = np.linalg.inv(st.interferometer_matrix())
    blocks = [_sos_statespace(ctl.sos[c]) for c in range(3)]
    nc = sum(b[0].shape[0] for b in blocks)
    Ac = np.zeros((nc, nc))
    Bc = np.zeros((nc, 3))
    Cc = np.zeros((3, nc))
    Dc = np.zeros((3, 3))
    o = 0
    for c, (a, b, cc, d) in enumerate(blocks):
        k = a.shape[0]
        Ac[o:o + k, o:o + k] = a
        Bc[o:o + k, c] = b[:, 0]
        Cc[c, o:o + k] = cc[0]
        Dc[c, c] = d[0, 0]
        o += k
    Tin, Tout = ctl.Tin[0], ctl.Tout[0]
    # e = Tin (r - Cq x - Sinv n);  F = Tout (Cc xc + Dc e) + f
    Ge_x = -Tin @ Cq
    Ge_w = np.hstack([Tin, -Tin @ Sinv, np.zeros((3, 3))])
    GF_x = Tout @ Dc @ Ge_x
    GF_c = Tout @ Cc
    GF_w = Tout @ Dc @ Ge_w + np.hstack([np.zeros((3, 6)), np.eye(3)])
    A = np.block([[Ad + Bd @ GF_x, Bd @ GF_c], [Bc @ Ge_x, Ac]])
    B = np.vstack([Bd @ GF_w, Bc @ Ge_w])
    C = np.block([[Cq, np.zeros((3, nc))], [GF_x, GF_c]])
    D = np.vstack([np.zeros((3, 9)), GF_w])
    return LinearClosedLoop(A=A, B=B, C=C, D=D, dt=dt)


def summary(ds, hp_fc: float = 0.5) -> dict:
    """Scalar results of a run (SI): the figures the CLI and the reproduction print.

    Keys: ``eps_m_rms`` (Eq. (35) as printed, measured pose, measurement phase),
    ``eps_m_abs_rms`` (max_x |Delta y_m|), ``eps_m_true_rms`` (true pose),
    ``peak_abs`` (max |Delta y_m| in the phase), ``steps``, ``wall_s``, ``seed``;
    spindle mode adds ``trend`` (max |eps_m| over the run) and ``hp_rms`` (eps_m
    high-passed at ``hp_fc`` [Hz]); steps add ``step_error_rel`` (per channel) and
    ``step_error_rel_max`` (Fig. 10's "< 2.5 %").
    """
    from stagelab.signals import highpass, rms
    from stagelab.dualstage.sim.metrics import relative_step_error

    m = ds.measuring.values.astype(bool)
    out = {
        "eps_m_rms": float(rms(ds.eps_m.values[m])),
        "eps_m_abs_rms": float(rms(ds.eps_m_abs.values[m])),
        "eps_m_true_rms": float(rms(ds.eps_m_true.values[m])),
        "peak_abs": float(np.max(ds.eps_m_abs.values[m])),
        "steps": int(ds.attrs.get("steps", ds.sizes["t"])),
        "wall_s": float(ds.attrs.get("wall_s", float("nan"))),
        "seed": int(ds.attrs.get("seed", 0)),
        "mode": ds.attrs.get("mode", ""),
        "trajectory": ds.attrs.get("trajectory", ""),
    }
    if ds.attrs.get("mode") == "spindle":
        t = ds.t.values
        e = ds.eps_m.values
        out["trend"] = float(np.max(np.abs(e)))
        out["hp_rms"] = float(rms(highpass(e, 1.0 / (t[1] - t[0]), hp_fc)[m]))
    if "nu_yaw" in ds:
        names = ("yaw", "pitch", "translation")
        nu = np.column_stack([ds[f"nu_{n}"].values for n in names])
        ref = np.column_stack([ds[f"nu_{n}_ref"].values for n in names])
        step = float(np.max(np.abs(ref)))
        rel = relative_step_error(nu, ref, step_size=step)
        out["step_error_rel"] = dict(zip(names, rel.tolist()))
        out["step_error_rel_max"] = float(np.max(rel))
    return out
