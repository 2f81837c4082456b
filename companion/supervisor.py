"""The safety supervisor: observations in, defined reactions out.

The rules are pure logic (no asyncio, no I/O) so each can be tested on its own; the service feeds
:meth:`Supervisor.check` one :class:`Observation` per supervisor period and hands the
:class:`Reaction` s it returns to the executor (which carries them out), the log and the ground
station (STATUSTEXT with the reaction's MAV_SEVERITY).

Reactions:

=================  ===========================================  ==========================
fault              trigger                                      action
=================  ===========================================  ==========================
link_lost          autopilot heartbeat timed out                STOW_WAIT (autopilot's own
                                                                failsafe takes over)
pilot_takeover     mode left GUIDED / OFFBOARD                  STOW_WAIT (resume when the
                                                                mode is back and allowed)
low_battery        remaining charge below the bound             FINISH_STROKE_RTL
tilt               |pitch| or |roll| above the bound            HOLD_STATIC
cog_bound          CoG shift outside [eps_l, eps_u] (+margin)   HOLD_STATIC
slider_jam         duty applied, encoder does not move          ABORT_PANEL
encoder_dropout    the device reports its encoder lost          ABORT_PANEL
limit_switch       a limit switch far from where the slider     ABORT_PANEL
                   should be
position_error     near a panel, position off the hover point   BACK_OFF
gps_accuracy       near a panel, reported accuracy too coarse   BACK_OFF (refuse to clean)
                   or unknown (companion.accuracy); on a
                   scanned panel the panel-relative accuracy
                   (companion.align, issue 17)
setpoint_floor     a position set-point below the altitude      ABORT_PANEL (the facade
                   floor (companion.altitude), never sent       holds; stow, next or land)
=================  ===========================================  ==========================

Every fault is edge-triggered: one reaction when it appears, one ``cleared`` notice when it has
been gone for ``clear_s``; the counts go into the flight summary.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum

from hardware.interfaces import DeviceFaultKind
from mission.airframe import Airframe

__all__ = [
    "DEVICE_FAULTS",
    "Action",
    "Fault",
    "Limits",
    "Observation",
    "Reaction",
    "Severity",
    "Supervisor",
]


class Severity(IntEnum):
    """MAV_SEVERITY (RFC 5424 levels, as STATUSTEXT carries them)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class Fault(StrEnum):
    LINK_LOST = "link_lost"
    PILOT_TAKEOVER = "pilot_takeover"
    LOW_BATTERY = "low_battery"
    TILT = "tilt"
    COG_BOUND = "cog_bound"
    SLIDER_JAM = "slider_jam"
    ENCODER_DROPOUT = "encoder_dropout"
    LIMIT_SWITCH = "limit_switch"
    POSITION_ERROR = "position_error"
    GPS_ACCURACY = "gps_accuracy"
    OPERATOR = "operator"   # not a rule: the operator's pause (companion.gcs), never counted
    SETPOINT_FLOOR = "setpoint_floor"


class Action(StrEnum):
    STOW_WAIT = "stow_wait"            # stop arm, stow, brush off, wait for control to return
    FINISH_STROKE_RTL = "finish_stroke_rtl"
    HOLD_STATIC = "hold_static"        # stop arm, slider to the static-law position, hold
    ABORT_PANEL = "abort_panel"        # stop slider, stow, abort this panel, continue or land
    BACK_OFF = "back_off"              # retract the arm, climb away from the panel
    NONE = "none"                      # a notice only (fault cleared)


_ACTION = {
    Fault.LINK_LOST: (Action.STOW_WAIT, Severity.CRITICAL),
    Fault.PILOT_TAKEOVER: (Action.STOW_WAIT, Severity.WARNING),
    Fault.LOW_BATTERY: (Action.FINISH_STROKE_RTL, Severity.CRITICAL),
    Fault.TILT: (Action.HOLD_STATIC, Severity.ERROR),
    Fault.COG_BOUND: (Action.HOLD_STATIC, Severity.ERROR),
    Fault.SLIDER_JAM: (Action.ABORT_PANEL, Severity.ERROR),
    Fault.ENCODER_DROPOUT: (Action.ABORT_PANEL, Severity.ERROR),
    Fault.LIMIT_SWITCH: (Action.ABORT_PANEL, Severity.ERROR),
    Fault.POSITION_ERROR: (Action.BACK_OFF, Severity.WARNING),
    Fault.GPS_ACCURACY: (Action.BACK_OFF, Severity.WARNING),
    Fault.SETPOINT_FLOOR: (Action.ABORT_PANEL, Severity.CRITICAL),
}

