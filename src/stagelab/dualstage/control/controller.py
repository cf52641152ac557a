"""Dual-stage position control of [Pechgraber2025] Secs. 5.2-5.3 and Table 1.

Control structure (Fig. 7): the measured reduced coordinates ``q_r = [y1, y2,
theta]`` are mapped to modal coordinates ``nu = U^-1 q_r`` (Eq. (27)), each
channel (yaw, pitch, translation) is controlled by the same SISO controller
``C_pos = C_pid * prod C_n,i`` (Eqs. (31)-(33)) -- possible because
``U^T M_r U = I`` aligns the mass lines -- and the modal forces are mapped
back to the actuator forces ``f_r^e = W_r^-1 U^-T f_dec``. ``U`` is
cross-faded between the stiction and sliding regimes with Eq. (28). The
coarse stage (spindle) follows with velocity feed-forward (Eq. (30)) plus a
P controller on the pusher-platform gap.

The controller itself is data: a :class:`~stagelab.dualstage.control.spec.ControllerSpec`
read from a controller file or a stage file's ``[controller]`` table (Table 1's
is in the bundled ``pechgraber2025`` stage, with its provenance).
:func:`build_control` applies it to a plant: the controller's own transforms
(from its design plant, or given as matrices) and gains; where the
transforms are not the plant's own modal ones, the channels are the plant
seen through them (:func:`~stagelab.dualstage.control.modal.transformed_plant`).

Units (module docstring of :mod:`~stagelab.dualstage.control.spec`): PID
gains per unit modal mass [1/s^2, 1/s^3, 1/s, s]; P_cp in rev/(s m) (Eq. (30)
gives a spindle speed in rev/s, ``omega_ff = (y1' + y2') / (2 p)`` with the
pitch p in m/rev): a gap error of 1 mm at P_cp = 1.35e3 commands 1.35 rev/s =
13.5 mm/s, a loop crossover of P_cp p / (2 pi) = 2.15 Hz ("low bandwidth", Sec. 5.2).

The analysis of the loops is in :mod:`~stagelab.dualstage.control.loops`, the
tuning in :mod:`~stagelab.dualstage.control.tuning` and the document for a
real-time target in :mod:`~stagelab.dualstage.control.export`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import stagelab.control  # to_control: looked up when called (control_systems)
from stagelab.control import Controller, DiscreteController
from stagelab.dualstage.control.modal import (MODE_NAMES, BlendCheck, CrossFade, ModalDecoupling, TransformedPlant,
                                              blend_check, transformed_plant)
from stagelab.dualstage.control.spec import ControllerSpec
from stagelab.dualstage.loader import load
from stagelab.dualstage.model.linear import linear_model
from stagelab.errors import StageConfigError

__all__ = ["CoarseStageController", "DualStageControl", "build_control"]


@dataclass(frozen=True)
class CoarseStageController:
    """Spindle (coarse stage) command: Eq. (30) feed-forward + P on the gap.

    Parameters
    ----------
    kp : float
        P gain ``P_cp`` [rev/(s m)] on the gap error.
    pitch : float
        Spindle pitch ``p`` [m/rev].
    ff_gain : float
        Gain on the Eq. (30) feed-forward [-] (1: Eq. (30), 0: none).
    """

    kp: float
    pitch: float
    ff_gain: float = 1.0

    def __post_init__(self) -> None:
        for k in ("kp", "pitch", "ff_gain"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and (v > 0 or (k == "ff_gain" and v == 0))):
                raise StageConfigError(f"expected a positive number, received {getattr(self, k)!r}", key=f"coarse.{k}")
            object.__setattr__(self, k, v)

    def feedforward(self, y1_dot_ref, y2_dot_ref):
        """Spindle speed feed-forward ``ff_gain (y1' + y2') / (2 p)`` [rev/s], [Pechgraber2025] Eq. (30)."""
        return self.ff_gain * (np.asarray(y1_dot_ref) + np.asarray(y2_dot_ref)) / (2.0 * self.pitch)  # Eq. (30)

    def command(self, gap_error, y1_dot_ref=0.0, y2_dot_ref=0.0):
        """Spindle speed [rev/s]: feed-forward plus ``kp * gap_error``.

        Parameters
        ----------
        gap_error : float
            Platform position minus pusher position minus the nominal gap [m]
            (positive: the platform runs ahead, the spindle speeds up).
        y1_dot_ref, y2_dot_ref : float
            Reference velocities [m/s].
        """
        return self.feedforward(y1_dot_ref, y2_dot_ref) + self.kp * np.asarray(gap_error)

    def command_rad_s(self, gap_error, y1_dot_ref=0.0, y2_dot_ref=0.0):
        """As :meth:`command`, in [rad/s] (for a motor driver taking angular velocity)."""
        return 2.0 * math.pi * self.command(gap_error, y1_dot_ref, y2_dot_ref)

    @property
    def crossover_hz(self) -> float:
        """Crossover of the gap loop ``L = kp p / s`` [Hz] (the pusher moves ``p`` per rev)."""
        return self.kp * self.pitch / (2.0 * math.pi)

    @classmethod
    def for_crossover(cls, fc_hz: float, pitch: float) -> "CoarseStageController":
        """Gain for a desired gap-loop crossover ``f_c,cp`` [Hz] (Sec. 5.3)."""
        return cls(kp=2.0 * math.pi * float(fc_hz) / float(pitch), pitch=pitch, ff_gain=1.0)


@dataclass(frozen=True, eq=False)
class DualStageControl:
    """The complete position controller of Fig. 7 for one stage.

    Attributes
    ----------
    stage : str
        Stage name (the plant).
    stiction, sliding : ModalDecoupling or TransformedPlant
        The plant of both regimes in the controller's coordinates: its own
        decoupling, or the plant seen through the controller's transforms.
    controllers : tuple of Controller
        One per channel in :data:`~stagelab.dualstage.control.modal.MODE_NAMES` order.
    crossfade : CrossFade
        Transition schedule (Eq. (28)).
    coarse : CoarseStageController
        Spindle command.
    fs : float
        Sample rate of the discrete controller [Hz].
    spec : ControllerSpec
        The controller as its file states it.
    """

    stage: str
    stiction: "ModalDecoupling | TransformedPlant"
    sliding: "ModalDecoupling | TransformedPlant"
    controllers: tuple
    crossfade: CrossFade
    coarse: CoarseStageController
    fs: float
    spec: ControllerSpec

    @property
    def fixed(self) -> bool:
        """The controller's transforms are not the plant's own (a fixed controller on another plant)."""
        return isinstance(self.stiction, TransformedPlant) or isinstance(self.sliding, TransformedPlant)

    @property
    def channels(self) -> tuple:
        """Channel names (yaw, pitch, translation)."""
        return MODE_NAMES

    def regime(self, name: str) -> ModalDecoupling:
        """Decoupling of ``"stiction"`` or ``"sliding"``."""
        if name not in ("stiction", "sliding"):
            raise StageConfigError(f"expected regime 'stiction' or 'sliding', received {name!r}", key="regime")
        return self.stiction if name == "stiction" else self.sliding

    def discretize(self, fs: float | None = None, *, delay: bool = False) -> tuple[DiscreteController, ...]:
        """Discrete controllers per channel (Tustin, notches pre-warped) at ``fs`` [Hz] (the controller's own if None)."""
        fs = self.fs if fs is None else fs
        return tuple(c.discretize(fs, delay=delay) for c in self.controllers)

    def control_systems(self, fs: float | None = None, *, form: str = "ss", delay: bool = False) -> dict:
        """python-control systems of the channel controllers, ``{channel: system}``.

        Parameters
        ----------
        fs : float, optional
            Sampling frequency [Hz]: the discrete controllers (Tustin, notches
            pre-warped, as exported); continuous if omitted.
        form : {"ss", "tf", "sections"}
            ``StateSpace`` (series of per-section realisations, default),
            ``TransferFunction`` (multiplied out; warns when inaccurate, as the
            31st-order discrete Table 1 controller is) or a list of per-section
            ``TransferFunction``.
        delay : bool
            With ``fs``: include the one-sample computation delay.
        """
        dt = None if fs is None else 1.0 / float(fs)
        # to_control looked up on the lazy package when called: importing stagelab.control.interop (with loopdata and
        # linear.frd) at the top would put it on the import path of dualstage simulate, which never exports a loop
        return {ch: stagelab.control.to_control(c, dt, form, delay=delay) for ch, c in zip(self.channels, self.controllers)}

    def transforms(self, w_sliding: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Blended ``(U^-1, W_r^-1 U^-T)`` at sliding weight ``w_sliding`` in [0, 1].

        ``nu = T_meas @ q_r``; ``f_r^e = T_force @ f_dec``.
        """
        w = float(w_sliding)
        if not 0.0 <= w <= 1.0:
            raise StageConfigError(f"expected a weight in [0, 1], received {w!r}", key="w_sliding")
        Tm = CrossFade.blend(self.stiction.U_inv, self.sliding.U_inv, w)
        Tf = CrossFade.blend(self.stiction.force_transform, self.sliding.force_transform, w)
        return Tm, Tf

    def blend_check(self) -> BlendCheck:
        """Smallest singular values over the blend (see :func:`~stagelab.dualstage.control.modal.blend_check`)."""
        return blend_check(self.stiction, self.sliding)

    def with_controller(self, spec: ControllerSpec | None = None, *, controllers=None) -> "DualStageControl":
        """This plant under another controller, without building the plant again.

        Parameters
        ----------
        spec : ControllerSpec, optional
            The controller file's settings (this one's if omitted); its
            decoupling must be this one's (the plant depends on it).
        controllers : sequence of 3 Controller, optional
            Channel controllers (yaw, pitch, translation) instead of the spec's.
        """
        spec = self.spec if spec is None else spec
        _check_spec(spec)
        if spec.decoupling is not self.spec.decoupling:
            raise StageConfigError(f"expected a controller with this plant's decoupling, received another one (rule "
                                   f"{spec.decoupling.rule!r}); build its plant with build_control", key="controller")
        return _assemble(self.stage, self.coarse.pitch, self.stiction, self.sliding, spec, controllers)


def build_control(stage, spec: ControllerSpec, *, controllers=None) -> DualStageControl:
    """Apply the controller ``spec`` to the plant ``stage``.

    Parameters
    ----------
    stage : DualStage, str, Path or StageDocument
        The plant (see :func:`stagelab.dualstage.load`).
    spec : ControllerSpec
        The controller (:func:`~stagelab.dualstage.control.spec.read_controller`): its transforms
        (from its design plant, or given as matrices), gains, notches, fs, cross-fade and coarse stage.
    controllers : sequence of 3 Controller, optional
        Channel controllers (yaw, pitch, translation) instead of the spec's.

    Returns
    -------
    DualStageControl
        Each regime is the plant's own modal decoupling when the controller's transforms are exactly
        its modal ones (a controller designed on this plant), else the plant seen through the
        controller's transforms (:func:`~stagelab.dualstage.control.modal.transformed_plant`).
    """
    _check_spec(spec)
    st = load(stage)
    trans = spec.decoupling.transforms()
    models = {"stiction": linear_model(st, "stiction"),
              "sliding": linear_model(st, "sliding", cart_mass=spec.decoupling.cart_mass)}
    plant = {reg: transformed_plant(models[reg], *trans[reg]) for reg in ("stiction", "sliding")}
    return _assemble(st.name, st.pitch, plant["stiction"], plant["sliding"], spec, controllers)


def _check_spec(spec) -> None:
    if not isinstance(spec, ControllerSpec):
        raise StageConfigError(f"expected a ControllerSpec (read_controller), received {spec!r}", key="controller")


def _assemble(stage: str, pitch: float, stiction, sliding, spec: ControllerSpec, controllers) -> DualStageControl:
    """The controller of Fig. 7 on the regimes' plants ``stiction``, ``sliding``; spindle pitch ``pitch`` [m/rev]."""
    controllers = spec.channels if controllers is None else tuple(controllers)
    if len(controllers) != 3 or not all(isinstance(c, Controller) for c in controllers):
        raise StageConfigError(f"expected 3 Controller objects (yaw, pitch, translation), received {controllers!r}",
                               key="controllers")
    coarse = CoarseStageController(kp=spec.coarse_kp, pitch=pitch, ff_gain=spec.feedforward)
    return DualStageControl(stage, stiction, sliding, controllers, CrossFade(spec.crossfade_T), coarse, spec.fs, spec)
