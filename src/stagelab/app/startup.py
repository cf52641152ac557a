"""What the app checks before it serves, and the stages as its pages read them (no Panel imported here).

``stagelab app STAGE --port N`` refuses a stage its page could not open and a
port it could not listen on with one line, before Panel is imported and the
server starts; the pages read stages through the same functions.
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass
from pathlib import Path

from stagelab.config import StageDocument, load_stage
from stagelab.dualstage import load as load_dual_stage
from stagelab.dualstage.control.spec import ControllerSpec, resolve_controller
from stagelab.dualstage.params import DualStage
from stagelab.errors import StageConfigError
from stagelab.lmstage import load as load_lm_stage

__all__ = ["HOST", "DualStageSetup", "dual_stage_setup", "check_stage", "check_port",
           "free_port"]

#: The app listens on the loopback interface only.
HOST = "127.0.0.1"


@dataclass(frozen=True)
class DualStageSetup:
    """A dual stage as the loop tuner opens it.

    Attributes
    ----------
    doc : StageDocument
        The stage file as read.
    stage : DualStage
        Its parameters.
    spec : ControllerSpec
        The controller the commands apply to it without ``--controller``
        (:func:`~stagelab.dualstage.control.spec.resolve_controller`).
    label : str
        How the commands name that controller.
    """

    doc: StageDocument
    stage: DualStage
    spec: ControllerSpec
    label: str


def dual_stage_setup(stage: str | Path) -> DualStageSetup:
    """Read a dual stage (bundled name or TOML path) and the controller the loop tuner starts from."""
    doc = load_stage(stage)
    st = load_dual_stage(doc)
    return DualStageSetup(doc, st, *resolve_controller(doc))


def check_stage(stage: str | Path) -> str:
    """Read ``stage`` as the page of its kind opens it; the route of that page (``lmstage`` or ``loop``).

    Raises
    ------
    StagelabError
        The stage cannot be found or read, is not valid TOML, or is not a valid
        stage of the kind it names (the library's one-line error).
    """
    doc = load_stage(stage)
    if doc.kind == "lmstage":
        load_lm_stage(doc)
        return "lmstage"
    dual_stage_setup(doc)
    return "loop"


def check_port(port: int) -> int:
    """``port`` if the app can listen on it at :data:`HOST` (0: any free port), else a one-line error (key ``port``)."""
    if not 0 <= port <= 65535:
        raise StageConfigError(f"expected a TCP port in 0..65535, received {port}", "port")
    if port == 0:
        return port
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds: a closing connection is no user
        try:
            s.bind((HOST, port))
        except OSError as exc:
            why = ("is in use (another server listens on it)" if exc.errno == errno.EADDRINUSE
                   else f"cannot be opened ({exc.strerror or exc})")
            raise StageConfigError(f"port {port} on {HOST} {why}; choose another port, or 0 for any free one",
                                   "port") from None
    return port


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])
