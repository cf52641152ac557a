"""Identification page ([Pechgraber2025] Section 4): grey-box fit of the stiction model to a record.

The record is an uploaded file (CSV or netCDF, read by
:func:`stagelab.dualstage.iodata.read_record`) or simulated as the CLI does it
(:func:`~stagelab.dualstage.identify_experiment.step_experiment`, then
:func:`~stagelab.dualstage.identify.simulate_record`). The fit is
:func:`~stagelab.sysid.timefit.fit_time_domain` with the free parameters
chosen on the page; the page shows the estimates with their standard errors
and provenance, the fit plots (:func:`stagelab.plots.sysid.identification_figure`)
and offers the identified stage file (:func:`~stagelab.dualstage.identify.identified_stage_toml`).
"""

from __future__ import annotations

import io
from html import escape
from pathlib import Path

import panel as pn

from stagelab.config import load_stage
from stagelab.dualstage.identify import identified_stage_toml, simulate_record, stiction_model
from stagelab.dualstage.identify_experiment import step_experiment
from stagelab.dualstage.iodata import read_record
from stagelab.dualstage import load
from stagelab.dualstage.params import IDENT_PARAM_NAMES, DualStage
from stagelab.errors import StageConfigError
from stagelab.fileio import figure_bytes
from stagelab.plots.sysid import identification_figure
from stagelab.sysid import fit_time_domain
from stagelab.units import parse_quantity

from stagelab.app.common import (CommandPane, ErrorBoard, Job, cli_text, html_table, page_layout, stage_select,
                                 upload_to_file)

__all__ = ["IdentifyPage"]

_KEYS = {"--step": "simulated", "--noise": "simulated", "--dt": "simulated", "--seed": "simulated",
         "step_duration": "simulated", "noise": "simulated", "seed": "simulated", "free": "free", "--free": "free",
         "stage": "stage"}

#: Resolution of the fit figure [dpi].
FIGURE_DPI = 80

#: Longest step of the simulated experiment the page runs [s] (the command line runs any).
MAX_STEP_S = 10.0


