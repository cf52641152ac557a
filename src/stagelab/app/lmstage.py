"""LM-stage page ([Cho2022]): yaw of an offset-driven platform, live.

Controls named as the options of ``stagelab yaw`` (FO, CM, CS, PA, mu,
damping, formulation, numerics, pa-model, point); on every change the page
calls :func:`stagelab.lmstage.simulate` as the command does and shows its
numbers; once the controls are still for a moment, the yaw response
(:func:`stagelab.plots.lmstage.yaw_response_figure`, drawn to PNG in a
background thread) and a CM x CS map of the converged yaw around the design
(one batched call of :func:`stagelab.lmstage.yaw_metrics` per CS row, dropped
when the controls change again). A button runs the balancing-weight design
(:func:`stagelab.lmstage.design.optimise`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import panel as pn
from bokeh.models import ColorBar, ColumnDataSource, LinearColorMapper
from bokeh.plotting import figure as bokeh_figure

from stagelab.errors import StageConfigError
from stagelab.fileio import figure_bytes
from stagelab.lmstage.design import optimise, space_from_table
from stagelab.lmstage.metrics import point_names, point_y
from stagelab.lmstage.yaw_summary import YawRow, yaw_rows
from stagelab.lmstage import (FORMULATIONS, NUMERICS, PA_MODELS, LMStage, Numerics, YawModel, YawResult, load, simulate,
                             yaw_metrics)
from stagelab.plots.lmstage import yaw_response_figure
from stagelab.units import parse_quantity

from stagelab.app.common import (CommandPane, Debounced, ErrorBoard, ErrorPane, Job, cli_number, cli_text, error_line,
                                 fmt, html_table, page_layout, stage_select, upload_to_file)

__all__ = ["LMStagePage", "MAP_OFFSETS"]

#: Offsets of the CM x CS map from the current design (fractions).
MAP_OFFSETS = np.linspace(-0.3, 0.3, 7)

#: Resolution of the yaw response figure [dpi].
FIGURE_DPI = 90

#: Quiet time after the last change before the figure and the map are redrawn [ms].
PLOTS_DELAY_MS = 250

#: Error keys of the library / the CLI -> the control that shows them.
_KEYS = {"fo": "FO", "--fo": "FO", "cm": "CM", "--cm": "CM", "cs": "CS", "--cs": "CS", "rails": "CS",
         "pa": "PA", "--pa": "PA", "mu": "mu", "--mu": "mu", "damping": "damping", "--damping": "damping",
         "formulation": "formulation", "numerics": "numerics", "pa_model": "pa-model", "--pa-model": "pa-model",
         "point": "point", "--point": "point"}

#: with_study parameter -> CLI option.
_OPTIONS = {"fo": "--fo", "cm": "--cm", "cs": "--cs", "pa": "--pa", "mu": "--mu", "damping": "--damping"}


class LMStagePage:
    """The LM-stage page: controls, numbers, figures, balancing-weight design.

    Parameters
    ----------
    stage : str, optional
        Bundled stage name or TOML path to start with (default the first bundled LM stage).
    """

    title = "LM stage [Cho2022]"

    def __init__(self, stage: str | None = None) -> None:
        self.stage_select = stage_select("lmstage", stage)
        first = self.stage_select.value
        self.upload = pn.widgets.FileInput(name="stage file (TOML)", accept=".toml", width=220)
        self.fo = pn.widgets.FloatInput(name="FO", step=0.05, width=110)
        self.cm = pn.widgets.FloatInput(name="CM", step=0.05, width=110)
        self.cs = pn.widgets.FloatInput(name="CS", step=0.05, width=110)
        self.pa = pn.widgets.TextInput(name="PA", width=110)
        self.mu = pn.widgets.FloatInput(name="mu", step=0.001, width=110)
        self.damping = pn.widgets.TextInput(name="damping", width=140)
        self.formulation = pn.widgets.Select(name="formulation", options=list(FORMULATIONS), width=150)
        self.numerics = pn.widgets.Select(name="numerics", options=list(NUMERICS), width=130)
        self.pa_model = pn.widgets.Select(name="pa-model", options=list(PA_MODELS), width=130)
        self.points = pn.widgets.MultiChoice(name="point", options=[], width=260)
        self.design_button = pn.widgets.Button(name="suggest balancing weight", button_type="primary", width=220)
        controls = ["stage", "FO", "CM", "CS", "PA", "mu", "damping", "formulation", "numerics", "pa-model", "point"]
        self.errors = ErrorBoard(_KEYS, controls)
        self.cli = CommandPane()
        self.numbers = pn.pane.HTML("", sizing_mode="stretch_width", margin=(0, 10))
        self.figure = pn.pane.PNG(None, sizing_mode="stretch_width", max_width=720)
        self.map_source = ColumnDataSource({"image": [np.zeros((2, 2))], "x": [0.0], "y": [0.0], "dw": [1.0], "dh": [1.0]},
                                           name="yaw_map")
        self.map_marker = ColumnDataSource({"x": [0.0], "y": [0.0]})
        self.map_mapper = LinearColorMapper(palette="Viridis256")
        self.map_pane = pn.pane.Bokeh(self._map_figure(), margin=(0, 10))
        self.map_error = ErrorPane()
        self.design_job = Job("balancing-weight design")
        self.figure_job = Job("figure")
        self.map_job = Job("map").hide_progress()
        self.map_yaw: np.ndarray | None = None
        self.design_out = pn.pane.HTML("", margin=(0, 10))
        self.design_cli = ""
        self.base: LMStage | None = None
        self.stage_arg = first
        self.result: YawResult | None = None
        self.values: dict[str, Any] = {}
        self.timings: dict[str, float] = {}
        self._loading = False
        self.changed: str | None = None  # the control changed last (where an error without a key is shown)
        self.generation = 0  # counts the changes
        self.plots_later = Debounced(self.update_plots, PLOTS_DELAY_MS)
        self.load(first)
        self.stage_select.param.watch(lambda e: self.load(e.new), "value")
        self.upload.param.watch(self._on_upload, "value")
        for w in (self.fo, self.cm, self.cs, self.pa, self.mu, self.damping, self.formulation, self.numerics,
                  self.pa_model, self.points):
            w.param.watch(self._on_control, "value")
        self.design_button.on_click(lambda _e: self.run_design())

    # ------------------------------------------------------------------ loading
    def load(self, stage: str | Path, label: str | None = None) -> None:
        """Load a stage (bundled name or TOML path) and show it at its own FO, CM, CS, mu."""
        try:
            base = load(stage)
        except Exception as exc:  # a bad file: shown, the previous stage stays
            self.errors.show(exc, "stage", folder=Path(stage).parent if label else None)
            return
        self.base = base
        self.stage_arg = label or str(stage)
        self._loading = True
        try:
            self.fo.value, self.cm.value, self.cs.value, self.mu.value = base.fo, base.cm, base.cs, base.mu
            pa_now = -max((b.rail_offset for b in base.blocks), key=abs)
            self.pa.value = ""
            self.pa.placeholder = f"{pa_now * 1e6:g} um (stage)"
            self.damping.value = ""
            self.damping.placeholder = f"{base.blocks[0].damping * 1e-3:g} N*s/mm (stage)"
            self.points.options = point_names(base)
            self.points.value = []
        finally:
            self._loading = False
        self.update()

    def _on_upload(self, event) -> None:
        if event.new is None:
            return
        try:
            path = upload_to_file(event.new, self.upload.filename or "stage.toml")
        except Exception as exc:
            self.errors.show(exc, "stage")
            return
        self.load(path, label=Path(self.upload.filename or path.name).name)

    def _on_control(self, event) -> None:
        if not self._loading:
            self.changed = event.obj.name
            self.update()

    # ------------------------------------------------------------------ inputs
    def study(self) -> dict[str, float | None]:
        """The study parameters of :meth:`LMStage.with_study` that differ from the stage's own (None: unchanged)."""
        b = self.base
        out: dict[str, float | None] = {}
        for key, widget, own in (("fo", self.fo, b.fo), ("cm", self.cm, b.cm), ("cs", self.cs, b.cs),
                                 ("mu", self.mu, b.mu)):
            v = widget.value
            if v is None:
                raise StageConfigError("expected a number, got an empty field", _OPTIONS[key])
            out[key] = None if math.isclose(float(v), own, rel_tol=0.0, abs_tol=1e-12) else float(v)
        out["pa"] = self._quantity(self.pa.value, "m", "--pa")
        out["damping"] = self._quantity(self.damping.value, "N*s/m", "--damping")
        return out

    @staticmethod
    def _quantity(text: str, unit: str, key: str) -> float | None:
        text = (text or "").strip()
        if not text:
            return None
        try:
            return float(text)  # bare numbers are SI, as on the command line
        except ValueError:
            return parse_quantity(text, unit, key)

    def cli_args(self) -> list[str]:
        """``stagelab yaw`` with the options that reproduce the page."""
        s = self.values
        args = ["stagelab", "yaw", self.stage_arg]
        for key in ("fo", "cm", "cs", "mu"):
            if s.get(key) is not None:
                args += [_OPTIONS[key], cli_number(s[key])]
        if (self.pa.value or "").strip():
            args += ["--pa", self.pa.value.strip()]
        if (self.damping.value or "").strip():
            args += ["--damping", self.damping.value.strip()]
        if self.formulation.value != FORMULATIONS[0]:
            args += ["--formulation", self.formulation.value]
        if self.numerics.value != NUMERICS[0]:
            args += ["--numerics", self.numerics.value]
        if self.pa_model.value != PA_MODELS[0]:
            args += ["--pa-model", self.pa_model.value]
        for name in self.points.value:
            args += ["--point", name]
        return args

    # ------------------------------------------------------------------ computing
    def stage(self) -> LMStage:
        """The stage with the study parameters on screen applied."""
        self.values = self.study()
        try:
            return self.base.with_study(**self.values)
        except StageConfigError as exc:
            if exc.key in _OPTIONS:  # as the CLI names it
                raise StageConfigError(exc.message, _OPTIONS[exc.key]) from None
            raise

    def update(self) -> None:
        """Recompute the numbers now; the figure and the map once the controls are still (:class:`Debounced`)."""
        if self.base is None:
            return
        started, cpu = time.perf_counter(), time.process_time()
        self.generation += 1  # a map of the previous values still being computed stops
        try:
            st = self.stage()
            for name in self.points.value:
                point_y(st, name)
            model = YawModel.coerce(self.formulation.value, pa_model=self.pa_model.value)
            model.lever_arm(st)  # a reading the formulation cannot take fails here, beside its control
            res = simulate(st, model, self.numerics.value)
            res.motion.check()  # as stagelab yaw: no numbers for a platform standing still
        except Exception as exc:
            self.errors.show(exc, fallback=self.changed)
            self.cli.set(cli_text(self.cli_args() if self.values else ["stagelab", "yaw", self.stage_arg]))
            return
        self.errors.clear()
        self.result = res
        self.numbers.object = self.numbers_html(st, res)
        self.cli.set(cli_text(self.cli_args()))
        self.timings["numbers_s"] = time.perf_counter() - started
        self.timings["numbers_cpu_s"] = time.process_time() - cpu
        self.plots_later()

    def rows(self, st: LMStage, res: YawResult) -> list[YawRow]:
        """The rows of the run as ``stagelab yaw`` prints them (:func:`stagelab.lmstage.yaw_summary.yaw_rows`)."""
        model = YawModel.coerce(self.formulation.value, pa_model=self.pa_model.value)
        return yaw_rows(st, res, model, Numerics.coerce(self.numerics.value), self.points.value,
                        self.base.study_tables)

    def numbers_html(self, st: LMStage, res: YawResult) -> str:
        rows = self.rows(st, res)
        return html_table([(q, v, u) for q, v, u, _ in rows], ["quantity", "value", "unit"], [k for *_, k in rows])

    def displayed(self, key: str) -> str:
        """The text of a number as shown (``key`` of :meth:`rows`); for tests and scripts."""
        st = self.stage()
        for _, value, _, k in self.rows(st, self.result):
            if k == key:
                return fmt(value)
        raise KeyError(key)

    def update_plots(self) -> None:
        """The yaw response figure, then the CM x CS map, both drawn off the event loop (the next change waits for neither)."""
        if self.result is None:
            return
        result, generation, started = self.result, self.generation, time.perf_counter()
        try:
            grid = self.map_inputs()
        except Exception as exc:  # the figure is drawn; the map's pane says why there is no map
            grid = None
            self._map_failed(exc)

        def work() -> bytes | None:
            if self.generation != generation:
                return None
            # a figure of stagelab.plots has no pyplot state: it is drawn in this thread as in any other
            return figure_bytes(yaw_response_figure(result), "png", dpi=FIGURE_DPI)

        def done(png: bytes | None) -> None:
            if png is None:
                return
            self.figure.object = png
            self.timings["figure_s"] = time.perf_counter() - started
            if grid is not None:
                self.update_map(generation, *grid)

        self.figure_job.request(work, done, self._map_failed)

    def update_map(self, generation: int, cm: np.ndarray, cs: np.ndarray, stages: list[LMStage],
                   options: dict) -> None:
        """The CM x CS map of :meth:`map_inputs` in the background: one batch per CS row, dropped on a newer change."""
        started = time.perf_counter()

        def work() -> np.ndarray | None:
            rows = []
            for i in range(cs.size):
                if self.generation != generation:
                    return None
                rows.append(yaw_metrics(stages[i * cm.size:(i + 1) * cm.size], **options)["yaw_urad"])
            return np.asarray(rows)

        def done(yaw: np.ndarray | None) -> None:
            if yaw is not None:
                self._map_done(cm, cs, yaw)
                self.timings["map_s"] = time.perf_counter() - started

        self.map_job.request(work, done, self._map_failed)

    def map_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """CM and CS values of the map: :data:`MAP_OFFSETS` around the current design, kept in range."""
        st = self.result.stage
        cm = np.unique(np.clip(st.cm + MAP_OFFSETS, -1.0, 1.0))
        cs = np.unique(np.clip(st.cs + MAP_OFFSETS, -0.9, 1.0))
        return cm, cs

    def map_inputs(self) -> tuple[np.ndarray, np.ndarray, list[LMStage], dict]:
        """Grid, stages (row-major over CS, then CM) and :func:`yaw_metrics` options of the map."""
        cm, cs = self.map_grid()
        study = dict(self.values)
        stages = [self.base.with_study(**{**study, "cm": float(a), "cs": float(b)}) for b in cs for a in cm]
        model = YawModel.coerce(self.formulation.value, pa_model=self.pa_model.value)
        return cm, cs, stages, {"model": model, "numerics": self.numerics.value}

    def _map_failed(self, exc: BaseException) -> None:
        self.map_error.show(error_line(exc))

    def _map_done(self, cm: np.ndarray, cs: np.ndarray, yaw: np.ndarray) -> None:
        """Draw the converged yaw [urad], shape (n_cs, n_cm)."""
        self.map_error.show("")
        self.map_yaw = yaw
        dx = (cm[-1] - cm[0]) / max(cm.size - 1, 1)
        dy = (cs[-1] - cs[0]) / max(cs.size - 1, 1)
        self.map_source.data = {"image": [yaw], "x": [cm[0] * 100 - dx * 50], "y": [cs[0] * 100 - dy * 50],
                                "dw": [(cm[-1] - cm[0] + dx) * 100], "dh": [(cs[-1] - cs[0] + dy) * 100]}
        finite = yaw[np.isfinite(yaw)]
        if finite.size:
            self.map_mapper.low, self.map_mapper.high = float(finite.min()), float(finite.max())
        st = self.result.stage
        self.map_marker.data = {"x": [st.cm * 100], "y": [st.cs * 100]}

    def _map_figure(self):
        p = bokeh_figure(width=430, height=360, title="converged yaw [urad] over CM x CS (design: cross)",
                         x_axis_label="CM [%]", y_axis_label="CS [%]", tools="hover,save",
                         tooltips=[("CM [%]", "$x{0.0}"), ("CS [%]", "$y{0.0}"), ("yaw [urad]", "@image{0.0000}")])
        p.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.map_source, color_mapper=self.map_mapper)
        p.scatter("x", "y", source=self.map_marker, marker="cross", size=16, color="red", line_width=2)
        p.add_layout(ColorBar(color_mapper=self.map_mapper, width=10), "right")
        return p

    # ------------------------------------------------------------------ design
    def run_design(self) -> None:
        """Balancing-weight design of the stage on screen with its own guides (:func:`optimise`), in the background."""
        try:
            st = self.stage()
            space = dataclasses.replace(space_from_table(st, self.base.study_tables.get("design")), guides=())
        except Exception as exc:
            self.errors.show(exc)
            return
        formulation, numerics = self.formulation.value, self.numerics.value
        pa_model = self.pa_model.value if self.pa_model.value != PA_MODELS[0] else None
        self.design_job.start(lambda: optimise(st, space, YawModel.coerce(formulation, pa_model=pa_model), numerics),
                              self._design_done, lambda exc: self.errors.show(exc))

    def _design_done(self, res) -> None:
        rows = [("balancing weight", res.balancing_mass, "kg"), ("at y", res.balancing_y * 1e3, "mm"),
                ("guides", ", ".join(res.guides), ""), ("worst-case yaw error", res.yaw_error * 1e6, "um"),
                ("as given", res.baseline_yaw_error * 1e6, "um"), ("worst case in", res.worst_phase, "")]
        self.design_out.object = html_table(rows, ["balancing-weight design", "value", "unit"],
                                            ["balancing_mass_kg", "balancing_y_mm", None, "design_yaw_error_um"])
        args = ["stagelab", "design", self.stage_arg]
        args += [a for i, g in enumerate(res.guides) for a in ("--guides", f"rail{i + 1}={g}")]
        if self.formulation.value != FORMULATIONS[0]:
            args += ["--formulation", self.formulation.value]
        notes = []
        if any(v is not None for v in self.values.values()):
            notes.append("the design ran on the stage with FO/CM/CS/PA/mu/damping as on screen; "
                         "`stagelab design` takes them from the stage file (--set)")
        self.design_cli = cli_text(args, notes=notes)
        self.cli.set(cli_text(self.cli_args()) + "\n" + self.design_cli)

    # ------------------------------------------------------------------ layout
    def view(self) -> pn.viewable.Viewable:
        """The page."""
        e = self.errors
        controls = pn.Column(
            "### Stage",
            pn.Row(e.beside("stage", self.stage_select), self.upload),
            "### Study parameters ([Cho2022] Eqs. (13), (17), (18))",
            pn.Row(e.beside("FO", self.fo), e.beside("CM", self.cm), e.beside("CS", self.cs)),
            pn.Row(e.beside("PA", self.pa), e.beside("mu", self.mu), e.beside("damping", self.damping)),
            pn.Row(e.beside("formulation", self.formulation), e.beside("numerics", self.numerics),
                   e.beside("pa-model", self.pa_model)),
            e.beside("point", self.points),
            "### Balancing weight",
            self.design_button, self.design_job.panel, self.design_out,
            width=470,
        )
        results = pn.Column(
            e.page, "### Yaw", self.numbers, self.figure,
            "### CM x CS map", self.map_job.panel, self.map_error, self.map_pane,
            sizing_mode="stretch_width",
        )
        return page_layout(controls, results, self.cli, self.title)
