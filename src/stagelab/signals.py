"""System-independent signal evaluation: RMS, settling, PSD, CAS, spatial PSD, high-pass.

Used by both systems of stagelab (settling of the [Cho2022] yaw, the
[Pechgraber2025] Fig. 12 spectra of the measurement error). Everything here
takes plain numpy arrays in SI units and returns numpy arrays or floats; no
plotting.

Conventions
-----------
* PSD: one-sided power spectral density (Welch, ``scipy.signal.welch``,
  ``scaling="density"``) in [unit^2/Hz] over temporal frequency, or
  [unit^2/(1/m)] = [unit^2 m] over spatial frequency [1/m].
* CAS (cumulative amplitude spectrum): ``CAS(f) = sqrt(int_0^f PSD df')``
  [unit]; its last value is the rms of the (mean-removed) signal (Parseval).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stagelab.errors import StageConfigError

__all__ = [
    "rms",
    "settling_time",
    "settling_from_extrema",
    "SETTLING_METHODS",
    "Spectrum",
    "psd",
    "cumulative_amplitude_spectrum",
    "spatial_psd",
    "resample_uniform",
    "highpass",
]


def _as_1d(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise StageConfigError(f"expected a non-empty 1-D array, received shape {arr.shape}", key=name)
    return arr


def rms(x, *, remove_mean: bool = False, axis: int = -1) -> float | np.ndarray:
    """Root mean square ``sqrt(mean(x^2))`` [unit of x].

    Parameters
    ----------
    x : array_like
        Samples (equally spaced).
    remove_mean : bool
        Subtract the mean first (then this is the standard deviation).
    axis : int
        Axis along which to average.
    """
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        raise StageConfigError("expected a non-empty array for the rms", key="x")
    if remove_mean:
        a = a - a.mean(axis=axis, keepdims=True)
    out = np.sqrt(np.mean(a * a, axis=axis))
    return float(out) if np.ndim(out) == 0 else out


#: Definitions of :func:`settling_time`.
SETTLING_METHODS = ("band", "envelope")


def settling_from_extrema(rows: np.ndarray, value: np.ndarray, time: np.ndarray, n: int, band: float, *,
                          unsettled_nan: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Envelope settling of ``n`` vibrations from their extrema ([Cho2022] Fig. 12; ``method="envelope"``).

    At every extremum after the first the amplitude is half the distance to
    the mean of its two neighbouring extrema (a slow drift of the mean is not
    counted); the vibration has settled at the crossing of the band,
    interpolated on the exponential envelope between the last amplitude above
    the band and the next one (at the next one where it is not smaller).

    Parameters
    ----------
    rows : ndarray of int
        Vibration (``0 <= row < n``) of each extremum; extrema in time order within a row, rows in order.
    value : ndarray
        Value of each extremum [unit of the signal].
    time : ndarray
        Time of each extremum [s].
    n : int
        Number of vibrations.
    band : float
        Half-width of the band [unit of the signal].
    unsettled_nan : bool
        NaN where the last amplitude of a vibration is above the band; else
        such a vibration keeps its last settling before it.

    Returns
    -------
    settle : ndarray, shape (n,)
        Settling time [s, on the clock of ``time``]; 0 where the vibration never leaves the band.
    left : ndarray of bool, shape (n,)
        The vibration has an amplitude above the band.
    """
    settle = np.zeros(n)
    left = np.zeros(n, dtype=bool)
    same = rows[:-2] == rows[2:]  # amplitudes at extrema with a neighbour on each side in the same row
    amp = (np.abs(value[1:-1] - 0.5 * (value[:-2] + value[2:])) * 0.5)[same]
    t_amp, r_amp = time[1:-1][same], rows[1:-1][same]
    big = amp > band
    left[r_amp[big]] = True
    settled = np.nonzero(big[:-1] & ~big[1:] & (r_amp[:-1] == r_amp[1:]))[0]  # settles at the amplitude after each
    last = settled[np.append(r_amp[settled][1:] != r_amp[settled][:-1], True)] if settled.size else settled
    for q in last.tolist():
        a0, a1, t0, t1 = float(amp[q]), float(amp[q + 1]), float(t_amp[q]), float(t_amp[q + 1])
        settle[r_amp[q]] = t0 + (t1 - t0) * math.log(a0 / band) / math.log(a0 / a1) if a1 < a0 else t1
    if unsettled_nan and amp.size:
        ends = np.nonzero(np.append(r_amp[1:] != r_amp[:-1], True))[0]  # each row's last amplitude
        settle[r_amp[ends[big[ends]]]] = math.nan
    return settle, left


