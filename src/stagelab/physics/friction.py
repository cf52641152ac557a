"""Friction models: Coulomb, static LuGre ([Pechgraber2025] Eq. (22)), dynamic LuGre.

Scalar kernels (``coulomb``, ``lugre_static``, ``stribeck``, ``lugre_dzdt``,
``lugre_force``, ``lugre_z_step``) are self-contained plain Python on floats
(no calls to other Python functions) that ``numba.njit`` compiles as they
are, so a simulator can call them from its compiled loop
(:mod:`stagelab.dualstage.model.kernels` holds compiled copies) (pass the parameters as floats or as the array of
:meth:`LuGre.to_array`, order :data:`LUGRE_PARAM_NAMES`). The frozen
:class:`LuGre` dataclass holds a validated parameter set.

Dynamic LuGre (Canudas de Wit et al., 1995) with the Stribeck curve of
Eq. (22)::

    g(v)   = r_c + (r_s - r_c) exp(-(v/v0)^2)          [N]
    dz/dt  = v - sigma0 |v| z / g(v)                   [m/s]
    F      = sigma0 z + sigma1 dz/dt + r_v v           [N]

In steady sliding dz/dt = 0, so z = sgn(v) g(v)/sigma0 and
F = g(v) sgn(v) + r_v v, which is exactly Eq. (22). At v = 0 the bristles
act as a spring sigma0 (pre-sliding); below the stiction force r_s the
body sticks, above it it slides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stagelab.errors import StageConfigError

__all__ = [
    "LUGRE_PARAM_NAMES",
    "LuGre",
    "coulomb",
    "stribeck",
    "lugre_static",
    "lugre_dzdt",
    "lugre_force",
    "lugre_z_step",
    "lugre_static_array",
    "sliding_velocity",
]

#: Order of :meth:`LuGre.to_array`.
LUGRE_PARAM_NAMES = ("r_c", "r_s", "r_v", "v0", "sigma0", "sigma1")


def _sign(v: float) -> float:
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


def coulomb(v: float, r_c: float, r_v: float = 0.0) -> float:
    """Coulomb plus viscous friction, F = r_c sgn(v) + r_v v [N].

    Parameters
    ----------
    v : float
        Sliding velocity [m/s].
    r_c : float
        Coulomb force [N].
    r_v : float
        Viscous coefficient [N s/m].
    """
    sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    return r_c * sgn + r_v * v


def stribeck(v: float, r_c: float, r_s: float, v0: float) -> float:
    """Stribeck curve g(v) = r_c + (r_s - r_c) exp(-(v/v0)^2) [N] ([Pechgraber2025] Eq. (22))."""
    x = v / v0
    return r_c + (r_s - r_c) * math.exp(-x * x)


def lugre_static(v: float, r_c: float, r_s: float, r_v: float, v0: float) -> float:
    """Static LuGre friction force, [Pechgraber2025] Eq. (22).

    F_r = r_c sgn(v) + r_v v + (r_s - r_c) exp(-(v/v0)^2) sgn(v).

    Parameters
    ----------
    v : float
        Cart velocity [m/s].
    r_c, r_s : float
        Coulomb and stiction force [N].
    r_v : float
        Viscous coefficient [N s/m].
    v0 : float
        Stribeck velocity [m/s].

    Returns
    -------
    float
        Friction force [N], opposing the motion when applied as -F_r (Eq. (15)).
        ``0`` at ``v = 0`` (the map is discontinuous there; the force in
        stiction is whatever holds the cart, up to r_s).
    """
    x = v / v0
    sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    return (r_c + (r_s - r_c) * math.exp(-x * x)) * sgn + r_v * v


def lugre_dzdt(z: float, v: float, r_c: float, r_s: float, v0: float, sigma0: float) -> float:
    """Bristle state rate of the dynamic LuGre model, dz/dt = v - sigma0 |v| z / g(v) [m/s]."""
    x = v / v0
    return v - sigma0 * abs(v) * z / (r_c + (r_s - r_c) * math.exp(-x * x))


def lugre_force(z: float, v: float, r_c: float, r_s: float, r_v: float, v0: float,
                sigma0: float, sigma1: float) -> float:
    """Dynamic LuGre friction force F = sigma0 z + sigma1 dz/dt + r_v v [N].

    Its steady state (dz/dt = 0) is [Pechgraber2025] Eq. (22) exactly.

    Parameters
    ----------
    z : float
        Bristle deflection [m].
    v : float
        Sliding velocity [m/s].
    r_c, r_s, r_v, v0 : float
        Eq. (22) parameters [N, N, N s/m, m/s].
    sigma0 : float
        Bristle stiffness [N/m].
    sigma1 : float
        Bristle damping [N s/m].
    """
    x = v / v0
    dz = v - sigma0 * abs(v) * z / (r_c + (r_s - r_c) * math.exp(-x * x))
    return sigma0 * z + sigma1 * dz + r_v * v


def lugre_z_step(z: float, v: float, h: float, r_c: float, r_s: float, v0: float, sigma0: float) -> float:
    """Advance the bristle state over ``h`` [s] with ``v`` held constant (exact).

    With v constant, dz/dt = v - a z, a = sigma0 |v| / g(v), is linear in z:
    z(h) = z_ss + (z - z_ss) exp(-a h), z_ss = v / a. The update is
    unconditionally stable, unlike explicit Euler on the stiff bristle
    equation (a is ~5e4 1/s at 0.1 m/s for sigma0 = 1e6 N/m).

    Parameters
    ----------
    z : float
        Bristle deflection at the start [m].
    v : float
        Sliding velocity over the step [m/s].
    h : float
        Step [s].
    r_c, r_s, v0, sigma0 : float
        LuGre parameters [N, N, m/s, N/m].
    """
    x = v / v0
    a = sigma0 * abs(v) / (r_c + (r_s - r_c) * math.exp(-x * x))
    if a * h < 1e-12:
        return z + v * h
    z_ss = v / a
    return z_ss + (z - z_ss) * math.exp(-a * h)


def lugre_static_array(v: np.ndarray, r_c: float, r_s: float, r_v: float, v0: float) -> np.ndarray:
    """Vectorised :func:`lugre_static` over an array of velocities [m/s] -> [N]."""
    v = np.asarray(v, dtype=float)
    return (r_c + (r_s - r_c) * np.exp(-((v / v0) ** 2))) * np.sign(v) + r_v * v


def sliding_velocity(force: float, r_c: float, r_s: float, r_v: float, v0: float, *, from_rest: bool = True) -> float:
    """Steady velocity at which Eq. (22) balances a constant driving ``force`` [N].

    A body of any mass pushed by a constant force against Eq. (22) settles
    where F_r(v) = |force| with F_r rising through it (F_r' > 0, stable). For
    v > 0, F_r(v) = g(v) + r_v v starts at r_s, may rise to a local maximum
    F_r(v_a), fall through the Stribeck drop to a local minimum F_r(v_b) and
    then rises for good; so there can be a slow and a fast stable velocity.

    Parameters
    ----------
    force : float
        Constant driving force [N].
    r_c, r_s, r_v, v0 : float
        Eq. (22) parameters [N, N, N s/m, m/s].
    from_rest : bool
        True: the body starts at rest; it sticks while ``|force| <= r_s``
        (returns 0), else it accelerates to the *first* (slowest) stable
        velocity. False: the body is already sliding fast; it decelerates to
        the *last* (fastest) stable velocity if ``|force|`` exceeds the local
        minimum F_r(v_b), else to the slow one if ``|force| > r_s``, else it
        stops (returns 0). Both states are possible for r_c < |force| <= r_s.

    Returns
    -------
    float
        Velocity [m/s] with the sign of ``force``, or 0.
    """
    f = abs(force)
    if from_rest and f <= r_s:
        return 0.0
    if f <= r_c:
        return 0.0
    if r_v <= 0.0:
        raise ValueError(f"without viscous friction (r_v = {r_v}) a force of {force} N above r_c accelerates "
                         "the body forever: there is no steady sliding velocity")
    from scipy.optimize import brentq

    def h(x):
        return lugre_static(x, r_c, r_s, r_v, v0) - f

    def slope(x):  # F_r'(v) for v > 0
        return r_v - 2.0 * (r_s - r_c) * x / (v0 * v0) * math.exp(-(x / v0) ** 2)

    hi = (f - r_c) / r_v + v0  # g(v) >= r_c, so F_r(hi) > f
    vm = v0 / math.sqrt(2.0)   # where the Stribeck drop is steepest
    slow = fast = None
    if slope(vm) >= 0.0:  # F_r rises monotonically from r_s: one root if f > r_s
        if f > r_s:
            slow = fast = brentq(h, 0.0, hi, xtol=1e-16, rtol=1e-13)
    else:
        v_a = brentq(slope, 0.0, vm, xtol=1e-18, rtol=1e-14)       # local maximum of F_r
        top = 2.0 * vm
        while slope(top) <= 0.0:
            top *= 2.0
        v_b = brentq(slope, vm, top, xtol=1e-18, rtol=1e-14)       # local minimum of F_r
        if r_s < f < lugre_static(v_a, r_c, r_s, r_v, v0):
            slow = brentq(h, 0.0, v_a, xtol=1e-16, rtol=1e-13)
        if f > lugre_static(v_b, r_c, r_s, r_v, v0):
            fast = brentq(h, v_b, max(hi, v_b), xtol=1e-16, rtol=1e-13)
    v = (slow if slow is not None else fast) if from_rest else (fast if fast is not None else slow)
    return 0.0 if v is None else math.copysign(v, force)


@dataclass(frozen=True)
class LuGre:
    """LuGre friction parameters of one contact (static Eq. (22) plus bristles).

    Attributes
    ----------
    r_c : float
        Coulomb force [N], > 0 (the bristle equation divides by g(v) >= r_c).
    r_s : float
        Stiction force [N], >= r_c.
    r_v : float
        Viscous coefficient [N s/m].
    v0 : float
        Stribeck velocity [m/s].
    sigma0 : float
        Bristle stiffness [N/m] (dynamic model only).
    sigma1 : float
        Bristle damping [N s/m] (dynamic model only).
    """

    r_c: float
    r_s: float
    r_v: float
    v0: float
    sigma0: float = 1e6
    sigma1: float = 300.0

    def __post_init__(self) -> None:
        for name in LUGRE_PARAM_NAMES:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise StageConfigError(f"expected a finite number, got {value!r}", f"friction.{name}")
            object.__setattr__(self, name, float(value))
        if self.r_c <= 0:
            # the bristle equation divides by g(v) -> r_c at speed (the exponential underflows past ~27 v0)
            raise StageConfigError(
                f"the Coulomb force must be > 0 N, got {self.r_c} (the dynamic LuGre model divides by the "
                "Stribeck curve g(v), which tends to r_c); to simulate without cart friction switch the "
                "friction off instead", "friction.r_c")
        if self.r_s < self.r_c:
            raise StageConfigError(
                f"the stiction force ({self.r_s} N) must be >= the Coulomb force r_c ({self.r_c} N)", "friction.r_s")
        if self.r_v < 0:
            raise StageConfigError(f"the viscous coefficient must be >= 0 N s/m, got {self.r_v}", "friction.r_v")
        if self.v0 <= 0:
            raise StageConfigError(f"the Stribeck velocity must be > 0 m/s, got {self.v0}", "friction.v0")
        if self.sigma0 <= 0:
            raise StageConfigError(f"the bristle stiffness must be > 0 N/m, got {self.sigma0}", "friction.sigma0")
        if self.sigma1 < 0:
            raise StageConfigError(f"the bristle damping must be >= 0 N s/m, got {self.sigma1}", "friction.sigma1")

    def to_array(self) -> np.ndarray:
        """Parameters as a float array in the order of :data:`LUGRE_PARAM_NAMES`."""
        return np.array([getattr(self, n) for n in LUGRE_PARAM_NAMES], dtype=float)

    def static(self, v):
        """[Pechgraber2025] Eq. (22) at ``v`` [m/s] (scalar or array) -> [N]."""
        if np.ndim(v) == 0:
            return lugre_static(float(v), self.r_c, self.r_s, self.r_v, self.v0)
        return lugre_static_array(v, self.r_c, self.r_s, self.r_v, self.v0)

    def force(self, z: float, v: float) -> float:
        """Dynamic LuGre force [N] at bristle state ``z`` [m] and velocity ``v`` [m/s]."""
        return lugre_force(z, v, self.r_c, self.r_s, self.r_v, self.v0, self.sigma0, self.sigma1)

    def dzdt(self, z: float, v: float) -> float:
        """Bristle rate [m/s]."""
        return lugre_dzdt(z, v, self.r_c, self.r_s, self.v0, self.sigma0)

    def steady_z(self, v: float) -> float:
        """Steady-state bristle deflection sgn(v) g(v)/sigma0 [m]."""
        return _sign(v) * stribeck(v, self.r_c, self.r_s, self.v0) / self.sigma0
