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
:func:`stagelab.dualstage.sim._kernel.run_chunk` (numba, cached on disk),
fed by :func:`stagelab.dualstage.sim.pack.pack`.

:func:`simulate` runs in three stages -- setup and :func:`~stagelab.dualstage.sim.pack.pack`,
the chunked kernel run, assembly -- and returns a
:class:`~stagelab.dualstage.sim.result.SimulationResult` over time ``t`` with the
true and measured coordinates, forces, pusher, gap, friction, references, the
regime blend, and the measurement errors of Eqs. (34)-(35); ``attrs`` hold the
seed, stage, mode, disturbance set (with provenance) and settings.
Saturation, divergence (an unstable loop) and non-finite states raise
:class:`~stagelab.errors.SimulationError`; nothing returns silent NaN.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from stagelab.config import load_stage
from stagelab.dualstage.loader import load
from stagelab.dualstage.params import DualStage
from stagelab.dualstage.sim import trajectories as _traj
from stagelab.dualstage.sim._calibration import CALIBRATED
from stagelab.dualstage.sim.controller_setup import ControlSetup, control_setup
from stagelab.dualstage.sim.disturbances import DisturbanceSet, default_disturbances, from_stage_document
from stagelab.dualstage.sim.metrics import InspectionArea, eps_m_pair
from stagelab.dualstage.sim.pack import N_OUT, OUT_NAMES, KernelInputs, auto_n_sub, pack, scratch
from stagelab.dualstage.sim.result import SimulationResult
from stagelab.dualstage.sim.settings import SimSettings, check_mode
from stagelab.errors import SimulationError, StageConfigError
from stagelab.progress import Bar

__all__ = ["simulate", "load_disturbances", "prepare", "assemble", "RunSetup", "STATUS", "failure_message"]

_UNITS = {"y1": "m", "yc1": "m", "y2": "m", "yc2": "m", "theta": "rad", "y1_meas": "m", "y2_meas": "m",
          "theta_meas": "rad", "F_a": "N", "F_b": "N", "F_c": "N", "y_pusher": "m", "gap_meas": "m",
          "F_r1": "N", "F_r2": "N"}

#: Kernel status codes and their meaning (0 = completed).
STATUS = {
    1: "actuator saturation",
    2: "tracking error beyond the limit (unstable or diverging loop)",
    3: "non-finite state",
    4: "actuator stroke exceeded (pusher-platform gap beyond the limit)",
    5: "contact lost in the spindle-drive mode (the platform lifts off the pusher)",
}

_HINT = {
    1: " (raise the force limit, slow the move, or use saturation='clip')",
    2: " (check the controller gains and the plant; the closed loop is not stable)",
    3: "",
    4: " (the coarse stage does not follow: check the P_cp gain and the Eq. (30) feed-forward)",
    5: " (raise the pressing current settings.spindle_current or reduce the lead error)",
}


def load_disturbances(stage_doc=None) -> DisturbanceSet:
    """The stage file's ``[disturbances]`` (calibrated) or the built-in default set."""
    if stage_doc is not None:
        ds = from_stage_document(stage_doc)
        if ds is not None:
            return ds
    return default_disturbances(CALIBRATED)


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
) -> SimulationResult:
    """Run the sampled-data closed loop of Fig. 7 and return the time series.

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
        Stage (bundled name, file, document or parameters; see :func:`stagelab.dualstage.load`).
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
        Controller and transforms; :func:`~stagelab.dualstage.sim.controller_setup.control_setup`
        of the stage if None.
    area : InspectionArea, optional
        Inspection width/height for Eqs. (34)-(35); the paper's with the stage's B.
    progress : bool
        Show a progress bar on a terminal's stderr (:class:`stagelab.progress.Bar`; ``settings.chunk`` samples a step).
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
    SimulationResult
        Variables over ``t`` [s]; ``.to_dataset()`` for an :class:`xarray.Dataset`.

    Raises
    ------
    SimulationError
        Actuator saturation (with ``saturation="raise"``), divergence / an
        unstable loop, non-finite state, or the actuator stroke exceeded.
    """
    setup = prepare(stage, trajectory, mode=mode, disturbances=disturbances, seed=seed, settings=settings,
                    control=control, area=area, x0=x0, open_loop_forces=open_loop_forces, add_preload=add_preload)
    rec = int(settings.record_every)
    out, wall, cpu = _run(setup.inputs, rec, int(settings.chunk), progress)
    return assemble(out, setup, rec, wall, cpu)


@dataclass(frozen=True, eq=False)
class RunSetup:
    """One run, set up: the kernel inputs and what assembling its result needs (attrs without timings)."""

    inputs: KernelInputs
    traj: _traj.Trajectory
    control: ControlSetup
    area: InspectionArea
    attrs: dict