#: every device fault kind (hardware.interfaces.DeviceFault.kind) onto its supervisor fault: a
#: stall is what a jammed belt and a lost encoder both look like to the driver; a fault of the
#: slider's homing or of another device in the slider's report is a slider fault too
DEVICE_FAULTS: dict[DeviceFaultKind, Fault] = {
    DeviceFaultKind.STALL: Fault.SLIDER_JAM,
    DeviceFaultKind.JAM: Fault.SLIDER_JAM,
    DeviceFaultKind.ENCODER_DROPOUT: Fault.ENCODER_DROPOUT,
    DeviceFaultKind.LIMIT_SWITCH: Fault.LIMIT_SWITCH,
    DeviceFaultKind.SERVO_WRITE: Fault.SLIDER_JAM,
    DeviceFaultKind.I2C_READ: Fault.SLIDER_JAM,
    DeviceFaultKind.HOMING_CLOSED: Fault.SLIDER_JAM,
    DeviceFaultKind.HOMING_STALLED: Fault.SLIDER_JAM,
    DeviceFaultKind.HOMING_REVERSED: Fault.SLIDER_JAM,
    DeviceFaultKind.HOMING_TIMEOUT: Fault.SLIDER_JAM,
}


@dataclass(frozen=True)
class Limits:
    """Bounds of the rules. Angles rad, lengths m, times s, charge 0..1."""

    max_tilt_rad: float = math.radians(15.0)
    eps_lower_m: float = -0.020
    eps_upper_m: float = 0.020
    cog_margin_m: float = 0.010       # slack beyond [eps_l, eps_u] for slider lag during motion
    low_battery_frac: float = 0.25
    max_position_error_m: float = 0.25
    max_position_accuracy_m: float = 0.10
    jam_duty: float = 0.5             # |duty| at or above which the slider must be moving
    jam_time_s: float = 0.8           # ... for this long
    jam_min_travel_m: float = 0.0015  # ... by at least this much
    limit_margin_m: float = 0.015     # a switch is unexpected if the set-point is this far off
    clear_s: float = 1.0              # a fault counts as gone after this long without it

    @classmethod
    def for_airframe(cls, af: Airframe, **overrides: float) -> Limits:
        """Limits with the airframe's CoG bounds (A3, section III-B)."""
        return cls(eps_lower_m=af.cog.eps_lower_m, eps_upper_m=af.cog.eps_upper_m, **overrides)


@dataclass
class Observation:
    """What the supervisor looks at, one snapshot. SI units; ``None`` = not known.

    ``cog_shift_x``: horizontal CoG offset from the model (m, ``mission.cog.cog_shift_x``).
    ``pos_error_m``: distance of the estimated position from the hover target (m).
    ``pos_accuracy_m``: the position accuracy the autopilot reports (GPS eph / h_acc, m).
    ``near_panel``: the arm is, or is about to be, near a panel surface (approach/settle/clean).
    ``arm_moving``: a stroke is being executed (CoG bound and slider rules apply).
    ``check_cog``: false under ``--law off``, which lets the CoG shift on purpose.
    """

    t: float
    link_ok: bool = True
    in_control: bool = True
    battery_remaining: float | None = None
    pitch: float | None = None
    roll: float | None = None
    cog_shift_x: float | None = None
    slider_pos_m: float | None = None
    slider_setpoint_m: float | None = None
    slider_duty: float = 0.0
    at_start: bool = False
    at_end: bool = False
    slider_min_m: float = 0.0
    slider_max_m: float = math.inf
    device_fault: DeviceFaultKind | None = None
    pos_error_m: float | None = None
    pos_accuracy_m: float | None = None
    near_panel: bool = False
    arm_moving: bool = False
    check_cog: bool = True


@dataclass(frozen=True)
class Reaction:
    """A fault appearing (``cleared`` False) or going away (``cleared`` True)."""

    t: float
    fault: Fault
    action: Action
    severity: Severity
    message: str
    cleared: bool = False

    def statustext(self) -> str:
        """The STATUSTEXT line (MAVLink limits it to 50 characters)."""
        return f"PS {self.message}"[:50]


