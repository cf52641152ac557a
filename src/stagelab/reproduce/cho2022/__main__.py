"""``python -m stagelab.reproduce.cho2022``: print the errata checks of :func:`literal_reading`."""

from rich.console import Console

from stagelab.reproduce.cho2022.yaw_tables import literal_reading
from stagelab.results import Reproduction

Reproduction("Cho2022", tables=[literal_reading()]).print(Console(width=160))
