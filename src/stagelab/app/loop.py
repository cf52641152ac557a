"""Dual-stage loop tuner ([Pechgraber2025]): PID + notch controller per decoupled channel.

Per channel: the PID gains of Eq. (31), or an (fc, PM) target tuned by
:func:`stagelab.dualstage.control.controller.tune_control` on a regime, and the
notch table of Eq. (32). The page shows the Bode plot of L, S = 1/(1 + L) and
T = L/(1 + L) (from :func:`~stagelab.dualstage.control.controller.bode_data`)
and the margins table of ``stagelab dualstage loop``
(:func:`~stagelab.dualstage.control.controller.analyze_loops`); runs a short
closed-loop simulation (:func:`stagelab.dualstage.sim.simulate.simulate`);
downloads the controller file and the C header (:func:`stagelab.control.write_json`,
:func:`stagelab.control.write_c_header` of
:func:`~stagelab.dualstage.control.controller.export_document`).
"""

from __future__ import annotations

import io
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import panel as pn
from bokeh.layouts import column
from bokeh.models import ColumnDataSource, Range1d
from bokeh.plotting import figure as bokeh_figure

from stagelab.control import PID, Controller, Notch, write_c_header, write_json
from stagelab.dualstage.control.controller import (
    analyze_loops,
    bode_data,
    build_control,
    export_document,
    tune_control,
)
from stagelab.dualstage.control.modal import MODE_NAMES
from stagelab.dualstage.control.spec import ControllerSpec, read_controller
from stagelab.config import load_stage
from stagelab.dualstage import load
from stagelab.dualstage.params import DualStage
from stagelab.dualstage.sim import trajectories
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.settings import SimSettings
from stagelab.dualstage.sim.simulate import simulate
from stagelab.errors import StageConfigError
from stagelab.units import parse_quantity

from stagelab.app.common import CommandPane, ErrorBoard, Job, cli_text, defer, fmt, html_table, stage_select, upload_to_file

__all__ = ["LoopPage", "ChannelDesign"]

_KEYS = {"pid": "gains", "pid.kp": "gains", "pid.ki": "gains", "pid.kd": "gains", "pid.tf": "gains",
         "notch": "notches", "notches": "notches", "fc": "target", "phase_margin": "target", "on": "target",
         "fs": "discrete", "--static": "simulation", "stage": "stage"}

#: The stage whose controller a stage file without a ``[controller]`` table starts from.
DEFAULT_CONTROLLER_STAGE = "pechgraber2025"

_COLORS = {"L": "#1f77b4", "S": "#d62728", "T": "#2ca02c"}


@dataclass
class ChannelDesign:
    """What the page holds for one channel: gains or a target, and the notches."""

    pid: PID
    notches: list
    mode: str = "gains"
    fc: float = 80.0
    pm: float = 40.0
    on: str = "stiction"

    def controller(self) -> Controller:
        """The channel's :class:`~stagelab.control.Controller` (Eq. (33))."""
        return Controller(self.pid, tuple(self.notches))


