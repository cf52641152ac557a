"""Serving the app: one route per page on 127.0.0.1, built on Panel (HoloViz).

Each browser session gets its own page objects; a failure inside a callback
is shown in the page and never stops the server.
"""

from __future__ import annotations

import socket
import webbrowser
from typing import Callable

import panel as pn

from stagelab.config import load_stage

from stagelab.app.identify import IdentifyPage
from stagelab.app.lmstage import LMStagePage
from stagelab.app.loop import LoopPage

__all__ = ["PAGES", "HOST", "page_factories", "serve", "free_port", "first_route"]

#: Route -> page class.
PAGES = {"lmstage": LMStagePage, "loop": LoopPage, "identify": IdentifyPage}

#: The app listens on the loopback interface only.
HOST = "127.0.0.1"

def _stage_for(route: str, stage: str | None) -> str | None:
    """The stage a page starts with: ``stage`` when it is of the page's kind, else the page's default."""
    if stage is None:
        return None
    kind = load_stage(stage).kind
    return stage if (kind == "lmstage") == (route == "lmstage") else None


def first_route(stage: str | None) -> str:
    """The route to open first: the page of the stage's kind (LM stage if none)."""
    if stage is None:
        return "lmstage"
    return "lmstage" if load_stage(stage).kind == "lmstage" else "loop"


def _nav(current: str) -> pn.pane.HTML:
    links = " | ".join(f"<b>{cls.title}</b>" if route == current else f'<a href="/{route}">{cls.title}</a>'
                       for route, cls in PAGES.items())
    return pn.pane.HTML(f"<h2 style='margin:4px 0'>stagelab</h2><p>{links}</p>", sizing_mode="stretch_width")


def page_factories(stage: str | None = None) -> dict[str, Callable[[], pn.viewable.Viewable]]:
    """``{route: function building a fresh page}`` for :func:`panel.serve`."""
    def factory(route: str, cls) -> Callable[[], pn.viewable.Viewable]:
        start = _stage_for(route, stage)

        def build() -> pn.viewable.Viewable:
            page = cls(start)
            view = pn.Column(_nav(route), page.view(), sizing_mode="stretch_width")
            view.stagelab_page = page  # the page object behind the view (scripts, tests)
            return view

        return build

    pn.extension("tabulator", notifications=False)
    return {route: factory(route, cls) for route, cls in PAGES.items()}


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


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
    if stage is not None:
        load_stage(stage)  # a bad stage fails here, as a one-line error, before the server starts
    port = free_port() if port == 0 else int(port)
    url = f"http://{HOST}:{port}/{first_route(stage)}"
    options = dict(port=port, address=HOST, websocket_origin=[f"{HOST}:{port}", f"localhost:{port}"], show=False,
                   title="stagelab")
    routes = page_factories(stage)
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
