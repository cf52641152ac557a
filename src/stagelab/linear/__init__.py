"""Linear models: state space from M, D, K, W; modes; exact (ZOH) discretisation; FRD data.

- :mod:`stagelab.linear.state_space`: ``(A, B)`` of ``M q'' + D q' + K q = W u`` and its sensitivities;
- :mod:`stagelab.linear.modes`: undamped modes, natural frequencies, modal damping;
- :mod:`stagelab.linear.discretize`: exact zero-order hold, with parameter sensitivities;
- :mod:`stagelab.linear.frd`: frequency-response data and its CSV / netCDF files.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stagelab._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (stagelab._lazy); listed here for type checkers and the API pages
    from stagelab.linear.discretize import zoh, zoh_sensitivities
    from stagelab.linear.frd import FRD, Channels, read_frd, read_frd_csv, write_frd_csv
    from stagelab.linear.modes import modal_damping, natural_frequencies, undamped_eigenvalues, undamped_modes
    from stagelab.linear.state_space import position_output, second_order_sensitivities, second_order_state_space

__all__ = [
    "zoh",
    "zoh_sensitivities",
    "FRD",
    "Channels",
    "read_frd",
    "read_frd_csv",
    "write_frd_csv",
    "undamped_modes",
    "undamped_eigenvalues",
    "natural_frequencies",
    "modal_damping",
    "second_order_state_space",
    "second_order_sensitivities",
    "position_output",
]

__getattr__, __dir__ = lazy_exports(__name__, __all__)
