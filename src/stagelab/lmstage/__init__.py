"""Yaw of an offset-driven platform on LM guides ([Cho2022]).

Public API
----------
- :func:`load`: bundled stage name or stage file (plus ``"dotted.key=VALUE"``
  overrides) -> :class:`LMStage`; :meth:`LMStage.with_study` maps the paper's
  FO, CM, CS, PA onto the stage.
- options: :class:`YawModel` (formulation, parallelism reading) and
  :class:`Numerics` (integrator scheme, step, convergence check), validated
  once; the functions below also take their string forms (``"cho2022"``).
- :func:`simulate`: one stage -> :class:`YawResult` (time series + metrics).
- :func:`pack`: stages -> kernel inputs (:class:`Packed`);
  :func:`simulate_batch` runs many of them in one compiled parallel call ->
  :class:`BatchResult`; :func:`simulate_stages` does the same for a list of
  stages and :func:`yaw_metrics` returns the numbers of ``stagelab yaw`` for
  each; :func:`default_step` is the step :func:`simulate_batch` takes for
  given rows; :func:`converge_batch` runs many designs with the step-halving
  refinement of :func:`simulate` (each equal to its single run).
- metrics: :func:`yaw_error`, :func:`abbe_error`; the settling time is
  :func:`stagelab.signals.settling_time` (``method="envelope"``).
"""

from __future__ import annotations

from stagelab.lmstage.converge import converge_batch
from stagelab.lmstage.metrics import abbe_error, yaw_error
from stagelab.lmstage.options import FORMULATIONS, NUMERICS, PA_MODELS, Numerics, YawModel
from stagelab.lmstage.pack import BLK, P, Packed, pack
from stagelab.lmstage.params import Block, Drive, LMStage, Platform, PointMass
from stagelab.lmstage.results import BatchResult, ConvergedBatch, YawResult
from stagelab.lmstage.simulate import simulate_batch
from stagelab.lmstage.stagefile import load, read_lmstage
from stagelab.lmstage.steps import default_step
from stagelab.lmstage.yaw import simulate, simulate_stages, yaw_metrics

__all__ = [
    "LMStage",
    "Platform",
    "PointMass",
    "Block",
    "Drive",
    "load",
    "read_lmstage",
    "YawModel",
    "Numerics",
    "FORMULATIONS",
    "NUMERICS",
    "PA_MODELS",
    "pack",
    "Packed",
    "P",
    "BLK",
    "simulate",
    "simulate_batch",
    "simulate_stages",
    "yaw_metrics",
    "default_step",
    "converge_batch",
    "YawResult",
    "BatchResult",
    "ConvergedBatch",
    "yaw_error",
    "abbe_error",
]
