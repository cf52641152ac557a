"""Kernel inputs of the yaw model: stages -> named parameter rows, built by :func:`pack` (and, for a chunk of
study points, :func:`stagelab.lmstage.study_rows.pack_study` from one packed row).

The compiled kernels (:mod:`stagelab.lmstage.model`, :mod:`stagelab.lmstage.kernels`)
take two arrays per batch of designs, together a :class:`Packed`:

``params`` : float64, shape (n, P.SIZE)
    The SI numbers of each design at the named indices ``P_*`` (``P.M`` is
    ``P_M``, ...) and, from ``P_BLK0`` on, ``MAX_BLOCKS`` blocks of
    ``B_SIZE`` entries at the offsets ``B_*`` (``BLK.K`` is ``B_K``, ...).
``flags`` : structured, shape (n,), dtype :data:`FLAGS`
    The integer and boolean options of each design, by field name:
    ``formulation`` (:data:`NEWTON_EULER` or :data:`CHO2022`), ``servo``
    (position servo instead of the open-loop drive), ``lateral_friction``,
    ``travel_in_lever_arms``, ``lateral_mu_mg``, ``pa_arm`` (the rail-offset
    force on the moment arm ``P_PAW``) and ``n_blocks``.

The index constants are defined here and nowhere else; code outside the
kernels reads and changes the rows through :meth:`Packed.column` and
:meth:`Packed.block_column`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Sequence

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.lmstage.options import Numerics, YawModel
from stagelab.physics.profiles import Trapezoidal

if TYPE_CHECKING:  # type hints only: params imports MAX_BLOCKS from here
    from stagelab.lmstage.params import LMStage

__all__ = [
    "NEWTON_EULER",
    "CHO2022",
    "MAX_BLOCKS",
    "FLAGS",
    "P",
    "BLK",
    "Packed",
    "pack",
    "inverse_mass",
    "initial_state",
]

#: Formulation codes of the ``formulation`` flag.
NEWTON_EULER = 0
CHO2022 = 1
_FORMULATION_CODES = {"newton-euler": NEWTON_EULER, "cho2022": CHO2022}

#: Largest number of blocks a parameter row can hold.
MAX_BLOCKS = 16

P_M = 0  # total moving mass [kg]
P_IC = 1  # yaw inertia about the centre of mass [kg m^2]
P_XC = 2  # centre of mass, body x [m]
P_YC = 3  # centre of mass, body y [m]
P_D = 4  # drive line, body y [m]
P_MU = 5  # friction coefficient [-]
P_G = 6  # gravity [m/s^2]
P_WB = 7  # servo bandwidth [rad/s]
P_ZETA = 8  # servo damping ratio [-]
P_ACC = 9  # profile acceleration [m/s^2]
P_TACC = 10  # acceleration time [s]
P_TCRUISE = 11  # cruise time [s]
P_TDEC = 12  # deceleration time [s]
P_TDWELL = 13  # dwell time [s]
P_YP0 = 14  # cho2022: initial pole y = centre of stiffness ([Cho2022] Eq. (16)) [m]
P_VS = 15  # friction regularisation velocity [m/s]
P_PAW = 16  # moment arm of the rail-offset force where the pa_arm flag is set [m]
P_MINV = 17  # 9 entries: inverse mass matrix (newton-euler), row major
P_BLK0 = 26  # first block entry
P_SIZE = P_BLK0 + 6 * MAX_BLOCKS

B_X = 0  # body x of the block centre [m]
B_Y = 1  # body y of the block centre (its rail) [m]
B_K = 2  # lateral stiffness [N/m]
B_C = 3  # lateral damping [N s/m]
B_E = 4  # lateral offset of the rail at the block [m]
B_W = 5  # vertical load carried by the block [N]
B_SIZE = 6

#: Integer and boolean options of a design (one record per row).
FLAGS = np.dtype(
    [
        ("formulation", np.int64),
        ("servo", np.bool_),
        ("lateral_friction", np.bool_),
        ("travel_in_lever_arms", np.bool_),
        ("lateral_mu_mg", np.bool_),
        ("pa_arm", np.bool_),
        ("n_blocks", np.int64),
    ]
)


class P:
    """Indices of a parameter row (``P.M`` is ``P_M``, ...; SI units)."""


class BLK:
    """Offsets of one block's entries (block n starts at ``P.BLK0 + BLK.SIZE n``)."""


