"""Serving the app: one route per page on 127.0.0.1, built on Panel (HoloViz).

Each browser session gets its own page objects; a failure inside a callback
is shown in the page and never stops the server.
"""

from __future__ import annotations

import webbrowser
from typing import Callable

import panel as pn

from stagelab.app.identify import IdentifyPage
from stagelab.app.lmstage import LMStagePage
from stagelab.app.loop import LoopPage
from stagelab.app.startup import HOST, check_port, check_stage, free_port

__all__ = ["PAGES", "page_factories", "serve"]

#: Route -> page class.
PAGES = {"lmstage": LMStagePage, "loop": LoopPage, "identify": IdentifyPage}


def _stage_for(route: str, stage: str | None, first: str) -> str | None:
    """The stage a page starts with: ``stage`` on the pages of its kind (``first``: its page), else the page's default."""
    if stage is None:
        return None
    return stage if (route == "lmstage") == (first == "lmstage") else None


def _nav(current: str) -> pn.pane.HTML:
    links = " | ".join(f"<b>{cls.title}</b>" if route == current else f'<a href="/{route}">{cls.title}</a>'
                       for route, cls in PAGES.items())
    return pn.pane.HTML(f"<h2 style='margin:4px 0'>stagelab</h2><p>{links}</p>", sizing_mode="stretch_width")


def page_factories(stage: str | None = None, first: str = "lmstage") -> dict[str, Callable[[], pn.viewable.Viewable]]:
    """``{route: function building a fresh page}`` for :func:`panel.serve`.

    ``stage`` (checked, :func:`~stagelab.app.startup.check_stage`) starts the pages of its kind,
    ``first`` the route of its page.
    """
    def factory(route: str, cls) -> Callable[[], pn.viewable.Viewable]:
        start = _stage_for(route, stage, first)

        def build() -> pn.viewable.Viewable:
            page = cls(start)
            view = pn.Column(_nav(route), page.view(), sizing_mode="stretch_width")
            view.stagelab_page = page  # the page object behind the view (scripts, tests)
            return view

        return build

    pn.extension("tabulator", notifications=False)
    return {route: factory(route, cls) for route, cls in PAGES.items()}


def serve(stage: str | None = None, port: int = 5006, show: bool = True, threaded: bool = False):
    """Serve the app on ``127.0.0.1:port`` (blocking unless ``threaded``).

    Parameters
    ----------
    stage : str, optional
        Bundled stage or TOML path the matching page starts with.
    port : int
        TCP port (0: a free one).
    show : bool
        Open the browser on the page of the stage's kind.
    threaded : bool
        Run the server in a thread and return it (``.stop()`` ends it).

    Returns
    -------
    The Bokeh server (threaded: the thread running it).
    """
    first = "lmstage" if stage is None else check_stage(stage)  # a bad stage or port: one line, no server
    port = check_port(int(port)) or free_port()
    url = f"http://{HOST}:{port}/{first}"
    options = dict(port=port, address=HOST, websocket_origin=[f"{HOST}:{port}", f"localhost:{port}"], show=False,
                   title="stagelab")
    routes = page_factories(stage, first)
    if threaded:
        server = pn.serve(routes, threaded=True, **options)
        if show:
            webbrowser.open(url)
        return server
    server = pn.serve(routes, start=False, **options)
    if show:
        server.io_loop.add_callback(webbrowser.open, url)
    print(f"stagelab app at {url} (Ctrl+C stops it)", flush=True)
    server.start()
    server.io_loop.start()
    return server
