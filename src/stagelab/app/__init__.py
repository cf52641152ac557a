"""A local web app on the library: LM-stage yaw, dual-stage loop tuning, identification.

Built on Panel (HoloViz); ``stagelab app`` serves it on 127.0.0.1. The pages
call the library's public functions and show their results and figures; they
hold no model code. Each page shows the command line that repeats what it
shows, and errors as the CLI prints them.

- :mod:`~stagelab.app.lmstage`: [Cho2022] yaw, live (FO, CM, CS, PA, mu, damping), CM x CS map,
  balancing-weight design;
- :mod:`~stagelab.app.loop`: [Pechgraber2025] PID + notch loops per channel, Bode of L, S, T,
  margins, closed-loop simulation, controller downloads;
- :mod:`~stagelab.app.identify`: grey-box fit of a record, estimates, fit plots, identified stage;
- :mod:`~stagelab.app.server`: the routes and :func:`~stagelab.app.server.serve`;
- :mod:`~stagelab.app.startup`: the checks before serving (stage, port) and the stages as the pages read them.

The page modules and :mod:`~stagelab.app.server` import Panel and Bokeh (the
``app`` extra); this package and :mod:`~stagelab.app.startup` do not, so that
``stagelab app`` refuses a bad stage or port before Panel is imported.
"""
