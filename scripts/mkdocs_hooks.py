"""mkdocs hooks of the stagelab docs site (``hooks:`` in mkdocs.yml).

stagelab docstrings put units in brackets (``[m]``, ``[N*s/m]``, STYLE.md), and
two bracketed groups in a row (``[y1, y2] [m, m]``) read as a Markdown reference
link, which mkdocs-autorefs then reports as an unresolved cross-reference and
``--strict`` turns into a failure. This hook demotes those reports to INFO when
the "target" is not a dotted Python path (so it cannot be a real reference);
unresolved references to real objects (``stagelab.x.y``) still fail the build.
"""

from __future__ import annotations

import logging
import re

_TARGET = re.compile(r"Could not find cross-reference target '([^']*)'")
_DOTTED = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)+$")


class _UnitBrackets(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        m = _TARGET.search(record.getMessage())
        if m and record.levelno >= logging.WARNING and not _DOTTED.match(m.group(1)):
            record.levelno, record.levelname = logging.INFO, "INFO"
        return True


def on_startup(command, dirty):  # noqa: ARG001 - mkdocs hook signature
    logging.getLogger("mkdocs.plugins.mkdocs_autorefs._internal.plugin").addFilter(_UnitBrackets())
