"""The 10 mm/s traverse of the dual-stage platform and the spectrum of its measurement error.

[Pechgraber2025] Sections 6.2-6.3, Fig. 12: the platform travels 0.7 m at
10 mm/s under the 10 kHz closed loop (Table 1's controller) with the bundled
disturbance set. The disturbance magnitudes are not in the paper: they are
*calibrated* to the paper's rms figures (7.5 um at 10 mm/s), so the rms below is
matched by calibration, not predicted. The spectra (temporal, and spatial over
the travel) show where the error comes from: the spindle disturbances are
periodic in the spindle angle, at harmonics n/p of the 10 mm pitch
(100 1/m, 200 1/m, ... along the travel). Writes the figure
``traverse_error_spectrum.png`` (PSD and cumulative amplitude spectrum).
"""

from __future__ import annotations

import time

import matplotlib.pyplot as plt
import numpy as np

from stagelab.dualstage.sim.simulate import simulate
from stagelab.dualstage.sim.trajectories import traverse
from stagelab.signals import psd, spatial_psd

VELOCITY = 0.010  # m/s

start = time.perf_counter()
run = simulate("pechgraber2025", traverse(VELOCITY), seed=0)
wall = time.perf_counter() - start
s = run.summary()
print(f"steps = {s['steps']}, wall_s = {wall:.1f} (including compilation on a first run)")
print(f"eps_m_rms_um = {s['eps_m_rms'] * 1e6:.3f} (calibrated to the paper's 7.5 um, not predicted)")
print(f"eps_m_abs_rms_um = {s['eps_m_abs_rms'] * 1e6:.3f}")

# the error over the measurement phase (constant velocity), in time and along the travel
m = run["measuring"].astype(bool)
e = run["eps_m"][m]
fs = 1.0 / float(run.t[1] - run.t[0])
temporal = psd(e, fs, nperseg=2**15)
print(f"CAS at {temporal.f[-1]:.0f} Hz = {temporal.cas[-1] * 1e6:.3f} um (rms of the mean-removed error: {np.std(e) * 1e6:.3f} um)")
position = run["y_ref"][m]
spatial = spatial_psd(position, e)
band = spatial.f > 20.0  # above 20 cycles/m (periods < 50 mm)
peak = spatial.f[band][np.argmax(spatial.psd[band])]
print(f"spatial PSD peak above 20 1/m: {peak:.1f} 1/m (period {1e3 / peak:.2f} mm)")

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
ax1.loglog(temporal.f[1:], temporal.psd[1:] * 1e12)
ax1.set_xlabel("frequency [Hz]")
ax1.set_ylabel("PSD of eps_m [um^2/Hz]")
ax1b = ax1.twinx()
ax1b.semilogx(temporal.f[1:], temporal.cas[1:] * 1e6, color="C1")
ax1b.set_ylabel("cumulative amplitude [um]", color="C1")
ax2.loglog(spatial.f[1:], spatial.psd[1:] * 1e12)
ax2.set_xlabel("spatial frequency [1/m]")
ax2.set_ylabel("PSD of eps_m [um^2 m]")
fig.suptitle("Measurement error at 10 mm/s (cf. [Pechgraber2025] Fig. 12; disturbances calibrated)")
fig.tight_layout()
fig.savefig("traverse_error_spectrum.png", dpi=100)
print("wrote traverse_error_spectrum.png")
