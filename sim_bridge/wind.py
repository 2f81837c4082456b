"""The wind the hexacopter flies in: a mean, seeded Gauss-Markov turbulence and timed gusts."""

from __future__ import annotations

import math
import random
from collections.abc import Sequence

__all__ = ["Wind"]


class Wind:
    """Wind velocity (m/s, NED): a mean, first-order Gauss-Markov turbulence and timed gusts.

    Turbulence per axis: dw = −w/τ dt + σ √(2/τ) dW (std σ = ``turbulence_m_s``, τ =
    ``tau_s``; vertical half as strong), seeded, updated at ``UPDATE_HZ``. Gusts:
    ``add_gust(vel_ned, t_start, duration)`` adds a constant velocity for the interval
    [t_start, t_start + duration).
    """

    def __init__(self, mean_ned: Sequence[float] = (0.0, 0.0, 0.0), turbulence_m_s: float = 0.0,
                 tau_s: float = 2.0, seed: int = 0) -> None:
        self.mean = tuple(float(v) for v in mean_ned)
        if len(self.mean) != 3:
            raise ValueError(f"wind mean_ned must have 3 components, got {mean_ned!r}")
        self.sigma = float(turbulence_m_s)
        self.tau = float(tau_s)
        self._rng = random.Random(seed)
        self._turb = [0.0, 0.0, 0.0]
        self._t_last = 0.0
        self._next = 0.0
        self._gusts: list[tuple[float, float, tuple[float, float, float]]] = []
        self.current = self.mean

    def add_gust(self, vel_ned: Sequence[float], t_start: float, duration_s: float) -> None:
        """Add a gust of ``vel_ned`` (m/s) from ``t_start`` for ``duration_s`` (s)."""
        v = tuple(float(x) for x in vel_ned)
        if len(v) != 3:
            raise ValueError(f"gust vel_ned must have 3 components, got {vel_ned!r}")
        self._gusts.append((t_start, t_start + duration_s, v))  # type: ignore[arg-type]

    UPDATE_HZ = 50.0
    """Rate of the turbulence update (exact Gauss-Markov discretisation over the interval)."""

    def step(self, t: float, dt: float) -> tuple[float, float, float]:
        """Advance to time t (s) by dt (s); returns the wind velocity (m/s, NED)."""
        if not self._gusts and (self.sigma <= 0 or t < self._next):
            return self.current
        wn, we, wd = self.mean
        tb = self._turb
        if self.sigma > 0:
            if t >= self._next:
                h = t - self._t_last
                self._t_last = t
                self._next = t + 1.0 / self.UPDATE_HZ
                phi = math.exp(-h / self.tau)
                s = self.sigma * math.sqrt(max(1.0 - phi * phi, 0.0))
                g = self._rng.gauss
                tb[0] = tb[0] * phi + s * g(0.0, 1.0)
                tb[1] = tb[1] * phi + s * g(0.0, 1.0)
                tb[2] = tb[2] * phi + 0.5 * s * g(0.0, 1.0)
            wn += tb[0]
            we += tb[1]
            wd += tb[2]
        if self._gusts:
            live = []
            for t0, t1, v in self._gusts:
                if t < t1:
                    live.append((t0, t1, v))
                    if t >= t0:
                        wn += v[0]
                        we += v[1]
                        wd += v[2]
            self._gusts = live
        self.current = (wn, we, wd)
        return self.current