for _name, _value in list(globals().items()):
    if _name.startswith("P_"):
        setattr(P, _name[2:], _value)
    elif _name.startswith("B_"):
        setattr(BLK, _name[2:], _value)

_COLUMNS = {name.lower(): getattr(P, name) for name in vars(P) if name.isupper() and name not in ("MINV", "BLK0", "SIZE")}
_BLOCK_COLUMNS = {"x": B_X, "y": B_Y, "k": B_K, "c": B_C, "e": B_E, "w": B_W}


class Packed(NamedTuple):
    """Kernel inputs of a batch of designs (module docstring).

    Attributes
    ----------
    params : ndarray, shape (n, P.SIZE)
        SI parameter rows.
    flags : ndarray, shape (n,), dtype FLAGS
        Integer and boolean options per row.
    """

    params: np.ndarray
    flags: np.ndarray

    @property
    def n(self) -> int:
        """Number of designs."""
        return int(self.params.shape[0])

    def take(self, rows) -> "Packed":
        """The designs ``rows`` (index array, slice or boolean mask), as a new contiguous batch."""
        return Packed(np.ascontiguousarray(self.params[rows]), np.ascontiguousarray(self.flags[rows]))

    def copy(self) -> "Packed":
        """A copy whose rows can be changed without touching these."""
        return Packed(self.params.copy(), self.flags.copy())

    def column(self, name: str) -> np.ndarray:
        """View of one named parameter of every row, shape (n,): ``"mu"``, ``"acc"``, ``"tacc"``, ... (``P_*`` in lower case)."""
        if name not in _COLUMNS:
            raise StageConfigError(f"unknown parameter column {name!r}; known: {', '.join(sorted(_COLUMNS))}", "column")
        return self.params[:, _COLUMNS[name]]

    def block_column(self, name: str) -> np.ndarray:
        """View of one block entry of every row, shape (n, MAX_BLOCKS): ``"x"``, ``"y"``, ``"k"``, ``"c"``, ``"e"``, ``"w"``.

        Entries of blocks past a row's ``n_blocks`` are 0.
        """
        if name not in _BLOCK_COLUMNS:
            raise StageConfigError(f"unknown block column {name!r}; known: {', '.join(_BLOCK_COLUMNS)}", "column")
        return self.params[:, P_BLK0:].reshape(self.n, MAX_BLOCKS, B_SIZE)[:, :, _BLOCK_COLUMNS[name]]

    def inverse_mass(self) -> np.ndarray:
        """Inverse mass matrices of the newton-euler formulation, shape (n, 3, 3)."""
        return self.params[:, P_MINV : P_MINV + 9].reshape(self.n, 3, 3)

    def block_used(self) -> np.ndarray:
        """Mask of the blocks each row has, shape (n, MAX_BLOCKS)."""
        return np.arange(MAX_BLOCKS)[None, :] < self.flags["n_blocks"][:, None]

    def is_cho2022(self) -> np.ndarray:
        """Rows of the ``cho2022`` formulation, shape (n,)."""
        return self.flags["formulation"] == CHO2022

    def formulation_rows(self) -> list[tuple[int, "slice | np.ndarray"]]:
        """The rows of each formulation present, ``[(code, rows), ...]``; ``rows`` is ``slice(None)`` for a uniform batch."""
        codes = self.flags["formulation"]
        present = np.unique(codes)
        if present.size == 1:
            return [(int(present[0]), slice(None))]
        return [(int(c), np.flatnonzero(codes == c)) for c in present]

    def open_loop(self) -> bool:
        """Whether every row has the open-loop drive (the ``exact`` method's domain)."""
        return bool(not np.any(self.flags["servo"]))

    @staticmethod
    def concat(parts: Sequence["Packed"]) -> "Packed":
        """One batch of the designs of ``parts``, in order."""
        if not parts:
            raise StageConfigError("no parameter rows to join")
        return Packed(np.concatenate([p.params for p in parts]), np.concatenate([p.flags for p in parts]))


