"""Calibrated default disturbance magnitudes (written by ``python -m stagelab.dualstage.sim.calibrate``).

These numbers are *calibrated*: chosen so that the simulation matches
[Pechgraber2025]'s static 147 nm rms, moving 7.5 um (10 mm/s) and 12.3 um
(100 mm/s) rms, and the spindle-drive-alone ~1000 um trend / 38 um rms
high-passed. They are not predictions. The bundled stage file's
``[disturbances]`` table holds the same values.
"""

CALIBRATED = {
    'actuator_noise': 0.12410155662057303,
    'spindle': 0.5371175970931691,
    'stepper': 0.40157212693665856,
    'frame': 0.0,
    'lead_trend': 0.0013748293423197163,
    'lead_harmonics': 4.952610435170335e-05,
    'interferometer_noise': 1e-09,
    'proximity_noise': 1e-06,
}

#: Figures achieved with these values (seed 0) [m].
ACHIEVED = {
    'static_rms': 1.4664054514936453e-07,
    'moving_rms_10mm_s': 7.500804476576376e-06,
    'moving_rms_100mm_s': 1.2299913200474443e-05,
    'spindle_trend': 0.0009999757379679623,
    'spindle_hp_rms': 3.800151005375813e-05,
}
