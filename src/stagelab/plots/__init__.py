"""Figures in the papers' style, one module per system.

- :mod:`stagelab.plots.figure`: :func:`~stagelab.plots.figure.new_figure`, the one figure factory;
- :mod:`stagelab.plots.lmstage`: [Cho2022] yaw responses and design studies;
- :mod:`stagelab.plots.dualstage`: [Pechgraber2025] simulation (Figs. 5, 10-12);
- :mod:`stagelab.plots.control`: decoupled plant and loop Bode plots (Fig. 8);
- :mod:`stagelab.plots.sysid`: grey-box identification fits (Figs. 6, 8).

Every public plot function is named ``*_figure``, takes results (never
computes them), draws into ``ax=`` (``axes=`` for several panels) when given
and returns the :class:`matplotlib.figure.Figure`. Figures are built without
pyplot and without choosing a backend; save them with
:func:`stagelab.fileio.atomic_save_figure`.
"""