def prepare(stage, trajectory: _traj.Trajectory | None, *, mode: str, disturbances, seed: int, settings: SimSettings,
            control: ControlSetup | None, area: InspectionArea | None, x0=None, open_loop_forces=None,
            add_preload: bool = True) -> RunSetup:
    """Stage, trajectory, disturbances, controller and :func:`~stagelab.dualstage.sim.pack.pack` of one run.

    The arguments are those of :func:`simulate`; ``disturbances`` may also be a
    :class:`DisturbanceSet` already loaded.
    """
    check_mode(mode)
    doc = None if isinstance(stage, DualStage) else load_stage(stage if stage is not None else "pechgraber2025")
    st = load(stage if doc is None else doc)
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
    n_sub = int(settings.n_sub) if settings.n_sub is not None else auto_n_sub(traj, st, fs)
    inputs = pack(st, traj, ctl, dset, settings, mode=mode, seed=seed, n_sub=n_sub, x0=x0,
                  open_loop_forces=open_loop_forces, add_preload=add_preload)
    attrs = {
        "title": f"[Pechgraber2025] {'open-loop' if inputs.open_loop else 'closed-loop'} simulation "
                 f"({mode} mode, {traj.kind})",
        "open_loop": int(inputs.open_loop),
        "stage": st.name,
        "mode": mode,
        "trajectory": traj.kind,
        "trajectory_info": json.dumps(traj.info),
        "seed": int(seed),
        "disturbances": dset.label,
        "disturbance_sources": json.dumps(dset.sources()),
        "disturbance_summary": json.dumps(dset.summary(), default=float),
        "settings": settings.to_attrs(),
        "n_sub": n_sub,
        "steps": int(traj.n),
        "wall_s": float("nan"),
        "cpu_s": float("nan"),
        "controller": json.dumps(ctl.info),
        "inspection": json.dumps({"w_i": area.w_i, "h_i": area.h_i, "B": area.B}),
        "note": "disturbance magnitudes are calibrated to the paper's figures (matched, not predicted)",
    }
    return RunSetup(inputs, traj, ctl, area, attrs)


def assemble(out: np.ndarray, setup: RunSetup, rec: int, wall: float, cpu: float, **extra) -> SimulationResult:
    """The recorded rows of a run (possibly cut short) as its :class:`SimulationResult`; timings [s] into attrs."""
    attrs = dict(setup.attrs, wall_s=float(wall), cpu_s=float(cpu), **extra)
    return _assemble(out, setup.traj, setup.control, setup.area, rec, attrs)


def _run(inputs: KernelInputs, rec: int, chunk: int, progress: bool) -> tuple[np.ndarray, float, float]:
    """Advance the loop chunk by chunk; returns the recorded rows, wall and CPU time [s]."""
    from stagelab.dualstage.sim import _kernel  # numba: the compiled loop; keeps numba off the import path

    n = inputs.n
    x = inputs.x.copy()
    zi = inputs.zi.copy()
    args = inputs.loop
    work = scratch(x.shape[0])
    out = np.empty(((n + rec - 1) // rec, N_OUT))
    chunk = max(chunk // rec * rec, rec)
    t_start = time.perf_counter()
    c_start = time.process_time()
    bar = Bar(n, "simulate", enabled=progress)
    try:
        k = 0
        while k < n:
            k1 = min(n, k + chunk)
            status, kk = _kernel.run_chunk(k, k1, x, zi, *args, out[k // rec:], rec, *work)
            if status != 0:
                _raise(status, kk, inputs.const)
            bar.advance(k1 - k)
            k = k1
    finally:
        bar.close()
    wall = time.perf_counter() - t_start
    cpu = time.process_time() - c_start
    if not np.all(np.isfinite(out)):
        raise SimulationError("the simulation produced non-finite values")
    return out, wall, cpu


def failure_message(status: int, k: int, fs: float, f_max: float) -> str:
    """What a nonzero kernel status means, where it happened and what to try."""
    detail = f"; force limit {f_max:g} N" if status == 1 else ""
    return f"{STATUS[status]} at t = {k / fs:.4f} s (sample {k}){detail}{_HINT[status]}"


def _raise(status: int, k: int, const) -> None:
    raise SimulationError(failure_message(status, k, const.fs, const.f_max))


def _assemble(out: np.ndarray, traj: _traj.Trajectory, ctl: ControlSetup, area: InspectionArea, rec: int,
              attrs: dict) -> SimulationResult:
    """The recorded rows, references and Eqs. (34)-(35) errors as a :class:`SimulationResult`."""
    sl = slice(None, out.shape[0] * rec, rec)
    cols = {name: out[:, i] for i, name in enumerate(OUT_NAMES)}
    y_d = traj.y_d[sl]
    e_true, ea_true = eps_m_pair(cols["y1"], cols["y2"], cols["theta"], y_d, area)
    e_meas, ea_meas = eps_m_pair(cols["y1_meas"], cols["y2_meas"], cols["theta_meas"], y_d, area)
    meta: dict[str, dict[str, str]] = {k: {"units": _UNITS[k]} for k in cols}
    data: dict[str, Any] = dict(cols)

    def add(name, values, **m):
        data[name] = values
        meta[name] = m

    add("y1_ref", traj.q_ref[sl, 0], units="m")
    add("y2_ref", traj.q_ref[sl, 1], units="m")
    add("theta_ref", traj.q_ref[sl, 2], units="rad")
    add("y_ref", y_d, units="m")
    add("v_ref", traj.v_d[sl], units="m/s")
    add("gamma", traj.gamma[sl], units="1", long_name="regime blend, 0 stiction, 1 sliding (Eq. (28))")
    add("measuring", traj.measuring[sl].astype(np.int8), long_name="measurement phase")
    add("eps_m", e_meas, units="m", long_name="Eq. (35) as printed (signed max) from the measured pose")
    add("eps_m_abs", ea_meas, units="m", long_name="max_x |Delta y_m| from the measured pose")
    add("eps_m_true", e_true, units="m", long_name="Eq. (35) as printed, true pose")
    add("eps_m_abs_true", ea_true, units="m", long_name="max_x |Delta y_m|, true pose")
    if traj.nu_ref is not None:
        qm = np.column_stack([cols["y1_meas"], cols["y2_meas"], cols["theta_meas"]])
        nu = qm @ ctl.Tin[0].T
        for i, name in enumerate(("yaw", "pitch", "translation")):
            add(f"nu_{name}", nu[:, i], units="m kg^0.5")
            add(f"nu_{name}_ref", traj.nu_ref[sl, i], units="m kg^0.5")
    add("t", traj.t[sl], units="s")
    return SimulationResult(data=data, meta=meta, attrs=attrs)
