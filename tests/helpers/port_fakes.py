"""Fakes of the service's typed ports (companion/contracts.py), for the executor's and the
service's unit tests: a vehicle that is where it is told to be and an arm that records what it
is told. Not a test module (no ``test_`` prefix): the unit tests import it.

Both run on any event loop; the tests use the lockstep virtual-time loop
(``sim_bridge.clock.run_lockstep``), so a 17 s stroke costs no wall time.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.contracts import (
    ArmContext,
    ArmStopped,
    Attitude,
    AttitudeTarget,
    BatterySample,
    HoverSetpoint,
    Station,
)
from mission.airframe import Airframe
from mission.loader import Mission, load_mission
from mission.plan_io import Plan, Stroke

TILTED = """\
name: tilted
altitude_ref: amsl
origin: {{lat: 24.4539, lon: 54.3773, alt_m: 12.0}}
airframe: f550
cleaning:
  passes: 1
  stroke_speed_m_s: max
  hover_offset_y_m: auto
  hover_offset_z_m: auto
  transit_alt_m: 3.0
panels:
{panels}"""
PANEL = """\
  - id: T{i}
    corner: {{east_m: {east}, north_m: 2.0, up_m: 0.3}}
    azimuth_deg: 210
    tilt_deg: 20
    width_m: {width}
    length_m: 0.25
