"""The HTML report: content, self-containment, provenance, errata, notebook reprs."""

from __future__ import annotations

import base64
import re
import time
from html.parser import HTMLParser

import pytest

from stagelab import report
from stagelab.report import errata as errata_module
from stagelab.report import model, provenance
from stagelab.results import Reproduction, Status, Table, relative_error, status_class

ERRATA = """# Errata

## [Cho2022]

### Table 7, CM 100 % / CS 0 %: sign misprint
The paper prints -6.02; stagelab gives +6.0.

### Eq. (7) is not the derivative of Eq. (6)
Use the true derivative.

## [Pechgraber2025]

### Eq. (13): /R is /B
Derived.
"""


def _png() -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], [0, 1])
    ax.set_title("a line")
    return fig


def _reproduction() -> Reproduction:
    rows = [
        {"fo": 0.2, "paper": 1.5, "stagelab": 1.49, "rel_err": relative_error(1.49, 1.5)},
        {"fo": 0.4, "paper": 3.0, "stagelab": 3.02, "rel_err": relative_error(3.02, 3.0)},
    ]
    t3 = Table("table3", "Table 3: yaw vs FO [urad]", ["fo", "paper", "stagelab", "rel_err"], rows, Status.REPRODUCED, "within 3 %")
    t8 = Table(
        "table8",
        "Table 8: settling time [ms]",
        ["cs", "paper", "stagelab"],
        [{"cs": 0.8, "paper": 54.0, "stagelab": None, "status": Status.NOT_REPRODUCIBLE}],
        Status.NOT_REPRODUCIBLE,
        "the literal model has no transient at CS 80 %",
    )
    return Reproduction("cho2022", [t3, t8])


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def _parse(text: str) -> _Collect:
    p = _Collect()
    p.feed(text)
    return p


