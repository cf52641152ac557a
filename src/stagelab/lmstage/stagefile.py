"""The lmstage stage file (TOML, ``kind = "lmstage"``): reading, loading, writing.

- :func:`load`: a bundled stage name or a path (plus ``"dotted.key=VALUE"``
  overrides) -> validated :class:`~stagelab.lmstage.params.LMStage`;
- :func:`read_lmstage`: a parsed :class:`~stagelab.config.StageDocument` -> LMStage;
- :func:`stage_to_toml`: LMStage -> stage-file text that reads back to the same stage;
- :func:`stage_as_edit`: LMStage -> the text of the file it was derived from, with
  only what differs rewritten (keys, comments and units of the file kept).

The schema is in :mod:`stagelab.lmstage.params`.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Mapping, Sequence

from stagelab.config import Reader, StageDocument, load_stage
from stagelab.config import toml_writer
from stagelab.config.toml_writer import DELETE, Quantity, dumps, quantity
from stagelab.errors import ModelError, StageConfigError
from stagelab.lmstage.params import MU_MAX, STUDY_TABLES, Block, Drive, LMStage, NamedPoint, Platform, PointMass
from stagelab.physics.guides import catalog
from stagelab.physics.guides import guide as _guide
from stagelab.physics.profiles import G_CHO2022, Trapezoidal

__all__ = ["load", "read_lmstage", "stage_to_toml", "stage_as_edit"]

#: Point names with a fixed meaning in :func:`stagelab.lmstage.metrics.point_xy`.
_RESERVED_POINTS = ("cm", "centre", "drive")

_TOP = ("kind", "name", "description", "gravity", "platform", "drive", "friction", "profile", "rails") + STUDY_TABLES
_BLOCK_KEYS = ("name", "x", "guide", "stiffness", "vertical_stiffness", "damping", "simply_supported")
_RAIL_KEYS = ("name", "y", "guide", "stiffness", "vertical_stiffness", "damping", "simply_supported", "parallelism", "blocks")


def _stiffness(r: Reader, inherited: dict, key_prefix: str) -> dict:
    out = dict(inherited)
    if r.has("guide") and r.has("stiffness"):
        raise StageConfigError("give either guide or stiffness, not both", r.key("stiffness"))
    if r.has("guide"):
        g = _guide(r.string("guide"), r.key("guide"))
        out.update(guide=g.name, stiffness=g.horizontal_stiffness, vertical_stiffness=g.vertical_stiffness)
    if r.has("stiffness"):
        out.update(guide=None, stiffness=r.quantity("stiffness", "N/m", nonnegative=True))
        out.setdefault("vertical_stiffness", None)
    if r.has("vertical_stiffness"):
        out["vertical_stiffness"] = r.quantity("vertical_stiffness", "N/m", positive=True)
    if r.has("damping"):
        out["damping"] = r.quantity("damping", "N*s/m", nonnegative=True)
    if r.has("simply_supported"):
        out["simply_supported"] = r.boolean("simply_supported")
    return out


def _prov(r: Reader, keys: Sequence[str], out: dict) -> None:
    for k in keys:
        if r.has(k):
            tag = r.provenance(k)
            if tag:
                out[r.key(k)] = tag


def _bandwidth(dr: Reader) -> float:
    """Servo bandwidth: written in Hz (cycles per second), returned in rad/s."""
    if not dr.has("bandwidth"):
        return 2 * math.pi * 30.0
    raw = dr.raw("bandwidth")
    if isinstance(raw, str) and "rad" in raw:
        raise StageConfigError(f"give the bandwidth in Hz (e.g. '30 Hz'), got {raw!r}", dr.key("bandwidth"))
    return 2 * math.pi * dr.quantity("bandwidth", "Hz", positive=True)


def _name(r: Reader, default: str | None, taken: set, what: str) -> str:
    """The ``name`` of a rail, block, point mass or point: not blank, not one of ``taken`` (then added to it)."""
    name = r.string("name") if default is None else r.string("name", default)
    if not name.strip():
        raise StageConfigError(f"expected a {what} name, got an empty string", r.key("name"))
    if name in taken:
        reserved = f" ({', '.join(_RESERVED_POINTS)} name points of every stage)" if name in _RESERVED_POINTS else ""
        raise StageConfigError(f"duplicate {what} name {name!r}{reserved}", r.key("name"))
    taken.add(name)
    return name


def _read_platform(root: Reader, prov: dict) -> Platform:
    """The ``[platform]`` table: plate, point masses, explicit centre of mass, named points."""
    pr = root.sub("platform")
    pr.check_unknown(("length", "width", "mass", "areal_density", "point_masses", "centre_of_mass_y", "points"))
    length = pr.quantity("length", "m", positive=True)
    width = pr.quantity("width", "m", positive=True)
    if pr.has("mass") and pr.has("areal_density"):
        raise StageConfigError("give either mass or areal_density, not both", pr.key("areal_density"))
    if pr.has("areal_density"):
        mass = pr.quantity("areal_density", "kg/m**2", positive=True) * length * width
    else:
        mass = pr.quantity("mass", "kg", positive=True)
    _prov(pr, ("length", "width", "mass", "areal_density", "centre_of_mass_y"), prov)
    pms = []
    point_names = set(_RESERVED_POINTS)
    for i, r in enumerate(pr.items("point_masses", [])):
        r.check_unknown(("name", "mass", "x", "y"))
        pm_name = _name(r, f"mass {i}", point_names, "point mass")
        pm = PointMass(pm_name, r.quantity("mass", "kg", nonnegative=True), r.quantity("x", "m"), r.quantity("y", "m"))
        for coord, lim, dim in (("x", length / 2, "length"), ("y", width / 2, "width")):
            if abs(getattr(pm, coord)) > lim * (1 + 1e-12):
                raise StageConfigError(
                    f"{coord} = {getattr(pm, coord):g} m lies outside the platform ({dim} {2 * lim:g} m)", r.key(coord)
                )
        _prov(r, ("mass", "x", "y"), prov)
        pms.append(pm)
    cmy = pr.quantity("centre_of_mass_y", "m", None)
    if cmy is not None and abs(cmy) > width / 2:
        raise StageConfigError(f"{cmy:g} m lies outside the platform (width {width:g} m)", pr.key("centre_of_mass_y"))
    pts = []
    for i, r in enumerate(pr.items("points", [])):
        r.check_unknown(("name", "x", "y"))
        pt = NamedPoint(_name(r, None, point_names, "point"), r.quantity("x", "m"), r.quantity("y", "m"))
        for coord, lim, dim in (("x", length / 2, "length"), ("y", width / 2, "width")):
            if abs(getattr(pt, coord)) > lim * (1 + 1e-12):
                raise StageConfigError(
                    f"{coord} = {getattr(pt, coord):g} m lies outside the platform ({dim} {2 * lim:g} m)", r.key(coord)
                )
        pts.append(pt)
    return Platform(length, width, mass, tuple(pms), cmy, tuple(pts))


def _read_drive(root: Reader, width: float, prov: dict) -> Drive:
    """The ``[drive]`` table: drive line (offset or FO, [Cho2022] Eq. (13)), mode and servo settings."""
    dr = root.sub("drive")
    dr.check_unknown(("offset", "fo", "mode", "bandwidth", "damping_ratio"))
    if dr.has("offset") and dr.has("fo"):
        raise StageConfigError("give either offset or fo, not both", dr.key("fo"))
    if dr.has("fo"):
        offset = dr.number("fo", minimum=-1.0, maximum=1.0) * width / 2
    else:
        offset = dr.quantity("offset", "m")
    if abs(offset) > width / 2 * (1 + 1e-12):
        raise StageConfigError(f"{offset:g} m lies outside the platform (|d| <= {width / 2:g} m)", dr.key("offset"))
    out = Drive(
        offset,
        dr.string("mode", "open-loop", choices=("open-loop", "servo")),
        _bandwidth(dr),
        dr.number("damping_ratio", 0.7, positive=True),
    )
    _prov(dr, ("offset", "fo", "bandwidth"), prov)
    return out


def _read_friction_profile(root: Reader, prov: dict) -> tuple[float, Trapezoidal]:
    """The ``[friction]`` and ``[profile]`` tables: mu and the trapezoidal profile ([Cho2022] Section 3.1.1)."""
    fr = root.sub("friction", {})
    fr.check_unknown(("mu",))
    mu = fr.number("mu", 0.02, nonnegative=True, maximum=MU_MAX)
    _prov(fr, ("mu",), prov)

    pf = root.sub("profile", {})
    pf.check_unknown(("acceleration", "t_acc", "t_cruise", "t_dec", "t_dwell"))
    profile = Trapezoidal(
        pf.quantity("acceleration", "m/s**2", G_CHO2022, positive=True),
        pf.quantity("t_acc", "s", 0.1, positive=True),
        pf.quantity("t_cruise", "s", 0.1, nonnegative=True),
        pf.quantity("t_dec", "s", 0.1, nonnegative=True),
        pf.quantity("t_dwell", "s", 0.0, nonnegative=True),
    )
    _prov(pf, ("acceleration", "t_acc", "t_cruise", "t_dec"), prov)
    return mu, profile


def _read_rails(root: Reader, length: float, width: float, prov: dict) -> list[Block]:
    """The ``[[rails]]`` with their blocks (stiffness from the guide catalogue or given, parallelism error)."""
    blocks: list[Block] = []
    names: set[str] = set()
    rail_names: set[str] = set()
    rails = root.items("rails")
    if not rails:
        raise StageConfigError("expected at least one [[rails]] table", "rails")
    for i, rr in enumerate(rails):
        rr.check_unknown(_RAIL_KEYS)
        rail_name = _name(rr, f"rail {i + 1}", rail_names, "rail")
        y = rr.quantity("y", "m")
        if abs(y) > width / 2 * (1 + 1e-12):
            raise StageConfigError(f"y = {y:g} m lies outside the platform (width {width:g} m)", rr.key("y"))
        base = _stiffness(rr, {"damping": 0.0, "simply_supported": False}, rr.key(""))
        parallelism = rr.quantity("parallelism", "m", 0.0, minimum=-0.01, maximum=0.01)
        _prov(rr, ("y", "stiffness", "damping", "parallelism"), prov)
        brs = rr.items("blocks")
        if not brs:
            raise StageConfigError("expected at least one block", rr.key("blocks"))
        xs = []
        specs = []
        for j, br in enumerate(brs):
            br.check_unknown(_BLOCK_KEYS)
            spec = _stiffness(br, base, br.key(""))
            x = br.quantity("x", "m")
            if abs(x) > length / 2 * (1 + 1e-12):
                raise StageConfigError(
                    f"x = {x:g} m lies outside the platform (length {length:g} m, |x| <= {length / 2:g} m)", br.key("x")
                )
            if "stiffness" not in spec:
                if not spec.get("simply_supported"):
                    raise StageConfigError("missing required key: give guide or stiffness (or simply_supported = true)", br.key("stiffness"))
                spec["stiffness"] = 0.0
            bname = _name(br, str(len(blocks) + len(specs) + 1), names, "block")
            _prov(br, ("x", "stiffness", "damping"), prov)
            xs.append(x)
            specs.append((bname, x, spec, br))
        xmin, xmax = min(xs), max(xs)
        for bname, x, spec, br in specs:
            ss = bool(spec.get("simply_supported", False))
            k = 0.0 if ss else float(spec["stiffness"])
            kv = spec.get("vertical_stiffness") or (spec["stiffness"] if spec.get("stiffness") else None)
            if kv is None or not kv > 0:
                kv = _guide("HSR20").vertical_stiffness if ss else k
            frac = (x - xmin) / (xmax - xmin) if xmax > xmin else 1.0
            blocks.append(
                Block(
                    name=bname,
                    rail=rail_name,
                    x=x,
                    y=y,
                    stiffness=k,
                    damping=0.0 if ss else float(spec.get("damping", 0.0)),
                    vertical_stiffness=float(kv),
                    rail_offset=-parallelism * frac,
                    guide=spec.get("guide"),
                    simply_supported=ss,
                )
            )
    return blocks


def read_lmstage(doc: StageDocument) -> LMStage:
    """Validate a parsed stage document into an :class:`LMStage`.

    Raises
    ------
    StageConfigError
        Naming the key path, the value received and what was expected.
    """
    doc.require_kind("lmstage")
    root = doc.reader()
    root.check_unknown(_TOP)
    prov: dict[str, str] = {}
    name = root.string("name", doc.name)
    description = root.string("description", "")
    gravity = root.quantity("gravity", "m/s**2", G_CHO2022, positive=True)
    _prov(root, ("gravity",), prov)
    study_tables = {}
    for key in STUDY_TABLES:  # passed through for the design studies, which validate them
        if root.has(key):
            raw = root.raw(key)
            if not isinstance(raw, dict):
                raise StageConfigError(f"expected a table ([{key}]), got {raw!r}", root.key(key))
            study_tables[key] = copy.deepcopy(raw)

    platform = _read_platform(root, prov)
    drive = _read_drive(root, platform.width, prov)
    mu, profile = _read_friction_profile(root, prov)
    blocks = _read_rails(root, platform.length, platform.width, prov)
    return LMStage(name=name, platform=platform, blocks=tuple(blocks), drive=drive, mu=mu, profile=profile,
                   gravity=gravity, description=description, provenance=prov, study_tables=study_tables)


def load(stage: str | Path | StageDocument | LMStage, overrides: Sequence[str] = ()) -> LMStage:
    """Load a bundled stage by name or a TOML file by path into an :class:`LMStage`.

    Parameters
    ----------
    stage : str, Path, StageDocument or LMStage
        ``"cho2022-no4"``, a path, or an already loaded stage (returned as is
        when there are no overrides).
    overrides : sequence of str
        ``"dotted.key=VALUE"`` overrides (``--set``), validated like the file.

    Returns
    -------
    LMStage
        The validated stage; the file's ``[design]`` / ``[repeatability]``
        tables are on :attr:`LMStage.study_tables`.
    """
    if isinstance(stage, LMStage):
        if overrides:
            raise StageConfigError(f"overrides {list(overrides)} need a stage file or name, not an LMStage object", "overrides")
        return stage
    return read_lmstage(load_stage(stage, overrides))


def _rail_table(rail: str, blocks: Sequence[Block], cat: Mapping) -> dict:
    """One ``[[rails]]`` entry with its blocks, each with its own stiffness, vertical stiffness and damping."""
    ys = {b.y for b in blocks}
    if len(ys) != 1:
        raise ModelError(f"rail {rail!r} has blocks at different y; cannot write it as one rail")
    xs = [b.x for b in blocks]
    xmin, xmax = min(xs), max(xs)
    # rail_offset = -parallelism * (x - xmin) / (xmax - xmin)  (read_lmstage)
    last = max(blocks, key=lambda b: b.x)
    parallelism = -last.rail_offset
    for b in blocks:
        frac = (b.x - xmin) / (xmax - xmin) if xmax > xmin else 1.0
        if not math.isclose(b.rail_offset, -parallelism * frac, rel_tol=1e-12, abs_tol=1e-18):
            raise ModelError(f"rail {rail!r}: the block offsets are not a linear parallelism error")
    out_blocks = []
    for b in blocks:
        entry: dict = {"name": b.name, "x": quantity(b.x, "m")}
        g = cat.get(b.guide) if b.guide else None
        exact = g is not None and g.vertical_stiffness == b.vertical_stiffness and (
            b.simply_supported or g.horizontal_stiffness == b.stiffness)
        if exact:
            entry["guide"] = b.guide
        if b.simply_supported:
            entry["simply_supported"] = True
            if not exact:
                entry["vertical_stiffness"] = quantity(b.vertical_stiffness, "N/m")
        else:
            if not exact:
                entry["stiffness"] = quantity(b.stiffness, "N/m")
                entry["vertical_stiffness"] = quantity(b.vertical_stiffness, "N/m")
            entry["damping"] = quantity(b.damping, "N*s/m")
        out_blocks.append(entry)
    return {"name": rail, "y": quantity(blocks[0].y, "m"), "parallelism": quantity(parallelism, "m"), "blocks": out_blocks}


def stage_to_toml(stage: LMStage, header: Sequence[str] = ()) -> str:
    """Serialise an :class:`LMStage` as a stage file (values exact: ``repr`` of the SI floats).

    Every block is written with its own stiffness, vertical stiffness and
    damping so that reading the file back gives the same stage; the text is
    written by :func:`stagelab.config.toml_writer.dumps`.
    """
    pf = stage.platform
    prof = stage.profile
    platform: dict = {"length": quantity(pf.length, "m"), "width": quantity(pf.width, "m"), "mass": quantity(pf.mass, "kg")}
    if pf.centre_of_mass_y is not None:
        platform["centre_of_mass_y"] = quantity(pf.centre_of_mass_y, "m")
    if pf.point_masses:
        platform["point_masses"] = [{"name": pm.name, "mass": quantity(pm.mass, "kg"), "x": quantity(pm.x, "m"),
                                     "y": quantity(pm.y, "m")} for pm in pf.point_masses]
    drive: dict = {"offset": quantity(stage.drive.offset, "m"), "mode": stage.drive.mode}
    if stage.drive.mode == "servo":
        # the stage file gives the bandwidth in Hz (read_lmstage refuses rad/s)
        drive.update(bandwidth=quantity(stage.drive.bandwidth / (2 * math.pi), "Hz"),
                     damping_ratio=float(stage.drive.damping_ratio))
    cat = catalog()
    data = {
        "kind": "lmstage",
        "name": stage.name,
        "description": stage.description,
        "gravity": quantity(stage.gravity, "m/s^2"),
        "platform": platform,
        "drive": drive,
        "friction": {"mu": float(stage.mu)},
        "profile": {"acceleration": quantity(prof.acceleration, "m/s^2"), "t_acc": quantity(prof.t_acc, "s"),
                    "t_cruise": quantity(prof.t_cruise, "s"), "t_dec": quantity(prof.t_dec, "s"),
                    "t_dwell": quantity(prof.t_dwell, "s")},
        "rails": [_rail_table(rail, blocks, cat) for rail, blocks in stage.rails().items()],
    }
    return dumps(data, header)


#: Keys of a rail or block that choose its lateral stiffness (replaced together when the guide changes).
_STIFFNESS_KEYS = ("guide", "stiffness", "vertical_stiffness", "simply_supported")


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)


def _mass_changes(orig: LMStage, new: LMStage, changes: dict) -> None:
    """Point masses (changed, or added at the end) and an explicit centre of mass."""
    old_pms, new_pms = orig.platform.point_masses, new.platform.point_masses
    for i, pm in enumerate(new_pms):
        if i >= len(old_pms):
            changes[("platform", "point_masses", toml_writer.APPEND)] = {
                "name": pm.name, **{k: toml_writer.tagged(_formatted(getattr(pm, k), si, unit), "designed")
                                    for k, si, unit in (("mass", "kg", "kg"), ("x", "m", "mm"), ("y", "m", "mm"))}}
            continue
        for key, si, unit in (("mass", "kg", "kg"), ("x", "m", "mm"), ("y", "m", "mm")):
            if not _close(getattr(pm, key), getattr(old_pms[i], key)):
                changes[("platform", "point_masses", i, key)] = Quantity(getattr(pm, key), si, unit)
    cm_old, cm_new = orig.platform.centre_of_mass_y, new.platform.centre_of_mass_y
    if not _close(cm_old, cm_new):
        changes[("platform", "centre_of_mass_y")] = DELETE if cm_new is None else Quantity(cm_new, "m", "mm")


def _formatted(value: float, si_unit: str, unit: str) -> str:
    return toml_writer.formatted(Quantity(value, si_unit, unit), None)


def _rail_changes(doc: StageDocument, orig: LMStage, new: LMStage, changes: dict) -> None:
    """Each rail's guide model (at rail level, block-level choices removed), damping and parallelism."""
    file_rails = doc.data.get("rails", [])
    for i, ((_, old_blocks), (_, blocks)) in enumerate(zip(orig.rails().items(), new.rails().items())):
        rail = file_rails[i]
        key = lambda b: (b.guide, b.simply_supported, b.stiffness, b.vertical_stiffness)  # noqa: E731
        if [key(b) for b in blocks] != [key(b) for b in old_blocks]:
            first = blocks[0]
            if any(key(b) != key(first) for b in blocks):
                raise ModelError("the blocks of one rail got different guides; cannot write them per rail")
            for k in _STIFFNESS_KEYS:
                if k in rail:
                    changes[("rails", i, k)] = DELETE
                for j, block in enumerate(rail.get("blocks", [])):
                    if k in block:
                        changes[("rails", i, "blocks", j, k)] = DELETE
            if first.simply_supported:
                changes[("rails", i, "guide")] = rail.get("guide") or old_blocks[0].guide or DELETE
                changes[("rails", i, "simply_supported")] = True
            else:
                changes[("rails", i, "guide")] = first.guide
        if blocks[0].damping > 0 and not _close(blocks[0].damping, old_blocks[0].damping):
            changes[("rails", i, "damping")] = Quantity(blocks[0].damping, "N*s/m", "N*s/mm")
        xmax = max(blocks, key=lambda b: b.x)
        old_xmax = max(old_blocks, key=lambda b: b.x)
        if not _close(xmax.rail_offset, old_xmax.rail_offset):
            changes[("rails", i, "parallelism")] = Quantity(-xmax.rail_offset, "m", "um")