def _envelope_settling(t: np.ndarray, x: np.ndarray, band: float) -> float | None:
    """Settling of a vibration by its envelope (``method="envelope"`` of :func:`settling_time`), absolute time [s].

    None: the vibration never leaves the band.
    """
    d = np.diff(x)
    ext = np.nonzero(d[1:] * d[:-1] < 0)[0] + 1
    settle, left = settling_from_extrema(np.zeros(ext.size, dtype=np.int64), x[ext], t[ext], 1, band)
    return float(settle[0]) if left[0] else None


def _band_settling(t: np.ndarray, x: np.ndarray, band: float, reference: float | None) -> float | None:
    """First time after which ``|x - reference|`` stays within ``band`` (``method="band"``), absolute time [s].

    None: the signal never leaves the band.
    """
    centre = x[-1] if reference is None else float(reference)
    outside = np.abs(x - centre) > band
    if not outside.any():
        return None
    last = int(np.nonzero(outside)[0][-1])
    if last == t.size - 1:
        return math.inf
    return float(t[last + 1])


def settling_time(
    t,
    x,
    band: float,
    *,
    method: str = "band",
    reference: float | None = None,
    start: float | None = None,
    t_end: float | None = None,
) -> float:
    """Settling time of a signal into a band [s], by one of two definitions.

    ``method="band"`` (classical)
        The time after which ``|x - reference|`` stays within ``band``;
        ``inf`` if the signal is outside at the last sample (never settles).
    ``method="envelope"`` (vibration about a drifting mean, [Cho2022] Fig. 12)
        The time after which the *vibration* stays inside ``band``: at every
        extremum the amplitude is half the distance to the mean of its two
        neighbouring extrema, so that a slow drift of the mean (the
        quasi-static yaw of the ``cho2022`` lever arms) is not counted; the
        crossing of the band is interpolated on the exponential envelope
        between the last amplitude above the band and the next. NaN if the
        vibration has not settled by the end of the window. The yaw
        integrators apply the same definition, with each extremum refined by
        a parabola, to the yaw they record over the window
        (:func:`stagelab.lmstage.metrics.window_settling`).

    Parameters
    ----------
    t : array_like, shape (N,)
        Time [s], increasing.
    x : array_like, shape (N,)
        Signal.
    band : float
        Half-width of the band [unit of x], > 0.
    method : {"band", "envelope"}
        Definition (above).
    reference : float, optional
        ``"band"``: band centre; the last sample if omitted.
    start : float, optional
        Time from which the settling time is measured [s]; ``t[0]`` if omitted.
    t_end : float, optional
        End of the window [s] (samples after it are ignored); the last sample if omitted.

    Returns
    -------
    float
        ``t_settle - start`` [s]: 0 if the signal (vibration) is within the
        band from ``start`` on; ``inf`` (band) or NaN (envelope) if it does
        not settle in the window.
    """
    if not isinstance(method, str) or method not in SETTLING_METHODS:
        raise StageConfigError(f"expected one of {', '.join(map(repr, SETTLING_METHODS))}, received {method!r}",
                               key="method")
    t = _as_1d(t, "t")
    x = _as_1d(x, "x")
    if t.shape != x.shape:
        raise StageConfigError(f"t has shape {t.shape} but x has shape {x.shape}", key="x")
    if not band > 0:
        raise StageConfigError(f"expected a positive band, received {band!r}", key="band")
    t0 = t[0] if start is None else float(start)
    sel = t >= t0
    if t_end is not None:
        sel &= t <= t_end + 1e-12
    t, x = t[sel], x[sel]
    if t.size == 0:
        raise StageConfigError(f"no samples between start = {t0} s and t_end = {t_end} s", key="start")
    settled = _envelope_settling(t, x, band) if method == "envelope" else _band_settling(t, x, band, reference)
    if settled is None:
        return 0.0
    if not math.isfinite(settled):
        return settled
    return float(settled - t0)


