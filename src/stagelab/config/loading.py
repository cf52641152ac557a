"""Reading stage files: bundled names or paths -> :class:`StageDocument`, with overrides.

Bundled stages live in ``stagelab/data/stages/NAME.toml`` and are addressed
by ``NAME``. Overrides (``--set dotted.key=VALUE`` on the CLI) are applied to
the document before validation, so they are validated like the file itself.
"""

from __future__ import annotations

import copy
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Sequence

from stagelab.config.files import missing_file, read_text_file, read_toml
from stagelab.config.reader import Reader
from stagelab.errors import StageConfigError

__all__ = ["StageDocument", "bundled_stages", "load_stage", "apply_overrides", "stage_text"]

_KEY_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def bundled_stages() -> dict[str, Path]:
    """Return the bundled stage files by name.

    Returns
    -------
    dict of str to Path
        ``{"cho2022-no1": Path(...), ...}``, sorted by name.
    """
    root = resources.files("stagelab") / "data" / "stages"
    out = {}
    if not root.is_dir():
        return out
    for entry in root.iterdir():
        if entry.name.endswith(".toml"):
            out[entry.name[: -len(".toml")]] = Path(str(entry))
    return dict(sorted(out.items()))


def stage_text(name: str) -> str:
    """Return the text of a bundled stage file (to copy as a template)."""
    return read_text_file(_resolve(name), "stage file")


def _resolve(stage: str | Path) -> Path:
    bundled = bundled_stages()
    text = str(stage)
    if isinstance(stage, str) and text in bundled:
        return bundled[text]
    if not text.strip():
        raise StageConfigError(f"expected a bundled stage name or the path of a .toml file, got {text!r}", "stage")
    path = Path(stage)
    try:
        exists = path.exists()
    except OSError as exc:  # a name longer than the file system takes, ...
        raise StageConfigError(f"cannot read the stage file {text!r}: {exc.strerror or exc}", "stage") from None
    if path.suffix == ".toml" or exists:
        if path.is_dir():
            raise StageConfigError(f"{str(path)!r} is a directory; expected a stage file (.toml)", "stage")
        if not path.exists():
            raise StageConfigError(missing_file(path, "stage file"), "stage")
        return path
    names = ", ".join(bundled) or "(none)"
    raise StageConfigError(f"unknown stage {text!r}; bundled: {names}; or give the path of a .toml file", "stage")


@dataclass(frozen=True)
class StageDocument:
    """A parsed (not yet validated) stage file.

    Attributes
    ----------
    name : str
        The stage name (bundled name, the file's ``name`` key, or its stem).
    kind : str
        Which system reads it: ``"lmstage"`` or ``"dualstage"``.
    data : dict
        The TOML content after overrides.
    source : Path or None
        Where it was read from.
    overrides : tuple of str
        The ``dotted.key=VALUE`` overrides applied.
    """

    name: str
    kind: str
    data: dict
    source: Path | None = None
    overrides: tuple[str, ...] = ()

    def reader(self) -> "Reader":
        """A :class:`Reader` on the document root."""
        return Reader(self.data)

    def require_kind(self, kind: str) -> None:
        """Raise if this document is not of ``kind``."""
        if self.kind != kind:
            raise StageConfigError(
                f"stage {self.name!r} is of kind {self.kind!r}, but a {kind!r} stage is needed here",
                "kind",
            )


