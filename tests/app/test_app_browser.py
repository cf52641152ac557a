"""The app in a real browser: headless Chromium (playwright) drives the served pages.

The server runs in a thread on a free 127.0.0.1 port. Each test loads a page,
changes a control the way a person would and checks the number the page
shows against the library. Skipped, with the reason, where playwright or
Chromium is not installed. With ``STAGELAB_UPDATE_SCREENSHOT=1`` the
screenshots of the pages are written to ``docs/img/app-*.png`` (as committed)::

    STAGELAB_UPDATE_SCREENSHOT=1 pytest tests/app/test_app_browser.py
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

pytest.importorskip("panel", reason="the app needs Panel (pip install stagelab[app])")
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")

#: Panel 1.9 announces renames for 2.0 (``name`` -> ``label``); the app keeps the 1.4+ spelling.
pytestmark = pytest.mark.filterwarnings("ignore:.*deprecated and will be removed in version 2.0:PendingDeprecationWarning")

from stagelab.app.server import serve  # noqa: E402
from stagelab.app.startup import free_port  # noqa: E402
from stagelab.control import loop_margins  # noqa: E402
from stagelab.control import PID, Controller  # noqa: E402
from stagelab.dualstage.control.controller import build_control  # noqa: E402
from stagelab.dualstage import load as load_dual  # noqa: E402
from stagelab.dualstage.control.spec import read_controller  # noqa: E402
from stagelab.dualstage.identify import simulate_record  # noqa: E402
from stagelab.dualstage.identify_experiment import step_experiment  # noqa: E402
from stagelab.dualstage.iodata import write_csv  # noqa: E402
from stagelab.lmstage import load, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
IMG = ROOT / "docs" / "img"
TIMEOUT_MS = 180_000  # first loads compile the numba kernels on a cold cache


def _chromium() -> str:
    for candidate in (os.environ.get("STAGELAB_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium")):
        if candidate and Path(candidate).is_file():
            return candidate
    pytest.skip("no Chromium found (/usr/bin/chromium): install Debian's 'chromium' package to run the browser tests")


@pytest.fixture(scope="module")
def base_url():
    port = free_port()
    server = serve(None, port=port, show=False, threaded=True)
    yield f"http://127.0.0.1:{port}"
    server.stop()


@pytest.fixture(scope="module")
def browser():
    executable = _chromium()
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, headless=True)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    pg = browser.new_page(viewport={"width": 1400, "height": 1000})
    pg.set_default_timeout(TIMEOUT_MS)
    pg.set_default_navigation_timeout(TIMEOUT_MS)
    yield pg
    pg.close()


def _shot(pg, name: str, tmp_path: Path) -> None:
    path = IMG / name if os.environ.get("STAGELAB_UPDATE_SCREENSHOT") == "1" else tmp_path / name
    pg.screenshot(path=str(path), full_page=True)
    assert path.stat().st_size > 10_000


def _value(pg, key: str) -> str:
    return pg.locator(f'[data-key="{key}"]').inner_text().strip()


def _set(pg, label: str, value: str) -> None:
    field = pg.get_by_label(label, exact=True)
    field.fill(value)
    field.press("Enter")


def test_lmstage_page_shows_the_library_yaw_for_a_new_fo(page, base_url, tmp_path):
    page.goto(f"{base_url}/lmstage")
    page.locator('[data-key="yaw_urad"]').wait_for(timeout=TIMEOUT_MS)
    expected = f"{simulate(load('cho2022-no1').with_study(fo=0.7)).yaw * 1e6:.4g}"
    _set(page, "FO", "0.7")
    sync_api.expect(page.locator('[data-key="yaw_urad"]')).to_have_text(expected, timeout=TIMEOUT_MS)
    page.get_by_text("stagelab yaw cho2022-no1 --fo 0.7").wait_for(timeout=TIMEOUT_MS)
    _set(page, "FO", "2")
    page.get_by_text("error: --fo: expected a force offset FO").wait_for(timeout=TIMEOUT_MS)
    _set(page, "FO", "")
    page.get_by_text("error: --fo: expected a number, got an empty field").wait_for(timeout=TIMEOUT_MS)
    _set(page, "FO", "0.7")
    page.get_by_text("error: --fo").wait_for(state="hidden", timeout=TIMEOUT_MS)
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('yaw_map').data.image[0].shape[0] === 7",
                           timeout=TIMEOUT_MS)  # figure, then map, follow in the background
    page.wait_for_timeout(1500)
    _shot(page, "app-lmstage.png", tmp_path)


def test_loop_page_shows_the_phase_margin_of_loop_margins_for_a_new_gain(page, base_url, tmp_path):
    page.goto(f"{base_url}/loop")
    page.locator('[data-key="pm_stiction_yaw"]').wait_for(timeout=TIMEOUT_MS)
    table1 = read_controller("pechgraber2025")
    p1 = table1.channels[0].pid
    c = Controller(PID(4.0e4, p1.ki, p1.kd, p1.tf), table1.channels[0].notches)
    md = build_control("pechgraber2025", table1).regime("stiction")
    m = loop_margins(lambda f: c.frequency_response(f) * md.channel_response(0, f), f_min=0.1, f_max=5000.0, n=20000)
    expected = f"{m.phase_margin_deg:.4g}"
    assert _value(page, "pm_stiction_yaw") != expected
    _set(page, "kp", "40000")
    page.get_by_text("stagelab dualstage loop pechgraber2025 --controller controller.toml").wait_for(timeout=TIMEOUT_MS)
    sync_api.expect(page.locator('[data-key="pm_stiction_yaw"]')).to_have_text(expected, timeout=TIMEOUT_MS)
    page.get_by_text("coupled D': stable").wait_for(timeout=TIMEOUT_MS)
    _shot(page, "app-loop.png", tmp_path)
    page.locator('input[type="file"]').set_input_files(
        files=[{"name": "bad.toml", "mimeType": "application/toml", "buffer": b"kind = 'dualstage'\n[platform\n"}])
    page.get_by_text("error: bad.toml is not valid TOML: Expected ']'").wait_for(timeout=TIMEOUT_MS)
    assert _value(page, "pm_stiction_yaw") == expected  # the stage on screen stays


def test_identify_page_shows_the_error_of_a_malformed_csv_and_fits_an_uploaded_record(page, base_url, tmp_path):
    page.goto(f"{base_url}/identify")
    page.get_by_text("Equivalent command line").wait_for(timeout=TIMEOUT_MS)
    page.locator('input[type="file"]').set_input_files(
        files=[{"name": "bad.csv", "mimeType": "text/csv", "buffer": b"t [s],F_a [N]\n0,1\nfoo,bar\n"}])
    err = page.get_by_text("error: bad.csv, line 3 (data row 1): 'foo' in column 't [s]' is not a number")
    err.wait_for(timeout=TIMEOUT_MS)
    assert "\n" not in err.inner_text().strip()
    stage = load_dual("pechgraber2025")
    record = simulate_record(stage, step_experiment(stage, step_duration=0.5).record, noise=1e-9, seed=0)
    csv = write_csv(record, tmp_path / "record.csv").read_bytes()
    page.locator('input[type="file"]').set_input_files(files=[{"name": "record.csv", "mimeType": "text/csv",
                                                               "buffer": csv}])
    page.get_by_text(f"record.csv: {record.n_samples} samples").wait_for(timeout=TIMEOUT_MS)
    err.wait_for(state="hidden", timeout=TIMEOUT_MS)
    page.get_by_role("button", name="run fit").click()
    page.locator('[data-key="nrmse_y1"]').wait_for(timeout=TIMEOUT_MS)
    page.get_by_text("fit: done").wait_for(timeout=TIMEOUT_MS)
    page.wait_for_timeout(1000)  # the fit figure (PNG) is the last to arrive
    _shot(page, "app-identify.png", tmp_path)
