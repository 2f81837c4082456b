"""Press control on the brush holder's compression (issue 17): hold the holder at mid travel.

The brush rides on a spring-loaded holder (airframe ``brush.mount_*``) in series with the
bristles (``mission.compensation.brush_normal_force``). Its travel sensor
(``hardware.interfaces.HolderTravel``) says how far the holder is compressed; the contact force
follows from it (preload + spring). Flying the hover point a fixed depth into the panel (the
executor's ``press_m``) keeps the force only as long as the panel is where the plan says and the
vehicle holds its height; this controller closes the loop instead: a PI on the compression
error gives the offset of the hover set-point along the panel's inward normal (m, positive:
further in), rate-limited and bounded, so the holder stays in the middle half of its travel
while the panel's height or the vehicle's wanders.

Pure of I/O and asyncio: the caller reads the sensor at its control rate and adds
``offset_m`` × the inward normal (``mission.frames.panel_inward_normal``) to the station's
set-point. :class:`PressLoop` is that caller in the control loop: on the panels scanned at
the approach it moves the brush point the arm is corrected onto, not the vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from hardware.interfaces import HolderSample, HolderTravel

__all__ = ["PressController", "PressError", "PressLoop"]


class PressError(ValueError):
    """Bad press-control settings."""


@dataclass
class PressController:
    """PI on the holder's compression (m) to the set-point ``target_m`` (default: mid travel).

    ``offset_m`` starts at ``initial_offset_m`` (e.g. the airframe's ``nominal_press_m``, the
    depth that puts the holder at mid travel on a panel exactly where planned) and moves by
    kp·e + ki·∫e (e = target − compression, m; ki per s), at most ``max_rate_m_s`` per second,
    within [``min_offset_m``, ``max_offset_m``]. An invalid sample (a broken wire) or no
    contact at all for ``lost_after_s`` holds the offset where it is (the integrator frozen):
    pressing harder on a sensor that reads nothing is how a brush is driven through a panel.
    """

    travel_m: float
    initial_offset_m: float = 0.0
    max_offset_m: float = 0.2
    kp: float = 0.6
    ki_per_s: float = 1.5
    max_rate_m_s: float = 0.05
    target_m: float | None = None
    lost_after_s: float = 0.5
    min_offset_m: float = 0.0
    offset_m: float = field(init=False)
    _integral: float = field(init=False, default=0.0)
    _no_contact_s: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        if not (self.travel_m > 0 and self.max_offset_m > 0 and self.kp >= 0
                and self.ki_per_s >= 0 and self.max_rate_m_s > 0 and self.lost_after_s > 0):
            raise PressError("press control needs travel_m, max_offset_m, max_rate_m_s, "
                             "lost_after_s > 0 and kp, ki_per_s >= 0")
        if self.target_m is None:
            self.target_m = 0.5 * self.travel_m
        if not 0 < self.target_m < self.travel_m:
            raise PressError(f"target_m {self.target_m!r} must lie inside the travel "
                             f"(0, {self.travel_m:g}) m")
        self.offset_m = min(max(self.initial_offset_m, self.min_offset_m), self.max_offset_m)
        self._base = self.offset_m

    def update(self, sample: HolderSample, dt_s: float) -> float:
        """One control step of ``dt_s`` (s): the new set-point offset along the inward normal, m."""
        dt = min(max(float(dt_s), 0.0), 0.1)
        if not sample.valid or not math.isfinite(sample.compression_m):
            return self.offset_m
        if sample.compression_m <= 0.0:
            self._no_contact_s += dt
            if self._no_contact_s >= self.lost_after_s:
                return self.offset_m
        else:
            self._no_contact_s = 0.0
        e = float(self.target_m) - sample.compression_m
        self._integral += self.ki_per_s * e * dt
        want = self._base + self.kp * e + self._integral
        step = min(max(want - self.offset_m, -self.max_rate_m_s * dt), self.max_rate_m_s * dt)
        new = min(max(self.offset_m + step, self.min_offset_m), self.max_offset_m)
        if new != self.offset_m + step:
            self._integral -= self.ki_per_s * e * dt      # anti-windup at the bounds
        self.offset_m = new
        return new

    def in_middle_half(self, sample: HolderSample) -> bool:
        """Whether the holder is in the middle half of its travel (issue 17's measure)."""
        return 0.25 * self.travel_m <= sample.compression_m <= 0.75 * self.travel_m


class PressLoop:
    """The press control inside the control loop (``companion.loops.ArmController.press``).

    On the panels in ``panels`` (those scanned at the approach: ``companion.align``), while a
    stroke is followed, each tick reads the holder and runs a :class:`PressController`; its
    offset less the executor's fixed press (``press_of(panel)``, the depth the station's
    target already holds) is the shift of the planned brush point along the inward normal
    that the loop's pose correction then puts the brush on (on top of the attitude and
    along-track correction). A controller lives for one panel (its offset carries from
    stroke to stroke). Per stroke, the share of ticks with the holder in the middle half of
    its travel is kept (``strokes``) and, at the stroke's end, sent to ``event`` as a
    ``holder`` event (panel, stroke, mid_travel_fraction, mean compression, final offset).
    """

    def __init__(self, holder: HolderTravel, press_of: Callable[[str], float],
                 panels: set[str], event: Callable[..., None] | None = None) -> None:
        self.holder = holder
        self.press_of = press_of
        self.panels = set(panels)
        self.event = event
        self.strokes: list[dict[str, float | str]] = []
        self.reach_m = 0.05
        #: False: measure only (the fixed press), for comparisons
        self.enabled = True
        self.kp = 0.5
        self.ki_per_s = 2.0
        self.max_rate_m_s = 0.08
        self._ctl: PressController | None = None
        self._panel = ""
        self._stroke = ""
        self._inside = 0
        self._n = 0
        self._sum = 0.0
        self._t = 0.0

    def controls(self, panel: str) -> bool:
        """Whether ``panel``'s strokes are press-controlled (it was scanned at the approach)."""
        return self.enabled and panel in self.panels

    def step(self, t: float, panel: str, stroke: str, dt_s: float,
             measure: bool = True) -> float:
        """One tick of a followed stroke on ``panel`` (``measure`` False: of the settle at
        its start, not counted in its figures): the brush point's shift along the inward
        normal (m; 0 on a panel not press-controlled or with a bad reading)."""
        if panel not in self.panels:
            return 0.0
        if panel != self._panel or self._ctl is None:
            self.end_stroke()
            self._panel = panel
            p0 = float(self.press_of(panel))
            # within what the arm's pose correction delivers (ArmController.max_correction_m,
            # shared with the along-track part), slower than its filter (0.3 s)
            self._ctl = PressController(travel_m=float(self.holder.travel_m), initial_offset_m=p0,
                                        min_offset_m=max(0.0, p0 - self.reach_m),
                                        max_offset_m=p0 + self.reach_m, kp=self.kp,
                                        ki_per_s=self.ki_per_s,
                                        max_rate_m_s=self.max_rate_m_s)
        if stroke != self._stroke:
            self.end_stroke()
            self._stroke = stroke
        s = self.holder.read()
        off = self._ctl.update(s, dt_s) if self.enabled else float(self.press_of(panel))
        if s.valid and measure:
            self._n += 1
            self._inside += self._ctl.in_middle_half(s)
            self._sum += s.compression_m
        self._t = t
        return off - float(self.press_of(panel))

    def end_stroke(self) -> None:
        """The stroke under way ended: keep (and send) its holder figures."""
        if self._n == 0:
            return
        row: dict[str, float | str] = {
            "panel": self._panel, "stroke": self._stroke,
            "mid_travel_fraction": round(self._inside / self._n, 4),
            "mean_compression_m": round(self._sum / self._n, 5),
            "offset_m": round(self._ctl.offset_m if self._ctl else 0.0, 5), "ticks": self._n}
        self.strokes.append(row)
        if self.event is not None:
            self.event(self._t, "holder", **row)
        self._inside = self._n = 0
        self._sum = 0.0
