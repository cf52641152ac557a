"""Controller files: the position controller of [Pechgraber2025] Fig. 7 as data.

A ``[controller]`` table, in a stage file or in a TOML file of its own, holds
everything the controller of Secs. 5.2-5.3 needs::

    [controller]
    name = "table1"
    fs = {value = "10 kHz", source = "paper"}           # sample rate of the discrete controller
    crossfade_T = {value = "1 s", source = "paper"}      # T of the cross-fade, Eq. (28)

    [controller.decoupling]
    rule = "modal"        # U from Eq. (26) of the design plant; or "matrices" (given below)
    # stage = "pechgraber2025"   # the design plant (default: the stage file holding this table)
    # cart_mass = false          # sliding model with the cart masses

    [controller.coarse]
    kp = {value = "1350 rev/(s*m)", source = "paper"}   # P_cp on the gap
    feedforward = 1.0                                   # gain on the Eq. (30) spindle feed-forward

    [controller.notches]                                # Eq. (32), shared by the channels
    f0 = ["245 Hz", "325 Hz"]
    D = [0.006, 0.01]
    xi = [0.25, 0.13]

    [controller.yaw]                                    # Eq. (31), one table per channel
    kp = "5.6e4 1/s**2"
    kI = "1.76e6 1/s**3"
    kd = "445 1/s"
    Tt = "0.497 ms"
    # [controller.yaw.notches] replaces the shared notches for this channel

With ``rule = "matrices"`` the transforms are given per regime,
``[controller.decoupling.stiction]`` / ``[controller.decoupling.sliding]`` with
``U_inv`` (``nu = U^-1 q_r``, 3x3) and ``force`` (``f_r^e = W_r^-1 U^-T f_dec``,
3x3) in SI units. The PID gains are per unit modal mass (``U^T M_r U = I``).
Any value may carry provenance (``{value = ..., source = ..., note = ...}``).

:func:`read_controller` reads a file (or a stage document) into a frozen
:class:`ControllerSpec`; :func:`controller_table` and :func:`write_controller`
write one back (numbers in shortest round-trip form, so a written file loads
back identically).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from stagelab.config import Reader, StageDocument, bundled_stages, load_stage
from stagelab.config.files import missing_file, read_text_file
from stagelab.config.toml_writer import dumps, quantity, tagged
from stagelab.control import PID, Controller, Notch
from stagelab.dualstage.control.modal import MODE_NAMES, ModalDecoupling, modal_decoupling
from stagelab.dualstage.loader import load
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.params import DualStage
from stagelab.errors import StageConfigError
from stagelab.fileio import atomic_write_text

__all__ = ["REGIME_NAMES", "DEFAULT_CONTROLLER_STAGE", "Decoupling", "ControllerSpec", "read_controller",
           "stage_controller", "resolve_controller", "controller_label", "controller_table", "write_controller"]

#: Friction regimes a controller carries transforms for.
REGIME_NAMES = ("stiction", "sliding")

#: The stage whose controller a stage file without a ``[controller]`` table gets.
DEFAULT_CONTROLLER_STAGE = "pechgraber2025"

_ROOT_KEYS = ("name", "description", "reference", "fs", "crossfade_T", "decoupling", "coarse", "notches",
              *MODE_NAMES)
#: PID keys of a channel table, their units and the :class:`~stagelab.control.PID` field.
_PID_KEYS = {"kp": ("1/s**2", "kp"), "kI": ("1/s**3", "ki"), "kd": ("1/s", "kd"), "Tt": ("s", "tf")}
_NOTCH_KEYS = ("f0", "D", "xi")


def _matrix(value, key: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise StageConfigError(f"expected a 3x3 matrix of numbers, received {value!r}", key) from None
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise StageConfigError(f"expected a finite 3x3 matrix (list of 3 rows of 3 numbers), received {value!r}", key)
    if abs(np.linalg.det(a)) < 1e-300 or np.linalg.cond(a) > 1e12:
        raise StageConfigError(f"expected an invertible 3x3 matrix, received {value!r}", key)
    return a


@dataclass(frozen=True, eq=False)
class Decoupling:
    """Where the controller's transforms ``U^-1`` and ``W_r^-1 U^-T`` of both regimes come from.

    Parameters
    ----------
    rule : {"modal", "matrices"}
        ``"modal"``: Eqs. (26)-(27) on the linear models of ``design``;
        ``"matrices"``: the given ``matrices``.
    design : DualStage or None
        Design plant (``rule="modal"``).
    cart_mass : bool
        Sliding model with the cart masses (``rule="modal"``).
    stage : str or None
        How the file names the design plant (bundled name or path), written back.
    matrices : mapping
        ``{regime: (U_inv, force)}`` (``rule="matrices"``), 3x3 arrays [SI].
    note : str
        Free text.
    """

    rule: str
    design: DualStage | None = None
    cart_mass: bool = False
    stage: str | None = None
    matrices: Mapping[str, tuple] = field(default_factory=dict)
    note: str = ""

    def __post_init__(self) -> None:
        if self.rule not in ("modal", "matrices"):
            raise StageConfigError(f"expected rule 'modal' or 'matrices', received {self.rule!r}",
                                   "controller.decoupling.rule")
        if self.rule == "modal" and not isinstance(self.design, DualStage):
            raise StageConfigError("rule 'modal' needs the design stage (controller.decoupling.stage)",
                                   "controller.decoupling.stage")
        if self.rule == "matrices":
            if set(self.matrices) != set(REGIME_NAMES):
                raise StageConfigError(f"expected transforms for {', '.join(REGIME_NAMES)}, received "
                                       f"{sorted(self.matrices)}", "controller.decoupling")
            mats = {reg: tuple(_matrix(m, f"controller.decoupling.{reg}.{k}") for m, k in
                               zip(self.matrices[reg], ("U_inv", "force"))) for reg in REGIME_NAMES}
            object.__setattr__(self, "matrices", mats)

    def modal(self) -> dict[str, ModalDecoupling] | None:
        """The design plant's modal decoupling per regime (``rule="modal"``), else None."""
        if self.rule != "modal":
            return None
        return {"stiction": modal_decoupling(linear_model(self.design, "stiction")),
                "sliding": modal_decoupling(linear_model(self.design, "sliding", cart_mass=self.cart_mass))}

    def transforms(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{regime: (U_inv, force)}``: ``nu = U_inv q_r``, ``f_r^e = force f_dec``."""
        md = self.modal()
        if md is None:
            return dict(self.matrices)
        return {reg: (m.U_inv, m.force_transform) for reg, m in md.items()}


@dataclass(frozen=True, eq=False)
class ControllerSpec:
    """A dual-stage position controller as a controller file states it (Fig. 7, Eqs. (27)-(33)).

    Parameters
    ----------
    channels : tuple of 3 Controller
        PID (Eq. (31)) and notches (Eq. (32)) of the yaw, pitch and translation channels.
    fs : float
        Sample rate of the discrete controller [Hz].
    crossfade_T : float
        Cross-fade time ``T`` of Eq. (28) [s].
    coarse_kp : float
        Coarse-stage P gain ``P_cp`` on the gap [rev/(s m)].
    feedforward : float
        Gain on the Eq. (30) spindle feed-forward [-] (1: Eq. (30), 0: none).
    decoupling : Decoupling
        The transforms' rule or values.
    name, description, reference : str
        Free text.
    provenance, notes : mapping
        Dotted key (``"yaw.kp"``, ``"notches.f0"``, ``"coarse.kp"``) -> source tag / note.
    """

    channels: tuple
    fs: float
    crossfade_T: float
    coarse_kp: float
    feedforward: float
    decoupling: Decoupling
    name: str = ""
    description: str = ""
    reference: str = ""
    provenance: Mapping[str, str] = field(default_factory=dict)
    notes: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        chans = tuple(self.channels)
        if len(chans) != 3 or not all(isinstance(c, Controller) for c in chans):
            raise StageConfigError(f"expected 3 Controller objects ({', '.join(MODE_NAMES)}), received {chans!r}",
                                   "controller")
        object.__setattr__(self, "channels", chans)
        for key, lo in (("fs", 0.0), ("crossfade_T", 0.0), ("coarse_kp", 0.0), ("feedforward", None)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
                    lo is not None and not v > lo):
                what = "a finite number" if lo is None else "a positive number"
                raise StageConfigError(f"expected {what}, received {v!r}", f"controller.{_FILE_KEY[key]}")
            object.__setattr__(self, key, float(v))
        if not isinstance(self.decoupling, Decoupling):
            raise StageConfigError(f"expected a Decoupling, received {self.decoupling!r}", "controller.decoupling")
        object.__setattr__(self, "provenance", dict(self.provenance))
        object.__setattr__(self, "notes", dict(self.notes))

    @property
    def channel_names(self) -> tuple:
        """Channel names (yaw, pitch, translation)."""
        return MODE_NAMES

    def channel(self, name: str) -> Controller:
        """The controller of channel ``name`` (yaw, pitch or translation)."""
        if name not in MODE_NAMES:
            raise StageConfigError(f"expected a channel {', '.join(MODE_NAMES)}, received {name!r}", "channel")
        return self.channels[MODE_NAMES.index(name)]

    def with_channels(self, channels, **changes) -> "ControllerSpec":
        """A copy with other channel controllers (and other fields in ``changes``); their provenance is dropped."""
        keep = {k: v for k, v in self.provenance.items() if k.split(".")[0] not in (*MODE_NAMES, "notches")}
        notes = {k: v for k, v in self.notes.items() if k.split(".")[0] not in (*MODE_NAMES, "notches")}
        return replace(self, channels=tuple(channels), provenance={**keep, **changes.pop("provenance", {})},
                       notes={**notes, **changes.pop("notes", {})}, **changes)

    def with_design(self, stage: DualStage) -> "ControllerSpec":
        """The same gains decoupled on another design plant (rule ``modal``)."""
        dec = Decoupling("modal", design=stage, cart_mass=self.decoupling.cart_mass, note=self.decoupling.note)
        return replace(self, decoupling=dec)


_FILE_KEY = {"fs": "fs", "crossfade_T": "crossfade_T", "coarse_kp": "coarse.kp", "feedforward": "coarse.feedforward"}


# ------------------------------------------------------------------ reading
def _tags(r: Reader, key: str, name: str, prov: dict, notes: dict) -> None:
    if r.provenance(key):
        prov[name] = r.provenance(key)
    if r.note(key):
        notes[name] = r.note(key)


def _read_notches(r: Reader, prefix: str, prov: dict, notes: dict) -> tuple[Notch, ...]:
    r.check_unknown(_NOTCH_KEYS)
    cols = {"f0": r.quantities("f0", "Hz")}
    n = len(cols["f0"])
    cols["D"] = r.quantities("D", "1", length=n)
    cols["xi"] = r.quantities("xi", "1", length=n)
    for k in _NOTCH_KEYS:
        _tags(r, k, f"{prefix}.{k}", prov, notes)
    out = []
    for i, (f0, d, xi) in enumerate(zip(cols["f0"], cols["D"], cols["xi"])):
        try:
            out.append(Notch(f0=f0, depth=d, width=xi))
        except StageConfigError as exc:
            raise StageConfigError(f"notch {i + 1}: {exc.args[0]}", f"{r.path}[{i}]") from None
    return tuple(out)


def _read_channel(root: Reader, name: str, shared, prov: dict, notes: dict) -> Controller:
    r = root.sub(name)
    r.check_unknown((*_PID_KEYS, "notches"))
    gains = {}
    for key, (unit, fld) in _PID_KEYS.items():
        gains[fld] = r.quantity(key, unit, nonnegative=True)
        _tags(r, key, f"{name}.{key}", prov, notes)
    try:
        pid = PID(**gains)
    except StageConfigError as exc:
        raise StageConfigError(exc.args[0], r.key("Tt")) from None
    if r.has("notches"):
        notch = _read_notches(r.sub("notches"), f"{name}.notches", prov, notes)
    elif shared is not None:
        notch = shared
    else:
        raise StageConfigError("missing the notch table ([controller.notches] or a channel's own)",
                               root.key("notches"))
    return Controller(pid, notch)


def _read_decoupling(r: Reader, home: StageDocument | None, base: Path | None) -> Decoupling:
    rule = r.string("rule", choices=("modal", "matrices"))
    if rule == "matrices":
        r.check_unknown(("rule", "note", "designed_on", *REGIME_NAMES))
        mats = {}
        for reg in REGIME_NAMES:
            s = r.sub(reg)
            s.check_unknown(("U_inv", "force"))
            mats[reg] = (_matrix(s.raw("U_inv"), s.key("U_inv")), _matrix(s.raw("force"), s.key("force")))
        return Decoupling("matrices", matrices=mats, stage=r.string("designed_on", default=None),
                          note=r.string("note", default=""))
    r.check_unknown(("rule", "note", "stage", "cart_mass"))
    cart = r.boolean("cart_mass", default=False)
    ref = r.string("stage", default=None)
    note = r.string("note", default="")
    if ref is None:
        if home is None:
            raise StageConfigError("a controller file of its own needs the design stage with rule 'modal' "
                                   "(a bundled name or a stage file)", r.key("stage"))
        return Decoupling("modal", design=load(home), cart_mass=cart, stage=_stage_ref(home), note=note)
    where = ref if ref in bundled_stages() or base is None or Path(ref).is_absolute() else str(base / ref)
    return Decoupling("modal", design=load(where), cart_mass=cart,
                      stage=ref if ref in bundled_stages() else str(Path(where).resolve()), note=note)


def _stage_ref(doc: StageDocument) -> str | None:
    """How a controller file written elsewhere can name ``doc`` (None: it cannot, write the matrices)."""
    if doc.overrides:
        return None
    if doc.name in bundled_stages() and (doc.source is None or doc.source == bundled_stages()[doc.name]):
        return doc.name
    return None if doc.source is None else str(Path(doc.source).resolve())


def controller_from_table(table: dict, *, home: StageDocument | None = None, base: Path | None = None,
                          path: str = "controller") -> ControllerSpec:
    """A :class:`ControllerSpec` from a parsed ``[controller]`` table.

    ``home``: the stage document holding the table (the design plant when the
    rule is ``modal`` without ``stage``); ``base``: directory relative stage
    paths are read from.
    """
    root = Reader(table, path)
    root.check_unknown(_ROOT_KEYS)
    prov: dict[str, str] = {}
    notes: dict[str, str] = {}
    fs = root.quantity("fs", "Hz", positive=True)
    T = root.quantity("crossfade_T", "s", positive=True)
    coarse = root.sub("coarse")
    coarse.check_unknown(("kp", "feedforward"))
    kp = coarse.quantity("kp", "rev/(s*m)", positive=True)
    ff = coarse.number("feedforward", default=1.0)
    for r, key, name in ((root, "fs", "fs"), (root, "crossfade_T", "crossfade_T"), (coarse, "kp", "coarse.kp"),
                         (coarse, "feedforward", "coarse.feedforward")):
        _tags(r, key, name, prov, notes)
    shared = _read_notches(root.sub("notches"), "notches", prov, notes) if root.has("notches") else None
    channels = tuple(_read_channel(root, ch, shared, prov, notes) for ch in MODE_NAMES)
    dec = _read_decoupling(root.sub("decoupling"), home, base)
    text = {k: root.string(k, default="") for k in ("name", "description", "reference")}
    return ControllerSpec(channels, fs, T, kp, ff, dec, provenance=prov, notes=notes, **text)


def read_controller(source: "str | Path | StageDocument") -> ControllerSpec:
    """Read a controller: a stage document or stage file with a ``[controller]`` table, or a controller file.

    Parameters
    ----------
    source : str, Path or StageDocument
        A bundled stage name, the path of a stage file or of a controller file
        (TOML with a ``[controller]`` table and no ``kind``), or a stage document.

    Returns
    -------
    ControllerSpec

    Raises
    ------
    StageConfigError
        No ``[controller]`` table, or a key that is missing, unknown or out of range (the error names it).
    """
    if isinstance(source, StageDocument):
        return _from_document(source)
    if str(source) in bundled_stages():
        return _from_document(load_stage(str(source)))
    path = Path(source)
    if path.is_dir():
        raise StageConfigError(f"{str(path)!r} is a directory; expected a controller file (.toml)", "controller")
    if not path.is_file():
        raise StageConfigError(missing_file(path, "controller file"), "controller")
    try:
        data = tomllib.loads(read_text_file(path, "controller file"))
    except StageConfigError as exc:
        raise StageConfigError(exc.message, "controller") from None
    except tomllib.TOMLDecodeError as exc:
        raise StageConfigError(f"{path} is not valid TOML: {exc}", "controller") from None
    if "kind" in data:
        return _from_document(load_stage(path))
    extra = sorted(set(data) - {"controller"})
    if extra:
        raise StageConfigError(f"unknown key(s) {', '.join(map(repr, extra))} in a controller file; expected "
                               "one [controller] table (or a stage file with kind = \"dualstage\")", extra[0])
    if "controller" not in data:
        raise StageConfigError(f"{path} has no [controller] table", "controller")
    return controller_from_table(data["controller"], base=path.parent)


def stage_controller(stage: "str | Path | StageDocument | DualStage") -> ControllerSpec:
    """The stage's own controller: its ``[controller]`` table, decoupled on the stage itself.

    A :class:`DualStage` carries no document: its table is read from the
    bundled stage of the same name and its transforms derived on the
    :class:`DualStage` (so a changed parameter set is decoupled anew).

    Raises
    ------
    StageConfigError
        If the stage has no ``[controller]`` table.
    """
    if isinstance(stage, DualStage):
        if stage.name not in bundled_stages():
            raise StageConfigError(f"stage {stage.name!r} carries no controller; read one with read_controller() "
                                   "and pass it", "controller")
        return read_controller(stage.name).with_design(stage)
    return _from_document(load_stage(stage))


def resolve_controller(doc: StageDocument, controller: "str | Path | None" = None) -> tuple[ControllerSpec, str]:
    """The controller applied to the stage document ``doc``, and the label naming it (:func:`controller_label`).

    ``controller``: a controller file (or a stage with one) whose transforms and
    gains are applied as they are; None: the stage's own ``[controller]``
    decoupled on it, or, for a stage file without one, the controller of
    :data:`DEFAULT_CONTROLLER_STAGE` decoupled on it.
    """
    if controller is not None:
        spec = read_controller(controller)
        return spec, controller_label(spec, controller)
    if "controller" in doc.data:
        spec = read_controller(doc)
        return spec, controller_label(spec)
    spec = read_controller(DEFAULT_CONTROLLER_STAGE).with_design(load(doc))
    return spec, controller_label(spec, own=False)


def controller_label(spec: ControllerSpec, file: "str | Path | None" = None, *, own: bool = True) -> str:
    """How the commands name a controller (their heading, the ``meta`` of an export document).

    ``file``: the controller file it was read from; ``own=False``: the controller of
    :data:`DEFAULT_CONTROLLER_STAGE` on a stage file that has none.
    """
    if file is not None:
        return f"controller {spec.name or str(file)!r} of {file}"
    if own:
        return f"controller {spec.name!r}"
    return f"controller {spec.name!r} of {DEFAULT_CONTROLLER_STAGE} (the stage file has none)"


def _from_document(doc: StageDocument) -> ControllerSpec:
    doc.require_kind("dualstage")
    if "controller" not in doc.data:
        raise StageConfigError(f"stage {doc.name!r} has no [controller] table; give a controller file", "controller")
    base = None if doc.source is None else Path(doc.source).parent
    return controller_from_table(doc.data["controller"], home=doc, base=base)


# ------------------------------------------------------------------ writing
def _put(out: dict, key: str, value, spec: ControllerSpec, name: str) -> None:
    src = spec.provenance.get(name)
    out[key] = tagged(value, src, spec.notes.get(name, "")) if src else value


def _notch_table(notches, spec: ControllerSpec, prefix: str) -> dict:
    out: dict = {}
    _put(out, "f0", [quantity(n.f0, "Hz") for n in notches], spec, f"{prefix}.f0")
    _put(out, "D", [float(n.depth) for n in notches], spec, f"{prefix}.D")
    _put(out, "xi", [float(n.width) for n in notches], spec, f"{prefix}.xi")
    return out


def _decoupling_table(dec: Decoupling) -> dict:
    note = {"note": dec.note} if dec.note else {}
    if dec.rule == "modal" and dec.stage is not None:
        out = {"rule": "modal", "stage": dec.stage, **note}
        if dec.cart_mass:
            out["cart_mass"] = True
        return out
    out = {"rule": "matrices", **note}
    name = dec.stage if dec.rule == "matrices" else (dec.design.name if dec.design is not None else None)
    if name:
        out["designed_on"] = name
    for reg, (tm, tf) in dec.transforms().items():
        out[reg] = {"U_inv": [[float(x) for x in row] for row in tm], "force": [[float(x) for x in row] for row in tf]}
    return out


def controller_table(spec: ControllerSpec) -> dict:
    """The ``[controller]`` table of ``spec`` (for :func:`stagelab.config.toml_writer.dumps`).

    Transforms derived from a design plant the file cannot name (an inline or
    overridden stage) are written as ``rule = "matrices"``.
    """
    out: dict = {k: getattr(spec, k) for k in ("name", "description", "reference") if getattr(spec, k)}
    _put(out, "fs", quantity(spec.fs, "Hz"), spec, "fs")
    _put(out, "crossfade_T", quantity(spec.crossfade_T, "s"), spec, "crossfade_T")
    out["decoupling"] = _decoupling_table(spec.decoupling)
    coarse: dict = {}
    _put(coarse, "kp", quantity(spec.coarse_kp, "rev/(s*m)"), spec, "coarse.kp")
    _put(coarse, "feedforward", spec.feedforward, spec, "coarse.feedforward")
    out["coarse"] = coarse
    first = spec.channels[0].notches
    shared = all(c.notches == first for c in spec.channels)
    if shared:
        out["notches"] = _notch_table(first, spec, "notches")
    for name, c in zip(MODE_NAMES, spec.channels):
        ch: dict = {}
        for key, (unit, fld) in _PID_KEYS.items():
            _put(ch, key, quantity(getattr(c.pid, fld), unit), spec, f"{name}.{key}")
        if not shared:
            ch["notches"] = _notch_table(c.notches, spec, f"{name}.notches")
        out[name] = ch
    return out


def write_controller(path: "str | Path", spec: ControllerSpec, header=()) -> Path:
    """Write ``spec`` as a controller file of its own (atomic); :func:`read_controller` reads it back identically.

    Parameters
    ----------
    path : str or Path
        Output TOML file.
    spec : ControllerSpec
        The controller.
    header : sequence of str
        Comment lines at the top.
    """
    head = ["[Pechgraber2025] dual-stage position controller (Fig. 7, Eqs. (27)-(33)): stagelab controller file",
            *header]
    return atomic_write_text(path, dumps({"controller": controller_table(spec)}, header=head))
