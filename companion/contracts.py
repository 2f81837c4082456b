"""The typed contracts between the parts of the companion service (sim_bridge/contracts.py style).

The service (:mod:`companion.service`) runs one task per concern: the control loop
(:class:`companion.loops.ArmController`), the mission executor
(:class:`companion.executor.MissionExecutor`), the supervisor task and telemetry. They meet only
through the types here:

* :class:`VehicleView` - the autopilot as the service sees it (implemented over the MAVLink
  facade by :class:`companion.service.AutopilotVehicle`; by fakes in the unit tests). Its state
  part, :class:`VehicleState`, is all the control loop reads.
* :class:`ArmPort` - the arm commands the executor awaits (implemented by the control loop);
  :class:`SafetyPort` - the two the supervisor task may give at once.
* time-stamped samples (:class:`Attitude`, :class:`AttitudeTarget`, :class:`BatterySample`,
  :class:`CogEstimate`), the hover set-point (:class:`HoverSetpoint`), the station the arm holds
  over a stroke (:class:`Station`), the executor's context for the loop (:class:`ArmContext`);
* the slider law's contract: :class:`LawInputs` in, :class:`LawSetpoint` out, behind
  :class:`SliderLaw` (the laws and their registry are :mod:`companion.laws`);
* the mission phases (:class:`Phase`) and the phase sets every part decides by, defined once;
* :class:`DeviceFaultKind`, the kinds of device fault the drivers raise (defined next to the
  drivers in :mod:`hardware.interfaces`; re-exported here).

Units are SI; positions NED in metres in the autopilot's local frame, angles in rad (ZYX Euler of
body FRD in NED), times in s on the event loop's clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, ClassVar, Protocol

from hardware.interfaces import DeviceFaultKind

if TYPE_CHECKING:  # annotations only: the CLI builds its parsers without numpy or pydantic
    import numpy as np

    from mission.airframe import Airframe
    from mission.plan_io import Stroke

__all__ = [
    "ARM_OUT_PHASES",
    "BACK_OFF_PHASES",
    "CONTACT_PHASES",
    "FREE_AT_PANEL_PHASES",
    "GROUND_PHASES",
    "NEAR_PANEL_PHASES",
    "TRAVEL_PHASES",
    "ArmContext",
    "ArmPort",
    "ArmStopped",
    "Attitude",
    "AttitudeTarget",
    "BatterySample",
    "CogEstimate",
    "ContactLoad",
    "DeviceFaultKind",
    "HoverSetpoint",
    "LawInputs",
    "LawSetpoint",
    "Phase",
    "SafetyPort",
    "SliderLaw",
    "Station",
    "VehicleState",
    "VehicleView",
    "phase_values",
]


class Phase(StrEnum):
    """The executor's phases (companion/executor.py's module docstring); the string is what the
    logs (control.csv, events.jsonl) carry."""

    WAIT_VEHICLE = "wait_vehicle"
    TAKEOFF = "takeoff"
    TRANSIT = "transit"
    APPROACH = "approach"
    SETTLE = "settle"
    CLEAN = "clean"
    REPOSITION = "reposition"
    RETRACT = "retract"
    PAUSED = "paused"
    HOLD = "hold"
    BACK_OFF = "back_off"
    RETURN = "return"
    DONE = "done"


#: the brush is on (or is being put on) the panel: settling onto a stroke, brushing, and the short
#: lift between strokes of a segment (the counterweight needs seconds to travel, so the contact
#: feed-forward is not moved back and forth for a lift of a few centimetres)
CONTACT_PHASES: frozenset[Phase] = frozenset({Phase.SETTLE, Phase.CLEAN, Phase.REPOSITION})
#: the arm is out at a panel (held included): tilt matters, the hover point is the position
#: reference of the position-error rule
ARM_OUT_PHASES: frozenset[Phase] = CONTACT_PHASES | {Phase.HOLD}
#: near a panel surface or about to be: the position accuracy and error rules apply
NEAR_PANEL_PHASES: frozenset[Phase] = ARM_OUT_PHASES | {Phase.APPROACH}
#: a position fault interrupts these (the arm is out or being unfolded)
BACK_OFF_PHASES: frozenset[Phase] = CONTACT_PHASES | {Phase.APPROACH}
#: the companion does not fly the vehicle: the mode is the pilot's business
GROUND_PHASES: frozenset[Phase] = frozenset({Phase.WAIT_VEHICLE, Phase.TAKEOFF, Phase.RETURN,
                                             Phase.DONE})
#: at a panel with the arm out but the brush off the surface (unfolding, settling, retracting):
#: what the CoG does to the vehicle without contact forces on top (the summary's "free" metrics)
FREE_AT_PANEL_PHASES: frozenset[Phase] = frozenset({Phase.APPROACH, Phase.SETTLE,
                                                    Phase.RETRACT})


#: on the way to a panel or home: not at a panel even with a panel id in the log
TRAVEL_PHASES: frozenset[Phase] = frozenset({Phase.TRANSIT, Phase.RETURN, Phase.DONE})


def phase_values(phases: frozenset[Phase]) -> list[str]:
    """The log strings of ``phases`` (for ``np.isin`` on control.csv's phase column)."""
    return sorted(p.value for p in phases)


# ---- time-stamped samples ------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Attitude:
    """The measured attitude (ATTITUDE): roll, pitch, yaw (rad) and pitch rate (rad/s) at ``t``."""

    t: float
    roll: float
    pitch: float
    yaw: float
    pitch_rate: float


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """The autopilot's attitude-controller target (roll, pitch; rad) received at ``t``
    (NAV_CONTROLLER_OUTPUT on ArduCopter, ATTITUDE_TARGET on PX4)."""

    t: float
    roll: float
    pitch: float


@dataclass(frozen=True, slots=True)
class BatterySample:
    """Battery voltage (V) and current (A)."""

    voltage_v: float
    current_a: float


@dataclass(frozen=True, slots=True)
class CogEstimate:
    """The supervisor's horizontal CoG shift (m, eq 1 at the commanded q_a and the measured d_c)
    at loop time ``t``; published by the supervisor task for telemetry (never written into the
    control loop's snapshot)."""

    t: float
    cog_x_m: float


# ---- set-points ------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class HoverSetpoint:
    """A position set-point: ``ned`` (3,) m in the autopilot's local frame, heading ``yaw`` rad."""

    ned: np.ndarray
    yaw: float


@dataclass(frozen=True, slots=True)
class Station:
    """The hover set-point the vehicle holds over a stroke (local NED m, yaw rad), the panel's
    tilt (rad) and the stroke's first planned q_a (2,) rad: the arm corrects the measured pose
    error against it (companion/pose_correction.py)."""

    target_ned: np.ndarray
    yaw: float
    tilt_rad: float
    q_anchor: np.ndarray


@dataclass(frozen=True, slots=True)
class ArmContext:
    """What the executor tells the control loop about where the mission is: the phase (None
    before the executor has said), panel id, stroke label ("3/8"), over a panel (the dynamic law
    may run), and the direction the brush moves along the current (or next) stroke:
    ``stroke_dir`` +1 forward, −1 backwards in F_B (the sign of the brush point's x travel
    from the stroke's first to its last planned q_a), 0 outside a stroke's phases."""

    phase: Phase | None = None
    panel: str = ""
    stroke: str = ""
    over_panel: bool = False
    stroke_dir: int = 0


# ---- the slider law --------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ContactLoad:
    """The nominal brush load on a panel: normal force (N) on a panel tilted ``tilt_rad``."""

    force_n: float
    tilt_rad: float


@dataclass(frozen=True, slots=True)
class LawInputs:
    """What a slider law gets each control period.

    ``t`` s; ``q_a`` (2,) commanded active link angles (rad); ``pitch``/``pitch_rate`` measured
    (rad, rad/s; pitch None when unknown); ``pitch_target`` the autopilot's attitude target pitch
    (rad; None without a fresh one, and always on the hook bench); ``plan_d_c`` the plan's d_c(t)
    while a stroke is followed (the static law (2)+(4) along the very q_a(t)), else None;
    ``contact`` the nominal brush load while the brush is on a panel (CONTACT_PHASES), else None;
    ``over_panel`` the executor says the vehicle hovers over a panel; ``held`` the executor holds
    the machine static (tilt / CoG bound); ``in_control`` the companion flies the vehicle;
    ``eta`` the rotors' front-rear thrust differential η from the autopilot's motor outputs
    (:meth:`VehicleState.motor_eta`; None when unknown or stale); ``stroke_dir`` the brush's
    direction along the current or next stroke (:attr:`ArmContext.stroke_dir`: +1 forward,
    −1 backwards in F_B, 0 none); ``stroke_left_s`` the plan's time left (s) of the stroke
    being followed, else None.
    """

    t: float
    q_a: np.ndarray
    pitch: float | None
    pitch_rate: float
    pitch_target: float | None = None
    plan_d_c: float | None = None
    contact: ContactLoad | None = None
    over_panel: bool = False
    held: bool = False
    in_control: bool = True
    eta: float | None = None
    stroke_dir: int = 0
    stroke_left_s: float | None = None


@dataclass(frozen=True, slots=True)
class LawSetpoint:
    """A law's answer: the slider set-point d_c (m), the law that gave it (logged: a composite
    law names the part that ran), and the CoG offset it means on purpose (m; c_x* of (2c) under
    the contact feed-forward, else 0: the supervisor's CoG bound is checked against it)."""

    d_c_m: float
    law: str
    cog_ref_m: float = 0.0


class SliderLaw(Protocol):
    """A slider set-point law (companion/laws.py holds them and their registry)."""

    #: the ``--law`` name
    name: ClassVar[str]
    #: the law keeps the CoG within its bounds (the supervisor's CoG rule applies); False for
    #: a law that lets it shift on purpose (``off``)
    holds_cog: ClassVar[bool]
    #: the law holds the counterweight at the contact-moment reference (2c) while the brush
    #: is on a panel (``LawInputs.contact``): the lift-off is then released over the time the
    #: counterweight needs (companion/liftoff.py); False: the brush lifts off at once
    contact_feed_forward: ClassVar[bool]

    def setpoint(self, inputs: LawInputs) -> LawSetpoint:
        """The slider set-point for this period."""
        ...

    def reset(self) -> None:
        """Forget internal state (integrators, filters): a stroke starts."""
        ...

    def tune(self, name: str, value: float) -> bool:
        """Set the law's parameter ``name`` (the ground station's PS_* parameters); False when
        the law has no such parameter (it is then ignored)."""
        ...

    def learnt(self) -> dict[str, float]:
        """What the law learnt about the machine (kept per airframe: ``companion.trim``);
        empty for a law that learns nothing."""
        ...


# ---- the vehicle -----------------------------------------------------------------------------
class VehicleState(Protocol):
    """The autopilot's state as the service reads it (the control loop reads only this)."""

    @property
    def link_ok(self) -> bool:
        """The autopilot's heartbeat is live."""
        ...

    @property
    def in_control(self) -> bool:
        """The mode is the companion's (GUIDED / OFFBOARD) and the link is live."""
        ...

    def position(self) -> np.ndarray | None:
        """Estimated local NED position (3,) m, None before any."""
        ...

    def velocity(self) -> np.ndarray | None:
        """Estimated local NED velocity (3,) m/s, None before any."""
        ...

    def position_accuracy(self) -> float | None:
        """Horizontal position accuracy the autopilot reports (GPS eph / h_acc), m."""
        ...

    def attitude(self) -> Attitude | None:
        """The latest measured attitude, None before any."""
        ...

    def attitude_target(self) -> AttitudeTarget | None:
        """The autopilot's attitude target, None when none is fresh."""
        ...

    def setpoint(self) -> HoverSetpoint | None:
        """The position set-point the autopilot is flying to, None (takeoff, RTL, none)."""
        ...

    def landed(self) -> bool:
        """The vehicle is on the ground (disarmed)."""
        ...

    def battery(self) -> BatterySample | None:
        """Latest battery voltage and current, None before any."""
        ...

    def battery_remaining(self) -> float | None:
        """Remaining charge 0..1, None when unknown."""
        ...

    def motor_imbalance(self) -> float:
        """(max − min) / mean of the rotor outputs above idle, NaN when unknown."""
        ...

    def motor_eta(self) -> float:
        """η, the signed front-rear thrust differential of the rotors (Σ x_i f_i / (R Σ f_i),
        + = front rotors harder: the CoG is forward) from the autopilot's motor outputs,
        NaN without a fresh one (mission.motors)."""
        ...


class VehicleView(VehicleState, Protocol):
    """The autopilot as the executor and the service's tasks use it: its state, the mission
    frame mapping, the actions (each bounded in time) and the ground station."""

    def to_local(self, mission_ned: np.ndarray) -> np.ndarray:
        """Mission-local NED (m) into the autopilot's local NED (m)."""
        ...

    async def wait_ready(self, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until the vehicle is ready to fly."""
        ...

    async def takeoff(self, alt_m: float, timeout: float) -> None:
        """Arm, take off to ``alt_m`` and take control."""
        ...

    async def goto(self, sp: HoverSetpoint) -> None:
        """Stream ``sp`` as the position set-point (ignored while the pilot has control)."""
        ...

    async def rtl(self) -> None:
        """Return to launch."""
        ...

    async def land(self) -> None:
        """Land where it is."""
        ...

    def keep_control_available(self, on: bool) -> None:
        """While paused: keep the pilot's switch back to the companion's mode possible (PX4
        needs a set-point stream already running; ArduCopter nothing)."""
        ...

    def statustext(self, text: str, severity: int) -> None:
        """A STATUSTEXT to the ground station (MAV_SEVERITY)."""
        ...

    def named_value(self, name: str, value: float) -> None:
        """A NAMED_VALUE_FLOAT to the ground station."""
        ...


# ---- the arm ---------------------------------------------------------------------------------
class ArmStopped(Exception):
    """A motion was stopped by the control loop itself because the companion lost control
    (raised by :meth:`ArmPort.move_to` / :meth:`ArmPort.follow`)."""


class SafetyPort(Protocol):
    """The arm commands the supervisor task gives at once (a period matters)."""

    def slider_enabled(self, on: bool) -> None:
        """Stop (False) or re-enable (True, clearing a latched device fault) the slider."""
        ...

    def force_static(self, on: bool) -> None:
        """Hold the slider at the static law's set-point (True) or let the law run."""
        ...


class ArmPort(SafetyPort, Protocol):
    """The arm as the executor commands it (implemented by the control loop)."""

    #: the airframe the arm is (the executor takes the brush lever from its kinematics)
    af: Airframe

    async def move_to(self, q_a: np.ndarray, timeout: float) -> None:
        """Move the servos to link angles ``q_a`` (2,) rad."""
        ...

    async def stow(self, timeout: float) -> None:
        """Stow the arm, brush off (allowed while the pilot has control)."""
        ...

    async def follow(self, stroke: Stroke, offset_s: float = 0.0) -> float:
        """Follow the stroke's q_a(t) from ``offset_s`` s to its end; returns its duration."""
        ...

    def freeze(self) -> float:
        """Stop where it is; returns how far (s) into the stroke it had got."""
        ...

    async def wait_slider(self, timeout: float) -> bool:
        """Wait until the counterweight is at its set-point; True if it arrived in time."""
        ...

    def slider_fault(self) -> DeviceFaultKind | None:
        """The device fault the slider has latched, None when it runs."""
        ...

    def set_station(self, station: Station | None) -> None:
        """The station held over a stroke (pose correction), or None."""
        ...

    def set_brush(self, on: bool) -> None:
        """Brush motor on or off (on only while the companion has control)."""
        ...

    def set_context(self, ctx: ArmContext) -> None:
        """Where the mission is (phase, panel, stroke, over a panel)."""
        ...

    def release_contact(self, hold_force_n: float) -> float:
        """A planned lift-off starts: the contact load the slider law is given falls to none
        over the time the counterweight needs to follow, through ``hold_force_n`` (N, where the
        brush is held before it is lifted); returns that time (s, 0: none)."""
        ...

    def lift_ready(self) -> bool:
        """The lift-off under way has released the law's force to half of what the brush
        presses with: lift it now (True with none under way)."""
        ...