class IdentifyPage:
    """The identification page.

    Parameters
    ----------
    stage : str, optional
        Bundled dual-stage name or TOML path (geometry and initial values; default ``pechgraber2025``).
    """

    title = "Identification [Pechgraber2025]"

    def __init__(self, stage: str | None = None) -> None:
        self.stage_select = stage_select("dualstage", stage)
        first = self.stage_select.value
        self.source = pn.widgets.RadioButtonGroup(name="record", options=["simulated", "upload"], value="simulated")
        self.upload = pn.widgets.FileInput(name="record (CSV or netCDF)", accept=".csv,.nc", width=260)
        self.step = pn.widgets.TextInput(name="step", value="2 s", width=90)
        self.noise = pn.widgets.TextInput(name="noise", value="1 nm", width=90)
        self.seed = pn.widgets.IntInput(name="seed", value=0, width=80)
        self.free = pn.widgets.MultiChoice(name="free", options=list(IDENT_PARAM_NAMES),
                                           value=list(IDENT_PARAM_NAMES), width=420)
        self.fit_button = pn.widgets.Button(name="run fit", button_type="primary", width=160)
        self.download = pn.widgets.FileDownload(callback=self._identified_toml, filename="identified.toml",
                                                label="identified stage (.toml)", button_type="success", width=240,
                                                disabled=True)
        self.errors = ErrorBoard(_KEYS, ["stage", "upload", "simulated", "free"])
        self.cli = CommandPane()
        self.record_info = pn.pane.HTML("", margin=(0, 10))
        self.estimates = pn.pane.HTML("", margin=(0, 10), sizing_mode="stretch_width")
        self.figure = pn.pane.PNG(None, sizing_mode="stretch_width", max_width=760)
        self.job = Job("fit")
        self.stage_arg = first
        self.record = None
        self.record_arg: str | None = None
        self.result = None
        self.doc = None
        self.stage_select.param.watch(lambda e: self._set_stage(e.new), "value")
        self.upload.param.watch(self._on_upload, "value")
        self.source.param.watch(lambda e: self._show_cli(), "value")
        for w in (self.step, self.noise, self.seed, self.free):
            w.param.watch(lambda e: self._show_cli(), "value")
        self.fit_button.on_click(lambda e: self.run_fit())
        self._show_cli()

    def _set_stage(self, name: str) -> None:
        self.stage_arg = name
        self._show_cli()

    # ------------------------------------------------------------------ record
    def _on_upload(self, event) -> None:
        if event.new:
            self.read_upload(event.new, self.upload.filename or "record.csv")

    def read_upload(self, data: bytes, filename: str) -> None:
        """Read an uploaded record (outputs required); errors are shown beside the upload control."""
        self.record, self.record_arg = None, None
        path = None
        try:
            path = upload_to_file(data, filename)
            rec = read_record(path, require_outputs=True)
        except Exception as exc:
            self.errors.show(exc, "upload", folder=path.parent if path is not None else None)
            self.record_info.object = ""
            return
        self.errors.clear()
        self.record, self.record_arg = rec, Path(filename).name
        self.source.value = "upload"
        self.record_info.object = self._record_html(rec, Path(filename).name)
        self._show_cli()

    @staticmethod
    def _record_html(rec, label: str) -> str:
        src = rec.metadata.get("source", "measured (no source given in the file)")
        return (f"<p><b>record</b> {escape(label)}: {rec.n_samples} samples, dt = {rec.dt:g} s; "
                f"source: {escape(str(src))}</p>")

    def simulated_record(self, stage: DualStage):
        """The record the CLI's ``experiment`` + ``simulate-data`` give for the settings on screen."""
        exp = step_experiment(stage, step_duration=self.step_duration())
        return simulate_record(stage, exp.record, noise=parse_quantity(self.noise.value, "m", "--noise"),
                               seed=self.seed_value())

    def step_duration(self) -> float:
        """The ``step`` on screen [s], at most :data:`MAX_STEP_S`."""
        step = parse_quantity(self.step.value, "s", "--step")
        if not step <= MAX_STEP_S:
            raise StageConfigError(f"expected a step of at most {MAX_STEP_S:g} s on this page, received {step:g} s; "
                                   "run longer experiments with stagelab dualstage experiment", "--step")
        return step

    def seed_value(self) -> int:
        """The ``seed`` on screen (0 if empty)."""
        seed = self.seed.value
        if seed is not None and seed < 0:
            raise StageConfigError(f"expected a non-negative integer seed, received {seed}", "--seed")
        return int(seed or 0)

    # ------------------------------------------------------------------ fit
    def run_fit(self) -> None:
        """Fit in the background; estimates, figure and download when done."""
        try:
            doc = load_stage(self.stage_arg)
            stage = load(doc)
            free = list(self.free.value)
            if not free:
                raise StageConfigError("choose at least one free parameter", "--free")
            if self.source.value == "upload" and self.record is None:
                raise StageConfigError("no record uploaded; upload a CSV or netCDF record, or use a simulated one",
                                       "upload")
            self.step_duration()
            self.seed_value()
            parse_quantity(self.noise.value, "m", "--noise")
        except Exception as exc:
            self.errors.show(exc)
            return
        self.errors.clear()
        uploaded = self.record if self.source.value == "upload" else None

        def work():
            rec = uploaded if uploaded is not None else self.simulated_record(stage)
            result = fit_time_domain(stiction_model(stage), rec, free)
            figure = identification_figure(result, rec.inputs)  # drawn off the event loop: no pyplot state
            return doc, stage, rec, result, figure_bytes(figure, "png", dpi=FIGURE_DPI)

        fallback = "simulated" if uploaded is None else "upload"
        self.job.start(work, self._fit_done, lambda exc: self.errors.show(exc, fallback=fallback))

    def _fit_done(self, out) -> None:
        doc, stage, rec, result, png = out
        self.doc, self.result = doc, result
        if self.source.value == "simulated":
            self.record_info.object = self._record_html(rec, "simulated (not a measurement)")
        prov = [(e.name, stage.source(e.name), e.initial, e.unit) for e in result.parameters]
        self.estimates.object = (
            result._repr_html_()
            + html_table(prov, ["parameter", "initial value from", "initial", "unit"])
            + html_table([(k, v, f"{100 * (1 - v):.4f}") for k, v in result.nrmse.items()],
                         ["output", "NRMSE", "fit [%]"], [f"nrmse_{k}" for k in result.nrmse])
        )
        self.figure.object = png
        self.download.disabled = False
        self._show_cli()

    def _identified_toml(self) -> io.StringIO:
        try:
            return io.StringIO(identified_stage_toml(self.doc, self.result))
        except Exception as exc:
            self.errors.show(exc)
            raise

    # ------------------------------------------------------------------ CLI line
    def _show_cli(self) -> None:
        free = ",".join(self.free.value)
        cmds = []
        if self.source.value == "simulated":
            data = "record.csv"
            cmds.append(["stagelab", "dualstage", "experiment", self.stage_arg, "--out", "steps.csv",
                         "--step", self.step.value])
            cmds.append(["stagelab", "dualstage", "simulate-data", self.stage_arg, "--inputs", "steps.csv",
                         "--noise", self.noise.value, "--seed", str(self.seed.value), "--out", data])
        else:
            data = self.record_arg or "RECORD.csv"
        ident = ["stagelab", "dualstage", "identify", data, "--stage", self.stage_arg]
        if list(self.free.value) != list(IDENT_PARAM_NAMES):
            ident += ["--free", free]
        cmds.append(ident + ["--stage-out", "identified.toml"])
        self.cli.set(cli_text(*cmds))

    # ------------------------------------------------------------------ layout
    def view(self) -> pn.viewable.Viewable:
        """The page."""
        e = self.errors
        controls = pn.Column(
            "### Stage (geometry and initial values)",
            e.beside("stage", self.stage_select),
            "### Record",
            self.source,
            e.beside("upload", self.upload),
            e.beside("simulated", pn.Row(self.step, self.noise, self.seed)),
            "### Free parameters",
            e.beside("free", self.free),
            pn.Row(self.fit_button, self.job.panel),
            self.download,
            width=460,
        )
        results = pn.Column(e.page, self.record_info, "### Estimates", self.estimates, "### Fit", self.figure,
                            sizing_mode="stretch_width")
        return page_layout(controls, results, self.cli, self.title)
