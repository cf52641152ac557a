"""Dual-stage loop tuner ([Pechgraber2025]): PID + notch controller per decoupled channel.

Per channel: the PID gains of Eq. (31), or an (fc, PM) target tuned by
:func:`stagelab.dualstage.control.tuning.tune_channel` on a regime (that channel only), and the
notch table of Eq. (32). The page shows the Bode plot of L, S = 1/(1 + L) and
T = L/(1 + L) (from :func:`~stagelab.dualstage.control.loops.bode_data`)
and the margins table of ``stagelab dualstage loop``, one loop at a time
(:func:`~stagelab.dualstage.control.loops.channel_loop`: a change of one
channel recomputes that channel's two loops, then the MIMO check
:func:`~stagelab.dualstage.control.loops.mimo_stable`); runs a short
closed-loop simulation as ``stagelab dualstage simulate --static`` does
(:func:`stagelab.dualstage.sim.simulate.simulate`); downloads the controller
file (:func:`~stagelab.dualstage.control.spec.write_controller`, read back by
``--controller``), and the export document and C header of ``stagelab dualstage
export`` (:func:`~stagelab.dualstage.control.export.export_document`,
:func:`stagelab.control.write_json`, :func:`stagelab.control.write_c_header`).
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
from stagelab.dualstage.control.controller import DualStageControl, build_control
from stagelab.dualstage.control.export import export_document
from stagelab.dualstage.control.loops import FixedController, LoopAnalysis, bode_data, channel_loop, mimo_stable
from stagelab.dualstage.control.modal import MODE_NAMES
from stagelab.dualstage.control.spec import (DEFAULT_CONTROLLER_STAGE, REGIME_NAMES, ControllerSpec, controller_label,
                                             read_controller, write_controller)
from stagelab.dualstage.control.tuning import tune_channel
from stagelab.dualstage.params import DualStage
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.settings import SimCase, SimSettings
from stagelab.dualstage.sim.simulate import load_disturbances, simulate
from stagelab.errors import StageConfigError
from stagelab.units import parse_quantity

from stagelab.app.common import (CommandPane, Debounced, ErrorBoard, Job, cli_number, cli_text, fmt, html_table,
                                 page_layout, stage_select, upload_to_file)
from stagelab.app.startup import dual_stage_setup

__all__ = ["LoopPage", "ChannelDesign"]

_KEYS = {"pid": "gains", "pid.kp": "gains", "pid.ki": "gains", "pid.kd": "gains", "pid.tf": "gains",
         "notch": "notches", "notches": "notches", "fc": "target", "phase_margin": "target", "on": "target",
         "fs": "discrete", "--static": "simulation", "stage": "stage"}

_COLORS = {"L": "#1f77b4", "S": "#d62728", "T": "#2ca02c"}

#: Quiet time after the last change before the margins are recomputed [ms] (the Bode data go first).
MARGINS_DELAY_MS = 150

#: Longest static hold the page simulates [s].
MAX_STATIC_S = 5.0

#: File names of the downloads, as the command pane names them.
CONTROLLER_FILE, EXPORT_FILE, HEADER_FILE = "controller.toml", "controller.json", "controller.h"

#: Name and description of a controller designed on the page (its controller file says so).
_APP_CONTROLLER = ("stagelab-app", "per-channel PID gains and notches as designed in stagelab app")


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
        self.spec_label = controller_label(self.spec)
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
        self.toml_download = pn.widgets.FileDownload(callback=self._controller_toml, filename=CONTROLLER_FILE,
                                                     label="controller file (.toml)", button_type="success", width=180)
        self.json_download = pn.widgets.FileDownload(callback=self._controller_json, filename=EXPORT_FILE,
                                                     label="export (.json)", button_type="success", width=150)
        self.header_download = pn.widgets.FileDownload(callback=self._controller_header, filename=HEADER_FILE,
                                                       label="C header (.h)", button_type="success", width=150)
        self.errors = ErrorBoard(_KEYS, ["stage", "gains", "target", "notches", "discrete", "simulation"])
        self.cli = CommandPane()
        self.margins = pn.pane.HTML("", margin=(0, 10))
        self.sim_job = Job("closed-loop simulation")
        self.margins_job = Job("margins").hide_progress()
        self.mimo_job = Job("MIMO check").hide_progress()
        self.loops: dict = {}  # (regime, channel) -> (controller, options, LoopMargins, SISO stable)
        self.mimo: tuple | None = None  # (controllers, options, {regime: stable})
        self.fixed: tuple | None = None  # (controllers, options, FixedController): frozen once per controller change
        self.plant: tuple | None = None  # (stage, spec, DualStageControl): the plant built once per stage and spec
        self.margins_later = Debounced(self.update_margins, MARGINS_DELAY_MS)
        self.sim_out = pn.pane.HTML("", margin=(0, 10))
        self.sources = {k: ColumnDataSource({"f": [], "mag": [], "phase": []}, name=f"bode_{k}") for k in ("L", "S", "T")}
        self.bode = pn.pane.Bokeh(self._bode_figure(), margin=(0, 10))
        self.stage_arg = first
        self.stage: DualStage | None = None
        self.doc = None
        self.designs = self._designs()
        self.ctrl = None
        self.analysis = None
        self.sim_args: list[str] = []
        self.timings: dict[str, float] = {}
        self._loading = False
        self.changed: str | None = None  # the error pane of the control changed last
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
            w.param.watch(lambda e: self._changed("discrete"), "value")
        self.notch_table.param.watch(self._on_notches, "value")
        self.add_notch.on_click(lambda e: self.edit_notches(add=True))
        self.remove_notch.on_click(lambda e: self.edit_notches(remove=self.notch_table.selection))
        self.sim_button.on_click(lambda e: self.run_simulation())

    # ------------------------------------------------------------------ stage
    def load(self, stage: str | Path, label: str | None = None) -> None:
        """Load a dual stage and start from its own controller (Table 1's of the bundled stage if it has none)."""
        try:
            setup = dual_stage_setup(stage)
        except Exception as exc:
            self.errors.show(exc, "stage", folder=Path(stage).parent if label else None)
            return
        self.doc, self.stage, self.spec, self.spec_label = setup.doc, setup.stage, setup.spec, setup.label
        self.loops, self.mimo, self.fixed = {}, None, None
        self.stage_arg = label or str(stage)
        self.designs = self._designs()
        self.show_channel()
        self._changed()

    def _on_upload(self, event) -> None:
        if event.new is not None:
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
        self._changed("gains")

    def _on_target(self, _event) -> None:
        if self._loading:
            return
        for key, widget in (("--fc", self.fc), ("--pm", self.pm)):
            if widget.value is None:
                self.errors.show(StageConfigError("expected a number, got an empty field", key), "target")
                return
        d = self.design
        d.mode, d.fc, d.pm, d.on = self.mode.value, self.fc.value, self.pm.value, self.on.value
        for w in (self.kp, self.ki, self.kd, self.tf):
            w.disabled = d.mode == "targets"
        self._retune_and_refresh("target")

    def _retune_and_refresh(self, control: str) -> None:
        """Tune the channel again if it follows a target, then refresh the plot and the table (``control``: changed)."""
        if self.design.mode == "targets":
            try:
                self.tune_channel()
            except Exception as exc:
                self.errors.show(exc, "target")
                return
        self._changed(control)

    def tune_channel(self) -> None:
        """Tune the channel on screen for its (fc, PM) target with its notches (:func:`tune_channel`; the other two keep
        their gains, as ``stagelab dualstage tune`` would give them)."""
        d, ch = self.design, self.channel.value
        fs = self.fs.value if self.discrete.value else None
        d.pid = tune_channel(self.plant_control(), ch, d.fc, d.pm, on=d.on, notches=d.notches, fs=fs,
                             delay=self.delay.value).pid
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
        self._retune_and_refresh("notches")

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
    def plant_control(self) -> DualStageControl:
        """The stage under its own controller (:func:`build_control`), built again only when the stage or spec changes.

        A change of gains, notches or targets reuses its plant (:meth:`DualStageControl.with_controller`).
        """
        if self.plant is None or self.plant[0] is not self.stage or self.plant[1] is not self.spec:
            self.plant = (self.stage, self.spec, build_control(self.stage, self.spec))
        return self.plant[2]

    def controllers(self) -> tuple[Controller, ...]:
        """The three channel controllers on screen."""
        return tuple(self.designs[ch].controller() for ch in MODE_NAMES)

    def _discrete(self) -> dict:
        fs = self.fs.value
        if self.discrete.value and not (fs is not None and np.isfinite(fs) and fs > 0):
            raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs!r}", key="fs")
        return {"discrete": bool(self.discrete.value), "fs": float(fs or self.spec.fs), "delay": bool(self.delay.value)}

    def _changed(self, control: str | None = None) -> None:
        """A control changed (``control``: its error pane): the Bode plot now, the margins table right after."""
        self.changed = control
        try:
            self.ctrl = self.plant_control().with_controller(controllers=self.controllers())
            self._discrete()
        except Exception as exc:
            self.errors.show(exc, fallback=control)
            return
        self.errors.clear()
        self.cli.set(self.cli_command())
        self.update_bode()
        self.margins_later()

    def update_bode(self) -> None:
        """L, S, T of the channel and regime on screen."""
        if self.ctrl is None:
            return
        started, cpu = time.perf_counter(), time.process_time()
        try:
            opts = self._discrete()
            data = bode_data(self.ctrl, discrete=opts["discrete"], fs=opts["fs"], delay=opts["delay"])
        except Exception as exc:
            self.errors.show(exc, fallback=self.changed)
            return
        i = MODE_NAMES.index(self.channel.value)
        L = data[self.regime.value]["L"][i]
        f = data["f_hz"]
        with np.errstate(all="ignore"):  # a loop that overflows shows as gaps; its margins say why
            for name, H in (("L", L), ("S", 1.0 / (1.0 + L)), ("T", L / (1.0 + L))):
                self.sources[name].data = {"f": f, "mag": 20 * np.log10(np.abs(H)),
                                           "phase": np.degrees(np.unwrap(np.angle(H)))}
        self.bode_title.text = f"{self.channel.value} channel, {self.regime.value} regime"
        self.timings["bode_s"] = time.perf_counter() - started
        self.timings["bode_cpu_s"] = time.process_time() - cpu

    def update_margins(self) -> None:
        """The loop table of ``stagelab dualstage loop``, in the background: only the loops whose controller changed.

        A change of one channel recomputes its two loops (stiction and sliding,
        :func:`channel_loop`); the table shows them at once, then the MIMO check
        of both regimes (:func:`mimo_stable`) follows.
        """
        if self.ctrl is None:
            return
        try:
            opts = self._discrete()
        except Exception as exc:
            self.errors.show(exc, "discrete")
            return
        ctrl, started = self.ctrl, time.perf_counter()
        todo = [(reg, ch, c) for reg in REGIME_NAMES for ch, c in zip(MODE_NAMES, ctrl.controllers)
                if self.loops.get((reg, ch), (None, None))[:2] != (c, opts)]

        def work() -> tuple:
            fixed = self.fixed_controller(ctrl, opts)
            return fixed, {(reg, ch): (c, opts, *channel_loop(ctrl, reg, ch, fixed)) for reg, ch, c in todo}

        def done(out: tuple) -> None:
            fixed, loops = out
            self.fixed = (ctrl.controllers, opts, fixed)
            self.loops.update(loops)
            self.timings["margins_s"] = time.perf_counter() - started
            self.timings["margins_loops"] = len(loops)
            self.show_margins(self.loop_analysis())
            self.update_mimo()

        self.margins_job.request(work, done, lambda exc: self.errors.show(exc, fallback=self.changed))

    def update_mimo(self) -> None:
        """The MIMO closed-loop check of both regimes (full coupled D') for the controllers on screen."""
        ctrl, opts, started = self.ctrl, self._discrete(), time.perf_counter()
        if self.mimo is not None and self.mimo[:2] == (ctrl.controllers, opts):
            return

        def done(stable: dict) -> None:
            self.mimo = (ctrl.controllers, opts, stable)
            self.timings["mimo_s"] = time.perf_counter() - started
            self.show_margins(self.loop_analysis())

        def work() -> dict:
            fixed = self.fixed_controller(ctrl, opts)
            return {reg: mimo_stable(ctrl, reg, fixed) for reg in REGIME_NAMES}

        self.mimo_job.request(work, done, lambda exc: self.errors.show(exc, fallback=self.changed))

    def fixed_controller(self, ctrl, opts: dict) -> FixedController:
        """``ctrl``'s controllers frozen for the loops (:meth:`FixedController.of`): the last one if they are unchanged."""
        last = self.fixed
        if last is not None and last[:2] == (ctrl.controllers, opts):
            return last[2]
        return FixedController.of(ctrl, **opts)

    def loop_analysis(self) -> LoopAnalysis | None:
        """The loop table of the controllers on screen from the loops computed so far (None if one is missing).

        The MIMO entries are those of the controllers on screen, or empty while their check runs.
        """
        ctrl, opts = self.ctrl, self._discrete()
        margins: dict = {reg: {} for reg in REGIME_NAMES}
        siso: dict = {reg: {} for reg in REGIME_NAMES}
        for reg in REGIME_NAMES:
            for ch, c in zip(MODE_NAMES, ctrl.controllers):
                entry = self.loops.get((reg, ch))
                if entry is None or entry[:2] != (c, opts):
                    return None
                margins[reg][ch], siso[reg][ch] = entry[2], entry[3]
        current = self.mimo is not None and self.mimo[:2] == (ctrl.controllers, opts)
        fsd = float(opts["fs"]) if opts["discrete"] else None
        return LoopAnalysis(margins, siso, dict(self.mimo[2]) if current else {}, opts["discrete"], fsd,
                            opts["delay"])

    def show_margins(self, analysis: LoopAnalysis | None) -> None:
        """Render a :class:`~stagelab.dualstage.control.loops.LoopAnalysis` as the CLI's table."""
        if analysis is None:  # a newer change is being computed
            return
        self.analysis = analysis
        rows = [(r["regime"], r["channel"], r["crossover_hz"], r["phase_margin_deg"], r["gain_margin_db"],
                 r["modulus_margin"], "yes" if r["stable"] else "NO") for r in analysis.rows()]
        table = html_table(rows, ["regime", "channel", "crossover [Hz]", "PM [deg]", "GM [dB]", "modulus margin",
                                  "stable"], keys=[f"pm_{r[0]}_{r[1]}" for r in rows], key_column=3)
        mimo = ("stable" if analysis.all_mimo_stable else "UNSTABLE") if analysis.mimo_stable else "computing ..."
        self.margins.object = table + f"<p>MIMO closed loop with the full coupled D': <b>{mimo}</b></p>"

    def displayed_pm(self, regime: str, channel: str) -> str:
        """The phase margin as the table shows it (tests, scripts)."""
        return fmt(self.analysis.margins[regime][channel].phase_margin_deg)

    # ------------------------------------------------------------------ CLI line
    def modified(self) -> bool:
        """The controllers on screen differ from the stage's own (gains, notches or a target)."""
        return any(d.mode != "gains" or d.controller() != c for d, c in zip(self.designs.values(), self.spec.channels))

    def controller_spec(self) -> ControllerSpec:
        """The controller on screen as a controller file holds it (the stage's own while unchanged)."""
        if not self.modified():
            return self.spec
        name, description = _APP_CONTROLLER
        return self.spec.with_channels(self.controllers(), name=name, description=description, reference="")

    def _tune_line(self, tail: list[str]) -> list[str] | None:
        """``stagelab dualstage tune ... --out controller.toml`` when every channel follows one target, else None."""
        d = list(self.designs.values())
        one = all(x.mode == "targets" and (x.fc, x.pm, x.on) == (d[0].fc, d[0].pm, d[0].on) for x in d)
        notches = {tuple(x.notches) for x in d}
        own = {c.notches for c in self.spec.channels}
        if not one or len(notches) != 1 or not (notches == own or notches == {()}):
            return None
        nn = ["--no-notches"] if notches == {()} else []
        return ["stagelab", "dualstage", "tune", self.stage_arg, "--fc", cli_number(d[0].fc), "--pm",
                cli_number(d[0].pm), "--on", d[0].on, *nn, *tail, "--out", CONTROLLER_FILE]

    def cli_command(self) -> str:
        """The commands that repeat the page: the loop table, the exports, the simulation.

        A controller designed on the page is the controller file of the download
        (``controller.toml``), given to each command with ``--controller``; where
        one ``tune`` gives the same controller, that line writes the file.
        """
        opts = self._discrete()
        delay = ["--delay"] if opts["delay"] else []
        tail = ["--discrete", "--fs", cli_number(opts["fs"]), *delay] if opts["discrete"] else []
        ctrl = ["--controller", CONTROLLER_FILE] if self.modified() else []
        fs = (["--fs", cli_number(opts["fs"])] if opts["fs"] != self.spec.fs else []) + delay
        export = ["stagelab", "dualstage", "export", self.stage_arg, *ctrl, *fs]
        cmds, head = [], ""
        if ctrl:
            tune_line = self._tune_line(tail)
            head = (f"# {CONTROLLER_FILE}: the 'controller file (.toml)' download"
                    + (" (or written by the tune line)" if tune_line else "") + "\n")
            if tune_line:
                cmds.append(tune_line)
        cmds += [["stagelab", "dualstage", "loop", self.stage_arg, *ctrl, *tail],
                 [*export, "--out", EXPORT_FILE], [*export, "--format", "c", "--out", HEADER_FILE]]
        if self.sim_args:
            cmds.append(["stagelab", "dualstage", "simulate", self.stage_arg, *ctrl, *self.sim_args])
        return head + cli_text(*cmds)

    # ------------------------------------------------------------------ simulation
    def simulation_case(self) -> SimCase:
        """The static hold of ``stagelab dualstage simulate --static`` for the duration on screen (at most
        :data:`MAX_STATIC_S`: the page runs short simulations; the command line runs any)."""
        duration = parse_quantity(self.static.value, "s", "--static")
        if not duration <= MAX_STATIC_S:
            raise StageConfigError(f"expected a static hold of at most {MAX_STATIC_S:g} s on this page, received "
                                   f"{duration:g} s; run longer ones with stagelab dualstage simulate", "--static")
        return SimCase(trajectory="static", duration=duration)

    def run_simulation(self) -> None:
        """The closed loop of ``stagelab dualstage simulate --static`` (calibrated disturbances, seed 0), off the loop."""
        try:
            case = self.simulation_case()
            setup = control_setup(self.stage, controller=self.controller_spec())
            traj = case.build_trajectory(setup)
        except Exception as exc:
            self.errors.show(exc, "simulation")
            return
        stage, dset = self.stage, load_disturbances(self.doc)
        args = ["--static", self.static.value.replace(" ", "")]
        self.sim_job.start(lambda: simulate(stage, traj, disturbances=dset, seed=case.seed, control=setup,
                                            settings=SimSettings(fs=setup.fs)).summary(),
                           lambda summ: self._sim_done(summ, args), lambda exc: self.errors.show(exc, "simulation"))

    def _sim_done(self, summ: dict, args: list[str]) -> None:
        rows = [("eps_m rms, Eq. (35) as printed", summ["eps_m_rms"] * 1e6, "um"),
                ("static rms", summ["eps_m_rms"] * 1e9, "nm"),
                ("peak max_x |Delta y_m|", summ["peak_abs"] * 1e6, "um"),
                ("controller samples", summ["steps"], "")]
        self.sim_out.object = html_table(rows, ["closed loop (static hold)", "value", "unit"],
                                         ["eps_m_rms_um", "static_rms_nm", "peak_error_um", None])
        self.sim_args = args
        self.cli.set(self.cli_command())

    # ------------------------------------------------------------------ downloads
    def export_label(self) -> str:
        """How ``stagelab dualstage export`` names the controller of the command pane (its document's meta)."""
        return controller_label(self.controller_spec(), CONTROLLER_FILE) if self.modified() else self.spec_label

    def export(self) -> dict:
        """The document of ``stagelab dualstage export`` for the controller on screen (:func:`export_document`)."""
        opts = self._discrete()
        spec = self.controller_spec()
        doc = export_document(self.plant_control().with_controller(spec), opts["fs"], delay=opts["delay"])
        doc["meta"]["controller"] = self.export_label()
        return doc

    def _written(self, write, name: str) -> io.BytesIO:
        try:
            with tempfile.TemporaryDirectory(prefix="stagelab-app-") as tmp:
                path = write(Path(tmp) / name)
                return io.BytesIO(Path(path).read_bytes())
        except Exception as exc:
            self.errors.show(exc)
            raise

    def _controller_toml(self) -> io.BytesIO:
        return self._written(lambda p: write_controller(p, self.controller_spec()), CONTROLLER_FILE)

    def _controller_json(self) -> io.BytesIO:
        return self._written(lambda p: write_json(p, self.export()), EXPORT_FILE)

    def _controller_header(self) -> io.BytesIO:
        return self._written(lambda p: write_c_header(p, self.export(), prefix="stagelab_ds"), HEADER_FILE)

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
            pn.Row(self.toml_download, self.json_download, self.header_download),
            width=560,
        )
        results = pn.Column(e.page, "### Bode of L, S, T", self.bode, "### Margins (stagelab dualstage loop)",
                            self.margins_job.panel, self.margins, sizing_mode="stretch_width")
        return page_layout(controls, results, self.cli, self.title)