def _same(a: LMStage, b: LMStage) -> bool:
    """The two stages agree in every number the yaw model reads (to 1e-12)."""
    def numbers(st: LMStage) -> list:
        pf = st.platform
        out = [pf.length, pf.width, pf.mass, pf.centre_of_mass_y, st.drive.offset, st.mu, st.gravity]
        out += [v for pm in pf.point_masses for v in (pm.mass, pm.x, pm.y)]
        out += [v for bl in st.blocks for v in (bl.x, bl.y, bl.stiffness, bl.damping, bl.vertical_stiffness,
                                                bl.rail_offset, float(bl.simply_supported))]
        return out
    na, nb = numbers(a), numbers(b)
    return len(na) == len(nb) and all(_close(x, y) for x, y in zip(na, nb))


def stage_as_edit(doc: StageDocument, stage: LMStage, *, source: str, header: Sequence[str] = (),
                  name: str | None = None, description: str | None = None) -> str | None:
    """``stage`` written as an edit of the file ``doc`` was read from: the user's next input.

    Only what differs from the stage of ``doc`` is rewritten (point masses and
    an explicit centre of mass, each rail's guide, damping and parallelism), in
    the units the file wrote and tagged ``source``; everything else (keys such
    as ``fo``, comments, provenance, per-rail settings) stays as the file has it.

    Returns
    -------
    str or None
        The text, which reads back to ``stage``; None when ``doc`` has no file
        or the edit would not read back to ``stage`` (write :func:`stage_to_toml` then).
    """
    if doc.source is None or doc.overrides:
        return None
    text = Path(doc.source).read_text(encoding="utf-8-sig")
    orig = read_lmstage(doc)
    changes: dict = {}
    if name is not None:
        changes[("name",)] = name
    if description is not None:
        changes[("description",)] = description
    _mass_changes(orig, stage, changes)
    _rail_changes(doc, orig, stage, changes)
    out = toml_writer.update(text, changes, source=source, header=header,
                             plain=[k for k in changes if k[-1] in ("name", "description", "guide", "simply_supported")])
    back = read_lmstage(StageDocument(name or doc.name, "lmstage", toml_writer.parse(out)))
    return out if _same(back, stage) else None
