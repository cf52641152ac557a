"""Yaw of an offset-driven platform on LM guides ([Cho2022]).

Public API
----------
- :func:`load_lmstage` / :func:`read_lmstage`: stage file -> :class:`LMStage`;
  :meth:`LMStage.with_study` maps the paper's FO, CM, CS, PA onto the stage.
- :func:`simulate`: one stage -> :class:`YawResult` (time series + metrics).
- :func:`simulate_batch`: many parameter vectors (rows of
  :func:`parameter_vector`) in one compiled parallel call -> :class:`BatchResult`;
  :func:`simulate_stages` does the same for a list of stages and
  :func:`yaw_metrics` returns the numbers of ``stagelab yaw`` for each;
  :func:`default_step` is the step :func:`simulate_batch` takes for given rows;
  :func:`converge_batch` runs many designs with the step-halving refinement of
  :func:`simulate` (each equal to its single run).
- metrics: :func:`settling_time`, :func:`yaw_error`, :func:`abbe_error`.
"""

from __future__ import annotations

from stagelab.lmstage.metrics import abbe_error, settling_time, settling_time_band, yaw_error
from stagelab.lmstage.model import BLK, P
from stagelab.lmstage.params import Block, Drive, LMStage, Platform, PointMass, load_lmstage, read_lmstage
from stagelab.lmstage.simulate import (
    FORMULATIONS,
    NUMERICS,
    BatchResult,
    ConvergedBatch,
    YawResult,
    converge_batch,
    default_step,
    parameter_vector,
    simulate,
    simulate_batch,
    simulate_stages,
    yaw_metrics,
)

__all__ = [
    "LMStage",
    "Platform",
    "PointMass",
    "Block",
    "Drive",
    "load_lmstage",
    "read_lmstage",
    "simulate",
    "simulate_batch",
    "simulate_stages",
    "yaw_metrics",
    "parameter_vector",
    "default_step",
    "converge_batch",
    "ConvergedBatch",
    "YawResult",
    "BatchResult",
    "FORMULATIONS",
    "NUMERICS",
    "P",
    "BLK",
    "settling_time",
    "settling_time_band",
    "yaw_error",
    "abbe_error",
]