@dataclass(frozen=True)
class Spectrum:
    """A one-sided PSD with its cumulative amplitude spectrum.

    Attributes
    ----------
    f : ndarray
        Frequency [Hz] (temporal) or [1/m] (spatial).
    psd : ndarray
        Power spectral density [unit^2/Hz] or [unit^2 m].
    cas : ndarray
        Cumulative amplitude spectrum ``sqrt(int_0^f psd)`` [unit].
    domain : str
        ``"temporal"`` or ``"spatial"``.
    """

    f: np.ndarray
    psd: np.ndarray
    cas: np.ndarray
    domain: str = "temporal"

    @property
    def rms(self) -> float:
        """rms from the spectrum (last CAS value) [unit]."""
        return float(self.cas[-1])

    def peak(self, f_min: float = 0.0) -> float:
        """Frequency of the largest PSD value above ``f_min``."""
        sel = self.f > f_min
        return float(self.f[sel][np.argmax(self.psd[sel])])


def cumulative_amplitude_spectrum(f, pxx) -> np.ndarray:
    """Cumulative amplitude spectrum ``CAS(f) = sqrt(int_0^f PSD df')``.

    Integrated with the trapezoidal rule from the first frequency bin (the
    Welch DC bin of a mean-removed signal is ~0). The last value equals the
    rms of the signal the PSD came from (Parseval) for a stationary signal;
    Welch's windowed, averaged segments weight a transient by where it falls
    (and drop samples past the last full segment), so for a non-stationary
    signal it is an estimate.

    Parameters
    ----------
    f : array_like, shape (N,)
        Equally spaced frequencies (from 0).
    pxx : array_like, shape (N,)
        One-sided PSD.
    """
    f = _as_1d(f, "f")
    pxx = _as_1d(pxx, "pxx")
    if f.size != pxx.size:
        raise StageConfigError(f"f has {f.size} values, pxx has {pxx.size}", key="pxx")
    if f.size == 1:
        return np.zeros(1)
    # Welch bins are rectangle estimates: sum(psd)*df is Parseval-exact for the
    # one-sided spectrum (the half-weighted DC/Nyquist bins are already halved).
    df = f[1] - f[0]
    return np.sqrt(np.cumsum(pxx) * df)


def psd(x, fs: float, *, nperseg: int | None = None, window: str = "hann", detrend: str = "constant") -> Spectrum:
    """One-sided Welch PSD of an equally sampled signal, with its CAS.

    Parameters
    ----------
    x : array_like, shape (N,)
        Samples [unit].
    fs : float
        Sampling rate [Hz] (or [1/m] for a spatial signal).
    nperseg : int, optional
        Segment length; ``min(N, 2**round(log2(N/8)))`` (about 8 segments, 50 %
        overlap) if omitted.
    window, detrend : str
        Passed to :func:`scipy.signal.welch`.

    Returns
    -------
    Spectrum
        ``f`` [Hz], ``psd`` [unit^2/Hz], ``cas`` [unit].
    """
    import scipy.signal  # scipy.signal takes ~1.5 s to import: loaded when used
    x = _as_1d(x, "x")
    if not (math.isfinite(fs) and fs > 0):
        raise StageConfigError(f"expected a positive sampling rate, received {fs!r}", key="fs")
    n = x.size
    if nperseg is None:
        nperseg = int(min(n, max(16, 2 ** round(math.log2(max(n / 8.0, 1.0))))))
    nperseg = int(min(nperseg, n))
    f, pxx = scipy.signal.welch(x, fs=fs, window=window, nperseg=nperseg, detrend=detrend, scaling="density")
    return Spectrum(f=f, psd=pxx, cas=cumulative_amplitude_spectrum(f, pxx))


