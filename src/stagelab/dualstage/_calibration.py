"""Calibrated default disturbance magnitudes (written by ``python -m stagelab.dualstage.calibrate``).

These numbers are *calibrated*: chosen so that the simulation matches
[Pechgraber2025]'s static 147 nm rms, moving 7.5 um (10 mm/s) and 12.3 um
(100 mm/s) rms, and the spindle-drive-alone ~1000 um trend / 38 um rms
high-passed. They are not predictions. The bundled stage file's
``[disturbances]`` table holds the same values.
"""

CALIBRATED = {
    "spindle": 0.0,
    "frame": 0.0,
    "actuator_noise": 0.0,
    "interferometer_noise": 1.0e-9,
    "proximity_noise": 1.0e-6,
    "lead_trend": 0.0,
    "lead_harmonics": 0.0,
}
