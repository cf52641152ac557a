"""Shared control library: PID + notch cascades as SOS, discretisation, margins, tuning, export.

Implements [Pechgraber2025] Eqs. (31)-(33) generically (nothing here knows
about a particular stage).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stagelab._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (stagelab._lazy); listed here for type checkers and the API pages
    from stagelab.control.cascade import Controller, DiscreteController
    from stagelab.control.export import controller_document, read_json, write_c_header, write_json
    from stagelab.control.interop import from_control, sos_to_control, to_control
    from stagelab.control.margins import LoopMargins, NyquistCount, frequency_grid, loop_margins, nyquist_count
    from stagelab.control.notch import Notch
    from stagelab.control.pid import PID
    from stagelab.control.sos import (
        as_sos,
        delay_section,
        freqresp_continuous,
        freqresp_discrete,
        sos_filter,
        sos_gain,
        sos_step,
        sos_step_py,
        tustin,
    )
    from stagelab.control.tuning import (TuningResult, WorstCaseTuning, place_notches, plant_response, series_to_parallel,
                                        tune, tune_worst_case)

__all__ = [
    "as_sos",
    "Controller",
    "controller_document",
    "delay_section",
    "DiscreteController",
    "freqresp_continuous",
    "freqresp_discrete",
    "frequency_grid",
    "from_control",
    "loop_margins",
    "LoopMargins",
    "Notch",
    "nyquist_count",
    "NyquistCount",
    "PID",
    "place_notches",
    "plant_response",
    "read_json",
    "series_to_parallel",
    "sos_filter",
    "sos_gain",
    "sos_step",
    "sos_step_py",
    "sos_to_control",
    "to_control",
    "tune",
    "TuningResult",
    "tune_worst_case",
    "WorstCaseTuning",
    "tustin",
    "write_c_header",
    "write_json",
]

__getattr__, __dir__ = lazy_exports(__name__, __all__)