@dataclass
class Supervisor:
    """Edge-triggered rule set over :class:`Observation` s."""

    limits: Limits = field(default_factory=Limits)
    active: dict[Fault, float] = field(default_factory=dict)   # fault -> last time seen
    counts: Counter[str] = field(default_factory=Counter)
    history: list[Reaction] = field(default_factory=list)
    _slider_hist: deque[tuple[float, float, float]] = field(default_factory=deque)

    def reset_slider_history(self) -> None:
        """Forget slider motion history (after homing or a deliberate stop)."""
        self._slider_hist.clear()

    def faults_now(self, obs: Observation) -> dict[Fault, str]:
        """The faults present in ``obs`` with a human-readable detail each (pure)."""
        lim = self.limits
        out: dict[Fault, str] = {}
        if not obs.link_ok:
            out[Fault.LINK_LOST] = "autopilot link lost"
        elif not obs.in_control:
            out[Fault.PILOT_TAKEOVER] = "pilot took over"
        if obs.battery_remaining is not None and obs.battery_remaining < lim.low_battery_frac:
            out[Fault.LOW_BATTERY] = f"battery {obs.battery_remaining * 100:.0f}%"
        tilt = max(abs(obs.pitch or 0.0), abs(obs.roll or 0.0))
        if tilt > lim.max_tilt_rad:
            out[Fault.TILT] = f"tilt {math.degrees(tilt):.1f}deg"
        if obs.check_cog and obs.arm_moving and obs.cog_shift_x is not None:
            c = obs.cog_shift_x
            if not (lim.eps_lower_m - lim.cog_margin_m <= c <= lim.eps_upper_m + lim.cog_margin_m):
                out[Fault.COG_BOUND] = f"CoG shift {c * 1000:.0f}mm"
        if obs.device_fault:
            out[DEVICE_FAULTS[obs.device_fault]] = f"slider {obs.device_fault}"
        if obs.slider_pos_m is not None and obs.slider_setpoint_m is not None:
            sp = obs.slider_setpoint_m
            if obs.at_start and sp > obs.slider_min_m + lim.limit_margin_m:
                out[Fault.LIMIT_SWITCH] = "start limit switch hit"
            if obs.at_end and sp < obs.slider_max_m - lim.limit_margin_m:
                out[Fault.LIMIT_SWITCH] = "end limit switch hit"
        jam = self._jam(obs)
        if jam and Fault.ENCODER_DROPOUT not in out and Fault.LIMIT_SWITCH not in out:
            out[Fault.SLIDER_JAM] = jam
        if obs.near_panel:
            if obs.pos_accuracy_m is not None and obs.pos_accuracy_m > lim.max_position_accuracy_m:
                out[Fault.GPS_ACCURACY] = (f"pos accuracy {obs.pos_accuracy_m:.2f}m > "
                                           f"{lim.max_position_accuracy_m:.2f}m")
            if obs.pos_error_m is not None and obs.pos_error_m > lim.max_position_error_m:
                out[Fault.POSITION_ERROR] = f"pos error {obs.pos_error_m:.2f}m"
        return out

    def _jam(self, obs: Observation) -> str | None:
        """Slider driven hard for ``jam_time_s`` without moving ``jam_min_travel_m``."""
        lim = self.limits
        if obs.slider_pos_m is None or abs(obs.slider_duty) < lim.jam_duty:
            self._slider_hist.clear()
            return None
        h = self._slider_hist
        h.append((obs.t, obs.slider_pos_m, obs.slider_duty))
        while h and obs.t - h[0][0] > lim.jam_time_s * 1.5:
            h.popleft()
        if obs.t - h[0][0] < lim.jam_time_s:
            return None
        if any((d > 0) != (obs.slider_duty > 0) for _, _, d in h):
            return None  # direction changed: not a sustained push
        travel = abs(obs.slider_pos_m - h[0][1])
        if travel < lim.jam_min_travel_m:
            return f"slider stuck ({travel * 1000:.1f}mm in {obs.t - h[0][0]:.1f}s)"
        return None

    def check(self, obs: Observation) -> list[Reaction]:
        """Reactions for the faults that appeared or cleared since the last call."""
        now = self.faults_now(obs)
        out: list[Reaction] = []
        for fault, detail in now.items():
            if fault not in self.active:
                action, sev = _ACTION[fault]
                r = Reaction(obs.t, fault, action, sev, f"{detail}: {action.value}")
                out.append(r)
                self.counts[fault.value] += 1
            self.active[fault] = obs.t
        for fault, last in list(self.active.items()):
            if fault not in now and obs.t - last >= self.limits.clear_s:
                del self.active[fault]
                out.append(Reaction(obs.t, fault, Action.NONE, Severity.INFO,
                                    f"{fault.value} cleared", cleared=True))
        self.history.extend(out)
        return out

    def record(self, t: float, fault: Fault, detail: str) -> Reaction:
        """A fault found outside :meth:`check` (the executor's pre-clean accuracy check):
        counted and kept like the others; the caller carries out the action."""
        action, sev = _ACTION[fault]
        r = Reaction(t, fault, action, sev, f"{detail}: {action.value}")
        self.counts[fault.value] += 1
        self.history.append(r)
        return r

    def is_active(self, fault: Fault) -> bool:
        return fault in self.active