def test_report_contains_everything(tmp_path):
    fig = _png()
    started = time.time() - 3.0
    path = report.write_report(
        tmp_path / "out",
        title="Design check <X>",
        reproductions=[_reproduction()],
        results=[("Yaw of my stage", {"yaw_urad": 1.25, "inputs": {"fo": 0.8}})],
        stages=["pechgraber2025"],
        figures=[("my figure", fig)],
        command="stagelab reproduce cho2022 --html out",
        seeds={"noise": 7},
        started=started,
    )
    assert path == tmp_path / "out" / "index.html"
    text = path.read_text(encoding="utf-8")
    # title escaped, not injected
    assert "Design check &lt;X&gt;" in text and "<X>" not in text
    # summary and the reproduction labels with their reasons
    assert "the literal model has no transient at CS 80 %" in text
    assert re.search(r'class="badge bad">not reproducible<', text)
    assert re.search(r'class="badge ok">reproduced<', text)
    # the relative error of the first row, formatted
    assert "-0.006667" in text
    # results mapping flattened
    assert "inputs: fo" in text and "1.25" in text
    # stage parameters with provenance; the paper's own values and the assumptions
    assert "flexure.k1" in text and "47200 N/m" in text
    assert 'class="prov prov-paper">paper<' in text and 'class="prov prov-assumed">assumed<' in text
    # footer
    assert "stagelab reproduce cho2022 --html out" in text
    assert "noise = 7" in text
    m = re.search(r"Run time</dt><dd>([0-9.]+) s", text)
    assert m and float(m.group(1)) >= 3.0
    for dist in ("numpy", "matplotlib", "jinja2"):
        assert f"<td>{dist}</td>" in text
    # self-contained: no external resource, no script
    tags = _parse(text).tags
    assert not [t for t, a in tags if t == "script"]
    assert not [a for t, a in tags if t == "link"]
    imgs = [a["src"] for t, a in tags if t == "img"]
    assert len(imgs) == 1
    assert imgs[0].startswith("data:image/png;base64,")
    assert base64.b64decode(imgs[0].split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert not re.search(r"(src|href)=\"(https?:)?//", text)


def test_stage_parameters_walks_tables_and_arrays():
    data = {
        "kind": "lmstage",
        "name": "x",
        "platform": {"mass": {"value": "97.5 kg", "source": "paper", "note": "Table 2"}, "width": 0.5},
        "blocks": [{"x": {"value": "0.1 m", "source": "assumed"}}, {"x": 0.2}],
    }
    params = report.stage_parameters(data)
    assert params == [
        {"key": "platform.mass", "value": "97.5 kg", "source": "paper", "note": "Table 2"},
        {"key": "platform.width", "value": "0.5", "source": "not stated", "note": ""},
        {"key": "blocks[0].x", "value": "0.1 m", "source": "assumed", "note": ""},
        {"key": "blocks[1].x", "value": "0.2", "source": "not stated", "note": ""},
    ]


def test_errata_sections():
    whole = report.errata_sections(ERRATA, ["cho2022"])
    assert [h for h, _ in whole] == ["[Cho2022]"]
    assert "-6.02" in whole[0][1] and "/R is /B" not in whole[0][1]
    sub = report.errata_sections(ERRATA, ["cho2022/table 7"])
    assert len(sub) == 1 and "-6.02" in sub[0][1] and "Eq. (7)" not in sub[0][1]
    assert report.errata_sections(ERRATA, ["pechgraber2025"])[0][0] == "[Pechgraber2025]"
    assert report.errata_sections(ERRATA, ["nobody2099"]) == []
    # duplicates collapse
    assert len(report.errata_sections(ERRATA, ["cho2022", "cho2022"])) == 1


def test_errata_source_is_stated(tmp_path):
    repo = report.load_errata()
    assert repo is not None and repo.origin == "repository"
    assert repo.path.endswith("docs/errata.md")
    snap = report.load_errata(prefer_repository=False)
    assert snap is not None and snap.origin == "bundled snapshot"
    # both papers have a section in the shipped snapshot
    assert {h for h, _ in report.errata_sections(snap.text, ["cho2022", "pechgraber2025"])} == {"[Cho2022]", "[Pechgraber2025]"}
    text = report.render_report(title="t", errata_keys=["cho2022"], errata=snap)
    assert "bundled snapshot" in text and "may be older" in text


def test_result_entries_of_every_kind():
    import numpy as np
    import xarray as xr

    ds = xr.Dataset({"yaw_urad": (("cm", "cs"), np.arange(6.0).reshape(2, 3))}, coords={"cm": [0, 0.5], "cs": [0, 0.5, 1]})
    tables = []
    for entry in (
        {"a": 1.0},
        [{"x": 1, "y": 2}, {"x": 3, "z": 4}],
        {"title": "T", "columns": ["p"], "rows": [{"p": 1}]},
        ds,
        _reproduction(),
    ):
        tables.extend(model.as_result_tables(entry))
    assert [len(t.rows) for t in tables] == [1, 2, 1, 6, 2, 1]
    assert tables[1].columns == ["x", "y", "z"]
    assert tables[3].columns == ["cm", "cs", "yaw_urad"]
    with pytest.raises(TypeError, match="cannot show a int"):
        model.as_result_tables(3)
    with pytest.raises(ValueError, match="not a PNG"):
        model.as_figure(b"hello")


def test_reprs_are_readable():
    rep = _reproduction()
    t = rep.tables[0]
    text = repr(t)
    assert "table3" in text and "reproduced" in text and "1.49" in text and "3.02" in text
    assert "within 3 %" in text
    summary = repr(rep)
    assert "cho2022" in summary and "table8" in summary and "not reproducible" in summary
    page = rep._repr_html_()
    tags = _parse(page).tags
    assert sum(1 for tag, _ in tags if tag == "table") == 2
    assert sum(1 for tag, _ in tags if tag == "tr") == (1 + 2) + (1 + 1)  # header + rows of both tables
    assert "<td class=\"num\">1.49</td>" in t._repr_html_()
    # the dataclass fields and equality are untouched
    assert t == Table(t.key, t.title, t.columns, t.rows, t.status, t.note)


def test_cli_reproduce_html(tmp_path, monkeypatch):
    """``stagelab reproduce PAPER --html DIR`` writes the report with the figures embedded."""
    from typer.testing import CliRunner

    import stagelab.cli.reproduce as cli_reproduce
    from stagelab.cli import app

    calls = []

    def fake_run(name, figures_dir=None, progress=True):
        calls.append((name, figures_dir))
        fig = _png()
        path = figures_dir / "fig10.png"
        fig.savefig(path)
        rep = _reproduction()
        rep.figures.append(path)
        return rep

    monkeypatch.setattr(cli_reproduce, "run_reproduction", fake_run)
    out = tmp_path / "html"
    result = CliRunner().invoke(app, ["reproduce", "cho2022", "--html", str(out), "--json", str(tmp_path / "r.json")])
    assert result.exit_code == 0, result.output
    assert calls == [("cho2022", out / "figures")]
    text = (out / "index.html").read_text(encoding="utf-8")
    assert text.count('<img src="data:image/png;base64,') == 1
    assert "Table 3: yaw vs FO" in text and "not reproducible" in text
    assert "Errata that apply" in text and "[Cho2022]" in text
    assert "wrote" in result.output


def test_write_html_without_option_writes_nothing(tmp_path):
    from stagelab.cli.emit import Report, write_html

    assert write_html(None, Report("x", results=[{"a": 1}])) is None
    path = write_html(tmp_path / "r", Report("x", results=[{"a": 1}], command=["stagelab", "yaw", "my stage.toml"]))
    assert path.is_file() and "stagelab yaw &#39;my stage.toml&#39;" in path.read_text()


def test_status_colours_follow_the_label():
    c = status_class
    # reproduced, calibrated, not reproducible, predicted
    assert [c(s) for s in Status] == ["ok", "cal", "bad", "ok"]
    assert c("recovered") == "ok" and c("not recovered within 0.001 of the truth") == "bad"
    assert c("reproduced (misprint)") == "ok"
    assert c("sign erratum") == c("missing in print") == "cal"
    assert c("agrees") == "ok" and c("unstable") == "bad" and c("something else") == "plain"


def test_errata_key_without_a_section_is_named(tmp_path):
    errata = report.ErrataText(ERRATA, "repository", "docs/errata.md", "0" * 64)
    text = report.render_report(title="t", errata_keys=["cho2022/table 7", "cho2022/no such entry"], errata=errata)
    assert "-6.02" in text and "Eq. (7)" not in text
    assert "No errata section found for: cho2022/no such entry." in text


def test_errata_numbered_items_are_entries():
    text = """## [Cho2022]

Intro.

1. **Drive force — confirmed.** F = m a.
   More about Table 7 here, not in the title.
2. **Table 7 — reproduced in 35 of 36 cells.** One misprint
   across two lines.
3. **Table 11 — not reproducible.** Inputs missing.

## [Pechgraber2025]
"""
    found = report.errata_sections(text, ["cho2022/table 7"])
    assert len(found) == 1
    body = found[0][1]
    assert body.startswith("2. **Table 7") and "two lines" in body and "Drive force" not in body and "Table 11" not in body
    assert report.errata_sections(text, ["cho2022/table 11"])[0][1].startswith("3. **Table 11")
    # the real errata document parses into entries for both papers
    real = report.load_errata()
    for paper in ("cho2022", "pechgraber2025"):
        (head, body), = report.errata_sections(real.text, [paper])
        assert errata_module._entries(body), paper


def test_validated_parameter_object_as_stage():
    from stagelab.dualstage import load

    section = provenance.stage_section(load("pechgraber2025"))
    k1 = next(p for p in section.parameters if p["key"] == "k1")
    assert k1["value"] == "47200 (SI)" and k1["source"] == "paper"
    assert section.counts.get("paper", 0) >= 20


def test_html_dir_is_checked_before_any_computation(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import stagelab.cli.reproduce as cli_reproduce
    from stagelab.cli import app

    def must_not_run(*args, **kwargs):
        raise AssertionError("the reproduction ran although --html is unusable")

    monkeypatch.setattr(cli_reproduce, "run_reproduction", must_not_run)
    afile = tmp_path / "a-file"
    afile.write_text("x")
    result = CliRunner().invoke(app, ["reproduce", "cho2022", "--html", str(afile)])
    flat = lambda text: " ".join(text.replace("│", " ").split())  # noqa: E731 - rich boxes wrap the message
    assert result.exit_code == 2
    assert "is a file; expected a directory" in flat(result.output)
    (tmp_path / "d" / "index.html").mkdir(parents=True)
    result = CliRunner().invoke(app, ["reproduce", "cho2022", "--html", str(tmp_path / "d")])
    assert result.exit_code == 2 and "is a directory" in flat(result.output) and "is a file" not in flat(result.output)


def test_report_module_does_not_import_the_cli():
    import ast
    from pathlib import Path

    imported = []
    for path in Path(report.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        imported += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module]
    assert not [m for m in imported if m.split(".")[0] == "cli" or m.startswith("stagelab.cli")], imported
