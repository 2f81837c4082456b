"""The planned lift-off (issue 11): the brush's press released over the time the counterweight
needs, the contact-moment set-point (2c) following the falling force.

While the brush presses on a panel the slider law holds the counterweight at the contact-moment
reference (2c) of :mod:`mission.compensation`: on the f550 about 7 cm forward of where the arm's
weight alone wants it. Lifted off at once after the last stroke, that set-point steps by the
whole 7 cm, which the 13.4 mm/s slider needs 5-7 s to follow; meanwhile the counterweight sits
where a contact that is gone needed it: a composite CoG shift of 2.3-2.7 % of L_x* (measured,
static law, nominal f550, ``bench/compensation.py --quick``), the flight's largest.

Planned instead (:func:`lift_off`, the start of the executor's RETRACT after a stroke):

1. The plan: the force falls from the nominal F_n to none over T = |Δd_c| / v, the set-point
   change (2c) makes at the commanded arm pose over the speed the counterweight follows at
   (``ArmController.release_contact``: 80 % of the slider's no-load speed, the loop's
   On-During rate), so the set-point never runs ahead of the slider.
2. The vehicle's set-point backs out along the panel's normal in step with it: to the depth at
   which the brush's static force (bristles in series with the spring-loaded holder,
   :func:`mission.compensation.press_depth`) is the plan's force of the moment. The control
   loop gives the law the force the holder's travel sensor measures (the plan's without one),
   at no more than that rate: the autopilot's position loop, its integrator wound up against
   the brush's push, lags the backing set-point by a centimetre or two (measured: 0.75 N held
   where the plan said 0.6 N), and the law follows the force there is, not the one planned.
3. Except below the holder's preload: there only the bristles give, 1.7 mm for 0.5 N on the
   f550, far less than the vehicle's position noise along the normal (the holder's compression
   wanders by ±8 mm while brushing), so that part of the force cannot be ramped by position;
   it goes at once when the brush leaves. The brush is held at ``hold_compression_m`` on the
   holder (force F_h) while the law's force goes on falling below the measured one, to half
   of it when the plan's force is F_h / 2; the brush is lifted clear then (the climb of the
   RETRACT), and the law's force falls on to none. The step that cannot be avoided is split
   in two halves, the counterweight half a step ahead before and half behind after, which
   halves its peak. A rigid brush (no holder) holds its press and splits its whole force the
   same way.

The touch-down needs none of this: the settle puts the counterweight at (2c) while the
vehicle comes down, and the stroke starts only when it has arrived (the executor's
``wait_slider``).
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from companion.contracts import HoverSetpoint, Phase
from companion.pose_correction import panel_inward_normal
from mission.airframe import Airframe
from mission.compensation import brush_normal_force, press_depth
from mission.plan_io import PanelPlan

if TYPE_CHECKING:
    from companion.executor import MissionExecutor

__all__ = ["HOLD_COMPRESSION_M", "ReleasePlan", "lift_off", "release_plan"]

#: m: the holder's compression held while the law's force falls below its preload, above the
#: vehicle's position noise along the normal (±8 mm of compression while brushing, f550) so
#: the brush rides on the spring instead of bouncing at the preload's edge
HOLD_COMPRESSION_M = 0.01


@dataclass(frozen=True)
class ReleasePlan:
    """A lift-off's schedule, τ (s) from its start: the planned contact force falls linearly
    from ``force_n`` to 0 over ``duration_s``; the brush is at depth :meth:`depth` (m along
    the normal below the surface) until it is lifted: when the control loop says the law's
    force is half the brush's (``ArmPort.lift_ready``), at ``lift_s`` if the brush presses
    as planned."""

    duration_s: float
    press_m: float          # the depth the strokes were brushed at (m)
    force_n: float          # its static force F_n (N)
    hold_depth_m: float     # the depth held below F_h (m)
    hold_force_n: float     # F_h (N)
    lift_s: float           # the planned force is F_h / 2 then (s)
    depth_of: tuple[np.ndarray, np.ndarray]   # (force N, depth m): the inverse force model

    def law_force(self, tau: float) -> float:
        """The contact force (N) the law is given at τ (s)."""
        if self.duration_s <= 0:
            return 0.0
        return self.force_n * min(1.0, max(0.0, 1.0 - tau / self.duration_s))

    def depth(self, tau: float) -> float:
        """The brush point's depth below the surface (m) at τ (s) until the brush is lifted."""
        f = self.law_force(tau)
        if f <= self.hold_force_n:
            return self.hold_depth_m
        return float(np.interp(f, *self.depth_of))


