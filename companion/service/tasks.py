"""The supervisor and telemetry tasks of the service.

The supervisor task observes (the control loop's :class:`~companion.loops.Snapshot`, read only,
and the vehicle), runs the rules of :mod:`companion.supervisor`, gives the commands that cannot
wait for the executor's turn through :class:`~companion.contracts.SafetyPort`, queues every
:class:`~companion.supervisor.Reaction` for the executor and publishes its CoG estimate
(:class:`SupervisorOutput`) for telemetry.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.contracts import (
    ARM_OUT_PHASES,
    GROUND_PHASES,
    NEAR_PANEL_PHASES,
    CogEstimate,
    Phase,
    SafetyPort,
    VehicleView,
)
from companion.loops import Snapshot
from companion.summary import EventLog
from companion.supervisor import Fault, Observation, Reaction, Supervisor
from mission.airframe import Airframe
from mission.cog import cog_shift_x

__all__ = ["SupervisorOutput", "supervise", "telemetry"]


@dataclass
class SupervisorOutput:
    """What the supervisor task publishes besides its reactions: the latest CoG estimate
    (read by telemetry)."""

    cog: CogEstimate | None = None


async def supervise(sup: Supervisor, af: Airframe, snapshot: Callable[[], Snapshot],
                    safety: SafetyPort, vehicle: VehicleView, out: asyncio.Queue[Reaction],
                    events: EventLog | None, period_s: float, check_cog: bool,
                    executor_phase: Callable[[], Phase],
                    target: Callable[[], np.ndarray | None],
                    published: SupervisorOutput | None = None,
                    accuracy: Callable[[], float | None] | None = None) -> None:
    """The supervisor task: observe, run the rules, act and report (module docstring).

    ``snapshot()``: the control loop's latest :class:`~companion.loops.Snapshot` (read only);
    ``safety``: the commands that cannot wait for the executor's turn; ``target()``: where the
    executor wants the vehicle; ``published``: where the CoG estimate goes; ``accuracy()``: the
    position accuracy the rules hold near a panel (default the vehicle's reported one; the
    executor's ``accuracy_now``: panel-relative on a scanned panel, issue 17)."""
    accuracy = accuracy or vehicle.position_accuracy
    lo, hi = af.slider.L_c_m / 2, af.slider.L_s_m - af.slider.L_c_m / 2
    while True:
        s = snapshot()
        cog_x: float | None = None
        if math.isfinite(s.d_c):  # eq 1 with the commanded q_a and the measured d_c
            cog_x = float(cog_shift_x(af, np.asarray(s.q_cmd, dtype=float), s.d_c))
            if published is not None:
                published.cog = CogEstimate(s.t, cog_x)
        pos = vehicle.position()
        tgt = target()
        phase = executor_phase()
        pos_err = None
        if pos is not None and tgt is not None and phase in ARM_OUT_PHASES:
            # only once the vehicle has been told to be at the hover point (settled)
            pos_err = float(np.linalg.norm(pos - tgt))
            if phase is Phase.SETTLE and pos_err > sup.limits.max_position_error_m:
                pos_err = None  # still descending onto the hover point: not an error yet
        # before the companion has control, and once it has handed it back, the mode is the
        # pilot's business: no takeover to react to
        flying = phase not in GROUND_PHASES
        arm_out = phase in ARM_OUT_PHASES
        obs = Observation(
            t=s.t, link_ok=vehicle.link_ok or not flying,
            in_control=vehicle.in_control or not flying,
            battery_remaining=vehicle.battery_remaining(),
            # tilt matters with the arm out near a panel; in transit it is the autopilot's
            pitch=s.pitch if arm_out else None, roll=s.roll if arm_out else None,
            # against the law's own reference: under the contact feed-forward (2c) the CoG
            # sits ahead of the centre on purpose, to cancel the brush's contact moment
            cog_shift_x=None if cog_x is None else cog_x - s.cog_ref,
            slider_pos_m=s.d_c if math.isfinite(s.d_c) else None, slider_setpoint_m=s.d_sp,
            slider_duty=s.duty, at_start=s.at_start, at_end=s.at_end, slider_min_m=lo,
            slider_max_m=hi, device_fault=s.device_fault, pos_error_m=pos_err,
            pos_accuracy_m=accuracy(), near_panel=phase in NEAR_PANEL_PHASES,
            arm_moving=s.mode == "follow", check_cog=check_cog)
        for r in sup.check(obs):
            if not r.cleared:
                # actions that cannot wait for the executor's turn
                if r.fault in (Fault.SLIDER_JAM, Fault.ENCODER_DROPOUT, Fault.LIMIT_SWITCH):
                    safety.slider_enabled(False)
                elif r.fault in (Fault.TILT, Fault.COG_BOUND) and s.mode == "follow":
                    safety.force_static(True)
            vehicle.statustext(r.statustext(), int(r.severity))
            if events is not None:
                events.write(r.t, "supervisor", fault=r.fault.value, action=r.action.value,
                             severity=r.severity.name, message=r.message, cleared=r.cleared)
            await out.put(r)
        await asyncio.sleep(period_s)


async def telemetry(snapshot: Callable[[], Snapshot], published: SupervisorOutput,
                    vehicle: VehicleView, period_s: float) -> None:
    """NAMED_VALUE_FLOAT of slider position (m), CoG offset (m), pitch error (rad)."""
    while True:
        s = snapshot()
        cog = published.cog
        vehicle.named_value("ps_slider", float(s.d_c) if math.isfinite(s.d_c) else 0.0)
        vehicle.named_value("ps_cog_x", cog.cog_x_m if cog is not None else 0.0)
        vehicle.named_value("ps_pitch_e", float(s.pitch_err) if math.isfinite(s.pitch_err)
                            else 0.0)
        await asyncio.sleep(period_s)
