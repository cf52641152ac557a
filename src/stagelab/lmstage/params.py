"""Validated parameters of an LM-guide stage ([Cho2022]) and its stage file.

A stage file (TOML, ``kind = "lmstage"``) is read by
:func:`stagelab.lmstage.load` (:mod:`stagelab.lmstage.stagefile`) into frozen dataclasses holding SI floats:
:class:`LMStage` with a :class:`Platform` (plate plus point masses), its
:class:`Block` s (one per LM block, grouped by rail), friction, drive and
motion profile. Every value is checked before any computation; errors are
:class:`~stagelab.errors.StageConfigError` naming the key path.

Schema (quantities are strings with units or bare SI numbers; any quantity
may carry provenance ``{value = ..., source = "paper"|"assumed"|..., note = ...}``)::

    kind = "lmstage"
    name = "..."
    description = "..."
    gravity = "9.8 m/s^2"              # optional, default 9.8 m/s^2 ([Cho2022])

    [platform]
    length = "0.5 m"                   # along x (travel)
    width = "1.0 m"                    # along y
    mass = "97.5 kg"                   # or areal_density = "195 kg/m^2"
    # centre_of_mass_y = "0.1 m"       # optional: place the CM explicitly (keeps mass and inertia)
    [[platform.point_masses]]          # optional, e.g. balancing weights
    name = "balancing weight"
    mass = "17.8 kg"
    x = "0 m"
    y = "0.3 m"
    [[platform.points]]                # optional named points (probe, camera, tool) for the Abbe error
    name = "probe"
    x = "0.1 m"
    y = "-0.2 m"

    [drive]
    offset = "0.4 m"                   # drive line y = d; or fo = 0.8 (d = FO w/2, Eq. 13)
    mode = "open-loop"                 # F = m a_ref(t) ([Cho2022]); or "servo"
    # bandwidth = "30 Hz"              # servo only: closed-loop bandwidth f_b (omega_b = 2 pi f_b)
    # damping_ratio = 0.7              # servo only

    [friction]
    mu = 0.02

    [profile]                          # trapezoidal
    acceleration = "9.8 m/s^2"
    t_acc = "0.1 s"
    t_cruise = "0.1 s"
    t_dec = "0.1 s"
    t_dwell = "0 s"

    [[rails]]                          # any number of rails, any number of blocks
    name = "rail 1"
    y = "0.5 m"                        # lateral position of the rail
    guide = "HSR20"                    # catalogue model, or stiffness = "250 kN/mm"
    damping = "10 N*s/mm"
    parallelism = "0 um"               # lateral offset of the rail at its last block (Fig. 15)
    # simply_supported = true          # zero lateral stiffness and damping
    [[rails.blocks]]
    name = "1"
    x = "-0.25 m"                      # each block may override guide/stiffness/damping/simply_supported

    [design]                           # optional: read by stagelab.lmstage.design (stagelab design)
    [repeatability]                    # optional: read by stagelab.lmstage.repeatability

The study tables (:data:`STUDY_TABLES`) belong to the design studies, whose
modules validate them; the yaw model does not use them. :func:`stagelab.lmstage.stagefile.read_lmstage`
checks that each is a table and passes it through unchanged on
:attr:`LMStage.study_tables` (so that a stage file written by ``stagelab
design`` is read by ``stagelab yaw``); any other unknown top-level key is an error.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.lmstage.pack import MAX_BLOCKS
from stagelab.physics.guides import centre_of_stiffness, ratio_from_cs
from stagelab.physics.profiles import G_CHO2022, Trapezoidal

__all__ = [
    "PointMass",
    "NamedPoint",
    "Platform",
    "Block",
    "Drive",
    "LMStage",
    "STUDY_TABLES",
    "MU_MAX",
]

#: Largest friction coefficient of a guide [-]: rolling guides have about 0.002-0.02, dry sliding pairs
#: stay below 1; a larger value can only be a mistake (and its regularised stiction needs ever smaller steps).
MU_MAX = 1.0

#: Top-level tables of a stage file that belong to the design studies
#: (:mod:`stagelab.lmstage.design`, :mod:`stagelab.lmstage.repeatability`):
#: passed through on :attr:`LMStage.study_tables`, not used by the yaw model.
STUDY_TABLES = ("design", "repeatability")


def _check_finite(obj, names: Sequence[str], prefix: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise StageConfigError(f"expected a finite number, got {v!r}", f"{prefix}.{name}" if prefix else name)


@dataclass(frozen=True)
class PointMass:
    """A lumped mass on the platform (balancing weight, payload).

    Parameters
    ----------
    name : str
        Label.
    mass : float
        Mass [kg].
    x, y : float
        Position relative to the platform's geometric centre [m].
    """

    name: str
    mass: float
    x: float
    y: float

    def __post_init__(self) -> None:
        _check_finite(self, ("mass", "x", "y"), f"platform.point_masses[{self.name}]")
        if self.mass < 0:
            raise StageConfigError(f"expected a non-negative mass in kg, got {self.mass!r}", f"platform.point_masses[{self.name}].mass")


@dataclass(frozen=True)
class NamedPoint:
    """A named point of the platform (probe, camera, tool centre) where position errors are read.

    Parameters
    ----------
    name : str
        Label, used by :func:`stagelab.lmstage.metrics.abbe_error`.
    x, y : float
        Position relative to the platform's geometric centre [m].
    """

    name: str
    x: float
    y: float

    def __post_init__(self) -> None:
        _check_finite(self, ("x", "y"), f"platform.points[{self.name}]")


@dataclass(frozen=True)
class Platform:
    """Rigid rectangular plate plus point masses.

    Parameters
    ----------
    length : float
        Length along the travel x [m].
    width : float
        Width along y [m].
    mass : float
        Mass of the uniform plate [kg].
    point_masses : tuple of PointMass
        Extra masses.
    centre_of_mass_y : float or None
        If given, the centre of mass is placed at this y [m] keeping the total
        mass and the centroidal inertia (used for the CM study of [Cho2022] Table 7).
    points : tuple of NamedPoint
        Named points (no mass) where position errors are read (Abbe error).
    """

    length: float
    width: float
    mass: float
    point_masses: tuple[PointMass, ...] = ()
    centre_of_mass_y: float | None = None
    points: tuple[NamedPoint, ...] = ()

    def __post_init__(self) -> None:
        _check_finite(self, ("length", "width", "mass"), "platform")
        for name in ("length", "width", "mass"):
            if not getattr(self, name) > 0:
                raise StageConfigError(f"expected a positive value, got {getattr(self, name)!r}", f"platform.{name}")
        for pt in self.points:
            if abs(pt.x) > self.length / 2 * (1 + 1e-12) or abs(pt.y) > self.width / 2 * (1 + 1e-12):
                raise StageConfigError(
                    f"({pt.x:g}, {pt.y:g}) m lies outside the platform ({self.length:g} m x {self.width:g} m)",
                    f"platform.points[{pt.name}]",
                )
        if self.centre_of_mass_y is not None:
            if not math.isfinite(self.centre_of_mass_y) or abs(self.centre_of_mass_y) > self.width / 2:
                raise StageConfigError(
                    f"centre of mass y = {self.centre_of_mass_y!r} m lies outside the platform (width {self.width} m)",
                    "platform.centre_of_mass_y",
                )

    @property
    def total_mass(self) -> float:
        """Plate plus point masses [kg]."""
        return self.mass + sum(p.mass for p in self.point_masses)

    @property
    def centre_of_mass(self) -> tuple[float, float]:
        """Centre of mass (x_c, y_c) relative to the geometric centre [m], [Cho2022] Eq. (15)."""
        m = self.total_mass
        xc = sum(p.mass * p.x for p in self.point_masses) / m
        yc = sum(p.mass * p.y for p in self.point_masses) / m
        if self.centre_of_mass_y is not None:
            yc = self.centre_of_mass_y
        return xc, yc

    @property
    def inertia(self) -> float:
        """Yaw moment of inertia about the centre of mass [kg m^2].

        The integral term of [Cho2022] Eq. (2) (the pole term is added by the
        ``cho2022`` formulation): uniform plate ``m (l^2 + w^2) / 12`` plus the point masses, by the
        parallel-axis theorem, about the mass-weighted centre (the explicit
        ``centre_of_mass_y`` does not change it).
        """
        m = self.total_mass
        xc = sum(p.mass * p.x for p in self.point_masses) / m
        yc = sum(p.mass * p.y for p in self.point_masses) / m
        inertia = self.mass * (self.length**2 + self.width**2) / 12.0 + self.mass * (xc**2 + yc**2)
        for p in self.point_masses:
            inertia += p.mass * ((p.x - xc) ** 2 + (p.y - yc) ** 2)
        return inertia


@dataclass(frozen=True)
class Block:
    """One LM block: a lateral spring and damper to its rail.

    Stiffness and damping act laterally (along y) at the block centre; the
    vertical stiffness only shares the platform weight between blocks.

    Parameters
    ----------
    name : str
        Label (``"1"`` ... ``"4"`` for the paper's blocks).
    rail : str
        Name of its rail.
    x, y : float
        Block centre relative to the platform's geometric centre [m].
    stiffness : float
        Lateral (horizontal) stiffness [N/m]; 0 if simply supported.
    damping : float
        Lateral damping [N s/m]; 0 if simply supported.
    vertical_stiffness : float
        Vertical stiffness [N/m] (shares the weight between blocks).
    rail_offset : float
        Lateral offset of the rail at this block [m] (parallelism error).
    guide : str or None
        Catalogue model the stiffness came from.
    simply_supported : bool
        Vertical support only, no lateral constraint ([Cho2022] Fig. 22).
    """

    name: str
    rail: str
    x: float
    y: float
    stiffness: float
    damping: float
    vertical_stiffness: float
    rail_offset: float = 0.0
    guide: str | None = None
    simply_supported: bool = False

    def __post_init__(self) -> None:
        key = f"blocks[{self.name}]"
        _check_finite(self, ("x", "y", "stiffness", "damping", "vertical_stiffness", "rail_offset"), key)
        for name in ("stiffness", "damping"):
            if getattr(self, name) < 0:
                raise StageConfigError(f"expected a non-negative value, got {getattr(self, name)!r}", f"{key}.{name}")
        if not self.vertical_stiffness > 0:
            raise StageConfigError(f"expected a positive vertical stiffness, got {self.vertical_stiffness!r}", f"{key}.vertical_stiffness")
        if abs(self.rail_offset) > 0.01:
            raise StageConfigError(
                f"rail offset {self.rail_offset:g} m is not a parallelism error (expected |PA| <= 10 mm)", f"{key}.rail_offset"
            )


@dataclass(frozen=True)
class Drive:
    """Drive force on the drive line.

    Parameters
    ----------
    offset : float
        Lateral position d of the drive line relative to the geometric centre [m].
    mode : str
        ``"open-loop"``: ``F = m a_ref(t)`` (the force that reproduces [Cho2022]
        Tables 3-4); ``"servo"``: acceleration feed-forward plus PD position
        feedback at the drive line with closed-loop bandwidth ``bandwidth``.
    bandwidth : float
        Servo bandwidth [rad/s] (servo only).
    damping_ratio : float
        Servo damping ratio [-] (servo only).
    """

    offset: float
    mode: str = "open-loop"
    bandwidth: float = 2 * math.pi * 30.0
    damping_ratio: float = 0.7

    def __post_init__(self) -> None:
        _check_finite(self, ("offset", "bandwidth", "damping_ratio"), "drive")
        if self.mode not in ("open-loop", "servo"):
            raise StageConfigError(f"expected 'open-loop' or 'servo', got {self.mode!r}", "drive.mode")
        if not self.bandwidth > 0:
            raise StageConfigError(f"expected a positive bandwidth, got {self.bandwidth!r}", "drive.bandwidth")
        if not self.damping_ratio > 0:
            raise StageConfigError(f"expected a positive damping ratio, got {self.damping_ratio!r}", "drive.damping_ratio")


@dataclass(frozen=True)
class LMStage:
    """An offset-driven platform on LM-guide blocks ([Cho2022] Fig. 2).

    Built from a stage file by :func:`stagelab.lmstage.load`; every quantity is
    in SI units and is validated once, when the stage is built.

    Parameters
    ----------
    name : str
        Stage name.
    platform : Platform
        Mass properties.
    blocks : tuple of Block
        The blocks (at least two, not all on one line parallel to y).
    drive : Drive
        Drive line and mode.
    mu : float
        Friction coefficient of the blocks [-].
    profile : Trapezoidal
        Motion profile.
    gravity : float
        Gravity [m/s^2].
    description : str
        Free text.
    provenance : dict
        ``{key path: source tag}`` of the quantities that had one in the file.
    study_tables : mapping
        The stage file's :data:`STUDY_TABLES` (``[design]``, ``[repeatability]``)
        as read, ``{table name: dict}``; only the tables the file has. Their
        schema belongs to the design studies; the yaw model does not use them.
        Not part of the stage's equality or repr.
    """

    name: str
    platform: Platform
    blocks: tuple[Block, ...]
    drive: Drive
    mu: float = 0.02
    profile: Trapezoidal = field(default_factory=Trapezoidal)
    gravity: float = G_CHO2022
    description: str = ""
    provenance: dict = field(default_factory=dict, compare=False, hash=False)
    study_tables: Mapping[str, Mapping] = field(default_factory=dict, compare=False, hash=False, repr=False)

    def __post_init__(self) -> None:
        _check_finite(self, ("mu", "gravity"), "")
        unknown = sorted(set(self.study_tables) - set(STUDY_TABLES))
        if unknown:
            raise StageConfigError(f"unknown study table(s) {unknown}; expected any of {', '.join(STUDY_TABLES)}", unknown[0])
        if not 0 <= self.mu <= MU_MAX:
            raise StageConfigError(f"expected a friction coefficient in [0, {MU_MAX:g}], got {self.mu!r}", "friction.mu")
        if not self.gravity > 0:
            raise StageConfigError(f"expected a positive gravity, got {self.gravity!r}", "gravity")
        if len(self.blocks) < 1:
            raise StageConfigError("a stage needs at least one block", "rails")
        if len(self.blocks) > MAX_BLOCKS:
            raise StageConfigError(f"at most {MAX_BLOCKS} blocks are supported, got {len(self.blocks)}", "rails")
        half_l, half_w = self.platform.length / 2, self.platform.width / 2
        for b in self.blocks:
            if abs(b.x) > half_l * (1 + 1e-12):
                raise StageConfigError(
                    f"x = {b.x:g} m lies outside the platform (length {self.platform.length:g} m, |x| <= {half_l:g} m)",
                    f"blocks[{b.name}].x",
                )
            if abs(b.y) > half_w * (1 + 1e-12):
                raise StageConfigError(
                    f"y = {b.y:g} m lies outside the platform (width {self.platform.width:g} m, |y| <= {half_w:g} m)",
                    f"blocks[{b.name}].y",
                )
        if abs(self.drive.offset) > half_w * (1 + 1e-12):
            raise StageConfigError(
                f"offset = {self.drive.offset:g} m lies outside the platform (|d| <= {half_w:g} m)", "drive.offset"
            )
        ks = sum(b.stiffness * b.x * b.x for b in self.blocks)
        if not ks > 0:
            raise StageConfigError("the blocks give no yaw stiffness (sum k_n x_n^2 = 0)", "rails")

    # -- derived quantities -------------------------------------------------
    @property
    def mass(self) -> float:
        """Total moving mass [kg]."""
        return self.platform.total_mass

    @property
    def fo(self) -> float:
        """Normalised force offset FO = d / (w/2), [Cho2022] Eq. (13) (fraction)."""
        return self.drive.offset / (self.platform.width / 2)

    @property
    def cm(self) -> float:
        """Normalised centre of mass CM = y_c / (w/2), [Cho2022] Eq. (17) (fraction)."""
        return self.platform.centre_of_mass[1] / (self.platform.width / 2)

    @property
    def centre_of_stiffness(self) -> tuple[float, float]:
        """Centre of stiffness of the blocks [m], [Cho2022] Eq. (16)."""
        return centre_of_stiffness([b.x for b in self.blocks], [b.y for b in self.blocks], [b.stiffness for b in self.blocks])

    @property
    def cs(self) -> float:
        """Normalised centre of stiffness CS = y_s / (w/2), [Cho2022] Eq. (18) (fraction)."""
        return self.centre_of_stiffness[1] / (self.platform.width / 2)

    @property
    def yaw_stiffness(self) -> float:
        """Yaw stiffness about the origin ``sum k_n x_n^2`` [N m/rad]."""
        return float(sum(b.stiffness * b.x * b.x for b in self.blocks))

    def rails(self) -> dict[str, list[Block]]:
        """Blocks grouped by rail, in file order."""
        out: dict[str, list[Block]] = {}
        for b in self.blocks:
            out.setdefault(b.rail, []).append(b)
        return out

    def vertical_loads(self, centre_of_mass_y: np.ndarray | None = None) -> np.ndarray:
        """Share of the weight carried by each block [N], shape (n_blocks,).

        Rigid platform on vertical springs: the plane ``u(x, y) = a + b x + c y``
        of vertical deflection that balances the weight and its moments about
        x and y; ``W_n = kv_n u(x_n, y_n)`` (least squares if the blocks are collinear).
        Given ``centre_of_mass_y`` (shape (n,) [m]), the loads with the centre of
        mass moved to each of those y (as ``with_study(cm=...)`` does), shape (n, n_blocks).
        """
        m = self.mass
        xc, yc = self.platform.centre_of_mass
        kv = np.array([b.vertical_stiffness for b in self.blocks])
        x = np.array([b.x for b in self.blocks])
        y = np.array([b.y for b in self.blocks])
        basis = np.stack([np.ones_like(x), x, y], axis=1)
        A = (basis * kv[:, None]).T @ basis
        if centre_of_mass_y is None:
            rhs = m * self.gravity * np.array([1.0, xc, yc])
            return kv * (basis @ np.linalg.lstsq(A, rhs, rcond=None)[0])
        ys = np.asarray(centre_of_mass_y, dtype=float)
        rhs = m * self.gravity * np.stack([np.ones_like(ys), np.full_like(ys, xc), ys])
        coef = np.linalg.lstsq(A, rhs, rcond=None)[0]  # one column per centre of mass
        return np.stack([kv * (basis @ coef[:, i]) for i in range(ys.size)]) if ys.size else np.zeros((0, kv.size))

    # -- modified copies ----------------------------------------------------
    def replace(self, **changes) -> "LMStage":
        """A copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_study(
        self,
        fo: float | None = None,
        cm: float | None = None,
        cs: float | None = None,
        pa: float | None = None,
        mu: float | None = None,
        damping: float | None = None,
    ) -> "LMStage":
        """Map the normalised study parameters of [Cho2022] onto this stage.

        Parameters
        ----------
        fo : float, optional
            Force offset FO (fraction, Eq. 13): drive line at ``d = FO w/2``.
        cm : float, optional
            Centre of mass CM (fraction, Eq. 17): the centre of mass is moved to
            ``y_c = CM w/2`` keeping mass and centroidal inertia.
        cs : float, optional
            Centre of stiffness CS (fraction, Eq. 18): the blocks of the rail with
            the lower y get ``k = r k_1`` with ``r = (1 - CS)/(1 + CS)`` where
            ``k_1`` is the stiffness of the upper rail's blocks (Table 6; r = 0
            makes them simply supported). Needs exactly two rails.
        pa : float, optional
            Parallelism error PA [m]: the lower rail is offset by ``-PA`` at its
            block of largest x (block 4) and by 0 at its other blocks (Fig. 15).
        mu : float, optional
            Friction coefficient [-].
        damping : float, optional
            Lateral damping of every block with a lateral spring [N s/m].

        Returns
        -------
        LMStage
        """
        check_study(fo, cm, cs, pa, mu, damping)
        st = self
        w2 = self.platform.width / 2
        if fo is not None:
            st = st.replace(drive=dataclasses.replace(st.drive, offset=float(fo) * w2))
        if cm is not None:
            st = st.replace(platform=dataclasses.replace(st.platform, centre_of_mass_y=float(cm) * w2))
        if mu is not None:
            st = st.replace(mu=float(mu))
        if cs is not None or pa is not None:
            upper, lower = st.study_rails()
            new = {b.name: b for b in st.blocks}
            if cs is not None:
                k, r = cs_stiffness(upper, float(cs))
                for b in lower:
                    new[b.name] = dataclasses.replace(
                        b, stiffness=k, damping=cs_damping(b, upper) if r > 0 else 0.0, simply_supported=r == 0.0,
                        guide=None,
                    )
            if pa is not None:
                for b, frac in zip(lower, pa_fractions(lower)):
                    new[b.name] = dataclasses.replace(new[b.name], rail_offset=-float(pa) * frac)
            st = st.replace(blocks=tuple(new[b.name] for b in st.blocks))
        if damping is not None:
            st = st.replace(
                blocks=tuple(dataclasses.replace(b, damping=float(damping)) if b.stiffness > 0 else b for b in st.blocks)
            )
        return st

    def study_rails(self) -> tuple[list[Block], list[Block]]:
        """The (upper, lower) rails of the CS and PA studies, by mean block y; the stage must have exactly two rails."""
        rails = self.rails()
        if len(rails) != 2:
            raise StageConfigError(f"CS and PA need exactly two rails, the stage has {len(rails)}", "rails")
        ba, bb = rails.values()
        return (ba, bb) if np.mean([b.y for b in ba]) > np.mean([b.y for b in bb]) else (bb, ba)


def cs_stiffness(upper: Sequence[Block], cs):
    """Stiffness of the lower rail's blocks for the centre of stiffness ``cs`` and the ratio r (Table 6) [N/m, -].

    ``k = r k_1`` with ``r = (1 - CS)/(1 + CS)`` and ``k_1`` the mean stiffness of
    the ``upper`` rail's blocks; ``cs`` a float or an array of them.
    """
    k1 = float(np.mean([b.stiffness for b in upper]))
    r = ratio_from_cs(cs)
    return r * k1, r


def cs_damping(block: Block, upper: Sequence[Block]) -> float:
    """Damping a lower-rail ``block`` keeps in the CS study when r > 0 [N s/m]: its own, or the upper rail's if it had no spring."""
    return block.damping if block.stiffness > 0 else upper[0].damping


def pa_fractions(lower: Sequence[Block]) -> list[float]:
    """Share of PA by which each block of the ``lower`` rail is offset: 0 at its smallest x, 1 at its largest (Fig. 15)."""
    xs = [b.x for b in lower]
    xmin, xmax = min(xs), max(xs)
    return [(b.x - xmin) / (xmax - xmin) if xmax > xmin else 1.0 for b in lower]


def check_study(fo, cm, cs, pa, mu, damping) -> None:
    """Validate the study parameters of :meth:`LMStage.with_study` before any change.

    Errors name the parameter (``fo``, ``cm``, ...), the value received and the
    range expected; the CLI shows them as ``--fo`` etc. Each argument is a
    float or None (not given).
    """

    def bad(value) -> bool:
        try:
            return not math.isfinite(float(value))
        except (TypeError, ValueError):
            return True

    checks = (
        ("fo", fo, lambda v: -1.0 <= v <= 1.0,
         "a force offset FO as a fraction in [-1, 1] (0.8 = 80 %, Eq. 13: the drive line lies on the platform)"),
        ("cm", cm, lambda v: -1.0 <= v <= 1.0,
         "a centre of mass CM as a fraction in [-1, 1] (0.8 = 80 %, Eq. 17: the centre of mass lies on the platform)"),
        ("cs", cs, lambda v: -1.0 < v <= 1.0,
         "a centre of stiffness CS as a fraction in (-1, 1] (0.8 = 80 %, Eq. 18; CS = 1 is k3 = k4 = 0)"),
        ("pa", pa, lambda v: abs(v) <= 0.01, "a parallelism error PA in m with |PA| <= 10 mm"),
        ("mu", mu, lambda v: 0.0 <= v <= MU_MAX, f"a friction coefficient in [0, {MU_MAX:g}]"),
        ("damping", damping, lambda v: v >= 0.0, "a non-negative lateral damping in N s/m"),
    )
    for key, value, ok, expected in checks:
        if value is None:
            continue
        if bad(value) or not ok(float(value)):
            try:
                shown = f"{float(value):g}"
            except (TypeError, ValueError):
                shown = repr(value)
            raise StageConfigError(f"expected {expected}, got {shown}", key)
