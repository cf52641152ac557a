"""Calibrated default disturbance magnitudes (written by ``python -m stagelab.dualstage.calibrate``).

These numbers are *calibrated*: chosen so that the simulation matches
[Pechgraber2025]'s static 147 nm rms, moving 7.5 um (10 mm/s) and 12.3 um
(100 mm/s) rms, and the spindle-drive-alone ~1000 um trend / 38 um rms
high-passed. They are not predictions. The bundled stage file's
``[disturbances]`` table holds the same values.
"""

CALIBRATED = {
    'actuator_noise': 0.1315845735686175,
    'spindle': 0.46061464068506053,
    'frame': 0.30135260867251673,
    'lead_trend': 0.0050991587276820755,
    'lead_harmonics': 5.237635141024086e-05,
    'interferometer_noise': 1e-09,
    'proximity_noise': 1e-06,
}

#: Figures achieved with these values (seed 0) [m].
ACHIEVED = {
    'static_rms': 1.469594160075458e-07,
    'moving_rms_10mm_s': 7.500078698048343e-06,
    'moving_rms_100mm_s': 1.229991670542488e-05,
    'spindle_trend': 0.0010001732026209418,
    'spindle_hp_rms': 3.7999583140049764e-05,
}