def load_stage(stage: str | Path | StageDocument, overrides: Sequence[str] = ()) -> StageDocument:
    """Read a bundled stage by name, or a TOML file by path, and apply overrides.

    Parameters
    ----------
    stage : str, Path or StageDocument
        Bundled stage name (see :func:`bundled_stages`) or path of a TOML file.
    overrides : sequence of str
        ``"dotted.key=VALUE"`` strings; VALUE is read as TOML (``3``, ``"5 um"``,
        ``true``) and, failing that, as a plain string (``5 um``).

    Returns
    -------
    StageDocument
    """
    if isinstance(stage, StageDocument):
        if not overrides:
            return stage
        data = apply_overrides(stage.data, overrides)
        return StageDocument(stage.name, stage.kind, data, stage.source, stage.overrides + tuple(overrides))
    path = _resolve(stage)
    data = read_toml(path)
    if not data:
        raise StageConfigError(f"{path} holds no stage (an empty TOML document); start from `stagelab stage show NAME`")
    data = apply_overrides(data, overrides)
    if "kind" not in data:
        raise StageConfigError("missing; expected kind = 'lmstage' or kind = 'dualstage' at the top of the file", "kind")
    kind = data.get("kind")
    if not isinstance(kind, str) or kind not in ("lmstage", "dualstage"):
        raise StageConfigError(f"expected 'lmstage' or 'dualstage', got {kind!r}", "kind")
    name = str(stage) if str(stage) in bundled_stages() else str(data.get("name") or path.stem)
    return StageDocument(name=name, kind=kind, data=data, source=path, overrides=tuple(overrides))


def _split_key(key: str) -> list[str | int]:
    if ".." in key or key.startswith(".") or key.endswith(".") or "[]" in key:
        raise StageConfigError(f"cannot read the key path {key!r}: a part of it is empty", key or None)
    parts: list[str | int] = []
    pos = 0
    for m in _KEY_PART.finditer(key):
        gap = key[pos : m.start()].strip(".")
        if gap:
            raise StageConfigError(f"cannot read the key path {key!r}", key)
        parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    if not parts:
        raise StageConfigError(f"empty key path in {key!r}")
    return [int(p) if isinstance(p, str) and p.isdigit() else p for p in parts]


def _parse_override_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def apply_overrides(data: dict, overrides: Iterable[str]) -> dict:
    """Return a deep copy of ``data`` with ``dotted.key=VALUE`` overrides applied.

    The key must name an existing table (new leaf keys are allowed, so that an
    optional entry can be set); list elements are addressed as ``blocks[3].k``
    or ``blocks.3.k``.
    """
    out = copy.deepcopy(data)
    seen: dict[tuple, str] = {}
    for item in overrides:
        if "=" not in item:
            raise StageConfigError(f"override {item!r} is not of the form dotted.key=VALUE", "overrides")
        key, _, raw = item.partition("=")
        key = key.strip()
        parts = _split_key(key)
        if tuple(parts) in seen:
            raise StageConfigError(f"{key} is set twice ({seen[tuple(parts)]!r}, {item.strip()!r}); set it once",
                                   "overrides")
        seen[tuple(parts)] = item.strip()
        node: Any = out
        walked = ""
        for part in parts[:-1]:
            walked = f"{walked}[{part}]" if isinstance(part, int) else (f"{walked}.{part}" if walked else part)
            try:
                node = node[part]
            except (KeyError, IndexError, TypeError):
                raise StageConfigError(f"override {item!r}: there is no {walked!r} in the stage", key) from None
        last = parts[-1]
        value = _parse_override_value(raw)
        if isinstance(node, list):
            if not isinstance(last, int) or not -len(node) <= last < len(node):
                raise StageConfigError(f"override {item!r}: index {last!r} outside the list of {len(node)}", key)
            node[last] = value
        elif isinstance(node, dict):
            old = node.get(last)
            if isinstance(old, dict) and isinstance(old.get("value"), (str, int, float)):
                # The new value is no longer what the file's tag says: tag it "override"
                # and keep the file's value and tag in the note.
                was = f"{old['value']!r}" + (f" [{old['source']}]" if old.get("source") else "")
                node[last] = {"value": value, "source": "override", "note": f"set by override {item.strip()!r} (the stage file: {was})"}
            else:
                node[last] = value
        else:
            raise StageConfigError(f"override {item!r}: {walked!r} is a value, not a table", key)
    return out
