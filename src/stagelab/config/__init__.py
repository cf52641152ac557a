"""Stage files: TOML documents -> validated SI parameters.

A stage file is a TOML document with a top-level ``kind`` (``"lmstage"`` or
``"dualstage"``) that tells which system reads it. Quantities are strings
with units (``"250 kN/mm"``) or bare SI numbers, optionally with provenance::

    k1 = {value = "250 kN/mm", source = "paper", note = "Table 1"}

Bundled stages live in ``stagelab/data/stages/NAME.toml`` and are addressed
by ``NAME``. Overrides (``--set dotted.key=VALUE`` on the CLI) are applied to
the document before validation, so they are validated like the file itself.

Every error is a :class:`~stagelab.errors.StageConfigError` naming the key
path, the value received and what was expected, raised before any work.

Modules: :mod:`stagelab.config.loading` (:func:`load_stage`,
:func:`bundled_stages`, :class:`StageDocument`, overrides),
:mod:`stagelab.config.files` (:func:`read_text_file`, :func:`read_toml`,
:func:`open_netcdf`: every file stagelab reads, one clear error each) and
:mod:`stagelab.config.reader` (:class:`Reader`, :data:`PROVENANCE`).
"""

from __future__ import annotations

from stagelab.config.files import open_netcdf, read_text_file, read_toml
from stagelab.config.loading import StageDocument, apply_overrides, bundled_stages, load_stage, stage_text
from stagelab.config.reader import PROVENANCE, Reader

__all__ = [
    "PROVENANCE",
    "StageDocument",
    "Reader",
    "bundled_stages",
    "load_stage",
    "apply_overrides",
    "stage_text",
    "read_text_file",
    "read_toml",
    "open_netcdf",
]
