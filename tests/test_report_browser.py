"""The HTML report opened in a real browser (headless Chromium driven by playwright).

Checks that every image decodes with a non-zero size, every table has rows,
the page logs no console errors and renders at 1280 px wide without horizontal
overflow; saves a full-page screenshot. Skipped, with the reason shown, where
Chromium or playwright is not installed (``.ci/run`` installs both).

The slow test does the same on the report of a real ``stagelab reproduce
PAPER --html DIR``; with ``STAGELAB_UPDATE_SCREENSHOT=1`` it writes the top of
the [Cho2022] report as the screenshot committed in
``docs/img/report-screenshot.png``::

    STAGELAB_UPDATE_SCREENSHOT=1 pytest -m slow tests/test_report_browser.py
"""

from __future__ import annotations

import os
import shutil
import struct
import time
from pathlib import Path

import pytest

from stagelab.report import write_report
from stagelab.results import Reproduction, Status, Table, relative_error

ROOT = Path(__file__).resolve().parent.parent
SCREENSHOT = ROOT / "docs" / "img" / "report-screenshot.png"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
WIDTH = 1280


def _chromium() -> str:
    for candidate in (os.environ.get("STAGELAB_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if candidate and Path(candidate).is_file():
            return candidate
    pytest.skip("no Chromium found (/usr/bin/chromium): install Debian's 'chromium' package to run the browser test")


def _sample_report(directory: Path) -> Path:
    """A report with two reproduced tables, a figure and a real bundled stage file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = np.linspace(0, 0.3, 301)
    yaw = 6.0 * (1 - np.exp(-t / 0.01) * np.cos(2 * np.pi * 60 * t))
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t * 1e3, yaw, label="FO 80 %")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("yaw [urad]")
    ax.set_title("Yaw response (synthetic, for the browser test)")
    ax.legend()
    rows = [
        {"fo": fo, "paper": p, "stagelab": s, "rel_err": relative_error(s, p)}
        for fo, p, s in [(0.2, 1.5, 1.49), (0.4, 3.0, 3.02), (0.6, 4.5, 4.47), (0.8, 6.0, 6.03)]
    ]
    rep = Reproduction(
        "cho2022",
        [
            Table("table3", "Table 3: converged yaw vs FO [urad]", ["fo", "paper", "stagelab", "rel_err"], rows, Status.REPRODUCED, "within 3 % in every cell"),
            Table(
                "table8",
                "Table 8: settling time [ms]",
                ["cs", "paper", "stagelab", "status"],
                [{"cs": 0.8, "paper": 54.0, "stagelab": None, "status": Status.NOT_REPRODUCIBLE}],
                Status.NOT_REPRODUCIBLE,
                "the literal model has no transient at CS 80 %",
            ),
        ],
    )
    return write_report(
        directory,
        title="stagelab report (browser test)",
        reproductions=[rep],
        results=[("Yaw of pechgraber2025 (synthetic numbers)", {"yaw_urad": 6.03, "settling_ms": 12.5})],
        stages=["pechgraber2025"],
        figures=[("Yaw vs time", fig)],
        errata_keys=["pechgraber2025"],
        command="pytest tests/test_report_browser.py",
        seeds=0,
        started=time.time(),
    )


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", "screenshot is not a PNG"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def browser():
    executable = _chromium()
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS, timeout=60_000)
        try:
            yield b
        finally:
            b.close()


def _inspect(browser, path: Path, screenshot: Path | None = None, clip_height: int | None = None) -> dict:
    """Open ``path`` at 1280 px and collect what the checks need."""
    page = browser.new_page(viewport={"width": WIDTH, "height": 900})
    out: dict = {"console_errors": [], "page_errors": [], "requests": []}
    page.on("console", lambda msg: out["console_errors"].append(msg.text) if msg.type == "error" else None)
    page.on("pageerror", lambda exc: out["page_errors"].append(str(exc)))
    page.on("request", lambda req: out["requests"].append(req.url))
    try:
        page.goto(path.as_uri(), wait_until="load")
        out["images"] = page.evaluate(
            "() => Array.from(document.images).map(i => ({src: i.src.slice(0, 22), complete: i.complete,"
            " w: i.naturalWidth, h: i.naturalHeight}))"
        )
        out["tables"] = page.evaluate(
            "() => Array.from(document.querySelectorAll('table')).map(t => ({id: t.id || t.className,"
            " rows: t.querySelectorAll('tbody tr').length}))"
        )
        out["scroll_width"], out["inner_width"] = page.evaluate(
            "() => [document.documentElement.scrollWidth, window.innerWidth]"
        )
        if screenshot is not None and clip_height is None:
            page.screenshot(path=str(screenshot), full_page=True)
        elif screenshot is not None:
            page.screenshot(path=str(screenshot), full_page=True, clip={"x": 0, "y": 0, "width": WIDTH, "height": clip_height})
    finally:
        page.close()
    return out


def _problems(seen: dict) -> list[str]:
    """Everything wrong with a page, as text (empty when the page is fine)."""
    problems = []
    if not seen["images"]:
        problems.append("no image")
    for img in seen["images"]:
        if not (img["complete"] and img["w"] > 0 and img["h"] > 0):
            problems.append(f"image did not decode: {img}")
        if not img["src"].startswith("data:image/"):
            problems.append(f"image not embedded: {img}")
    if not seen["tables"]:
        problems.append("no table")
    problems += [f"table without rows: {t}" for t in seen["tables"] if t["rows"] == 0]
    problems += [f"console error: {m}" for m in seen["console_errors"]]
    problems += [f"page error: {m}" for m in seen["page_errors"]]
    problems += [f"network request: {u}" for u in seen["requests"] if not u.startswith(("file:", "data:"))]
    if seen["scroll_width"] > WIDTH:
        problems.append(f"page is {seen['scroll_width']} px wide at a {WIDTH} px window")
    return problems


def test_report_in_headless_chromium(browser, tmp_path):
    index = _sample_report(tmp_path / "report")
    shot = tmp_path / "report-screenshot.png"
    seen = _inspect(browser, index, shot)
    assert _problems(seen) == []
    assert seen["inner_width"] == WIDTH
    assert len(seen["images"]) == 1
    # summary, two reproduced tables, the flattened results, the stage table, the versions table
    assert len(seen["tables"]) >= 6, seen["tables"]
    width, height = _png_size(shot)
    assert width == WIDTH and height > 900


def _available_papers() -> list[str]:
    import importlib

    from stagelab.reproduce import REGISTRY

    out = []
    for paper, module in REGISTRY.items():
        try:
            importlib.import_module(module)
        except ModuleNotFoundError:
            continue
        out.append(paper)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("paper", _available_papers())
def test_real_reproduction_report_in_chromium(browser, tmp_path, paper):
    """``stagelab reproduce PAPER --html DIR``, opened in Chromium, passes the same checks."""
    from typer.testing import CliRunner

    from stagelab.cli import app

    out = tmp_path / "report"
    result = CliRunner().invoke(app, ["reproduce", paper, "--no-progress", "--html", str(out)])
    assert result.exit_code == 0, result.output
    shot = tmp_path / "shot.png"
    seen = _inspect(browser, out / "index.html", shot, clip_height=2200)
    assert _problems(seen) == []
    assert _png_size(shot) == (WIDTH, 2200)
    if paper == "cho2022" and os.environ.get("STAGELAB_UPDATE_SCREENSHOT") == "1":
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shot, SCREENSHOT)


def test_checks_catch_a_broken_page(browser, tmp_path):
    """The same checks flag a broken image, an empty table, a console error and overflow."""
    bad = tmp_path / "bad.html"
    bad.write_text(
        "<!DOCTYPE html><html><body>"
        '<img src="data:image/png;base64,AAAA">'
        "<table><thead><tr><th>a</th></tr></thead><tbody></tbody></table>"
        '<div style="width:3000px">wide</div>'
        "<script>console.error('boom')</script>"
        "</body></html>",
        encoding="utf-8",
    )
    problems = " | ".join(_problems(_inspect(browser, bad)))
    for expected in ("image did not decode", "table without rows", "console error: boom", "px wide at a 1280 px window"):
        assert expected in problems, problems
