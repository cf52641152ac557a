"""Parameters of a dual-stage platform ([Pechgraber2025] Table 1), read from a stage file.

:class:`DualStage` is a frozen, self-validating dataclass of SI floats built
from a stage document (``kind = "dualstage"``) with :func:`stagelab.dualstage.load`.
:meth:`DualStage.param_vector` gives the float vector in the order of
:data:`PARAM_NAMES` that the generated model code and the compiled kernels
take.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from stagelab.config import Reader
from stagelab.config.spec import ParameterSpec, ParameterTable
from stagelab.errors import StageConfigError
from stagelab.physics.friction import LuGre
from stagelab.dualstage.model._generated import PARAM_NAMES

__all__ = ["DualStage", "PARAM_NAMES", "PARAMETERS", "FRICTION_PARAMETERS", "IDENT_PARAM_NAMES", "FIELD_KEYS",
           "IFM_LAYOUTS"]

#: The physical parameters of a dual-stage stage file ([Pechgraber2025] Table 1): key path, SI unit,
#: admissible range. ``d`` (actuator offset behind the crossbar) may be 0 (actuators on the crossbar
#: line), like the rotational dampings d2, d3; d1 may be negative (Table 1 prints a negative value).
PARAMETERS = ParameterTable([
    ParameterSpec("a", "geometry.a", "m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("b", "geometry.b", "m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("c", "geometry.c", "m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("d", "geometry.d", "m", 0.0, provenance="paper"),
    ParameterSpec("B", "geometry.B", "m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("B_ifm", "interferometers.B_ifm", "m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("H_ifm", "interferometers.H_ifm", "m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("m_p", "platform.m_p", "kg", 0.0, positive=True, provenance="paper"),
    ParameterSpec("x_g", "platform.x_g", "m", provenance="paper"),
    ParameterSpec("y_g", "platform.y_g", "m", provenance="paper"),
    ParameterSpec("z_g", "platform.z_g", "m", provenance="paper"),
    ParameterSpec("J_xx", "platform.J_xx", "kg*m**2", 0.0, positive=True, provenance="paper"),
    ParameterSpec("J_yy", "platform.J_yy", "kg*m**2", 0.0, positive=True, provenance="paper"),
    ParameterSpec("J_zz", "platform.J_zz", "kg*m**2", 0.0, positive=True, provenance="paper"),
    ParameterSpec("m_c", "carts.m_c", "kg", 0.0, positive=True, provenance="paper"),
    ParameterSpec("k1", "flexure.k1", "N/m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("k2", "flexure.k2", "N*m/rad", 0.0, positive=True, provenance="paper"),
    ParameterSpec("k3", "flexure.k3", "N*m/rad", 0.0, positive=True, provenance="paper"),
    ParameterSpec("d1", "flexure.d1", "N*s/m", provenance="paper"),
    ParameterSpec("d2", "flexure.d2", "N*m*s/rad", 0.0, provenance="paper"),
    ParameterSpec("d3", "flexure.d3", "N*m*s/rad", 0.0, provenance="paper"),
    ParameterSpec("k_a", "actuators.k_a", "N/A", 0.0, positive=True, provenance="paper"),
    ParameterSpec("F_max", "actuators.F_max", "N", 0.0, positive=True, provenance="paper"),
    ParameterSpec("pitch", "spindle.pitch", "m", 0.0, positive=True, provenance="paper"),
    ParameterSpec("g", "environment.g", "m/s**2", 0.0, positive=True, default=9.81, provenance="assumed"),
])
#: Cart friction ([Pechgraber2025] Eq. (22) plus the LuGre bristles), validated by :class:`LuGre`.
FRICTION_PARAMETERS = ParameterTable([
    ParameterSpec("r_c", "friction.r_c", "N", provenance="paper"),
    ParameterSpec("r_s", "friction.r_s", "N", provenance="paper"),
    ParameterSpec("r_v", "friction.r_v", "N*s/m", provenance="paper"),
    ParameterSpec("v0", "friction.v0", "m/s", provenance="paper"),
    ParameterSpec("sigma0", "friction.sigma0", "N/m", default=1e6, provenance="assumed"),
    ParameterSpec("sigma1", "friction.sigma1", "N*s/m", default=300.0, provenance="assumed"),
])
#: Parameters fitted by the grey-box identification ([Pechgraber2025] Sec. 4); geometry is fixed from CAD.
IDENT_PARAM_NAMES: tuple[str, ...] = ("m_p", "J_xx", "J_zz", "x_g", "y_g", "z_g", "k1", "k2", "k3", "d1", "d2", "d3")

#: Stage-file key path of every physical field of :class:`DualStage`.
FIELD_KEYS: dict[str, str] = PARAMETERS.keys()
_UNITS: dict[str, str] = PARAMETERS.units()

#: Supported interferometer layouts (body-frame (x, z) of the three beams).
IFM_LAYOUTS = ("pair-plus-upper",)

_TABLES = {
    **{t: keys + (("layout",) if t == "interferometers" else ()) for t, keys in PARAMETERS.tables().items()
       if t != "environment"},
    "friction": FRICTION_PARAMETERS.names,
    "environment": PARAMETERS.tables()["environment"],
}
_TOP = ("kind", "name", "description", "reference", *_TABLES)
#: Tables other parts of stagelab read from the stage file (disturbances, controller, ...); not read here.
_FOREIGN_TABLES = ("controller", "disturbances", "simulation", "sensors", "structural_modes", "identification",
                   "coarse_stage", "trajectory", "notches")


@dataclass(frozen=True)
class DualStage:
    """A dual-stage platform of [Pechgraber2025] (Table 1 symbols, SI units).

    Built by :func:`stagelab.dualstage.load` from a stage file; the symbols,
    units and bounds are those of :data:`PARAMETERS`.

    Attributes
    ----------
    name : str
        Stage name.
    a, b, c, d : float
        Actuator geometry of Eq. (16) [m].
    B : float
        Distance of the flexure mounts / carts [m].
    m_p : float
        Platform mass [kg].
    x_g, y_g, z_g : float
        Centre of mass in the body frame [m].
    J_xx, J_yy, J_zz : float
        Principal inertias at the centre of mass [kg m^2].
    m_c : float
        Mass of each linear cart [kg].
    k1 : float
        Translational flexure stiffness per side [N/m].
    k2, k3 : float
        Rotational flexure stiffnesses per side (psi, theta) [N m/rad].
    d1 : float
        Translational flexure damping [N s/m] (Table 1 prints a negative value).
    d2, d3 : float
        Rotational flexure damping [N m s/rad]; d2 enters as 4 d2/B^2 (Eq. (19)).
    k_a : float
        Actuator force constant [N/A].
    F_max : float
        Actuator force limit [N].
    pitch : float
        Spindle pitch [m].
    friction : LuGre
        Cart friction (Eq. (22) plus LuGre bristles).
    B_ifm, H_ifm : float
        Interferometer beam spacings [m].
    ifm_layout : str
        Interferometer layout (see :data:`IFM_LAYOUTS`).
    g : float
        Gravity [m/s^2].
    description : str
        Free text.
    provenance : mapping
        Field name -> ``paper`` / ``assumed`` / ``calibrated`` / ``identified``, or
        ``override`` for a value changed by a ``dotted.key=VALUE`` override.
    notes : mapping
        Field name -> note from the stage file.
    """

    name: str
    a: float
    b: float
    c: float
    d: float
    B: float
    m_p: float
    x_g: float
    y_g: float
    z_g: float
    J_xx: float
    J_yy: float
    J_zz: float
    m_c: float
    k1: float
    k2: float
    k3: float
    d1: float
    d2: float
    d3: float
    k_a: float
    F_max: float
    pitch: float
    friction: LuGre
    B_ifm: float
    H_ifm: float
    ifm_layout: str = "pair-plus-upper"
    g: float = 9.81
    description: str = ""
    provenance: Mapping[str, str] = field(default_factory=dict, compare=False, hash=False, repr=False)
    notes: Mapping[str, str] = field(default_factory=dict, compare=False, hash=False, repr=False)

    def __post_init__(self) -> None:
        for spec in PARAMETERS:
            value = getattr(self, spec.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise StageConfigError(f"expected a number in {spec.unit}, got {value!r}", spec.key)
            if not math.isfinite(float(value)):
                raise StageConfigError(f"expected a finite number in {spec.unit}, got {value!r}", spec.key)
            object.__setattr__(self, spec.name, float(value))
        for spec in PARAMETERS:
            spec.check(getattr(self, spec.name))
        if not isinstance(self.friction, LuGre):
            raise StageConfigError(f"expected a LuGre parameter set, got {self.friction!r}", "friction")
        if self.a >= self.B:
            raise StageConfigError(
                f"actuators A and C (spacing a = {self.a} m) must lie between the carts (B = {self.B} m)",
                FIELD_KEYS["a"])
        if self.ifm_layout not in IFM_LAYOUTS:
            raise StageConfigError(f"expected one of {', '.join(IFM_LAYOUTS)}, got {self.ifm_layout!r}",
                                   "interferometers.layout")
        # the 3x3 platform mass matrix at rest must be positive definite ([Pechgraber2025] Eq. (23))
        if self.m_p * (self.y_g ** 2 + self.z_g ** 2) + self.J_xx <= 0:  # pragma: no cover - guarded above
            raise StageConfigError("the platform inertia about x is not positive", FIELD_KEYS["J_xx"])
        object.__setattr__(self, "provenance", dict(self.provenance))
        object.__setattr__(self, "notes", dict(self.notes))

    # ------------------------------------------------------------ builders
    @classmethod
    def from_document(cls, doc) -> "DualStage":
        """Build from a :class:`stagelab.config.StageDocument` (validated, errors name the key)."""
        doc.require_kind("dualstage")
        root = Reader(doc.data)
        allowed = set(_TOP) | set(_FOREIGN_TABLES)
        root.check_unknown(allowed)
        for key in ("name", "description", "reference"):  # free text, but text
            root.string(key, "")
        values: dict[str, float] = {}
        provenance: dict[str, str] = {}
        notes: dict[str, str] = {}
        for table, keys in _TABLES.items():
            sub = root.sub(table, default={}) if table == "environment" else root.sub(table)
            sub.check_unknown(keys)
            for key in keys:
                if table == "interferometers" and key == "layout":
                    continue
                if table == "friction":
                    spec = FRICTION_PARAMETERS[key]
                    kwargs = {} if spec.default is None else {"default": spec.default}
                    values[f"friction.{key}"] = sub.quantity(key, spec.unit, **kwargs)
                    fname = f"friction.{key}"
                else:
                    spec = PARAMETERS[key]
                    kwargs = {} if spec.default is None else {"default": spec.default}
                    values[key] = sub.quantity(key, spec.unit, positive=spec.positive,
                                               nonnegative=spec.nonnegative, **kwargs)
                    fname = key
                src = sub.provenance(key)
                if src:
                    provenance[fname] = src
                note = sub.note(key)
                if note:
                    notes[fname] = note
        ifm = root.sub("interferometers")
        layout = ifm.string("layout", default="pair-plus-upper", choices=IFM_LAYOUTS)
        if ifm.provenance("layout"):
            provenance["ifm_layout"] = ifm.provenance("layout")
        if ifm.note("layout"):
            notes["ifm_layout"] = ifm.note("layout")
        fric = LuGre(**{k: values.pop(f"friction.{k}") for k in FRICTION_PARAMETERS.names})
        if "g" not in provenance and not root.sub("environment", default={}).has("g"):
            provenance["g"] = "assumed"
        return cls(
            name=doc.name,
            friction=fric,
            ifm_layout=layout,
            description=str(doc.data.get("description", "")),
            provenance=provenance,
            notes=notes,
            **values,
        )

    def replace(self, **changes) -> "DualStage":
        """A copy with some fields changed (validated again); changed fields lose their provenance tag."""
        def changed(key: str) -> bool:
            return key in changes or key.split(".")[0] in changes

        prov = {k: v for k, v in self.provenance.items() if not changed(k)}
        notes = {k: v for k, v in self.notes.items() if not changed(k)}
        return dataclasses.replace(self, provenance=prov, notes=notes, **changes)

    # ------------------------------------------------------------ views
    def param_vector(self, dtype=float) -> np.ndarray:
        """Parameters in the order of :data:`PARAM_NAMES` (SI), for the generated code and kernels."""
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=dtype)

    def source(self, name: str) -> str:
        """Provenance tag of field ``name`` (``"unknown"`` if the stage file gave none)."""
        return self.provenance.get(name, "unknown")

    def interferometer_beams(self) -> np.ndarray:
        """Body-frame (x, z) of the three interferometer beams [m], shape (3, 2).

        Layout ``pair-plus-upper`` (assumed, the paper gives only B_ifm and H_ifm):
        beam 1 at (+B_ifm/2, 0), beam 2 at (-B_ifm/2, 0), beam 3 at (+B_ifm/2, H_ifm).
        """
        h = self.B_ifm / 2
        return np.array([[h, 0.0], [-h, 0.0], [h, self.H_ifm]])

    def interferometer_matrix(self) -> np.ndarray:
        """Linearised beam readings per reduced coordinate, s = C q_r with q_r = [y1, y2, theta].

        A body point (x, z) moves along y by (y1 + y2)/2 + x (y1 - y2)/B - z theta
        ([Pechgraber2025] Eq. (5) to first order).
        """
        beams = self.interferometer_beams()
        C = np.empty((3, 3))
        for i, (x, z) in enumerate(beams):
            C[i] = [0.5 + x / self.B, 0.5 - x / self.B, -z]
        return C

    @property
    def warnings(self) -> list[str]:
        """Physically suspicious values that are kept on purpose (for reports).

        The statements are computed from this parameter set (stability of the
        stiction model, pitch stiffness against gravity), not copied from Table 1.
        """
        out = []
        k_pitch = 2 * self.k3 - self.m_p * self.g * self.z_g  # K33 of Eq. (25), derived (docs/errata.md)
        if k_pitch <= 0:
            out.append(
                f"theta has no restoring stiffness: 2 k3 = {2 * self.k3:.4g} N m/rad <= m_p g z_g = "
                f"{self.m_p * self.g * self.z_g:.4g} N m/rad (gravity on the raised centre of mass): the pitch "
                "mode diverges without feedback")
        if self.d1 < 0:
            from stagelab.dualstage.model.linear import linear_model  # circular: model.linear builds on DualStage

            if linear_model(self, "stiction").is_stable():
                st = "the stiction model stays stable through its coupling with d2 and d3"
            else:
                st = "the stiction model is UNSTABLE with this parameter set"
            out.append(
                f"flexure.d1 = {self.d1:g} N s/m is negative (as Table 1 prints it): {st}, but the free carts "
                "of the full model (no friction) oscillate with negative damping and are held stable only by "
                "the cart friction")
        return out
