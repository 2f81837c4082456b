"""The hover set-point trim: what the companion adds to a hover point over a panel so that an
autopilot holding a steady offset from its set-points puts the vehicle on the point anyway.

A real autopilot can hold a GUIDED position set-point a few cm off for as long as it is given
(the ArduCopter 4.7 SITL hexa: 17 mm N / 18 mm W for 25 s; its position loop is P only, over a
velocity estimate biased by 2 cm/s), more than the executor's 15 mm cross-track tolerance, so no
stroke ever started. While the vehicle holds still near the target, the held error across the
heading is integrated into the trim. Across the heading only: in the arm's plane the arm's
station takes the error out (companion/pose_correction.py), and a pressed hover point lies
inside the panel on purpose (the brush stops the vehicle short of it), which an integral along
the panel normal would push ever deeper.
"""

from __future__ import annotations

import math

import numpy as np

from companion.pose_correction import cross_track_error

__all__ = ["HOVER_TRIM_GAIN_1_S", "HOVER_TRIM_HOLD_S", "HoverTrim"]

HOVER_TRIM_GAIN_1_S = 0.3
"""The hover trim's gain (1/s: below the autopilot's 1/s position loop)."""

HOVER_TRIM_HOLD_S = {"auto": 5.0, "on": 1.0}
"""How long the vehicle holds still near but off a hover set-point before the trim integrates,
per ``fly --hover-trim`` mode (s). ``auto`` (the default) trims only a settle that has not
converged for 5 s, which is what ArduCopter 4.7 SITL does (17 mm N / 18 mm W off for as long
as it is given) and the built-in simulator's settles seldom do (in the reference flight it
did engage: 204.44 -> 208.44 s, max pitch error 3.92 -> 2.52°); ``on`` (from 1 s) widened
strokes' spread across their lines in the built-in simulator to 46-55 mm (the rooftop test
holds < 45 mm); ``off`` never trims."""


class HoverTrim:
    """The trim (m, local NED, horizontal across the heading) of the current panel.

    ``gain_1_s``: integral gain (1/s; below the autopilot's own 1/s position loop so the two
    do not fight over the error); ``max_m``: bound of the trim's size; ``speed_tol_m_s``: the
    vehicle counts as holding still below this; ``hold_s``: for this long before the trim
    integrates (an integral of the arrival would overshoot).
    """

    def __init__(self, gain_1_s: float, max_m: float, speed_tol_m_s: float,
                 hold_s: float = 1.0) -> None:
        if gain_1_s < 0 or max_m < 0:
            raise ValueError(f"hover trim gain and bound must be >= 0, got {gain_1_s}, {max_m}")
        self.gain_1_s = float(gain_1_s)
        self.max_m = float(max_m)
        self.speed_tol_m_s = float(speed_tol_m_s)
        self.hold_s = float(hold_s)
        self.trim = np.zeros(3)
        self._held_since: float | None = None
        self._t_prev: float | None = None

    @property
    def enabled(self) -> bool:
        return self.gain_1_s > 0

    def reset(self) -> None:
        """A new panel (or segment): trim afresh."""
        self.trim = np.zeros(3)
        self.restart()

    def restart(self) -> None:
        """A new set-point of the same panel: the trim stays, the holding clock restarts."""
        self._held_since = None
        self._t_prev = None

    def update(self, now: float, target: np.ndarray, p: np.ndarray, vel: np.ndarray | None,
               yaw: float, near_m: float) -> np.ndarray:
        """One step at time ``now`` (s): the vehicle at ``p`` (m) moving at ``vel`` (m/s)
        about ``target`` (m) at heading ``yaw`` (rad); the trim integrates once the vehicle
        has been slow and within ``near_m`` of the target for ``hold_s``. Returns the trim."""
        dt = 0.0 if self._t_prev is None else max(now - self._t_prev, 0.0)
        self._t_prev = now
        err = np.asarray(target, float) - np.asarray(p, float)
        slow = vel is None or float(np.linalg.norm(vel)) <= self.speed_tol_m_s
        if not slow or float(np.linalg.norm(err)) > near_m:
            self._held_since = None
            return self.trim
        if self._held_since is None:
            self._held_since = now
        if now - self._held_since < self.hold_s:
            return self.trim
        across = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        trim = self.trim + (self.gain_1_s * dt * cross_track_error(err, yaw)) * across
        n = float(np.linalg.norm(trim))
        if n > self.max_m:
            trim *= self.max_m / n
        self.trim = trim
        return self.trim