class LoopPage:
    """The loop-tuner page.

    Parameters
    ----------
    stage : str, optional
        Bundled dual-stage name or TOML path (default ``pechgraber2025``).
    """

    title = "Dual-stage loop tuner [Pechgraber2025]"

    def __init__(self, stage: str | None = None) -> None:
        self.spec: ControllerSpec = read_controller(DEFAULT_CONTROLLER_STAGE)
        self.stage_select = stage_select("dualstage", stage)
        first = self.stage_select.value
        self.upload = pn.widgets.FileInput(name="stage file (TOML)", accept=".toml", width=220)
        self.channel = pn.widgets.RadioButtonGroup(name="channel", options=list(MODE_NAMES), value=MODE_NAMES[0])
        self.regime = pn.widgets.RadioButtonGroup(name="regime", options=["stiction", "sliding"], value="stiction")
        self.mode = pn.widgets.RadioButtonGroup(name="design", options=["gains", "targets"], value="gains")
        self.kp = pn.widgets.FloatInput(name="kp", width=120)
        self.ki = pn.widgets.FloatInput(name="ki", width=120)
        self.kd = pn.widgets.FloatInput(name="kd", width=120)
        self.tf = pn.widgets.FloatInput(name="tf [s]", width=120)
        self.fc = pn.widgets.FloatInput(name="fc [Hz]", value=80.0, width=100)
        self.pm = pn.widgets.FloatInput(name="PM [deg]", value=40.0, width=100)
        self.on = pn.widgets.Select(name="on", options=["unit-mass", "stiction", "sliding"], value="stiction", width=120)
        self.notch_table = pn.widgets.Tabulator(self._frame(self.spec.channels[0].notches), show_index=False, selectable="checkbox",
                                                height=260, width=330, layout="fit_columns")
        self.add_notch = pn.widgets.Button(name="add notch", width=100)
        self.remove_notch = pn.widgets.Button(name="remove selected", width=130)
        self.discrete = pn.widgets.Checkbox(name="discrete (ZOH plant, Tustin)", value=False)
        self.fs = pn.widgets.FloatInput(name="fs [Hz]", value=self.spec.fs, width=100)
        self.delay = pn.widgets.Checkbox(name="one-sample delay", value=False)
        self.static = pn.widgets.TextInput(name="static hold", value="0.3 s", width=100)
        self.sim_button = pn.widgets.Button(name="simulate closed loop", button_type="primary", width=200)
        self.json_download = pn.widgets.FileDownload(callback=self._controller_json, filename="controller.json",
                                                     label="controller file (.json)", button_type="success", width=220)
        self.header_download = pn.widgets.FileDownload(callback=self._controller_header, filename="controller.h",
                                                       label="C header (.h)", button_type="success", width=220)
        self.errors = ErrorBoard(_KEYS, ["stage", "gains", "target", "notches", "discrete", "simulation"])
        self.cli = CommandPane()
        self.margins = pn.pane.HTML("", margin=(0, 10))
        self.sim_job = Job("closed-loop simulation")
        self.margins_job = Job("margins").hide_progress()
        self.sim_out = pn.pane.HTML("", margin=(0, 10))
        self.sources = {k: ColumnDataSource({"f": [], "mag": [], "phase": []}) for k in ("L", "S", "T")}
        self.bode = pn.pane.Bokeh(self._bode_figure(), margin=(0, 10))
        self.stage_arg = first
        self.stage: DualStage | None = None
        self.designs = self._designs()
        self.ctrl = None
        self.analysis = None
        self.sim_cli: str = ""
        self.timings: dict[str, float] = {}
        self._loading = False
        self.load(first)
        self.stage_select.param.watch(lambda e: self.load(e.new), "value")
        self.upload.param.watch(self._on_upload, "value")
        self.channel.param.watch(lambda e: self.show_channel(), "value")
        self.regime.param.watch(lambda e: self.update_bode(), "value")
        for w in (self.kp, self.ki, self.kd, self.tf):
            w.param.watch(self._on_gain, "value")
        for w in (self.mode, self.fc, self.pm, self.on):
            w.param.watch(self._on_target, "value")
        for w in (self.discrete, self.fs, self.delay):
            w.param.watch(lambda e: self._changed(), "value")
        self.notch_table.param.watch(self._on_notches, "value")
        self.add_notch.on_click(lambda e: self.edit_notches(add=True))
        self.remove_notch.on_click(lambda e: self.edit_notches(remove=self.notch_table.selection))
        self.sim_button.on_click(lambda e: self.run_simulation())

    # ------------------------------------------------------------------ stage
    def load(self, stage: str | Path, label: str | None = None) -> None:
        """Load a dual stage and start from its own controller (Table 1's of the bundled stage if it has none)."""
        try:
            doc = load_stage(stage)
            self.stage = load(doc)
            own = "controller" in doc.data
            self.spec = read_controller(doc if own else DEFAULT_CONTROLLER_STAGE)
            if not own:
                self.spec = self.spec.with_design(self.stage)
        except Exception as exc:
            self.errors.show(exc, "stage")
            return
        self.stage_arg = label or str(stage)
        self.designs = self._designs()
        self.show_channel()
        self._changed()

    def _on_upload(self, event) -> None:
        if event.new:
            try:
                path = upload_to_file(event.new, self.upload.filename or "stage.toml")
            except Exception as exc:
                self.errors.show(exc, "stage")
                return
            self.load(path, label=Path(path).name)

    def _designs(self) -> dict:
        return {ch: ChannelDesign(pid=c.pid, notches=list(c.notches)) for ch, c in zip(MODE_NAMES, self.spec.channels)}

    # ------------------------------------------------------------------ controls
    @staticmethod
    def _frame(notches) -> pd.DataFrame:
        return pd.DataFrame({"f0 [Hz]": [n.f0 for n in notches], "depth": [n.depth for n in notches],
                             "width": [n.width for n in notches]})

    @property
    def design(self) -> ChannelDesign:
        """The design of the channel on screen."""
        return self.designs[self.channel.value]

    def show_channel(self) -> None:
        """Put the channel's design into the controls."""
        d = self.design
        self._loading = True
        try:
            self.kp.value, self.ki.value, self.kd.value, self.tf.value = d.pid.kp, d.pid.ki, d.pid.kd, d.pid.tf
            self.mode.value, self.fc.value, self.pm.value, self.on.value = d.mode, d.fc, d.pm, d.on
            self.notch_table.value = self._frame(d.notches)
            for w in (self.kp, self.ki, self.kd, self.tf):
                w.disabled = d.mode == "targets"
        finally:
            self._loading = False
        self.update_bode()

    def _on_gain(self, _event) -> None:
        if self._loading:
            return
        try:
            self.design.pid = PID(kp=self.kp.value, ki=self.ki.value, kd=self.kd.value, tf=self.tf.value)
        except Exception as exc:
            self.errors.show(exc, "gains")
            return
        self._changed()

    def _on_target(self, _event) -> None:
        if self._loading:
            return
        d = self.design
        d.mode, d.fc, d.pm, d.on = self.mode.value, self.fc.value, self.pm.value, self.on.value
        for w in (self.kp, self.ki, self.kd, self.tf):
            w.disabled = d.mode == "targets"
        self._retune_and_refresh()

    def _retune_and_refresh(self) -> None:
        """Tune the channel again if it follows a target, then refresh the plot and the table."""
        if self.design.mode == "targets":
            try:
                self.tune_channel()
            except Exception as exc:
                self.errors.show(exc, "target")
                return
        self._changed()

    def tune_channel(self) -> None:
        """Tune the channel on screen for its (fc, PM) target with its notches (:func:`tune_control`)."""
        d, ch = self.design, self.channel.value
        fs = self.fs.value if self.discrete.value else None
        _, results = tune_control(d.fc, d.pm, stage=self.stage, spec=self.spec, on=d.on, notches=tuple(d.notches), fs=fs,
                                  delay=self.delay.value)
        d.pid = (results["all"] if d.on == "unit-mass" else results[ch]).pid
        self._loading = True
        try:
            self.kp.value, self.ki.value, self.kd.value, self.tf.value = d.pid.kp, d.pid.ki, d.pid.kd, d.pid.tf
        finally:
            self._loading = False

    def _on_notches(self, event) -> None:
        if not self._loading:
            self.set_notches(event.new)

    def set_notches(self, frame: pd.DataFrame) -> None:
        """Take the notch table (edited in the page) as the channel's notches."""
        try:
            rows = frame[["f0 [Hz]", "depth", "width"]].to_numpy(dtype=float) if len(frame) else np.zeros((0, 3))
            notches = []
            for i, (f0, depth, width) in enumerate(rows):
                try:
                    notches.append(Notch(f0=f0, depth=depth, width=width))
                except StageConfigError as exc:
                    raise StageConfigError(exc.message, f"notches[{i}].{str(exc.key).split('.')[-1]}") from None
        except Exception as exc:
            self.errors.show(exc, "notches")
            return
        self.design.notches = notches
        self._retune_and_refresh()

    def edit_notches(self, add: bool = False, remove=()) -> None:
        """Add a notch (at twice the highest frequency) or remove the rows ``remove``."""
        frame = self.notch_table.value.copy()
        if add:
            f_new = 2.0 * float(frame["f0 [Hz]"].max()) if len(frame) else 500.0
            frame = pd.concat([frame, pd.DataFrame({"f0 [Hz]": [f_new], "depth": [0.1], "width": [0.1]})],
                              ignore_index=True)
        if remove:
            frame = frame.drop(index=[frame.index[i] for i in remove if i < len(frame)]).reset_index(drop=True)
        self.notch_table.selection = []
        self.notch_table.value = frame  # the watcher takes it

    # ------------------------------------------------------------------ computing
    def controllers(self) -> tuple[Controller, ...]:
        """The three channel controllers on screen."""
        return tuple(self.designs[ch].controller() for ch in MODE_NAMES)

    def _discrete(self) -> dict:
        fs = self.fs.value
        if self.discrete.value and not (fs is not None and np.isfinite(fs) and fs > 0):
            raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs!r}", key="fs")
        return {"discrete": bool(self.discrete.value), "fs": float(fs or self.spec.fs), "delay": bool(self.delay.value)}

    def _changed(self) -> None:
        """A control changed: the Bode plot now, the margins table right after."""
        try:
            self.ctrl = build_control(self.stage, self.spec, controllers=self.controllers())
            self._discrete()
        except Exception as exc:
            self.errors.show(exc)
            return
        self.errors.clear()
        self.cli.set(self.cli_command())
        self.update_bode()
        defer(self.update_margins)

    def update_bode(self) -> None:
        """L, S, T of the channel and regime on screen."""
        if self.ctrl is None:
            return
        started, cpu = time.perf_counter(), time.process_time()
        try:
            opts = self._discrete()
            data = bode_data(self.ctrl, discrete=opts["discrete"], fs=opts["fs"], delay=opts["delay"])
        except Exception as exc:
            self.errors.show(exc, "discrete")
            return
        i = MODE_NAMES.index(self.channel.value)
        L = data[self.regime.value]["L"][i]
        f = data["f_hz"]
        for name, H in (("L", L), ("S", 1.0 / (1.0 + L)), ("T", L / (1.0 + L))):
            self.sources[name].data = {"f": f, "mag": 20 * np.log10(np.abs(H)),
                                       "phase": np.degrees(np.unwrap(np.angle(H)))}
        self.bode_title.text = f"{self.channel.value} channel, {self.regime.value} regime"
        self.timings["bode_s"] = time.perf_counter() - started
        self.timings["bode_cpu_s"] = time.process_time() - cpu

    def update_margins(self) -> None:
        """The loop table of ``stagelab dualstage loop`` for the controllers on screen (in the background)."""
        if self.ctrl is None:
            return
        try:
            opts = self._discrete()
        except Exception as exc:
            self.errors.show(exc, "discrete")
            return
        ctrl, started = self.ctrl, time.perf_counter()

        def done(analysis) -> None:
            self.show_margins(analysis)
            self.timings["margins_s"] = time.perf_counter() - started

        self.margins_job.request(lambda: analyze_loops(ctrl, discrete=opts["discrete"], fs=opts["fs"],
                                                       delay=opts["delay"]), done, lambda exc: self.errors.show(exc))

    def show_margins(self, analysis) -> None:
        """Render a :class:`~stagelab.dualstage.control.controller.LoopAnalysis` as the CLI's table."""
        self.analysis = analysis
        rows = [(r["regime"], r["channel"], r["crossover_hz"], r["phase_margin_deg"], r["gain_margin_db"],
                 r["modulus_margin"], "yes" if r["stable"] else "NO") for r in analysis.rows()]
        table = html_table(rows, ["regime", "channel", "crossover [Hz]", "PM [deg]", "GM [dB]", "modulus margin",
                                  "stable"], keys=[f"pm_{r[0]}_{r[1]}" for r in rows], key_column=3)
        mimo = "stable" if analysis.all_mimo_stable else "UNSTABLE"
        self.margins.object = table + f"<p>MIMO closed loop with the full coupled D': <b>{mimo}</b></p>"

    def displayed_pm(self, regime: str, channel: str) -> str:
        """The phase margin as the table shows it (tests, scripts)."""
        return fmt(self.analysis.margins[regime][channel].phase_margin_deg)

    # ------------------------------------------------------------------ CLI line
    def cli_command(self) -> str:
        """The commands that repeat the page (as close as the CLI allows)."""
        opts = self._discrete()
        tail = (["--discrete", "--fs", f"{opts['fs']:g}"] + (["--delay"] if opts["delay"] else [])) if opts["discrete"] else []
        d = list(self.designs.values())
        own = self.spec.channels
        table1 = all(x.mode == "gains" and x.pid == c.pid and tuple(x.notches) == c.notches for x, c in zip(d, own))
        same_target = all(x.mode == "targets" and (x.fc, x.pm, x.on) == (d[0].fc, d[0].pm, d[0].on) for x in d)
        notches_same = all(tuple(x.notches) == tuple(d[0].notches) for x in d)
        notes: list[str] = []
        if table1:
            cmds = [["stagelab", "dualstage", "loop", self.stage_arg, *tail]]
            export = ["stagelab", "dualstage", "export", self.stage_arg, "--out", "controller.json"]
        elif same_target and notches_same and tuple(d[0].notches) in (own[0].notches, ()):
            nn = ["--no-notches"] if not d[0].notches else []
            cmds = [["stagelab", "dualstage", "tune", self.stage_arg, "--fc", f"{d[0].fc:g}", "--pm", f"{d[0].pm:g}",
                     "--on", d[0].on, *nn, *tail]]
            export = ["stagelab", "dualstage", "export", self.stage_arg, "--out", "controller.json",
                      "--fc", f"{d[0].fc:g}", "--pm", f"{d[0].pm:g}"]
            if d[0].on != "unit-mass" or nn:
                notes.append("export --fc tunes on the unit mass with Table 1's notches; "
                             "the downloaded controller file holds the controller on screen")
        else:
            cmds = [["stagelab", "dualstage", "loop", self.stage_arg, *tail]]
            export = ["stagelab", "dualstage", "export", self.stage_arg, "--out", "controller.json"]
            notes.append("per-channel gains and notches as on screen: no CLI option takes them; "
                         "the downloaded controller file (.json) holds them")
        if opts["fs"] != self.spec.fs or opts["delay"]:
            export += ["--fs", f"{opts['fs']:g}"] + (["--delay"] if opts["delay"] else [])
        text = cli_text(*cmds, export, notes=notes)
        return text + ("\n" + self.sim_cli if self.sim_cli else "")

    # ------------------------------------------------------------------ simulation
    def run_simulation(self) -> None:
        """A short static hold of the closed loop at 10 kHz in the background; shows eps_m."""
        try:
            duration = parse_quantity(self.static.value, "s", "--static")
            traj = trajectories.static(duration, t_settle=0.2)
            setup = control_setup(self.stage, controller=self.spec, controllers=self.controllers())
        except Exception as exc:
            self.errors.show(exc, "simulation")
            return
        stage = self.stage
        self.sim_job.start(lambda: simulate(stage, traj, control=setup, settings=SimSettings()).summary(),
                           self._sim_done, lambda exc: self.errors.show(exc, "simulation"))

    def _sim_done(self, summ: dict) -> None:
        rows = [("eps_m rms, Eq. (35) as printed", summ["eps_m_rms"] * 1e6, "um"),
                ("static rms", summ["eps_m_rms"] * 1e9, "nm"),
                ("peak max_x |Delta y_m|", summ["peak_abs"] * 1e6, "um"),
                ("controller samples", summ["steps"], "")]
        self.sim_out.object = html_table(rows, ["closed loop (static hold)", "value", "unit"],
                                         ["eps_m_rms_um", "static_rms_nm", "peak_error_um", None])
        self.sim_cli = cli_text(["stagelab", "dualstage", "simulate", self.stage_arg, "--static",
                                 self.static.value.replace(" ", "")])
        self.cli.set(self.cli_command())

    # ------------------------------------------------------------------ downloads
    def export(self) -> dict:
        """The controller document on screen (:func:`export_document`)."""
        opts = self._discrete()
        ctrl = build_control(self.stage, self.spec, controllers=self.controllers())
        doc = export_document(ctrl, opts["fs"], delay=opts["delay"])
        doc["meta"]["controller"] = "stagelab app: per-channel controllers as designed on screen"
        return doc

    def _written(self, write, name: str) -> io.BytesIO:
        with tempfile.TemporaryDirectory(prefix="stagelab-app-") as tmp:
            path = write(Path(tmp) / name, self.export())
            return io.BytesIO(Path(path).read_bytes())

    def _controller_json(self) -> io.BytesIO:
        try:
            return self._written(write_json, "controller.json")
        except Exception as exc:
            self.errors.show(exc)
            raise

    def _controller_header(self) -> io.BytesIO:
        try:
            return self._written(lambda p, doc: write_c_header(p, doc, prefix="stagelab_ds"), "controller.h")
        except Exception as exc:
            self.errors.show(exc)
            raise

    # ------------------------------------------------------------------ layout
    def _bode_figure(self):
        mag = bokeh_figure(width=560, height=260, x_axis_type="log", title="", y_axis_label="magnitude [dB]",
                           tools="pan,wheel_zoom,box_zoom,reset,save,hover", tooltips=[("f [Hz]", "@f{0.0}"),
                                                                                     ("dB", "@mag{0.00}")])
        phase = bokeh_figure(width=560, height=200, x_axis_type="log", x_range=mag.x_range,
                             x_axis_label="frequency [Hz]", y_axis_label="phase [deg]", tools="pan,wheel_zoom,reset")
        for name, src in self.sources.items():
            mag.line("f", "mag", source=src, color=_COLORS[name], legend_label=name, line_width=1.6)
            phase.line("f", "phase", source=src, color=_COLORS[name], line_width=1.3)
        mag.y_range = Range1d(-80, 60)
        mag.legend.location = "bottom_left"
        mag.legend.click_policy = "hide"
        self.bode_title = mag.title
        phase.y_range = Range1d(-540, 180)
        return column(mag, phase)

    def view(self) -> pn.viewable.Viewable:
        """The page."""
        e = self.errors
        controls = pn.Column(
            "### Stage",
            pn.Row(e.beside("stage", self.stage_select), self.upload),
            "### Channel",
            self.channel, self.regime, self.mode,
            e.beside("gains", pn.Row(self.kp, self.ki, self.kd, self.tf)),
            e.beside("target", pn.Row(self.fc, self.pm, self.on)),
            "### Notches (Eq. (32))",
            e.beside("notches", self.notch_table), pn.Row(self.add_notch, self.remove_notch),
            e.beside("discrete", pn.Row(self.discrete, self.fs, self.delay)),
            "### Closed loop",
            e.beside("simulation", pn.Row(self.static, self.sim_button)), self.sim_job.panel, self.sim_out,
            pn.Row(self.json_download, self.header_download),
            width=560,
        )
        results = pn.Column(e.page, "### Bode of L, S, T", self.bode, "### Margins (stagelab dualstage loop)",
                            self.margins_job.panel, self.margins, sizing_mode="stretch_width")
        return pn.Column(pn.Row(controls, results, sizing_mode="stretch_width"), self.cli.pane,
                         sizing_mode="stretch_width", name=self.title)
