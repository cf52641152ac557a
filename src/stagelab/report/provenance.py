"""Where a report's numbers come from: stage parameters and the run itself.

:func:`stage_parameters` lists every parameter of a stage document with its
provenance tag (``paper``, ``assumed``, ``calibrated``, ``identified``,
``derived`` or *not stated*); :func:`stage_section` makes the report's view of
a stage. :func:`environment` and the run helpers give the footer: versions,
command line, seeds, start and run time.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import platform
import shlex
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping, Sequence

from stagelab.config import StageDocument, load_stage, read_text_file
from stagelab.errors import StageConfigError
from stagelab.report.model import StageSection
from stagelab.results import format_value

__all__ = ["stage_parameters", "stage_section", "environment", "command_line", "started_at", "seed_rows",
           "DEPENDENCIES", "PROVENANCE_ORDER"]

#: Distributions whose versions the footer lists (those not installed are skipped).
DEPENDENCIES = (
    "numpy",
    "scipy",
    "sympy",
    "numba",
    "control",
    "xarray",
    "h5netcdf",
    "dask",
    "distributed",
    "matplotlib",
    "typer",
    "rich",
    "pint",
    "jinja2",
)

PROVENANCE_ORDER = ("paper", "assumed", "calibrated", "identified", "designed", "derived", "override", "not stated")

#: Keys of a stage file shown in its header rather than as parameters.
_STAGE_META = ("kind", "name", "description", "reference")


def _scalar_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_scalar_text(v) for v in value) + "]"
    return str(value)


def _walk(data: Mapping[str, Any], prefix: str, out: list[dict[str, str]]) -> None:
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else str(key)
        if not prefix and key in _STAGE_META:
            continue
        if isinstance(value, dict) and "value" in value:
            out.append(
                {
                    "key": path,
                    "value": _scalar_text(value["value"]),
                    "source": str(value.get("source") or "not stated"),
                    "note": str(value.get("note") or ""),
                }
            )
        elif isinstance(value, dict):
            _walk(value, path, out)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, item in enumerate(value):
                _walk(item, f"{path}[{i}]", out)
        else:
            source = "label" if str(key) == "name" else "not stated"
            out.append({"key": path, "value": _scalar_text(value), "source": source, "note": ""})


def stage_parameters(data: Mapping[str, Any]) -> list[dict[str, str]]:
    """Every parameter of a stage document with its provenance.

    Parameters
    ----------
    data : mapping
        The parsed TOML document (``StageDocument.data``).

    Returns
    -------
    list of dict
        ``{"key": dotted path, "value": as written, "source": provenance tag or
        "not stated", "note": note or ""}``, in document order. Quantities written
        as ``{value, source, note}`` tables give their tag; plain values are
        *not stated* (the report does not invent a provenance); ``name`` entries
        (of rails, blocks, point masses) are identifiers, tagged ``label``.
    """
    out: list[dict[str, str]] = []
    _walk(data, "", out)
    return out


def _object_section(stage: Any) -> StageSection:
    """A validated parameter object (``LMStage``, ``DualStage``): its SI fields, no file."""
    prov = dict(getattr(stage, "provenance", {}) or {})
    params = []
    for f in dataclasses.fields(stage):
        value = getattr(stage, f.name)
        if f.name in ("name", "provenance", "description") or not isinstance(value, (int, float, str, bool)):
            continue
        params.append({"key": f.name, "value": _scalar_text(value) + " (SI)", "source": str(prov.get(f.name) or "not stated"), "note": ""})
    counts: dict[str, int] = {}
    for p in params:
        counts[p["source"]] = counts.get(p["source"], 0) + 1
    return StageSection(
        name=str(getattr(stage, "name", type(stage).__name__)),
        kind=type(stage).__name__,
        source="(validated parameters in memory; scalar fields only)",
        meta={"description": str(getattr(stage, "description", "") or "")} if getattr(stage, "description", "") else {},
        parameters=params,
        counts=counts,
    )


def stage_section(stage: Any) -> StageSection:
    """A stage as the report shows it: a name, path or ``StageDocument`` with its file, or a parameter object."""
    if not isinstance(stage, (str, Path, StageDocument)) and dataclasses.is_dataclass(stage):
        return _object_section(stage)
    doc = stage if isinstance(stage, StageDocument) else load_stage(stage)
    params = stage_parameters(doc.data)
    counts = {tag: 0 for tag in PROVENANCE_ORDER}
    for p in params:
        if p["source"] != "label":
            counts[p["source"]] = counts.get(p["source"], 0) + 1
    counts = {k: v for k, v in counts.items() if v}
    text = ""
    if doc.source is not None:
        try:
            text = read_text_file(doc.source, "stage file")  # as it was loaded: a byte-order mark dropped
        except StageConfigError:
            text = ""
    meta = {k: _scalar_text(doc.data[k]) for k in _STAGE_META if k in doc.data and k not in ("kind", "name")}
    return StageSection(
        name=doc.name,
        kind=doc.kind,
        source=str(doc.source) if doc.source else "(in memory)",
        meta=meta,
        parameters=params,
        counts=counts,
        overrides=list(doc.overrides),
        text=text,
    )


def environment() -> dict[str, str]:
    """Versions of stagelab, Python, the platform and the dependencies."""
    out = {}
    for dist in ("stagelab",) + DEPENDENCIES:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    out["python"] = platform.python_version()
    out["platform"] = platform.platform()
    return out


def command_line(command: str | Sequence[str] | None) -> str:
    if command is None:
        argv = list(sys.argv)
        if argv and Path(argv[0]).name == "stagelab":
            argv[0] = "stagelab"
        return shlex.join(argv)
    if isinstance(command, str):
        return command
    return shlex.join(list(command))


def started_at(started: Any) -> tuple[str, float | None]:
    """(ISO start time, elapsed seconds) from a datetime or a time.time() stamp."""
    now = time.time()
    if started is None:
        return "", None
    if isinstance(started, _dt.datetime):
        stamp = started.timestamp()
    else:
        stamp = float(started)
    iso = _dt.datetime.fromtimestamp(stamp, _dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    return iso, max(0.0, now - stamp)


def seed_rows(seeds: Any) -> list[tuple[str, str]]:
    if seeds is None:
        return []
    if isinstance(seeds, Mapping):
        return [(str(k), format_value(v)) for k, v in seeds.items()]
    return [("seed", format_value(seeds))]


