"""Grey-box identification of parametrised second-order MIMO models.

- :mod:`stagelab.sysid.model`: :class:`GreyBoxModel` (``M(p) q'' + D(p) q' + K(p) q = W(p) u``, ``y = C q``), exact simulation;
- :mod:`stagelab.sysid.timefit`: output-error fit to sampled input/output records;
- :mod:`stagelab.sysid.freqfit`: fit to frequency-response data, model frequency response;
- :mod:`stagelab.sysid.closed_loop_frf`: a simulated closed-loop FRF measurement;
- :mod:`stagelab.sysid.identifiability`: unidentifiable parameters from the Jacobian, statistics;
- :mod:`stagelab.sysid.results`: :class:`ParameterEstimate`, :class:`IdentificationResult`;
- :mod:`stagelab.sysid.records`: NaN gaps and uniform sampling of input/output records;
- :mod:`stagelab.sysid.leastsq`: scaling, bounds, weighting and the solver shared by the fits;
- :mod:`stagelab.sysid.threads`: single-threaded BLAS inside the fits.
"""

from stagelab.sysid.closed_loop_frf import simulate_closed_loop_frf
from stagelab.sysid.freqfit import fit_frequency_domain, frequency_response
from stagelab.sysid.identifiability import identifiability
from stagelab.sysid.model import GreyBoxModel, simulate_outputs
from stagelab.sysid.results import IdentificationResult, ParameterEstimate
from stagelab.sysid.timefit import fit_time_domain

__all__ = [
    "GreyBoxModel",
    "simulate_outputs",
    "fit_time_domain",
    "fit_frequency_domain",
    "frequency_response",
    "simulate_closed_loop_frf",
    "identifiability",
    "IdentificationResult",
    "ParameterEstimate",
]