def resample_uniform(position, x, dx: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Resample a signal given over (monotonic) position onto a uniform grid.

    Parameters
    ----------
    position : array_like, shape (N,)
        Position at each sample [m]; strictly monotonic after removing
        repeated values (standstill samples are dropped).
    x : array_like, shape (N,)
        Signal at each sample.
    dx : float, optional
        Grid spacing [m]; the median spacing of the samples if omitted.

    Returns
    -------
    grid, values : ndarray
        Uniform positions [m] (increasing) and linearly interpolated values.
    """
    p = _as_1d(position, "position")
    x = _as_1d(x, "x")
    if p.size != x.size:
        raise StageConfigError(f"position has {p.size} values, x has {x.size}", key="x")
    if p[-1] < p[0]:
        p, x = p[::-1], x[::-1]
    if np.any(np.diff(p) < 0):
        raise StageConfigError("expected a monotonic position (the platform reverses direction)", key="position")
    keep = np.concatenate([[True], np.diff(p) > 0])
    p, x = p[keep], x[keep]
    if p.size < 2:
        raise StageConfigError("expected a monotonic position (the signal must be sampled while moving)", key="position")
    if dx is None:
        dx = float(np.median(np.diff(p)))
    if not dx > 0:
        raise StageConfigError(f"expected a positive grid spacing, received {dx!r}", key="dx")
    n = int(math.floor((p[-1] - p[0]) / dx)) + 1
    grid = p[0] + dx * np.arange(n)
    return grid, np.interp(grid, p, x)


def spatial_psd(position, x, *, dx: float | None = None, nperseg: int | None = None) -> Spectrum:
    """PSD over spatial frequency [1/m] of a signal sampled over position.

    The signal is resampled on a uniform position grid (:func:`resample_uniform`)
    and passed to :func:`psd` with ``fs = 1/dx``; errors periodic in distance
    (e.g. the spindle pitch, [Pechgraber2025] Fig. 12 right) then appear at the
    same spatial frequency whatever the velocity.

    Returns
    -------
    Spectrum
        ``f`` [1/m], ``psd`` [unit^2 m], ``cas`` [unit], ``domain="spatial"``.
    """
    grid, values = resample_uniform(position, x, dx)
    step = grid[1] - grid[0]
    s = psd(values, 1.0 / step, nperseg=nperseg)
    return Spectrum(f=s.f, psd=s.psd, cas=s.cas, domain="spatial")


def highpass(x, fs: float, fc: float, *, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth high-pass (``scipy.signal.sosfiltfilt``).

    The filter runs forward and backward, so the effective order is
    ``2*order`` and the -3 dB point of a single pass becomes about -6 dB at
    ``fc``. Used for [Pechgraber2025] Fig. 11's spindle-drive error
    (``fc = 0.5 Hz``).

    Parameters
    ----------
    x : array_like, shape (N,)
        Samples.
    fs : float
        Sampling rate [Hz].
    fc : float
        Cut-off frequency [Hz], ``0 < fc < fs/2``.
    order : int
        Butterworth order of one pass.
    """
    import scipy.signal  # scipy.signal takes ~1.5 s to import: loaded when used
    x = _as_1d(x, "x")
    if not (0 < fc < 0.5 * fs):
        raise StageConfigError(f"expected 0 < fc < fs/2 = {0.5 * fs:g} Hz, received fc = {fc!r}", key="fc")
    sos = scipy.signal.butter(order, fc, btype="highpass", fs=fs, output="sos")
    return scipy.signal.sosfiltfilt(sos, x)
