"""Inputs of the compiled closed loop, built in one place: :func:`pack`.

:func:`stagelab.dualstage.sim._kernel.run_chunk` takes named groups
(namedtuples, which numba compiles as typed tuples; fields are read by name):

- :class:`LoopConstants`: scalar switches, limits and friction coefficients;
- :class:`PlantArrays`: parameter vector, linear matrices, contact geometry, structural modes;
- :class:`SensorArrays`: interferometer beams and the reconstruction ``S^-1``;
- :class:`ControllerArrays`: discrete SOS cascades and the two regimes' transforms;
- :class:`ReferenceArrays`: references, feed-forward forces, spindle speed, regime blend;
- :class:`~stagelab.dualstage.sim.disturbances.Realization`: one realisation of the disturbances.

The compiled loop itself takes them flattened (:class:`LoopArgs`, built by
:func:`loop_args`): the scalars and the small fixed-size matrices in one
float vector ``cf`` at the offsets ``C_*``, the switches in one integer
vector ``ci`` at ``I_*``, the variable-size arrays as they are, and the
linear plant and the spindle-drive contact as optional groups (``None`` when
the run has none), so that a run compiles only the branches it takes. Its
work arrays come from the caller (:func:`scratch`): the compiled loop
allocates nothing.

The layouts of the state vector, of the recorded output columns, of a
structural-mode row and of ``cf``/``ci`` are named here (``X_*``, ``OUT_*``,
``MODE_*``, ``C_*``, ``I_*``) and only here; the kernel imports them. Nothing here imports numba: :func:`pack` loads
the kernel's compiled lead-error function lazily (see there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from stagelab.dualstage.model.equations import damping_matrix, gravity_preload, input_matrix, potential_gradient
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.params import DualStage
from stagelab.dualstage.sim.controller_setup import ControlSetup, preload_sos_states
from stagelab.dualstage.sim.disturbances import DisturbanceSet, Realization
from stagelab.dualstage.sim.settings import SimSettings, StructuralMode
from stagelab.dualstage.sim.trajectories import Trajectory
from stagelab.errors import StageConfigError

__all__ = [
    "LoopConstants",
    "PlantArrays",
    "SensorArrays",
    "ControllerArrays",
    "ReferenceArrays",
    "KernelInputs",
    "BatchInputs",
    "Series",
    "LoopArgs",
    "loop_args",
    "scratch",
    "pack",
    "stack",
    "auto_n_sub",
    "OUT_NAMES",
    "N_OUT",
]

# ---------------------------------------------------------------- state vector layout
#: x = [q (5), q' (5), z1, z2, s (nut travel), eta (n_modes), eta' (n_modes)]; q = COORD_NAMES order
X_Q = 0           # q = [y1, yc1, y2, yc2, theta]
X_QD = 5          # q'
X_Z1 = 10         # LuGre bristle state, cart 1
X_Z2 = 11         # LuGre bristle state, cart 2
X_NUT = 12        # nut travel s [m] (pusher position without lead error)
X_ETA = 13        # structural-mode coordinates, then their rates
N_RIGID = 13      # states before the structural modes

# ---------------------------------------------------------------- structural-mode row layout
MODE_F = 0        # natural frequency [Hz]
MODE_ZETA = 1     # damping ratio [-]
MODE_B = 2        # 3 actuator participations [1/kg]
MODE_C = 5        # 3 beam participations [-]
MODE_G = 8        # 5 disturbance-force participations [1/kg]
MODE_ROW = 13

# ---------------------------------------------------------------- recorded output columns
OUT_NAMES = ("y1", "yc1", "y2", "yc2", "theta", "y1_meas", "y2_meas", "theta_meas",
             "F_a", "F_b", "F_c", "y_pusher", "gap_meas", "F_r1", "F_r2")
N_OUT = len(OUT_NAMES)
OUT_Q = 0         # 5 true coordinates
OUT_QM = 5        # 3 measured coordinates (y1, y2, theta)
OUT_F = 8         # 3 applied actuator forces (with noise)
OUT_PUSHER = 11   # pusher position
OUT_GAP = 12      # measured gap
OUT_FRICTION = 13  # 2 cart friction forces

# ---------------------------------------------------------------- loop constants cf (float64), SI
C_R_C = 0          # Coulomb level [N]
C_R_S = 1          # stiction level [N]
C_R_V = 2          # viscous coefficient [N s/m]
C_V0 = 3           # Stribeck velocity [m/s]
C_SIGMA0 = 4       # bristle stiffness [N/m]
C_SIGMA1 = 5       # bristle damping [N s/m]
C_PITCH = 6        # spindle pitch [m]
C_K_CONTACT = 7    # contact stiffness [N/m]
C_D_CONTACT = 8    # contact damping [N s/m]
C_FS = 9           # controller rate [Hz]
C_F_MAX = 10       # actuator force limit [N]
C_P_CP = 11        # coarse-stage P gain [rev/(s m)]
C_GAP_REF = 12     # gap reference [m]
C_ERROR_LIMIT = 13  # tracking-error limit on y [m]
C_THETA_LIMIT = 14  # tracking-error limit on theta [rad]
C_GAP_LIMIT = 15   # actuator stroke [m]
C_B = 16           # cart spacing [m]
C_D = 17           # 25: damping matrix (5, 5), row major
C_WR = 42          # 9: reduced input matrix W_r (3, 3), row major
C_BEAMS = 51       # 6: beam j at body (x, z) = entries 2j, 2j + 1 [m]
C_SINV = 57        # 9: S^-1 (3, 3), row major
C_TIN = 66         # 18: Tin (2, 3, 3), row major
C_TOUT = 84        # 18: Tout (2, 3, 3), row major
C_SP_PART = 102    # 5: participation of the spindle forces
C_SIZE = 107

# ---------------------------------------------------------------- loop switches ci (int64)
I_FRICTION = 0     # dynamic LuGre on the carts
I_N_SUB = 1        # RK4 substeps per sample
I_COARSE = 2       # gap control on
I_CLIP = 3         # clip saturated forces
I_EXACT_SENSORS = 4  # exact beam geometry
I_N_MODES = 5      # structural modes
I_FEEDBACK = 6     # controller on
I_SIZE = 7


class LoopConstants(NamedTuple):
    """Scalars of the loop (SI)."""

    nonlinear: bool      # Eq. (21) from generated code (else the linear matrices of PlantArrays)
    friction: bool       # dynamic LuGre on the carts
    r_c: float           # Coulomb level [N]
    r_s: float           # stiction level [N]
    r_v: float           # viscous coefficient [N s/m]
    v0: float            # Stribeck velocity [m/s]
    sigma0: float        # bristle stiffness [N/m]
    sigma1: float        # bristle damping [N s/m]
    pitch: float         # spindle pitch p [m]
    spindle_mode: bool   # spindle drive alone (platform pressed on the pusher)
    k_contact: float     # pusher-platform contact stiffness [N/m]
    d_contact: float     # contact damping [N s/m]
    fs: float            # controller rate [Hz]
    n_sub: int           # RK4 substeps per sample
    f_max: float         # actuator force limit [N]
    p_cp: float          # coarse-stage P gain [rev/(s m)]
    gap_ref: float       # gap reference [m]
    coarse: bool         # gap control on (else omega_ff only)
    error_limit: float   # tracking-error limit on y [m]
    theta_limit: float   # tracking-error limit on theta [rad]
    gap_limit: float     # actuator stroke |gap - gap_ref| [m]
    clip: bool           # clip saturated forces (else stop with status 1)
    exact_sensors: bool  # exact beam geometry (else linear readings S q)
    B: float             # cart spacing [m]
    n_modes: int         # number of structural modes
    feedback: bool       # controller on (else forces = F_ff only)


class PlantArrays(NamedTuple):
    """Plant arrays: parameters, linear matrices (linear plant only), contact geometry, modes."""

    p: np.ndarray        # parameter vector, PARAM_NAMES order
    Minv: np.ndarray     # (5, 5) inverse mass matrix
    D: np.ndarray        # (5, 5) damping: the linear plant's, or D_full of Eq. (20) for the nonlinear one
    K: np.ndarray        # (5, 5) stiffness
    W: np.ndarray        # (5, 5) input matrix
    g0: np.ndarray       # (5,) potential gradient at q = 0
    Wr: np.ndarray       # (3, 3) reduced input matrix at rest (actuator points from q_r)
    contact: np.ndarray  # (3, 3) per actuator: body x, body z, preload offset [m]
    modes: np.ndarray    # (max(n_modes, 1), MODE_ROW)


class SensorArrays(NamedTuple):
    """Interferometers."""

    beams: np.ndarray    # (3, 2) body (x, z) of the beams [m]
    Sinv: np.ndarray     # (3, 3) reconstruction q_m = S^-1 s


class ControllerArrays(NamedTuple):
    """Discrete controller."""

    sos: np.ndarray      # (3, nsec, 6) SOS per decoupled channel
    Tin: np.ndarray      # (2, 3, 3) U^-1 of stiction [0], sliding [1]
    Tout: np.ndarray     # (2, 3, 3) W_r^-1 U^-T of both regimes


class ReferenceArrays(NamedTuple):
    """Time-varying inputs (one row: held constant)."""

    q_ref: np.ndarray    # (N, 3) reference q_r
    F_ff: np.ndarray     # (N or 1, 3) feed-forward / open-loop forces [N]
    omega_ff: np.ndarray  # (N,) Eq. (30) spindle speed [rev/s]
    gamma: np.ndarray    # (N,) regime blend (Eq. (28))


class Series(NamedTuple):
    """Per-sample inputs of the compiled loop (one row: held constant) and the lead-error arrays."""

    q_ref: np.ndarray      # (N, 3) reference q_r
    F_ff: np.ndarray       # (N or 1, 3) feed-forward forces [N]
    omega_ff: np.ndarray   # (N,) spindle speed [rev/s]
    gamma: np.ndarray      # (N,) regime blend
    dgen: np.ndarray       # (N or 1, 5) generalised disturbance forces
    nact: np.ndarray       # (N or 1, 3) actuator force noise [N]
    nifm: np.ndarray       # (N or 1, 3) interferometer noise [m]
    nops: np.ndarray       # (N or 1,) proximity-sensor noise [m]
    spindle: np.ndarray    # (n_h, 3) spindle-force harmonics
    lead_poly: np.ndarray  # (3, n) lead-error trend coefficients
    lead_harm: np.ndarray  # (n_l, 7) lead-error harmonics


class LoopArgs(NamedTuple):
    """The compiled loop's arguments of one run (see the module docstring).

    ``lin`` is ``(Minv, K, W, g0)`` of the linear plant, None for Eq. (21);
    ``contact`` is the contact geometry ``PlantArrays.contact`` in the spindle-drive mode, else None
    (the lead error's arrays are ``series.lead_poly`` and ``series.lead_harm`` in either mode).
    """

    cf: np.ndarray
    ci: np.ndarray
    p: np.ndarray
    modes: np.ndarray
    sos: np.ndarray
    series: Series
    lin: tuple | None
    contact: np.ndarray | None


#: The scalars of :class:`LoopConstants` in ``cf``: (offset, field).
_CF_SCALARS = ((C_R_C, "r_c"), (C_R_S, "r_s"), (C_R_V, "r_v"), (C_V0, "v0"), (C_SIGMA0, "sigma0"),
               (C_SIGMA1, "sigma1"), (C_PITCH, "pitch"), (C_K_CONTACT, "k_contact"), (C_D_CONTACT, "d_contact"),
               (C_FS, "fs"), (C_F_MAX, "f_max"), (C_P_CP, "p_cp"), (C_GAP_REF, "gap_ref"),
               (C_ERROR_LIMIT, "error_limit"), (C_THETA_LIMIT, "theta_limit"), (C_GAP_LIMIT, "gap_limit"), (C_B, "B"))
#: The switches of :class:`LoopConstants` in ``ci``: (offset, field).
_CI_SWITCHES = ((I_FRICTION, "friction"), (I_N_SUB, "n_sub"), (I_COARSE, "coarse"), (I_CLIP, "clip"),
                (I_EXACT_SENSORS, "exact_sensors"), (I_N_MODES, "n_modes"), (I_FEEDBACK, "feedback"))


def loop_args(const: LoopConstants, plant: PlantArrays, sensors: SensorArrays, controller: ControllerArrays,
              refs: ReferenceArrays, dist: Realization) -> LoopArgs:
    """The named groups of one run flattened into :class:`LoopArgs`."""
    cf = np.zeros(C_SIZE)
    for off, name in _CF_SCALARS:
        cf[off] = getattr(const, name)
    for off, a in ((C_D, plant.D), (C_WR, plant.Wr), (C_BEAMS, sensors.beams), (C_SINV, sensors.Sinv),
                   (C_TIN, controller.Tin), (C_TOUT, controller.Tout), (C_SP_PART, dist.sp_part)):
        cf[off:off + a.size] = a.ravel()
    ci = np.zeros(I_SIZE, dtype=np.int64)
    for off, name in _CI_SWITCHES:
        ci[off] = getattr(const, name)
    series = Series(refs.q_ref, refs.F_ff, refs.omega_ff, refs.gamma, dist.dgen, dist.nact, dist.nifm, dist.nops,
                    dist.spindle, dist.lead_poly, dist.lead_harm)
    lin = None if const.nonlinear else (plant.Minv, plant.K, plant.W, plant.g0)
    contact = plant.contact if const.spindle_mode else None
    return LoopArgs(cf, ci, plant.p, plant.modes, controller.sos, series, lin, contact)


def scratch(nx: int) -> tuple[tuple, tuple]:
    """Work arrays of the compiled loop for a state of ``nx`` entries: ``(work, vec3)``.

    ``work``: the RK4 stages (4, nx), the stage state (nx), seven 5-vectors of the
    right-hand side (q, q', inputs, right side, accelerations, Coriolis and potential
    forces), the lead error (3), the factor of M(q) and W(q) (5, 5) and the held
    disturbance forces (5); ``vec3``: the eight 3-vectors of a controller sample
    (forces, noisy forces, beam readings, measured pose, errors, decoupled errors,
    controller outputs, lead error). Nothing is carried from one call to the next.
    """
    work = (np.zeros((4, nx)), np.zeros(nx), *(np.zeros(5) for _ in range(7)), np.zeros(3), np.zeros((5, 5)),
            np.zeros((5, 5)), np.zeros(5))
    return work, tuple(np.zeros(3) for _ in range(8))


@dataclass(frozen=True, eq=False)
class KernelInputs:
    """Everything :func:`~stagelab.dualstage.sim._kernel.run_chunk` takes, plus the initial state.

    ``x`` and ``zi`` are the initial plant and controller states; the run
    advances copies of them.
    """

    const: LoopConstants
    plant: PlantArrays
    sensors: SensorArrays
    controller: ControllerArrays
    refs: ReferenceArrays
    dist: Realization
    x: np.ndarray
    zi: np.ndarray
    open_loop: bool

    @property
    def n(self) -> int:
        """Controller samples."""
        return int(self.refs.q_ref.shape[0])

    @property
    def loop(self) -> LoopArgs:
        """The groups flattened for the compiled loop (:func:`loop_args`)."""
        return loop_args(self.const, self.plant, self.sensors, self.controller, self.refs, self.dist)


def auto_n_sub(traj: Trajectory, st: DualStage, fs: float) -> int:
    """RK4 substeps per sample from the stiffest rate, the LuGre bristles at top speed (``|lambda| h <= 1``)."""
    vmax = float(np.max(np.abs(traj.v_d))) if traj.n else 0.0
    fr = st.friction
    a = fr.sigma0 * max(vmax, 1e-3) / max(fr.r_c, 1e-9)  # bristle rate sigma0 |v| / g(v)
    # classical RK4 is stable for real eigenvalues |lambda h| < 2.78 and accurate for |lambda h| <~ 1
    return int(max(1, math.ceil(a / fs / 1.0)))


def _mode_rows(modes: tuple[StructuralMode, ...]) -> np.ndarray:
    rows = np.zeros((max(len(modes), 1), MODE_ROW))
    for i, m in enumerate(modes):
        rows[i, MODE_F] = m.f_hz
        rows[i, MODE_ZETA] = m.zeta
        rows[i, MODE_B:MODE_B + 3] = m.b
        rows[i, MODE_C:MODE_C + 3] = m.c
        rows[i, MODE_G:MODE_G + 5] = m.g
    return rows


def _linear_plant(st: DualStage, p: np.ndarray, settings: SimSettings):
    """(Minv, D, K, W, g0) of the linear plant; for the nonlinear one D_full of Eq. (20) and zeros."""
    if settings.plant != "linear":
        z = np.zeros((5, 5))
        return z, damping_matrix(p), z.copy(), z.copy(), np.zeros(5)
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
    else:
        lm = linear_model(st, "full", inputs="all")
        Minv, D5, K5, W5 = np.linalg.inv(lm.M), lm.D, lm.K, lm.W
    g0 = potential_gradient(p, np.zeros(5))
    return Minv, D5, K5, W5, g0


def _forces(st, traj, ctl, settings, mode, p, Wr, K5, g0, open_loop_forces, add_preload):
    """Feed-forward forces ``F_ff`` and the gravity preload ``F0`` [N] (Eq. (27) at rest)."""
    q_ref = traj.q_ref
    F_ff = np.zeros((1, 3))
    if traj.f_ff_dec is not None and np.any(traj.f_ff_dec):
        F_ff = np.ascontiguousarray(traj.f_ff_dec @ ctl.Tout[0].T)  # steps run in the stiction regime
    f0, _ = gravity_preload(p)
    F0 = np.asarray(f0, dtype=float)
    if settings.plant == "linear" and settings.linear_regime == "stiction":
        F0 = np.linalg.solve(Wr, K5[np.ix_([0, 2, 4], [0, 2, 4])] @ q_ref[0] + g0[[0, 2, 4]])
    if open_loop_forces is not None:
        if mode != "dual":
            raise StageConfigError("open_loop_forces apply to the dual-stage mode", key="mode")
        fol = np.asarray(open_loop_forces, dtype=float)
        n = traj.n
        if fol.shape != (n, 3) or not np.all(np.isfinite(fol)):
            raise StageConfigError(f"expected finite forces of shape ({n}, 3), received {fol.shape}",
                                   key="open_loop_forces")
        F_ff = np.ascontiguousarray(fol + (F0[None, :] if add_preload else 0.0))
    if mode == "spindle":
        F_const = np.full(3, settings.spindle_current * st.k_a)
        F_ff = F_const[None, :].copy()
    return F_ff, F0


def _controller_state(ctl, traj, F0, F_ff, feedback: bool, mode: str) -> np.ndarray:
    """SOS states holding the gravity preload at the start (integrators preloaded)."""
    g_start = float(traj.gamma[0])
    Tout0 = (1 - g_start) * ctl.Tout[0] + g_start * ctl.Tout[1]
    fdec0 = np.linalg.solve(Tout0, F0 - F_ff[0]) if mode == "dual" else np.zeros(3)
    zi = np.zeros((3, ctl.sos.shape[1], 2))
    if feedback:
        for c in range(3):
            zi[c] = preload_sos_states(ctl.sos[c], float(fdec0[c]))
    return zi


def _contact(st: DualStage, settings: SimSettings, mode: str, F0, F_ff) -> np.ndarray:
    """Contact geometry (spindle mode): body (x, z) of the actuator points (Eq. (16)) and the preload offset."""
    ctc = np.zeros((3, 3))
    ctc[:, 0] = [st.a / 2, 0.0, -st.a / 2]
    ctc[:, 1] = [st.c, st.b + st.c, st.c]
    if mode == "spindle":
        # the pusher points sit where the contact force balances the pull and gravity at rest
        Fc0 = F0 - F_ff[0]
        ctc[:, 2] = Fc0 / settings.contact_stiffness
    return ctc


def _initial_state(q_ref, n_modes, mode, st, Wr, ctc, real: Realization, x0) -> np.ndarray:
    """Plant state at the first reference (spindle mode: seated on the pusher)."""
    x = np.zeros(N_RIGID + 2 * n_modes)
    x[X_Q:X_Q + 5] = q_ref[0, 0], q_ref[0, 0], q_ref[0, 1], q_ref[0, 1], q_ref[0, 2]
    x[X_NUT] = 0.5 * (q_ref[0, 0] + q_ref[0, 1])
    if mode == "spindle":
        # compiled lead error: the kernel (and numba with it) is loaded only when a run is packed
        from stagelab.dualstage.sim._kernel import lead_error

        # seat the platform on the pusher: its actuator points where the pusher points are at s(0)
        lp = lead_error(x[X_NUT], st.pitch, real.lead_poly, real.lead_harm, np.zeros(3))
        pu = x[X_NUT] + lp[0] + ctc[:, 0] * lp[1] - ctc[:, 1] * lp[2]
        q_r = np.linalg.solve(Wr.T, pu)
        x[X_Q], x[X_Q + 2], x[X_Q + 4] = q_r
        x[X_Q + 1], x[X_Q + 3] = q_r[0], q_r[1]
    if x0 is not None:
        x[:] = np.asarray(x0, dtype=float)
    return x


def pack(
    st: DualStage,
    traj: Trajectory,
    ctl: ControlSetup,
    dset: DisturbanceSet,
    settings: SimSettings,
    *,
    mode: str,
    seed: int,
    n_sub: int,
    x0: np.ndarray | None = None,
    open_loop_forces: np.ndarray | None = None,
    add_preload: bool = True,
) -> KernelInputs:
    """Build the kernel's inputs and the initial state of one run.

    Parameters
    ----------
    st : DualStage
        Stage parameters.
    traj : Trajectory
        Reference, sampled at ``settings.fs``.
    ctl : ControlSetup
        Discrete controller and transforms.
    dset : DisturbanceSet
        Disturbances, realised here with ``seed``.
    settings : SimSettings
        Numerics and structure.
    mode : {"dual", "spindle"}
        Dual stage or spindle drive alone.
    seed : int
        Seed of the disturbance realisation.
    n_sub : int
        RK4 substeps per sample.
    x0 : ndarray, optional
        Initial plant state override.
    open_loop_forces : ndarray, shape (N, 3), optional
        Actuator forces [N] instead of the controller.
    add_preload : bool
        Add the gravity preload to ``open_loop_forces``.
    """
    fs = settings.fs
    p = st.param_vector()
    Wr = np.ascontiguousarray(input_matrix(p, np.zeros(5))[np.ix_([0, 2, 4], [0, 1, 2])])
    Minv, D5, K5, W5, g0 = _linear_plant(st, p, settings)
    friction_on = settings.friction and not (settings.plant == "linear" and settings.linear_regime == "stiction")
    q_ref = np.ascontiguousarray(traj.q_ref)
    open_loop = open_loop_forces is not None
    F_ff, F0 = _forces(st, traj, ctl, settings, mode, p, Wr, K5, g0, open_loop_forces, add_preload)
    feedback = bool(settings.feedback and mode == "dual" and not open_loop)
    zi = _controller_state(ctl, traj, F0, F_ff, feedback, mode)
    n_modes = len(settings.structural_modes)
    ctc = _contact(st, settings, mode, F0, F_ff)
    real = dset.realize(traj.n, fs, seed, speed=traj.v_d, pitch=st.pitch)
    x = _initial_state(q_ref, n_modes, mode, st, Wr, ctc, real, x0)
    fr = st.friction
    const = LoopConstants(
        nonlinear=settings.plant == "nonlinear", friction=bool(friction_on),
        r_c=fr.r_c, r_s=fr.r_s, r_v=fr.r_v, v0=fr.v0, sigma0=fr.sigma0, sigma1=fr.sigma1,
        pitch=st.pitch, spindle_mode=mode == "spindle",
        k_contact=float(settings.contact_stiffness), d_contact=float(settings.contact_damping),
        fs=float(fs), n_sub=int(n_sub),
        f_max=float(st.F_max if settings.force_limit is None else settings.force_limit),
        p_cp=float(ctl.coarse_gain), gap_ref=0.0, coarse=bool(settings.coarse),
        error_limit=float(settings.error_limit), theta_limit=float(settings.theta_limit),
        gap_limit=float(settings.gap_limit), clip=settings.saturation == "clip",
        exact_sensors=settings.sensor_geometry == "exact", B=st.B, n_modes=n_modes, feedback=feedback,
    )
    plant = PlantArrays(p=p, Minv=np.ascontiguousarray(Minv), D=np.ascontiguousarray(D5),
                        K=np.ascontiguousarray(K5), W=np.ascontiguousarray(W5), g0=np.ascontiguousarray(g0),
                        Wr=Wr, contact=ctc, modes=_mode_rows(settings.structural_modes))
    sensors = SensorArrays(beams=np.ascontiguousarray(st.interferometer_beams()),
                           Sinv=np.ascontiguousarray(np.linalg.inv(st.interferometer_matrix())))
    omega_ff = np.ascontiguousarray(ctl.ff_gain * (traj.qd_ref[:, 0] + traj.qd_ref[:, 1])
                                    / (2.0 * st.pitch))  # Eq. (30), rev/s
    refs = ReferenceArrays(q_ref=q_ref, F_ff=F_ff, omega_ff=omega_ff, gamma=np.ascontiguousarray(traj.gamma))
    return KernelInputs(const=const, plant=plant, sensors=sensors,
                        controller=ControllerArrays(sos=ctl.sos, Tin=ctl.Tin, Tout=ctl.Tout),
                        refs=refs, dist=real, x=x, zi=zi, open_loop=open_loop)


@dataclass(frozen=True, eq=False)
class BatchInputs:
    """The inputs of many runs for :func:`~stagelab.dualstage.sim._kernel.run_batch` (see :func:`stack`).

    ``cf``, ``ci``, ``p``, ``modes``, ``sos`` hold every run's :class:`LoopArgs`
    field on a leading run axis, as do the arrays of ``lin`` (None: Eq. (21))
    and ``contact`` (None: dual-stage mode); ``series`` every field stacked along
    its first axis, run ``r`` owning rows ``off[i, r]:off[i, r + 1]`` of field
    ``i``; ``x`` (runs, nx) and ``zi`` the initial states.
    """

    x: np.ndarray
    zi: np.ndarray
    series: Series
    off: np.ndarray
    cf: np.ndarray
    ci: np.ndarray
    p: np.ndarray
    modes: np.ndarray
    sos: np.ndarray
    lin: tuple | None
    contact: np.ndarray | None

    @property
    def n(self) -> np.ndarray:
        """Controller samples of each run."""
        return np.diff(self.off[0])


def _same_shapes(name: str, arrays: Sequence[np.ndarray], axis0: bool) -> None:
    shapes = {a.shape[1:] if axis0 else a.shape for a in arrays}
    if len(shapes) > 1:
        raise StageConfigError(f"the runs of a batch must share the shape of {name}; received {sorted(shapes)}",
                               key=name)


def _stacked(name: str, arrays: Sequence[np.ndarray]) -> np.ndarray:
    """Arrays of equal shape on a new leading run axis."""
    _same_shapes(name, arrays, axis0=False)
    return np.ascontiguousarray(np.stack(arrays))


def _concatenated(groups: Sequence[tuple], cls):
    """Fields concatenated along their first axis and the row offsets ``(n_fields, runs + 1)`` of each run."""
    fields = []
    off = np.zeros((len(cls._fields), len(groups) + 1), dtype=np.int64)
    for i, name in enumerate(cls._fields):
        values = [np.asarray(g[i]) for g in groups]
        _same_shapes(name, values, axis0=True)
        off[i, 1:] = np.cumsum([v.shape[0] for v in values])
        fields.append(np.ascontiguousarray(np.concatenate(values)))
    return cls(*fields), off


def stack(inputs: Sequence[KernelInputs]) -> BatchInputs:
    """Stack the :func:`pack` outputs of several runs into one :class:`BatchInputs`.

    The runs may differ in everything but the plant kind, the mode and the
    shapes of the fixed-size arrays (same number of structural modes and
    controller sections); references and disturbances may differ in length.

    Raises
    ------
    StageConfigError
        No runs, or runs whose arrays do not stack.
    """
    if not inputs:
        raise StageConfigError("a batch needs at least one run, received none", key="runs")
    loops = [k.loop for k in inputs]
    for key, kinds in (("plant", {lp.lin is None for lp in loops}), ("mode", {lp.contact is None for lp in loops})):
        if len(kinds) > 1:
            raise StageConfigError(f"the runs of a batch must share the {key}; received runs of both kinds", key=key)
    series, off = _concatenated([lp.series for lp in loops], Series)
    lin = None
    if loops[0].lin is not None:
        lin = tuple(_stacked(name, [lp.lin[i] for lp in loops]) for i, name in enumerate(("Minv", "K", "W", "g0")))
    contact = None if loops[0].contact is None else _stacked("contact", [lp.contact for lp in loops])
    _same_shapes("x", [k.x for k in inputs], axis0=False)
    _same_shapes("zi", [k.zi for k in inputs], axis0=False)
    fixed = {name: _stacked(name, [getattr(lp, name) for lp in loops]) for name in LoopArgs._fields[:5]}
    return BatchInputs(np.stack([k.x for k in inputs]), np.stack([k.zi for k in inputs]), series, off, lin=lin,
                       contact=contact, **fixed)
