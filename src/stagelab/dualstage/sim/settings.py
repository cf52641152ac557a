"""Options of the dual-stage closed-loop simulation, [Pechgraber2025] sections 5.2-6.3.

- :class:`StructuralMode`: a mode beyond the rigid body, in the loop;
- :class:`SimSettings`: numerics and structure of :func:`~stagelab.dualstage.sim.simulate.simulate`;
- :class:`SimCase`: one run as the command line states it (trajectory, mode,
  disturbances, seed), validated when built.

All are frozen and validated in ``__post_init__``; errors are
:class:`~stagelab.errors.StageConfigError` naming the key.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

from stagelab.dualstage.sim import trajectories as _traj
from stagelab.errors import StageConfigError

__all__ = ["StructuralMode", "MODE_240HZ_ASSUMED", "SimSettings", "SimCase", "MODES", "TRAJECTORY_KINDS", "check_mode"]

#: Operating modes: the dual stage, or the spindle drive alone (platform pressed on the pusher).
MODES = ("dual", "spindle")
#: Trajectories a :class:`SimCase` can name.
TRAJECTORY_KINDS = ("traverse", "static", "steps")


def check_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`MODES`, else :class:`~stagelab.errors.StageConfigError`."""
    if mode not in MODES:
        raise StageConfigError(f"expected mode 'dual' or 'spindle', received {mode!r}", key="mode")
    return mode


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



@dataclass(frozen=True)
class SimCase:
    """One simulation run as the command line states it.

    Parameters
    ----------
    trajectory : {"traverse", "static", "steps"}
        Traverse 0-0.7 m, static hold, or the Fig. 10 steps of the decoupled coordinates.
    velocity : float or None
        Traverse velocity [m/s] (``trajectory="traverse"`` only).
    duration : float or None
        Hold duration [s] (``trajectory="static"`` only).
    mode : {"dual", "spindle"}
        Dual stage or spindle drive alone (steps run in the dual-stage mode only).
    disturbances : bool
        The stage's calibrated disturbances (False: none at all).
    seed : int
        Seed of the random disturbances.
    """

    trajectory: str
    velocity: float | None = None
    duration: float | None = None
    mode: str = "dual"
    disturbances: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if self.trajectory not in TRAJECTORY_KINDS:
            raise StageConfigError(f"expected one of {', '.join(TRAJECTORY_KINDS)}, received {self.trajectory!r}",
                                   key="trajectory")
        check_mode(self.mode)
        for key, kind in (("velocity", "traverse"), ("duration", "static")):
            value = getattr(self, key)
            if (value is not None) != (self.trajectory == kind):
                raise StageConfigError(f"{key} goes with trajectory {kind!r}, received {key}={value!r} for "
                                       f"{self.trajectory!r}", key=key)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise StageConfigError(f"expected a positive {key}, received {value!r}", key=key)
        if self.trajectory == "steps" and self.mode == "spindle":
            raise StageConfigError("--steps runs in the dual-stage mode only", key="mode")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def velocity_mm_s(self) -> float | None:
        """Traverse velocity [mm/s] (None for other trajectories)."""
        return None if self.velocity is None else self.velocity * 1e3

    def build_trajectory(self, control) -> _traj.Trajectory:
        """The reference of this case at ``control``'s sample rate and cross-fade time (steps use its stiction
        modal matrices)."""
        if self.trajectory == "traverse":
            return _traj.traverse(self.velocity, fs=control.fs, T_blend=control.crossfade_T)
        if self.trajectory == "static":
            return _traj.static(self.duration, t_settle=0.2, fs=control.fs)
        return _traj.steps(control.U_st, control.D_dec_st, control.K_dec_st, fs=control.fs)
