"""The errata of ``docs/errata.md`` that apply to a report.

``docs/`` is not installed with the package. :func:`load_errata` reads
``docs/errata.md`` from the source tree stagelab runs from (an editable install
or a clean clone) or from the current directory when that is a stagelab
checkout; failing both it uses the snapshot bundled as
``stagelab/report/templates/errata.md`` (refreshed with
``python scripts/sync_errata.py``). :func:`errata_sections` picks the sections
of given keys (``"cho2022"``, ``"cho2022/table 7"``).
"""

from __future__ import annotations

import hashlib
import re
from importlib import resources
from pathlib import Path
from typing import Iterable

from stagelab.report.model import ErrataText

__all__ = ["load_errata", "errata_sections", "markdown_html"]


def _source_tree_errata() -> list[Path]:
    here = Path(__file__).resolve()
    candidates = []
    # src/stagelab/report/__init__.py -> repository root three levels above the package
    root = here.parent.parent.parent.parent
    if (root / "pyproject.toml").is_file():
        candidates.append(root / "docs" / "errata.md")
    cwd = Path.cwd()
    pyproject = cwd / "pyproject.toml"
    if pyproject.is_file() and 'name = "stagelab"' in pyproject.read_text(encoding="utf-8", errors="replace"):
        candidates.append(cwd / "docs" / "errata.md")
    return candidates


def load_errata(prefer_repository: bool = True) -> ErrataText | None:
    """Read the errata document.

    Parameters
    ----------
    prefer_repository : bool
        Look for ``docs/errata.md`` of a stagelab source tree first (the one this
        module is imported from, then the current directory). When False, or
        when none is found, the snapshot bundled as ``stagelab/report/templates/errata.md``
        is used.

    Returns
    -------
    ErrataText or None
        None when neither exists.
    """
    if prefer_repository:
        for path in _source_tree_errata():
            if path.is_file():
                text = path.read_text(encoding="utf-8")
                return ErrataText(text, "repository", str(path), hashlib.sha256(text.encode()).hexdigest())
    snap = resources.files("stagelab.report") / "templates" / "errata.md"
    if snap.is_file():
        text = snap.read_text(encoding="utf-8")
        return ErrataText(text, "bundled snapshot", str(snap), hashlib.sha256(text.encode()).hexdigest())
    return None


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", text.lower())


def errata_sections(text: str, keys: Iterable[str]) -> list[tuple[str, str]]:
    """Extract the sections of the errata that apply.

    Parameters
    ----------
    text : str
        Markdown of ``docs/errata.md`` (one ``## [Paper]`` section per paper,
        entries below it as ``###`` headings).
    keys : iterable of str
        ``"cho2022"`` selects the whole ``## [Cho2022]`` section;
        ``"cho2022/table 7"`` selects the entries of that section whose title
        contains ``table 7`` (case, spaces and punctuation ignored); entries are
        the ``###`` subsections and the top-level numbered items (titled by
        their bold lead) before and inside them.

    Returns
    -------
    list of (heading, markdown)
        In the order of ``keys``, without duplicates; a key that matches nothing
        gives no section (the template says so).
    """
    papers: dict[str, tuple[str, str]] = {}
    current: str | None = None
    lines: list[str] = []
    heading = ""

    def flush() -> None:
        if current is not None:
            papers[current] = (heading, "\n".join(lines).strip())

    for line in text.splitlines():
        m = re.match(r"^##\s+(?!#)(.*)$", line)
        if m:
            flush()
            heading = m.group(1).strip()
            current = _norm(heading)
            lines = []
        elif current is not None:
            lines.append(line)
    flush()

    out: list[tuple[str, str]] = []
    seen: set[tuple[str, str]] = set()
    for key in keys:
        paper, _, sub = key.partition("/")
        match = [k for k in papers if _norm(paper) and _norm(paper) in k]
        for k in match:
            head, body = papers[k]
            if not sub:
                item = (head, body)
            else:
                picked = _pick(_entries(body), sub)
                if not picked:
                    continue
                item = (f"{head} — {sub}", "\n\n".join(e.strip() for e in picked))
            if item not in seen:
                seen.add(item)
                out.append(item)
    return out


def _entries(body: str) -> list[str]:
    """The entries of a paper's section: its ``###`` subsections and the top-level numbered items of each part."""
    out = []
    for part in re.split(r"(?m)^(?=###\s)", body):
        if part.startswith("###"):
            out.append(part)
        out.extend(e for e in re.split(r"(?m)^(?=\d+\.\s)", part) if re.match(r"\d+\.\s", e))
    return out


def _pick(entries: list[str], sub: str) -> list[str]:
    """The entries whose title contains ``sub``: the matching ``###`` subsections if any, else the matching items."""
    picked = [e for e in entries if _norm(sub) in _norm(_entry_title(e))]
    sections = [e for e in picked if e.startswith("###")]
    return sections or picked


def _entry_title(entry: str) -> str:
    """An entry's title: the ``###`` heading, or the bold lead of a numbered item (else its first line)."""
    first = entry.splitlines()[0]
    if first.startswith("###"):
        return first
    m = re.match(r"\d+\.\s+\*\*(.+?)\*\*", " ".join(entry.split()))
    return m.group(1) if m else first


def markdown_html(text: str) -> str:
    """Markdown -> HTML (markdown-it-py, a dependency of rich; raw HTML escaped)."""
    from markdown_it import MarkdownIt  # markdown-it takes ~0.2 s to import: loaded when a report is written

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    return md.render(text)