def release_plan(af: Airframe, press_m: float, duration_s: float,
                 hold_compression_m: float = HOLD_COMPRESSION_M) -> ReleasePlan:
    """The lift-off of a brush pressed ``press_m`` (m) into the panel along its normal, its law
    force released over ``duration_s`` (s) (module docstring). On the holder the brush is held
    at ``hold_compression_m`` of compression at least (at the press when it is less)."""
    b = af.brush
    press = max(0.0, float(press_m))
    f_n = float(brush_normal_force(af, press)[0])
    if b.compliant:
        edge = float(press_depth(af, b.mount_preload_n))   # the holder starts to give here
        hold = min(press, edge + hold_compression_m * (1.0 + b.mount_stiffness_n_m
                                                       / b.contact_stiffness_n_m))
    else:
        hold = press
    f_h = float(brush_normal_force(af, hold)[0])
    T = max(0.0, float(duration_s))
    lift = T * (1.0 - 0.5 * f_h / f_n) if f_n > 0 else 0.0
    forces = np.linspace(f_h, f_n, 33) if f_n > f_h else np.array([f_h, f_h + 1e-9])
    return ReleasePlan(T, press, f_n, hold, f_h, lift, (forces, press_depth(af, forces)))


async def lift_off(ex: MissionExecutor, pp: PanelPlan | None) -> None:
    """The executor's RETRACT begins (phase and arm context); straight after a stroke (phase
    CLEAN, the companion in control, a station held) the press is released first as the
    module docstring says: the control loop's law force falls over the time the counterweight
    needs (``ArmPort.release_contact``), the hover set-point backs out along the panel's normal
    in step (each ``poll_s``) until the loop's force is half the brush's (``ArmPort.lift_ready``;
    at most ``duration_s``), when it returns: the climb that follows (the executor's
    ``_retract``) lifts the brush clear, while the loop's force goes on falling, and the stow
    waits for the counterweight. Never raises; the pilot taking over ends it at once."""
    held = ex._st_target      # the last stroke's station (its hover trim added below)
    brushed = (ex.status.phase is Phase.CLEAN and pp is not None and held is not None
               and ex.v.in_control and ex.v.link_ok)
    ex._phase(Phase.RETRACT)
    ex._ctx(Phase.RETRACT, False)
    if not brushed or pp is None or held is None:
        return
    station = np.asarray(held, dtype=float) + ex._trim.trim
    press = ex.cfg.press_m.get(str(pp.id), 0.0)
    hold = release_plan(ex.arm.af, press, 0.0).hold_force_n
    plan = release_plan(ex.arm.af, press, ex.arm.release_contact(hold))
    if plan.duration_s <= 0:        # a law without (2c): the brush lifts at once
        return
    inward = panel_inward_normal(ex._yaw, pp.pose.tilt_rad)
    t0 = ex._now()
    ex._event(t0, "lift_off", panel=str(pp.id), duration_s=round(plan.duration_s, 3),
              lift_s=round(plan.lift_s, 3), hold_force_n=round(plan.hold_force_n, 3))
    while (not ex.arm.lift_ready() and (tau := ex._now() - t0) < plan.duration_s
           and ex.v.in_control and ex.v.link_ok):
        await ex.v.goto(HoverSetpoint(station - (press - plan.depth(tau)) * inward, ex._yaw))
        await asyncio.sleep(ex.cfg.poll_s)
