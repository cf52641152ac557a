"""Options of the yaw model and of its numerics, validated once.

:class:`YawModel`
    Which equations of motion ([Cho2022] Eq. (10) as printed, or the
    Newton-Euler equations) and how the parallelism error acts (``pa_model``),
    plus the switches of the errata checks.
:class:`Numerics`
    How the equations are integrated: the ``"accurate"`` scheme (compiled RK4
    or the exact discretisation, step-halving check) or the ``"cho2022"``
    scheme (the paper's implicit Euler at 40 us with the damping read as
    N s/m), the integrator ``method``, the step and the convergence check.

Both are frozen dataclasses checked in ``__post_init__``; the public
functions of :mod:`stagelab.lmstage` take them, or their string forms
(``"cho2022"``), converted once by :meth:`YawModel.coerce` /
:meth:`Numerics.coerce`. The mapping from the numerics scheme to the
integrator is :meth:`Numerics.integrator` (the only place it is written).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from stagelab.errors import StageConfigError

__all__ = [
    "FORMULATIONS",
    "NUMERICS",
    "PA_MODELS",
    "METHODS",
    "CHO2022_DT",
    "CHO2022_DAMPING_SCALE",
    "REFINE_TOL",
    "REFINE_CHECKS",
    "check_choice",
    "YawModel",
    "Numerics",
]

#: Equations of motion (:mod:`stagelab.lmstage.model`).
FORMULATIONS = ("newton-euler", "cho2022")
#: Numerics schemes (module docstring).
NUMERICS = ("accurate", "cho2022")
#: Readings of the parallelism error PA ([Cho2022] Fig. 15, Table 9): the physical lever arm, or the paper's.
PA_MODELS = ("physical", "paper")
#: Integrators of :func:`stagelab.lmstage.simulate.simulate_batch` (``"auto"``: ``"exact"`` where it applies, else ``"rk4"``).
METHODS = ("auto", "exact", "rk4", "implicit-euler")
#: Integrators of the ``"accurate"`` scheme.
ACCURATE_METHODS = ("auto", "exact", "rk4")
#: Time step of the paper's integrator [s] (implicit Euler, GEKKO default collocation).
CHO2022_DT = 40e-6
#: The paper's damping "10 N s/mm" acts as 10 N s/m in its numbers: factor 1e-3.
CHO2022_DAMPING_SCALE = 1e-3
#: Relative tolerance of the step-halving check of :func:`stagelab.lmstage.simulate` / ``converge_batch``.
REFINE_TOL = 1e-4
#: Largest number of step-halving checks (the step is halved at most this many times).
REFINE_CHECKS = 5


def check_choice(value: Any, choices: Sequence[str], key: str) -> str:
    """``value`` if it is one of ``choices``, else a :class:`StageConfigError` naming ``key``, the value and the choices."""
    if not isinstance(value, str) or value not in choices:
        raise StageConfigError(f"expected one of {', '.join(choices)}, got {value!r}", key)
    return value


def _coerce(cls, value, name_field: str, names: Sequence[str], changes: dict):
    """``cls`` from an instance, its name (``name_field``) or None, with ``changes`` (None ignored)."""
    changes = {k: v for k, v in changes.items() if v is not None}
    if value is None:
        return cls(**changes)
    if isinstance(value, str):
        return cls(**{name_field: value}, **changes)
    if not isinstance(value, cls):
        key = "formulation" if name_field == "formulation" else "numerics"
        raise StageConfigError(f"expected a {cls.__name__} or one of {', '.join(names)}, got {value!r}", key)
    return replace(value, **changes) if changes else value


@dataclass(frozen=True)
class YawModel:
    """Equations of motion of the yaw model and the reading of the parallelism error.

    Parameters
    ----------
    formulation : {"newton-euler", "cho2022"}
        Equations of motion (:mod:`stagelab.lmstage.model`).
    pa_model : {"physical", "paper"}
        ``"physical"`` (default, both formulations): the rail-offset force
        ``k_n e_n`` acts at its block, on the block's lever arm (newton-euler:
        the block's x; cho2022: [Cho2022] Eq. (10)'s arm). ``"paper"``: the
        reading that reproduces [Cho2022] Table 9, the extra force on the
        moment arm ``pa_lever_arm`` (default the rail spacing ``w``;
        docs/errata.md); only with ``formulation="cho2022"``, whose Eq. (10)
        it modifies.
    pa_lever_arm : float, optional
        ``pa_model="paper"`` only: the moment arm [m] (None: the rail spacing,
        the platform width if the stage has one rail).
    lateral_friction : bool
        ``newton-euler``: the lateral reaction adds to the friction normal load
        ([Cho2022] Eq. (10) normal loads).
    friction_velocity : float
        Regularisation velocity of the Coulomb friction [m/s].
    travel_in_lever_arms, lateral_mu_mg : bool
        ``cho2022`` only, for the checks of docs/errata.md (erratum 4): False drops
        the travel x_p from the lever arms of [Cho2022] Eqs. (3)-(4), resp. the
        printed lateral ``-mu m g`` of Eq. (10)'s y-equation. The defaults are
        the literal reading that reproduces Tables 3-4.
    """

    formulation: str = "newton-euler"
    pa_model: str = "physical"
    pa_lever_arm: float | None = None
    lateral_friction: bool = True
    friction_velocity: float = 1e-4
    travel_in_lever_arms: bool = True
    lateral_mu_mg: bool = True

    def __post_init__(self) -> None:
        check_choice(self.formulation, FORMULATIONS, "formulation")
        check_choice(self.pa_model, PA_MODELS, "pa_model")
        if self.pa_model == "paper" and self.formulation != "cho2022":
            raise StageConfigError(
                "pa_model 'paper' (k4 PA on the moment arm w, Table 9) is a reading of [Cho2022] Eq. (10); "
                f"use formulation 'cho2022', or pa_model 'physical' (got formulation {self.formulation!r})",
                "pa_model",
            )
        if self.pa_lever_arm is not None:
            if self.pa_model != "paper":
                raise StageConfigError(
                    f"a PA lever arm ({self.pa_lever_arm!r} m) is the 'paper' reading; set pa_model 'paper'", "pa_lever_arm"
                )
            if not (isinstance(self.pa_lever_arm, (int, float)) and math.isfinite(self.pa_lever_arm)):
                raise StageConfigError(f"expected a finite lever arm in m, got {self.pa_lever_arm!r}", "pa_lever_arm")
        if not (isinstance(self.friction_velocity, (int, float)) and self.friction_velocity > 0
                and math.isfinite(self.friction_velocity)):
            raise StageConfigError(
                f"expected a positive regularisation velocity in m/s, got {self.friction_velocity!r}", "friction_velocity"
            )

    @classmethod
    def coerce(cls, model: "YawModel | str | None" = None, **changes: Any) -> "YawModel":
        """A :class:`YawModel` from an object, a formulation name or None, with ``changes`` (None ignored).

        ``YawModel.coerce("cho2022", pa_model="paper")`` is
        ``YawModel("cho2022", "paper")``; the string form is accepted at the
        public edge of :mod:`stagelab.lmstage` and converted here, once.
        """
        return _coerce(cls, model, "formulation", FORMULATIONS, changes)

    def lever_arm(self, stage) -> float | None:
        """Moment arm of the rail-offset force [m]: None for the physical lever arm, else the paper's.

        Parameters
        ----------
        stage : LMStage
            The stage (its rails give the rail spacing of the ``"paper"`` reading).
        """
        if self.pa_model == "physical":
            return None
        if self.pa_lever_arm is not None:
            return float(self.pa_lever_arm)
        ys = [float(np.mean([b.y for b in blocks])) for blocks in stage.rails().values()]
        return float(max(ys) - min(ys)) if len(ys) > 1 else stage.platform.width

    def __str__(self) -> str:
        return self.formulation

    def __repr__(self) -> str:
        extra = [f"{f}={getattr(self, f)!r}" for f, d in _MODEL_DEFAULTS.items() if getattr(self, f) != d]
        return f"YawModel({self.formulation!r}" + "".join(", " + e for e in extra) + ")"


@dataclass(frozen=True)
class Numerics:
    """How the yaw model is integrated.

    Parameters
    ----------
    scheme : {"accurate", "cho2022"}
        ``"accurate"``: compiled RK4 (or the exact discretisation of the guide
        dynamics) on a step from the fastest mode, checked by step halving.
        ``"cho2022"``: the integrator that reproduces the settling times of
        [Cho2022] Tables 5 and 8, implicit Euler at :data:`CHO2022_DT` with
        the damping scaled by :data:`CHO2022_DAMPING_SCALE` (docs/errata.md).
    method : {"auto", "exact", "rk4", "implicit-euler"}, optional
        Integrator; None: the scheme's (:meth:`integrator`). ``"cho2022"``
        admits only ``"implicit-euler"``.
    dt : float, optional
        Time step [s] (None: automatic; :data:`CHO2022_DT` for ``"cho2022"``).
    check_convergence : bool
        ``"accurate"``: rerun with half the step and refine while the yaw
        trajectory changes by ``tol`` or more relative to its peak.
    tol : float
        Relative tolerance of that check.
    checks : int
        Largest number of checks.
    """

    scheme: str = "accurate"
    method: str | None = None
    dt: float | None = None
    check_convergence: bool = True
    tol: float = REFINE_TOL
    checks: int = REFINE_CHECKS

    def __post_init__(self) -> None:
        check_choice(self.scheme, NUMERICS, "numerics")
        if self.method is not None:
            allowed = ACCURATE_METHODS if self.scheme == "accurate" else ("implicit-euler",)
            check_choice(self.method, allowed, "method")
        if self.dt is not None and not (isinstance(self.dt, (int, float)) and self.dt > 0 and math.isfinite(self.dt)):
            raise StageConfigError(f"expected a positive time step in s, got {self.dt!r}", "dt")
        if not (isinstance(self.tol, (int, float)) and self.tol > 0):
            raise StageConfigError(f"expected a positive relative tolerance, got {self.tol!r}", "tol")
        if not (isinstance(self.checks, int) and self.checks >= 1):
            raise StageConfigError(f"expected a positive number of checks, got {self.checks!r}", "checks")

    @classmethod
    def coerce(cls, numerics: "Numerics | str | None" = None, **changes: Any) -> "Numerics":
        """A :class:`Numerics` from an object, a scheme name or None, with ``changes`` (None ignored)."""
        return _coerce(cls, numerics, "scheme", NUMERICS, changes)

    @property
    def damping_scale(self) -> float:
        """Factor on the lateral damping in the parameter rows (:data:`CHO2022_DAMPING_SCALE` for ``"cho2022"``)."""
        return CHO2022_DAMPING_SCALE if self.scheme == "cho2022" else 1.0

    @property
    def refines(self) -> bool:
        """Whether runs take the step-halving check (``"accurate"`` with ``check_convergence``)."""
        return self.scheme == "accurate" and self.check_convergence

    def integrator(self, default: str = "rk4") -> str:
        """The integrator of this scheme: ``"implicit-euler"`` for ``"cho2022"``, else ``method`` or ``default``.

        ``default`` is the caller's choice for the accurate scheme: ``"rk4"``
        (the step ladder of ``stagelab yaw``) or ``"auto"`` (the exact
        discretisation where it applies).
        """
        if self.scheme == "cho2022":
            return "implicit-euler"
        return self.method or check_choice(default, ACCURATE_METHODS, "method")

    def __str__(self) -> str:
        return self.scheme

    def __repr__(self) -> str:
        extra = [f"{f}={getattr(self, f)!r}" for f, d in _NUMERICS_DEFAULTS.items() if getattr(self, f) != d]
        return f"Numerics({self.scheme!r}" + "".join(", " + e for e in extra) + ")"


_MODEL_DEFAULTS = {f: getattr(YawModel(), f) for f in ("pa_model", "pa_lever_arm", "lateral_friction", "friction_velocity",
                                                        "travel_in_lever_arms", "lateral_mu_mg")}
_NUMERICS_DEFAULTS = {f: getattr(Numerics(), f) for f in ("method", "dt", "check_convergence", "tol", "checks")}
