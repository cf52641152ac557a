"""Motion profiles (reference acceleration, velocity, position).

The trapezoidal profile is the one of [Cho2022] Section 3.1.1: acceleration
1 g (9.8 m/s^2) for 0.1 s, then cruise, deceleration back to rest and dwell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stagelab.errors import StageConfigError

__all__ = ["Trapezoidal", "G_CHO2022"]

#: The paper's 1 g [m/s^2] ([Cho2022] Section 3.1.1 writes 9.8 m/s^2).
G_CHO2022 = 9.8


@dataclass(frozen=True)
class Trapezoidal:
    """Trapezoidal velocity profile.

    Parameters
    ----------
    acceleration : float
        Acceleration of the first phase [m/s^2].
    t_acc : float
        Acceleration time [s].
    t_cruise : float
        Cruise time at ``acceleration * t_acc`` [s].
    t_dec : float
        Deceleration time back to rest [s] (deceleration ``acceleration * t_acc / t_dec``).
    t_dwell : float
        Rest after the move [s].
    """

    acceleration: float = G_CHO2022
    t_acc: float = 0.1
    t_cruise: float = 0.1
    t_dec: float = 0.1
    t_dwell: float = 0.0

    def __post_init__(self) -> None:
        for name in ("acceleration", "t_acc", "t_cruise", "t_dec", "t_dwell"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise StageConfigError(f"expected a finite number, got {v!r}", f"profile.{name}")
        if not self.acceleration > 0:
            raise StageConfigError(f"expected a positive acceleration, got {self.acceleration!r}", "profile.acceleration")
        if not self.t_acc > 0:
            raise StageConfigError(f"expected a positive time, got {self.t_acc!r}", "profile.t_acc")
        for name in ("t_cruise", "t_dec", "t_dwell"):
            if getattr(self, name) < 0:
                raise StageConfigError(f"expected a non-negative time, got {getattr(self, name)!r}", f"profile.{name}")

    @property
    def duration(self) -> float:
        """Total time of the profile [s]."""
        return self.t_acc + self.t_cruise + self.t_dec + self.t_dwell

    @property
    def v_max(self) -> float:
        """Cruise velocity [m/s]."""
        return self.acceleration * self.t_acc

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times at which the acceleration jumps [s]."""
        t1 = self.t_acc
        t2 = t1 + self.t_cruise
        t3 = t2 + self.t_dec
        return (0.0, t1, t2, t3)

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference ``(a, v, x)`` at times ``t`` [s] -> [m/s^2, m/s, m].

        At a breakpoint the acceleration of the segment that starts there is returned.
        """
        t = np.asarray(t, dtype=float)
        a0, ta, tc, td = self.acceleration, self.t_acc, self.t_cruise, self.t_dec
        vmax = self.v_max
        xa = 0.5 * a0 * ta * ta
        xc = xa + vmax * tc
        ad = vmax / td if td > 0 else 0.0
        t1, t2 = t - ta, t - ta - tc
        a = np.select([t < 0, t < ta, t1 < tc, (t2 < td) & (td > 0)], [0.0, a0, 0.0, -ad], 0.0)
        v = np.select([t < 0, t < ta, t1 < tc, (t2 < td) & (td > 0)], [0.0, a0 * t, vmax, vmax - ad * t2], 0.0)
        x = np.select(
            [t < 0, t < ta, t1 < tc, (t2 < td) & (td > 0)],
            [0.0, 0.5 * a0 * t * t, xa + vmax * t1, xc + vmax * t2 - 0.5 * ad * t2 * t2],
            xc + 0.5 * vmax * td,
        )
        return a, v, x

    def step(self, duration: float) -> "Trapezoidal":
        """The same acceleration held for ``duration`` (a constant-acceleration step, no cruise)."""
        return Trapezoidal(self.acceleration, duration, 0.0, 0.0, 0.0)