"""


def tilted_mission(d: Path, panels: int = 1, width_m: float = 0.30) -> Mission:
    """``panels`` ``width_m`` × 0.25 m panels on a 20° slope facing 210° (the vehicle's yaw is
    then 30°: neither axis-aligned nor flat); 0.30 m wide: five strokes each."""
    d.mkdir(parents=True, exist_ok=True)
    p = d / "tilted.yaml"
    p.write_text(TILTED.format(panels="".join(PANEL.format(i=i + 1, east=1.0 + 0.8 * i,
                                                           width=width_m)
                                              for i in range(panels))))
    return load_mission(p)


class TeleportVehicle:
    """A :class:`companion.contracts.VehicleView` that is where it is told to be at once, level,
    heading as commanded. ``accuracy`` (m) is the position accuracy it reports,
    ``battery_left`` its charge; ``in_control`` may be set to hand the vehicle to the pilot.
    Records every set-point, RTL / land and keep-control-available call, and the STATUSTEXTs."""

    def __init__(self, accuracy: float = 0.02) -> None:
        self.sp = np.zeros(3)
        self.yaw_sp = 0.0
        self.accuracy = accuracy
        self.battery_left = 0.9
        self.in_control = True
        self.link_ok = True
        self.on_ground = True
        self.gotos: list[HoverSetpoint] = []
        self.ended: list[str] = []
        self.keep_available: list[bool] = []
        self.texts: list[str] = []

    # ---- state
    def position(self) -> np.ndarray:
        return self.sp.copy()

    def velocity(self) -> np.ndarray:
        return np.zeros(3)

    def position_accuracy(self) -> float:
        return self.accuracy

    def attitude(self) -> Attitude:
        return Attitude(0.0, 0.0, 0.0, self.yaw_sp, 0.0)

    def attitude_target(self) -> AttitudeTarget | None:
        return None

    def setpoint(self) -> HoverSetpoint:
        return HoverSetpoint(self.sp.copy(), self.yaw_sp)

    def landed(self) -> bool:
        return self.on_ground

    def battery(self) -> BatterySample:
        return BatterySample(16.0, 10.0)

    def battery_remaining(self) -> float:
        return self.battery_left

    def motor_imbalance(self) -> float:
        return math.nan

    def motor_eta(self) -> float:
        return math.nan

    # ---- frame, actions, ground station
    def to_local(self, mission_ned: np.ndarray) -> np.ndarray:
        return np.array(mission_ned, dtype=float)   # the autopilot's origin is the mission's

    async def wait_ready(self, timeout: float) -> None:
        return None

    async def takeoff(self, alt_m: float, timeout: float) -> None:
        self.on_ground = False
        self.sp = np.array([0.0, 0.0, -alt_m])
        await asyncio.sleep(1.0)

    async def goto(self, sp: HoverSetpoint) -> None:
        if self.in_control:
            self.sp, self.yaw_sp = np.array(sp.ned, dtype=float), float(sp.yaw)
            self.gotos.append(sp)

    async def rtl(self) -> None:
        self.ended.append("rtl")
        self.sp = np.zeros(3)
        self.on_ground = True

    async def land(self) -> None:
        self.ended.append("land")
        self.on_ground = True

    def keep_control_available(self, on: bool) -> None:
        self.keep_available.append(on)

    def statustext(self, text: str, severity: int) -> None:
        self.texts.append(text)

    def named_value(self, name: str, value: float) -> None:
        return None


class OffsetVehicle(TeleportVehicle):
    """A TeleportVehicle that holds every set-point with a steady offset ``bias`` (m, local
    NED), as the ArduCopter 4.7 SITL hexa held 25 mm off a GUIDED position set-point."""

    def __init__(self, bias: np.ndarray, accuracy: float = 0.02) -> None:
        super().__init__(accuracy)
        self.bias = np.asarray(bias, dtype=float)

    def position(self) -> np.ndarray:
        return self.sp + self.bias


@dataclass
class Follow:
    """One :meth:`RecordingArm.follow` call: the stroke, the offset it started from, the
    vehicle's set-point and the arm's station then, and how far it got (s; None: to its end)."""

    stroke: Stroke
    offset_s: float
    sp: np.ndarray
    station: Station | None
    stopped_at: float | None = None


@dataclass
class RecordingArm:
    """A :class:`companion.contracts.ArmPort`: moves take 0.5 s, a stroke its duration; while
    the vehicle is not under the companion's control a follow stops at once (ArmStopped), as
    the control loop does. Records the follows, stations, contexts, brush, static holds and
    lift-offs."""

    af: Airframe
    vehicle: TeleportVehicle
    follows: list[Follow] = field(default_factory=list)
    contexts: list[ArmContext] = field(default_factory=list)
    forced_static: list[bool] = field(default_factory=list)
    slider_on: list[bool] = field(default_factory=list)
    #: the lift-offs started (loop time, hold force N) and the release time each is told (s)
    releases: list[tuple[float, float]] = field(default_factory=list)
    release_s: float = 0.0
    stows: int = 0
    brush: bool = False
    station: Station | None = None
    _t0: float = 0.0
    _current: Follow | None = None

    async def move_to(self, q_a: np.ndarray, timeout: float) -> None:
        self.station = None
        await asyncio.sleep(0.5)

    async def stow(self, timeout: float) -> None:
        self.station = None
        self.brush = False
        self.stows += 1
        await asyncio.sleep(0.5)

    async def follow(self, stroke: Stroke, offset_s: float = 0.0) -> float:
        loop = asyncio.get_running_loop()
        f = Follow(stroke, float(offset_s), self.vehicle.sp.copy(), self.station)
        self.follows.append(f)
        self._current, self._t0 = f, loop.time() - offset_s
        end = self._t0 + float(stroke.duration_s)
        while loop.time() < end:
            if not self.vehicle.in_control:
                f.stopped_at = loop.time() - self._t0
                raise ArmStopped("companion lost control")
            await asyncio.sleep(0.02)
        self._current = None
        return float(stroke.duration_s)

    def freeze(self) -> float:
        f = self._current
        self._current = None
        if f is None:
            return 0.0
        if f.stopped_at is None:
            f.stopped_at = asyncio.get_running_loop().time() - self._t0
        return f.stopped_at

    async def wait_slider(self, timeout: float) -> bool:
        return True

    def slider_fault(self) -> None:
        return None

    def set_station(self, station: Station | None) -> None:
        self.station = station

    def set_brush(self, on: bool) -> None:
        self.brush = on and self.vehicle.in_control

    def set_context(self, ctx: ArmContext) -> None:
        self.contexts.append(ctx)

    def slider_enabled(self, on: bool) -> None:
        self.slider_on.append(on)

    def force_static(self, on: bool) -> None:
        self.forced_static.append(on)

    def release_contact(self, hold_force_n: float) -> float:
        self.releases.append((asyncio.get_running_loop().time(), hold_force_n))
        return self.release_s

    def lift_ready(self) -> bool:
        t = asyncio.get_running_loop().time()
        return not self.releases or t >= self.releases[-1][0] + self.release_s


def strokes_of(plan: Plan) -> list[Stroke]:
    """Every stroke of the plan's feasible panels in execution order."""
    return [st for pp in plan.ordered_panels() for st in pp.strokes]