def inverse_mass(m: float, xc, yc, ic: float) -> np.ndarray:
    """Inverse mass matrix of the newton-euler formulation on ``q = (X, Y, theta)`` ([Cho2022] Eq. (1), about O).

    ``M = [[m, 0, m y_c], [0, m, -m x_c], [m y_c, -m x_c, I_c + m (x_c^2 + y_c^2)]]``;
    ``xc``, ``yc`` [m] floats or arrays (then shape (n, 3, 3)), ``m`` [kg], ``ic`` [kg m^2].
    """
    xc, yc = np.broadcast_arrays(np.asarray(xc, dtype=float), np.asarray(yc, dtype=float))
    mm = np.zeros(xc.shape + (3, 3))
    mm[..., 0, 0] = m
    mm[..., 0, 2] = m * yc
    mm[..., 1, 1] = m
    mm[..., 1, 2] = -m * xc
    mm[..., 2, 0] = m * yc
    mm[..., 2, 1] = -m * xc
    mm[..., 2, 2] = ic + m * (xc * xc + yc * yc)
    return np.linalg.inv(mm)


def _row(stage: "LMStage", model: YawModel, scale: float, prof: Trapezoidal, out: np.ndarray, flags) -> None:
    """Fill one parameter row and its flags from ``stage``."""
    m = stage.mass
    xc, yc = stage.platform.centre_of_mass
    ic = stage.platform.inertia
    arm = model.lever_arm(stage)
    out[P_M] = m
    out[P_IC] = ic
    out[P_XC] = xc
    out[P_YC] = yc
    out[P_D] = stage.drive.offset
    out[P_MU] = stage.mu
    out[P_G] = stage.gravity
    out[P_WB] = stage.drive.bandwidth
    out[P_ZETA] = stage.drive.damping_ratio
    out[P_ACC] = prof.acceleration
    out[P_TACC] = prof.t_acc
    out[P_TCRUISE] = prof.t_cruise
    out[P_TDEC] = prof.t_dec
    out[P_TDWELL] = prof.t_dwell
    out[P_YP0] = stage.centre_of_stiffness[1]
    out[P_VS] = model.friction_velocity
    out[P_PAW] = 0.0 if arm is None else float(arm)
    out[P_MINV : P_MINV + 9] = inverse_mass(m, xc, yc, ic).ravel()
    loads = stage.vertical_loads()
    for n, b in enumerate(stage.blocks):
        o = P_BLK0 + B_SIZE * n
        out[o + B_X] = b.x
        out[o + B_Y] = b.y
        out[o + B_K] = b.stiffness
        out[o + B_C] = b.damping * scale
        out[o + B_E] = b.rail_offset
        out[o + B_W] = loads[n]
    flags["formulation"] = _FORMULATION_CODES[model.formulation]
    flags["servo"] = stage.drive.mode != "open-loop"
    flags["lateral_friction"] = model.lateral_friction
    flags["travel_in_lever_arms"] = model.travel_in_lever_arms
    flags["lateral_mu_mg"] = model.lateral_mu_mg
    flags["pa_arm"] = arm is not None
    flags["n_blocks"] = len(stage.blocks)


def pack(
    stages: "LMStage | Sequence[LMStage]",
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
    profile: Trapezoidal | None = None,
) -> Packed:
    """Kernel inputs of one or many stages (the only place rows are built).

    Parameters
    ----------
    stages : LMStage or sequence of LMStage
        The designs (one row each).
    model : YawModel or str, optional
        Equations of motion and parallelism reading (default ``YawModel()``).
    numerics : Numerics or str, optional
        With the ``"cho2022"`` scheme the damping is scaled by
        :data:`~stagelab.lmstage.options.CHO2022_DAMPING_SCALE`.
    profile : Trapezoidal, optional
        Motion profile of every row (default: each stage's).

    Returns
    -------
    Packed
    """
    if not isinstance(stages, (list, tuple)):
        stages = [stages]
    if not stages:
        raise StageConfigError("no stages to pack", "stages")
    model = YawModel.coerce(model)
    scale = Numerics.coerce(numerics).damping_scale
    params = np.zeros((len(stages), P_SIZE))
    flags = np.zeros(len(stages), dtype=FLAGS)
    for i, st in enumerate(stages):
        _row(st, model, scale, profile or st.profile, params[i], flags[i])
    return Packed(params, flags)


def initial_state(inputs: Packed) -> np.ndarray:
    """Initial states of a batch, shape (n, 6): at rest; the ``cho2022`` pole starts at the centre of stiffness."""
    z0 = np.zeros((inputs.n, 6))
    cho = inputs.is_cho2022()
    z0[cho, 2] = inputs.params[cho, P_YP0]
    return z0
