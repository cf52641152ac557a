"""Pluggable, named, seeded disturbances of the dual-stage platform.

[Pechgraber2025] gives no disturbance magnitudes. It reports their effect: a
static error of 147 nm rms, a worst-case measurement error of 7.5 um rms at
10 mm/s and 12.3 um rms at 100 mm/s (Fig. 12: mostly below 60 Hz, spatially
periodic at fractions of the 10 mm spindle pitch), and, spindle drive alone,
a ~1000 um trend and 38 um rms high-passed (Fig. 11). stagelab models the
sources named in the paper and **calibrates** their magnitudes so that the
simulation matches those figures; the matched figures are therefore
*calibrated*, not predicted (see :func:`calibrate` and the ``[disturbances]``
table of the bundled stage, ``source = "calibrated"``).

Kinds (each an instance with a ``name``):

``spindle`` (and ``stepper``)
    Forces periodic in the spindle angle ``phi = s/p`` (harmonics ``n/p`` of
    the pitch: orders 1-4 of the spindle, 50 and 200 of the stepper), ``F = A sum_h r_h sin(2 pi n_h phi + phi_h)``
    with seeded phases, acting on the generalised coordinates with a
    participation vector (transmitted via the machine frame).
``frame``
    Machine-frame vibration while the spindle runs: band-limited (second-order
    low-pass) Gaussian forces on the carts, one independent source per row of
    ``participation``; gated by the commanded speed (off at standstill).
``actuator_noise``
    White force noise on F_a, F_b, F_c (current amplifiers) [N rms].
``interferometer_noise``
    White noise on each interferometer beam [m rms].
``proximity_noise``
    White noise on the pusher proximity sensor [m rms].
``lead_error``
    Spindle-drive-alone mode only: the pusher pose error (y, psi, theta) over
    the travel, a polynomial trend plus harmonics of the spindle angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, NamedTuple, Sequence

import numpy as np

from stagelab.config import Reader
from stagelab.errors import StageConfigError

__all__ = [
    "Disturbance",
    "SpindleForces",
    "FrameVibration",
    "ActuatorNoise",
    "InterferometerNoise",
    "ProximityNoise",
    "LeadError",
    "DisturbanceSet",
    "Realization",
    "default_disturbances",
    "from_stage_document",
    "KINDS",
]

_SOURCES = ("paper", "assumed", "calibrated", "identified")


def _pos(name: str, value: float, *, allow_zero: bool = True) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise StageConfigError(f"expected a {'non-negative' if allow_zero else 'positive'} finite number, received {value!r}",
                               key=f"disturbances.{name}")
    return v


def _vec(name: str, value, n: int) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise StageConfigError(f"expected {n} finite numbers, received {value!r}", key=f"disturbances.{name}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Disturbance:
    """Base of the named disturbances: ``name`` and provenance ``source``."""

    name: str
    source: str = "assumed"
    note: str = ""

    def __post_init__(self) -> None:
        if self.source not in _SOURCES:
            raise StageConfigError(f"expected source one of {', '.join(_SOURCES)}, received {self.source!r}",
                                   key=f"disturbances.{self.name}.source")

    kind = "base"

    def scaled(self, factor: float) -> "Disturbance":
        """A copy with the magnitude multiplied by ``factor``."""
        raise NotImplementedError


@dataclass(frozen=True)
class SpindleForces(Disturbance):
    """Forces periodic in the spindle angle (harmonics of the pitch).

    Parameters
    ----------
    amplitude : float
        Scale A [N].
    orders : tuple of float
        Harmonic orders n_h per spindle revolution (spatial frequency n_h/p).
    relative : tuple of float
        Relative amplitude r_h of each order.
    participation : 5 floats
        Generalised-force direction over q = [y1, yc1, y2, yc2, theta] [-, -, -, -, m].
    """

    amplitude: float = 0.0
    orders: tuple = (1.0, 2.0, 3.0, 4.0)
    relative: tuple = (1.0, 0.5, 0.35, 0.25)
    participation: tuple = (0.0, 1.0, 0.0, 0.6, 0.0)
    kind = "spindle"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "amplitude", _pos(f"{self.name}.amplitude", self.amplitude))
        orders = tuple(float(o) for o in self.orders)
        rel = tuple(float(r) for r in self.relative)
        if len(orders) != len(rel) or not orders or any(o <= 0 for o in orders):
            raise StageConfigError(f"expected as many positive orders as relative amplitudes, received {orders}, {rel}",
                                   key=f"disturbances.{self.name}.orders")
        object.__setattr__(self, "orders", orders)
        object.__setattr__(self, "relative", rel)
        object.__setattr__(self, "participation", _vec(f"{self.name}.participation", self.participation, 5))

    def scaled(self, factor: float) -> "SpindleForces":
        return replace(self, amplitude=self.amplitude * factor)


@dataclass(frozen=True)
class FrameVibration(Disturbance):
    """Band-limited machine-frame forces while the spindle runs.

    Parameters
    ----------
    rms : float
        rms force of each source while moving [N].
    band_hz : float
        Corner of the second-order Butterworth low-pass shaping the white noise [Hz].
    participation : tuple of 5-tuples
        One independent source per row (generalised-force direction).
    v_on : float
        Commanded speed at which the gate is fully open [m/s] (gate = min(1, |v_d|/v_on)).
    """

    rms: float = 0.0
    band_hz: float = 40.0
    participation: tuple = ((0.0, 1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0, 0.0))
    v_on: float = 1e-3
    kind = "frame"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "rms", _pos(f"{self.name}.rms", self.rms))
        object.__setattr__(self, "band_hz", _pos(f"{self.name}.band_hz", self.band_hz, allow_zero=False))
        object.__setattr__(self, "v_on", _pos(f"{self.name}.v_on", self.v_on, allow_zero=False))
        rows = tuple(_vec(f"{self.name}.participation[{i}]", r, 5) for i, r in enumerate(self.participation))
        if not rows:
            raise StageConfigError("expected at least one participation row", key=f"disturbances.{self.name}.participation")
        object.__setattr__(self, "participation", rows)

    def scaled(self, factor: float) -> "FrameVibration":
        return replace(self, rms=self.rms * factor)


@dataclass(frozen=True)
class ActuatorNoise(Disturbance):
    """White force noise on each actuator, ``rms`` [N] at the controller rate."""

    rms: float = 0.0
    kind = "actuator_noise"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "rms", _pos(f"{self.name}.rms", self.rms))

    def scaled(self, factor: float) -> "ActuatorNoise":
        return replace(self, rms=self.rms * factor)


@dataclass(frozen=True)
class InterferometerNoise(Disturbance):
    """White noise on each interferometer beam, ``rms`` [m] at the controller rate."""

    rms: float = 0.0
    kind = "interferometer_noise"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "rms", _pos(f"{self.name}.rms", self.rms))

    def scaled(self, factor: float) -> "InterferometerNoise":
        return replace(self, rms=self.rms * factor)


@dataclass(frozen=True)
class ProximityNoise(Disturbance):
    """White noise on the proximity sensor (pusher-platform gap), ``rms`` [m]."""

    rms: float = 0.0
    kind = "proximity_noise"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "rms", _pos(f"{self.name}.rms", self.rms))

    def scaled(self, factor: float) -> "ProximityNoise":
        return replace(self, rms=self.rms * factor)


@dataclass(frozen=True)
class LeadError(Disturbance):
    """Pusher pose error over the travel s (spindle-drive-alone mode).

    ``e_c(s) = sum_i poly[c][i] s^i + sum_h A_h,c sin(2 pi n_h s/p + phi_h,c)`` for the
    components c = (y [m], psi [rad], theta [rad]).

    Parameters
    ----------
    trend : 3 tuples
        Polynomial coefficients per component (SI, ascending powers of s [m]).
    orders : tuple of float
        Harmonic orders per spindle revolution.
    amplitudes : tuple of 3-tuples
        Amplitude per order and component [m, rad, rad].
    """

    trend: tuple = ((0.0,), (0.0,), (0.0,))
    orders: tuple = (1.0,)
    amplitudes: tuple = ((0.0, 0.0, 0.0),)
    kind = "lead_error"

    def __post_init__(self) -> None:
        super().__post_init__()
        trend = tuple(tuple(float(v) for v in row) for row in self.trend)
        if len(trend) != 3 or any(len(r) == 0 for r in trend):
            raise StageConfigError("expected three coefficient lists (y, psi, theta)", key=f"disturbances.{self.name}.trend")
        object.__setattr__(self, "trend", trend)
        orders = tuple(float(o) for o in self.orders)
        amps = tuple(_vec(f"{self.name}.amplitudes[{i}]", a, 3) for i, a in enumerate(self.amplitudes))
        if len(orders) != len(amps):
            raise StageConfigError("expected one amplitude triple per order", key=f"disturbances.{self.name}.amplitudes")
        object.__setattr__(self, "orders", orders)
        object.__setattr__(self, "amplitudes", amps)

    def scaled(self, factor: float) -> "LeadError":
        return replace(self, amplitudes=tuple(tuple(a * factor for a in row) for row in self.amplitudes))

    def scaled_trend(self, factor: float) -> "LeadError":
        """A copy with the trend multiplied by ``factor``."""
        return replace(self, trend=tuple(tuple(c * factor for c in row) for row in self.trend))

    def poly_array(self) -> np.ndarray:
        """Trend coefficients, shape (3, n) (zero-padded)."""
        n = max(len(r) for r in self.trend)
        out = np.zeros((3, n))
        for c, row in enumerate(self.trend):
            out[c, : len(row)] = row
        return out


KINDS = {
    "spindle": SpindleForces,
    "frame": FrameVibration,
    "actuator_noise": ActuatorNoise,
    "interferometer_noise": InterferometerNoise,
    "proximity_noise": ProximityNoise,
    "lead_error": LeadError,
}


class Realization(NamedTuple):
    """Arrays a simulation needs (one row per controller sample, or one row = constant).

    A namedtuple: the compiled loop takes it as it is (its disturbance group).

    Attributes
    ----------
    dgen : ndarray, (N, 5) or (1, 5)
        Generalised disturbance forces [N, N, N, N, N m].
    nact : ndarray, (N, 3) or (1, 3)
        Actuator force noise [N].
    nifm : ndarray, (N, 3) or (1, 3)
        Interferometer noise [m].
    nops : ndarray, (N,) or (1,)
        Proximity-sensor noise [m].
    spindle : ndarray, (n_h, 3)
        Rows ``[order, amplitude [N], phase [rad]]``.
    sp_part : ndarray, (5,)
        Participation of the spindle forces.
    lead_poly : ndarray, (3, n)
        Lead-error trend coefficients.
    lead_harm : ndarray, (n_l, 7)
        Rows ``[order, A_y, ph_y, A_psi, ph_psi, A_theta, ph_theta]``.
    """

    dgen: np.ndarray
    nact: np.ndarray
    nifm: np.ndarray
    nops: np.ndarray
    spindle: np.ndarray
    sp_part: np.ndarray
    lead_poly: np.ndarray
    lead_harm: np.ndarray


@dataclass(frozen=True)
class DisturbanceSet:
    """A named collection of disturbances (names unique).

    Parameters
    ----------
    items : tuple of Disturbance
    label : str
        Where the set comes from (``"stage file [disturbances]"``, ``"none"``, ...).
    """

    items: tuple = ()
    label: str = ""

    def __post_init__(self) -> None:
        items = tuple(self.items)
        names = [d.name for d in items]
        if len(set(names)) != len(names):
            raise StageConfigError(f"disturbance names must be unique, received {names}", key="disturbances")
        for d in items:
            if not isinstance(d, Disturbance):
                raise StageConfigError(f"expected Disturbance objects, received {d!r}", key="disturbances")
        object.__setattr__(self, "items", items)

    @property
    def names(self) -> tuple[str, ...]:
        """Names in order."""
        return tuple(d.name for d in self.items)

    def __getitem__(self, name: str) -> Disturbance:
        for d in self.items:
            if d.name == name:
                return d
        raise KeyError(f"no disturbance {name!r}; have {', '.join(self.names) or 'none'}")

    def only(self, *names: str) -> "DisturbanceSet":
        """The subset with these names (others dropped)."""
        for n in names:
            self[n]
        return DisturbanceSet(tuple(d for d in self.items if d.name in names), label=f"{self.label} (only {', '.join(names)})")

    def without(self, *names: str) -> "DisturbanceSet":
        """The set without these names."""
        return DisturbanceSet(tuple(d for d in self.items if d.name not in names), label=f"{self.label} (without {', '.join(names)})")

    def with_item(self, item: Disturbance) -> "DisturbanceSet":
        """Replace (by name) or add ``item``."""
        items = [item if d.name == item.name else d for d in self.items]
        if item.name not in self.names:
            items.append(item)
        return DisturbanceSet(tuple(items), label=self.label)

    def sources(self) -> dict[str, str]:
        """Name -> provenance tag."""
        return {d.name: d.source for d in self.items}

    def summary(self) -> dict[str, Any]:
        """JSON-friendly description."""
        out: dict[str, Any] = {}
        for d in self.items:
            entry = {"kind": d.kind, "source": d.source}
            for k in ("amplitude", "rms", "band_hz", "orders", "relative", "trend", "amplitudes"):
                if hasattr(d, k):
                    entry[k] = getattr(d, k)
            out[d.name] = entry
        return out

    # ------------------------------------------------------------ realise
    def realize(self, n: int, fs: float, seed: int, *, speed=None, pitch: float = 0.01) -> Realization:
        """Draw every disturbance for ``n`` samples at ``fs`` [Hz].

        Parameters
        ----------
        n : int
            Number of controller samples.
        fs : float
            Controller rate [Hz].
        seed : int
            Seed; each disturbance draws from its own stream
            (``SeedSequence(seed).spawn``, in the order of ``items``), so adding a
            disturbance does not change the others' draws... as long as it is appended.
        speed : ndarray, shape (n,), optional
            Commanded speed [m/s] (gates the frame vibration); zero if omitted.
        pitch : float
            Spindle pitch [m].
        """
        children = np.random.SeedSequence(int(seed)).spawn(max(len(self.items), 1))
        dgen = None
        nact = None
        nifm = None
        nops = None
        spindle_rows: list[list[float]] = []
        sp_part = np.zeros(5)
        lead_poly = np.zeros((3, 1))
        lead_rows: list[list[float]] = []
        spd = np.zeros(n) if speed is None else np.abs(np.asarray(speed, dtype=float))
        for d, ss in zip(self.items, children):
            rng = np.random.default_rng(ss)
            if isinstance(d, SpindleForces):
                if d.amplitude > 0:
                    phases = rng.uniform(0, 2 * math.pi, len(d.orders))
                    for o, r, ph in zip(d.orders, d.relative, phases):
                        spindle_rows.append([o, d.amplitude * r, float(ph)])
                    if np.any(sp_part) and not np.allclose(sp_part, d.participation):
                        raise StageConfigError("all spindle disturbances must share one participation vector",
                                               key=f"disturbances.{d.name}.participation")
                    sp_part = np.asarray(d.participation, dtype=float)
            elif isinstance(d, FrameVibration):
                if d.rms > 0:
                    gate = np.minimum(1.0, spd / d.v_on)
                    if np.any(gate > 0):
                        import scipy.signal  # scipy.signal takes ~1.5 s to import: only a moving stage vibrates

                        sos = scipy.signal.butter(2, d.band_hz, fs=fs, output="sos")
                        # unit-rms shaped noise: scale white noise by the filter's noise gain
                        imp = scipy.signal.sosfilt(sos, np.r_[1.0, np.zeros(int(20 * fs / d.band_hz))])
                        gain = math.sqrt(float(np.sum(imp * imp)))
                        dgen = np.zeros((n, 5)) if dgen is None else dgen
                        for row in d.participation:
                            w = rng.standard_normal(n + int(2 * fs / d.band_hz))
                            shaped = scipy.signal.sosfilt(sos, w)[-n:] / gain * d.rms
                            dgen += (gate * shaped)[:, None] * np.asarray(row)[None, :]
            elif isinstance(d, ActuatorNoise):
                if d.rms > 0:
                    x = rng.standard_normal((n, 3)) * d.rms
                    nact = x if nact is None else nact + x
            elif isinstance(d, InterferometerNoise):
                if d.rms > 0:
                    x = rng.standard_normal((n, 3)) * d.rms
                    nifm = x if nifm is None else nifm + x
            elif isinstance(d, ProximityNoise):
                if d.rms > 0:
                    x = rng.standard_normal(n) * d.rms
                    nops = x if nops is None else nops + x
            elif isinstance(d, LeadError):
                lead_poly = d.poly_array()
                ph = rng.uniform(0, 2 * math.pi, (len(d.orders), 3))
                for o, a, p3 in zip(d.orders, d.amplitudes, ph):
                    lead_rows.append([o, a[0], p3[0], a[1], p3[1], a[2], p3[2]])
        return Realization(
            dgen=np.ascontiguousarray(dgen if dgen is not None else np.zeros((1, 5))),
            nact=np.ascontiguousarray(nact if nact is not None else np.zeros((1, 3))),
            nifm=np.ascontiguousarray(nifm if nifm is not None else np.zeros((1, 3))),
            nops=np.ascontiguousarray(nops if nops is not None else np.zeros(1)),
            spindle=np.ascontiguousarray(np.array(spindle_rows, dtype=float).reshape(-1, 3)),
            sp_part=sp_part,
            lead_poly=np.ascontiguousarray(lead_poly),
            lead_harm=np.ascontiguousarray(np.array(lead_rows, dtype=float).reshape(-1, 7)),
        )


# ---------------------------------------------------------------- defaults
#: Magnitudes of the default set. ``calibrated`` ones are matched to the paper's
#: figures by :func:`calibrate` (run ``python -m stagelab.dualstage.sim.disturbances``);
#: the bundled stage file's ``[disturbances]`` table holds the same numbers.
_DEFAULT_VALUES = {
    "spindle": 0.0,
    "stepper": 0.0,
    "frame": 0.0,
    "actuator_noise": 0.0,
    "interferometer_noise": 1.0e-9,
    "proximity_noise": 1.0e-6,
    "lead_trend": 0.0,
    "lead_harmonics": 0.0,
}


def default_disturbances(values: dict | None = None) -> DisturbanceSet:
    """The default set with the given magnitudes (keys of the calibration)."""
    v = dict(_DEFAULT_VALUES)
    v.update(values or {})
    return DisturbanceSet((
        SpindleForces("spindle", source="calibrated", amplitude=v["spindle"],
                      note="spindle forces periodic in the spindle angle (orders 1-4 per rev, relative amplitudes "
                           "assumed)"),
        SpindleForces("stepper", source="calibrated", amplitude=v["stepper"], orders=(50.0, 200.0),
                      relative=(1.0, 0.3),
                      note="stepper torque ripple transmitted via the frame: 50 and 200 per rev (1.8 deg hybrid "
                           "stepper, 50 rotor teeth: electrical and full-step periods; relative amplitude assumed)"),
        FrameVibration("frame", source="assumed" if v["frame"] == 0.0 else "calibrated", rms=v["frame"],
                       note="broadband machine-frame vibration while the spindle runs, low-pass 40 Hz; off in the "
                            "default set (the paper attributes the errors to spindle-periodic forces, Fig. 12)"),
        ActuatorNoise("actuator_noise", source="calibrated", rms=v["actuator_noise"],
                      note="current-amplifier force noise, matched to the static 147 nm rms"),
        InterferometerNoise("interferometer_noise", source="assumed", rms=v["interferometer_noise"],
                            note="1 nm rms per beam at 10 kHz (displacement interferometers of the IDS3010 class)"),
        ProximityNoise("proximity_noise", source="assumed", rms=v["proximity_noise"],
                       note="1 um rms (reflective optical proximity sensor)"),
        LeadError("lead_error", source="calibrated",
                  trend=((0.0, v["lead_trend"]), (0.0,), (0.0,)),
                  orders=(1.0, 2.0, 3.0),
                  amplitudes=((v["lead_harmonics"], 0.0, 0.0),
                              (0.4 * v["lead_harmonics"], 0.0, 0.0),
                              (0.25 * v["lead_harmonics"], 0.0, 0.0)),
                  note="spindle-drive-alone mode: cumulative lead error of the spindle/pusher (a trend in y, "
                       "m per m of travel) and periodic lead error per revolution"),
    ), label="default")


#: ``[disturbances]`` entry -> its fields: (key, SI unit, name in :func:`default_disturbances`).
_ENTRIES = {
    "spindle": (("amplitude", "N", "spindle"),),
    "stepper": (("amplitude", "N", "stepper"),),
    "frame": (("rms", "N", "frame"),),
    "actuator_noise": (("rms", "N", "actuator_noise"),),
    "interferometer_noise": (("rms", "m", "interferometer_noise"),),
    "proximity_noise": (("rms", "m", "proximity_noise"),),
    "lead_error": (("trend", "1", "lead_trend"), ("harmonics", "m", "lead_harmonics")),
}


def from_stage_document(doc) -> DisturbanceSet | None:
    """The ``[disturbances]`` table of a stage document, or None if it has none.

    Format (all magnitudes with units)::

        [disturbances]
        source = "calibrated"
        spindle = {amplitude = "0.5 N", source = "calibrated"}
        stepper = {amplitude = "0.3 N", source = "calibrated"}
        frame = {rms = "0 N", source = "assumed"}
        actuator_noise = {rms = "0.01 N", source = "calibrated"}
        interferometer_noise = {rms = "1 nm", source = "assumed"}
        proximity_noise = {rms = "1 um", source = "assumed"}
        lead_error = {trend = "1.4 mm/m", harmonics = "50 um", source = "calibrated"}
    """
    data = doc.data if hasattr(doc, "data") else {}
    if data.get("disturbances", {}) == {}:
        return None
    root = Reader(data).sub("disturbances")
    root.check_unknown(("source", "note", *_ENTRIES))
    table_source = root.string("source", default="calibrated", choices=_SOURCES)
    root.string("note", default="")
    vals, sources = {}, {}
    for entry, fields in _ENTRIES.items():
        if not root.has(entry):
            continue
        e = root.sub(entry)
        e.check_unknown(("source", "note", *(f for f, _, _ in fields)))
        for field, unit, name in fields:
            vals[name] = e.quantity(field, unit, nonnegative=name != "lead_trend")
        sources[entry] = e.string("source", default=table_source, choices=_SOURCES)
        e.string("note", default="")
    base = default_disturbances(vals)
    items = [replace(d, source=sources.get(d.name, d.source)) for d in base.items]
    return DisturbanceSet(tuple(items), label=f"stage file [disturbances] ({table_source})")
