"""Tuning of the dual-stage position controllers ([Pechgraber2025] Sec. 5.3, Eq. (31)).

The PID gains of each channel for a target crossover and phase margin: on a regime's
diagonal channel, on the unit-mass line the normalisation ``U^T M U = I`` gives every
channel (the paper's approach), or for the worst loop over several plants.
"""

from __future__ import annotations

import numpy as np

from stagelab.control import Controller, TuningResult, tune, tune_worst_case
from stagelab.dualstage.control.controller import DualStageControl, build_control
from stagelab.dualstage.control.loops import channel_plant, sampled_response
from stagelab.dualstage.control.modal import MODE_NAMES
from stagelab.dualstage.control.spec import REGIME_NAMES, ControllerSpec
from stagelab.errors import StageConfigError
from stagelab.linear.discretize import zoh

__all__ = ["tune_control", "tune_channel"]


def _unit_mass_line(fs: float | None):
    """The mass line ``1/s^2`` as a callable of ``f_hz``, ZOH-sampled at ``fs`` [Hz] if given."""
    if fs is None:
        return lambda f: 1.0 / (2j * np.pi * np.asarray(f, float)) ** 2
    A, B, C = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    Ad, Bd = zoh(A, B, 1.0 / fs)
    return lambda f: sampled_response(Ad, Bd, C, f, fs)[:, 0, 0]


def tune_channel(base: DualStageControl, channel: str, fc: float, phase_margin: float, *, on: str, notches=(),
                 fs: float | None = None, delay: bool = False, integral_ratio: float = 10.0) -> TuningResult:
    """The PID of one channel for a crossover and phase margin (:func:`stagelab.control.tune`, Eq. (31)).

    Parameters
    ----------
    base : DualStageControl
        The plant in the controller's coordinates (:func:`~stagelab.dualstage.control.controller.build_control`).
    channel : {"yaw", "pitch", "translation"}
        The channel tuned; the others are left alone.
    fc, phase_margin : float
        Target crossover [Hz] and phase margin [deg].
    on : {"unit-mass", "stiction", "sliding"}
        The loop tuned: the mass line ``1/s^2`` (the same for every channel), or the
        channel's diagonal plant ``1/(s^2 + D'_ii s + omega_i^2)`` in that regime.
    notches : sequence of Notch
        Notches kept in the loop.
    fs, delay, integral_ratio : optional
        As :func:`tune_control`.

    Returns
    -------
    TuningResult
        The gains of :func:`tune_control` for this channel, computed without tuning the other two.
    """
    if channel not in MODE_NAMES:
        raise StageConfigError(f"expected a channel {', '.join(MODE_NAMES)}, received {channel!r}", key="channel")
    if on == "unit-mass":
        plant = _unit_mass_line(fs)
    elif on in REGIME_NAMES:
        plant = channel_plant(base.regime(on), MODE_NAMES.index(channel), fs)
    else:
        raise StageConfigError(f"expected on = 'unit-mass', 'stiction' or 'sliding', received {on!r}", key="on")
    return tune(plant, fc, phase_margin, tuple(notches), fs=fs, delay=delay, integral_ratio=integral_ratio)


def tune_control(
    fc: float,
    phase_margin: float,
    *,
    stage,
    spec: ControllerSpec,
    on: str = "worst-case",
    regimes: tuple = REGIME_NAMES,
    plants=(),
    notches=None,
    tune_notches: bool = False,
    fs: float | None = None,
    delay: bool = False,
    integral_ratio: float = 10.0,
) -> tuple[DualStageControl, dict]:
    """Tune the position controllers (:func:`stagelab.control.tune`, :func:`stagelab.control.tune_worst_case`).

    Parameters
    ----------
    fc, phase_margin : float
        Target crossover [Hz] and phase margin [deg].
    stage : DualStage, str, Path or StageDocument
        The design plant.
    spec : ControllerSpec
        The controller whose PID gains (and, with ``tune_notches``, notch depths)
        are replaced; its transforms, fs, cross-fade and coarse stage are kept.
    on : {"worst-case", "unit-mass", "stiction", "sliding"}
        ``"worst-case"``: one PID per channel, the worst loop over ``regimes``
        of ``stage`` and ``plants`` (each seen through the spec's transforms)
        meets ``phase_margin`` with every crossover at or above ``fc``;
        ``"unit-mass"``: one controller for all channels, tuned on the mass
        line ``1/s^2`` the normalisation ``U^T M U = I`` gives every channel
        (the paper's approach, Sec. 5.3); ``"stiction"``/``"sliding"``: one
        controller per channel, tuned on that regime's diagonal channel
        ``1/(s^2 + D'_ii s + omega_i^2)`` for exactly ``fc`` and ``phase_margin``.
    regimes : tuple of str
        Worst case: the friction regimes (``"stiction"``, ``"sliding"``).
    plants : sequence of DualStage, str, Path or StageDocument
        Worst case: further plants besides ``stage``.
    notches : sequence of Notch, optional
        Notches kept in the loop (default each channel's own in the spec).
    tune_notches : bool
        Worst case: also search the notch depths (see :func:`~stagelab.control.tune_worst_case`).
    fs, delay : optional
        Discrete design at ``fs`` [Hz] (ZOH plant, Tustin controller,
        optional one-sample delay).

    Returns
    -------
    (DualStageControl, dict)
        The controller on ``stage`` and ``{channel: TuningResult}`` (one key ``"all"`` for unit-mass),
        ``{channel: WorstCaseTuning}`` for the worst case (``met`` says whether the target was reached).
    """
    base = build_control(stage, spec)
    own = spec.channels if notches is None else (tuple(notches),) * 3
    own = tuple(c.notches if isinstance(c, Controller) else c for c in own)
    opts = {"fs": fs, "delay": delay, "integral_ratio": integral_ratio}
    if on == "worst-case":
        results = _tune_worst_case(base, spec, fc, phase_margin, regimes, plants, own, tune_notches, fs, delay,
                                   integral_ratio)
        controllers = tuple(results[ch].controller for ch in base.channels)
    elif on == "unit-mass":
        r = tune_channel(base, base.channels[0], fc, phase_margin, on=on, notches=own[0], **opts)
        results, controllers = {"all": r}, (r.controller,) * 3
    elif on in REGIME_NAMES:
        results = {ch: tune_channel(base, ch, fc, phase_margin, on=on, notches=own[i], **opts)
                   for i, ch in enumerate(base.channels)}
        controllers = tuple(results[ch].controller for ch in base.channels)
    else:
        raise StageConfigError(f"expected on = 'worst-case', 'unit-mass', 'stiction' or 'sliding', received {on!r}",
                               key="on")
    ctrl = build_control(stage, spec.with_channels(controllers))
    return ctrl, results


def _tune_worst_case(base, spec, fc, pm, regimes, plants, notches, tune_notches, fs, delay, integral_ratio) -> dict:
    """``{channel: WorstCaseTuning}`` over ``regimes`` of the design plant and of ``plants`` (fixed transforms)."""
    regimes = tuple(regimes)
    if not regimes or any(r not in REGIME_NAMES for r in regimes):
        raise StageConfigError(f"expected regimes among {', '.join(REGIME_NAMES)}, received {regimes!r}",
                               key="regimes")
    seen = [base] + [build_control(p, spec) for p in plants]
    out = {}
    for i, ch in enumerate(base.channels):
        loops = [channel_plant(c.regime(reg), i, fs) for c in seen for reg in regimes]
        out[ch] = tune_worst_case(loops, fc, pm, notches[i], tune_notches=tune_notches, fs=fs, delay=delay,
                                  integral_ratio=integral_ratio)
    return out

