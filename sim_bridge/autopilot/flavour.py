"""What a firmware flavour decides: the strategy interface :class:`SimAutopilot` calls wherever
ArduCopter and PX4 differ (mode numbers and names, parameters, checks, failsafe actions, command
results, takeoff, reposition, set-points). :mod:`.arducopter` and :mod:`.px4` implement it; the
shared core never asks which flavour it is.

A flavour object belongs to one autopilot (``self.ap``) and reads and writes its state, as the
firmware's vehicle-specific code does with the shared libraries.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from mission.motors import ThrustCurve
from sim_bridge.autopilot.protocol import Cmd, M
from sim_bridge.contracts import VehicleState
from sim_bridge.params import ParamStore

if TYPE_CHECKING:   # the core imports this module: the type only, no cycle at run time
    from sim_bridge.autopilot.core import SimAutopilot

__all__ = ["Flavour"]


class Flavour(ABC):
    """One firmware's behaviour where it differs from the other's."""

    name: str
    #: HEARTBEAT.autopilot (MAV_AUTOPILOT)
    mav_autopilot: int
    #: mode name -> (custom mode numbers, behaviour kind, needs a position estimate)
    modes: dict[str, tuple[Any, str, bool]]
    boot_mode: str
    #: MAV_RESULT of a command refused in the vehicle's present state
    rejected: int
    #: MAV_RESULT of a command refused for its parameters, or not possible at all
    refused: int
    #: MAV_RESULT of DO_SET_MODE without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    bad_base_mode: int
    #: the SRn_* parameters set the legacy stream rates of link n (ArduPilot)
    stream_rate_params: bool = False
    #: PING requests are answered (PX4's MavlinkReceiver)
    answers_ping: bool = False
    #: set-points are ignored on the ground until a takeoff command (Copter's auto_armed)
    setpoints_need_takeoff: bool = False
    #: why an AUTO / MISSION mode cannot start (no mission is ever stored here)
    no_mission_why: str = "init failed"
    #: the pilot's names for modes -> this flavour's names
    pilot_aliases: ClassVar[Mapping[str, str]] = {}
    #: SET_POSITION_TARGET_LOCAL_NED frames the firmware takes (ArduCopter: all four)
    local_frames: tuple[int, ...] = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED,
                                     M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
    #: a position given in a BODY frame is flown (ArduCopter) or ignored (PX4)
    body_positions: bool = True

    def __init__(self, ap: SimAutopilot) -> None:
        self.ap = ap

    # ---- tables
    @abstractmethod
    def params(self, *, battery_cells: int, capacity_mah: float, sysid: int,
               pitch_roll_ratio: float = 1.0) -> ParamStore:
        """The flavour's parameter table with its defaults (pitch rate gains: the roll ones
        times ``pitch_roll_ratio``)."""

    def extra_builders(self) -> dict[int, Callable[[], Any]]:
        """Streamable messages only this flavour sends: msgid -> builder."""
        return {}

    @abstractmethod
    def custom_mode(self, mode: str) -> int:
        """HEARTBEAT custom_mode word of ``mode``."""

    @abstractmethod
    def base_mode(self) -> int:
        """HEARTBEAT base_mode flags."""

    @abstractmethod
    def system_status(self) -> int:
        """HEARTBEAT system_status (MAV_STATE)."""

    @abstractmethod
    def mode_from_numbers(self, custom: float, sub: float) -> str | None:
        """Mode of DO_SET_MODE's param2 / param3, None if there is none."""

    @abstractmethod
    def mode_from_custom_mode(self, custom_mode: int) -> str | None:
        """Mode of the legacy SET_MODE message's custom_mode word."""

    # ---- mode changes
    def can_enter(self, kind: str) -> bool:
        """A mode of ``kind`` may be entered now (beyond the shared position check)."""
        return True

    @abstractmethod
    def mode_failed(self, name: str, why: str) -> None:
        """Tell the operator a mode change was refused (STATUSTEXT)."""

    def enter(self, kind: str) -> bool:
        """Enter a mode kind only this flavour has; False if the kind is not one of them."""
        return False

    def run(self, kind: str, now: float, est: VehicleState) -> bool:
        """One step of a mode kind only this flavour has; False if it is not one of them."""
        return False

    # ---- speeds and flight
    @abstractmethod
    def max_xy(self) -> float:
        """Default horizontal speed (m/s)."""

    @abstractmethod
    def max_z(self, up: bool) -> float:
        """Default climb (``up``) or descent speed (m/s)."""

    @abstractmethod
    def land_speed(self, alt: float) -> float:
        """Descent speed (m/s) of a landing at ``alt`` m above home."""

    @abstractmethod
    def rtl_return_alt(self, alt_now: float) -> float:
        """Altitude above home (m) an RTL returns at, from ``alt_now`` m."""

    @abstractmethod
    def rtl_loiter_s(self) -> float:
        """Time over home (s) before an RTL descends."""

    def rtl_final_alt(self) -> float:
        """Altitude above home (m) an RTL stops at instead of landing (0: it lands)."""
        return 0.0

    def guided_yaw(self, pos: np.ndarray, est: VehicleState) -> float:
        """Yaw (rad) of a position target that comes without one."""
        return float(est.rpy[2])

    # ---- arming
    @abstractmethod
    def prearm_failures(self, est: VehicleState, kind: str, needs_pos: bool) -> list[str]:
        """The texts of every failing pre-arm check (empty: may arm)."""

    @abstractmethod
    def armed_text(self) -> str:
        """STATUSTEXT on arming."""

    @abstractmethod
    def disarmed(self, why: str) -> None:
        """After a disarm: the STATUSTEXT and any mode change it brings."""

    @abstractmethod
    def auto_disarm_delay(self) -> float:
        """Time landed (s) before an armed vehicle disarms itself (<= 0: never)."""

    # ---- failsafes
    @abstractmethod
    def battery_failsafe(self, now: float, est: VehicleState) -> None:
        """Check the battery and carry out the low-battery action."""

    @abstractmethod
    def is_gcs_heartbeat(self, msg: Any) -> bool:
        """This HEARTBEAT counts as the ground station's for the GCS failsafe."""

    @abstractmethod
    def gcs_failsafe_settings(self) -> tuple[int, float]:
        """(action parameter, timeout s) of the GCS failsafe; action 0 = off."""

    @abstractmethod
    def gcs_texts(self) -> tuple[str, str]:
        """STATUSTEXTs (lost, regained) of the GCS failsafe."""

    @abstractmethod
    def gcs_failsafe_action(self, action: int) -> None:
        """Carry out the GCS failsafe action in the air."""

    # ---- commands
    @abstractmethod
    def takeoff(self, c: Cmd, est: VehicleState) -> int:
        """MAV_CMD_NAV_TAKEOFF -> MAV_RESULT."""

    @abstractmethod
    def reposition(self, c: Cmd, est: VehicleState, change_mode: bool) -> int:
        """MAV_CMD_DO_REPOSITION -> MAV_RESULT."""

    def unknown_mode(self, number: int) -> None:
        """DO_SET_MODE to a mode number this firmware does not have (refused after)."""
        return None

    def unknown_interval(self, msgid: int) -> None:
        """SET_MESSAGE_INTERVAL for a message this autopilot cannot send (refused after)."""
        return None

    # ---- set-points
    @abstractmethod
    def setpoint(self, pos: np.ndarray | None, vel: np.ndarray | None, yaw: float | None,
                 yaw_rate: float | None, est: VehicleState) -> None:
        """A valid SET_POSITION_TARGET_*: position (NED m) and / or velocity (NED m/s)."""

    def setpoint_invalid(self, est: VehicleState) -> None:
        """A SET_POSITION_TARGET_* the firmware rejects."""
        return None

    def frame_unsupported(self, frame: int, est: VehicleState) -> None:
        """A SET_POSITION_TARGET_LOCAL_NED in a frame not in :attr:`local_frames`."""
        self.setpoint_invalid(est)

    # ---- missions and telemetry
    @abstractmethod
    def mission_count(self, mission_type: int) -> int:
        """Items in the (empty) stored mission of ``mission_type``."""

    @abstractmethod
    def pwm_range(self) -> tuple[int, int]:
        """Motor PWM (min, max) in µs for SERVO_OUTPUT_RAW."""

    @abstractmethod
    def motor_channels(self) -> tuple[int | None, ...]:
        """For each of SERVO_OUTPUT_RAW's first 8 channels, the plant's rotor it drives (an
        index into ``Hexacopter.rotor_positions``, ArduPilot's hexa-X order) or None, as the
        firmware's output parameters say."""

    def thrust_curve(self) -> ThrustCurve:
        """How a rotor's thrust fraction becomes its PWM (mission.motors): linear over
        :meth:`pwm_range` unless the firmware linearises (ArduCopter's MOT_THST_EXPO)."""
        lo, hi = self.pwm_range()
        return ThrustCurve(expo=0.0, spin_min=0.0, spin_max=1.0, pwm_min=lo, pwm_max=hi)

    @abstractmethod
    def version(self) -> tuple[int, int]:
        """(capabilities, flight software version) of AUTOPILOT_VERSION."""
