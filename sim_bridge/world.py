"""The simulated world: one clock, the vehicle, its sensors, the arm plant, the panels, the faults.

One loop owns time: :meth:`World.run` steps every part at the physics rate on the running event
loop's clock (``loop.time()``), so the lockstep loop of ``sim_bridge.clock`` runs it as fast as
the machine allows and the real-time loop at wall speed (or ``speedup`` times it). Tests that
need no event loop call :meth:`World.step` / :meth:`World.advance` directly. Per physics step the
order is: arm plant (servos, slider, brush contact: loads the vehicle), vehicle (controller,
rotors, rigid body, battery), sensors (GPS, EKF, IMU), then the step hooks.

The world's local frame is NED about ``origin`` (lat, lon, alt AMSL), which is also where the
vehicle boots (home, on the ground). Panels are simple rectangles: bottom-left corner (NED, m),
azimuth (the compass bearing the panel faces, rad), tilt (rad), width along the bottom edge and
length up the slope (m), with the panel frame F_S (``mission.frames.panel_surface_axes_ned``).
:meth:`World.from_mission` / :func:`panels_from_mission` take the panels of a loaded mission.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mission.airframe import Airframe, load_airframe
from mission.frames import panel_surface_axes_ned
from sim_bridge.arm_plant import ArmPlant
from sim_bridge.faults import FaultInjector
from sim_bridge.machine_error import MachineError, WetBrush
from sim_bridge.machine_error import machine_error as _machine_error
from sim_bridge.sensors import Sensors
from sim_bridge.vehicle import Hexacopter, Wind

__all__ = [
    "DEFAULT_ORIGIN",
    "Panel",
    "World",
    "panels_from_mission",
]

DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)
"""(lat deg, lon deg, alt m AMSL): the PX4/ArduPilot SITL default home (Zürich)."""


@dataclass(frozen=True)
class Panel:
    """A flat rectangular panel surface in the world's NED frame (SI).

    ``corner_ned``: bottom-left corner (origin of F_S), m. ``azimuth_rad``: bearing the panel
    faces (down-slope, clockwise from north). ``tilt_rad``: slope α_S. ``width_m`` along X_S
    (the bottom edge), ``length_m`` up the slope. ``max_depth_m``: how far below the surface a
    point still counts as pressing on it (beyond, it is under the panel, not touching it).
    """

    id: str
    corner_ned: tuple[float, float, float]
    azimuth_rad: float
    tilt_rad: float
    width_m: float
    length_m: float
    max_depth_m: float = 0.20
    _axes: tuple[tuple[float, ...], ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (self.width_m > 0 and self.length_m > 0):
            raise ValueError(f"panel {self.id}: width_m and length_m must be > 0, got "
                             f"{self.width_m!r}, {self.length_m!r}")
        if not 0 <= self.tilt_rad < math.pi / 2:
            raise ValueError(f"panel {self.id}: tilt_rad must be in [0, π/2), got "
                             f"{self.tilt_rad!r}")
        if len(self.corner_ned) != 3:
            raise ValueError(f"panel {self.id}: corner_ned needs 3 values, got "
                             f"{self.corner_ned!r}")
        object.__setattr__(self, "corner_ned", tuple(float(v) for v in self.corner_ned))
        # rows: X_S, up the slope, the outward surface normal (NED)
        ax = panel_surface_axes_ned(self.azimuth_rad, self.tilt_rad)
        object.__setattr__(self, "_axes", tuple(tuple(float(v) for v in row) for row in ax))

    @property
    def normal_ned(self) -> tuple[float, float, float]:
        """Unit normal of the surface (pointing away from the panel, upwards), NED."""
        return self._axes[2]  # type: ignore[return-value]

    @property
    def upslope_ned(self) -> tuple[float, float, float]:
        """Unit vector up the slope along the surface, NED."""
        return self._axes[1]  # type: ignore[return-value]

    def local(self, p_ned: Sequence[float]) -> tuple[float, float, float]:
        """(x along the bottom edge, y up the slope, height above the surface), m, of a point."""
        c = self.corner_ned
        d0, d1, d2 = p_ned[0] - c[0], p_ned[1] - c[1], p_ned[2] - c[2]
        X, U, N = self._axes
        return (d0 * X[0] + d1 * X[1] + d2 * X[2], d0 * U[0] + d1 * U[1] + d2 * U[2],
                d0 * N[0] + d1 * N[1] + d2 * N[2])

    def surface_point(self, x_m: float, y_m: float, height_m: float = 0.0) -> np.ndarray:
        """NED point (3,) at ``x_m`` along the bottom edge, ``y_m`` up the slope and
        ``height_m`` above the surface."""
        X, U, N = self._axes
        return np.array([self.corner_ned[k] + x_m * X[k] + y_m * U[k] + height_m * N[k]
                         for k in range(3)])


def panels_from_mission(mission: Any, world_origin: Sequence[float] | None = None,
                        mission_origin: Sequence[float] | None = None) -> list[Panel]:
    """The mission's panels (``Mission.panels``: ``id``, ``corner_ned_m``,
    ``azimuth_rad``, ``tilt_rad``, ``width_m``, ``length_m``, in mission-local NED) as world
    panels. With ``world_origin`` different from the mission's origin (``mission_origin``, AMSL;
    default ``mission.origin``) the corners are re-expressed about the world's origin
    (``mission.geodesy.mission_ned_to_autopilot_ned``)."""
    out = []
    m_origin = tuple(mission.origin) if mission_origin is None else tuple(mission_origin)
    for p in mission.panels:
        corner = np.asarray(p.corner_ned_m, dtype=float)
        if world_origin is not None and tuple(world_origin) != m_origin:
            from mission.geodesy import mission_ned_to_autopilot_ned

            corner = mission_ned_to_autopilot_ned(corner, m_origin, tuple(world_origin))
        out.append(Panel(id=str(p.id), corner_ned=tuple(float(v) for v in corner),
                         azimuth_rad=float(p.azimuth_rad), tilt_rad=float(p.tilt_rad),
                         width_m=float(p.width_m), length_m=float(p.length_m)))
    return out


class World:
    """Owns simulated time and every part of the plant.

    ``airframe``: an Airframe (default: the default preset). ``panels``: :class:`Panel` objects
    or mission panels (adapted by :func:`panels_from_mission`'s rules). ``gps_error_m``:
    horizontal RMS GPS error (m). ``wind``: a :class:`~sim_bridge.vehicle.Wind` or a mean wind
    (3 values, m/s NED); ``turbulence_m_s`` its turbulence std. ``seed``: every random process.
    ``physics_hz``: rate of the physics steps. ``ekf_delay_s``: boot to EKF position.
    ``q_a0``/``d_c0``: initial arm (rad) and counterweight (m). ``machine_error``: a
    :class:`~sim_bridge.machine_error.MachineError` (or its specs, e.g. ``["brush+60g"]``): the
    simulated machine is ``airframe`` with that error (``self.airframe``, the truth), while
    ``self.nominal_airframe`` stays what the companion is given.
    """

    def __init__(self, airframe: Airframe | None = None, panels: Iterable[Any] = (), *,
                 gps_error_m: float = 0.02, wind: Wind | Sequence[float] | None = None,
                 turbulence_m_s: float = 0.0, seed: int = 0, physics_hz: float = 400.0,
                 origin: Sequence[float] = DEFAULT_ORIGIN, ekf_delay_s: float = 3.0,
                 kinematics_hz: float = 50.0, q_a0: Sequence[float] | None = None,
                 d_c0: float | None = None, battery_soc: float = 1.0,
                 machine_error: MachineError | Sequence[str] | None = None) -> None:
        if not physics_hz > 0:
            raise ValueError(f"physics_hz must be > 0, got {physics_hz!r}")
        self.nominal_airframe = airframe if airframe is not None else load_airframe()
        err = (machine_error if isinstance(machine_error, MachineError)
               else _machine_error(machine_error))
        self.machine_error = err
        # the machine the physics flies: the model plus its error (applied here, once)
        self.airframe = err.apply(self.nominal_airframe)
        self.origin = (float(origin[0]), float(origin[1]), float(origin[2]))
        self.seed = int(seed)
        self.physics_hz = float(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.steps = 0
        self.t = 0.0
        if isinstance(wind, Wind):
            w = wind
        else:
            w = Wind(mean_ned=(0.0, 0.0, 0.0) if wind is None else wind,
                     turbulence_m_s=turbulence_m_s, seed=self.seed * 1000 + 1)
        self.vehicle = Hexacopter(self.airframe, wind=w, battery_soc=battery_soc)
        if err.body_cog_m != (0.0, 0.0):
            self.vehicle.set_body_cog((err.body_cog_m[0], 0.0, err.body_cog_m[1]))
        self.sensors = Sensors(self.vehicle, self.origin, gps_error_m=gps_error_m,
                               ekf_delay_s=ekf_delay_s, seed=self.seed * 1000 + 2)
        self.vehicle.nav = self.sensors.position_error_ned
        self.panels: list[Panel] = [self._adapt(p) for p in panels]
        self.arm = ArmPlant(self.airframe, vehicle=self.vehicle, panels=self.panels,
                            q_a0=q_a0, d_c0=d_c0, kinematics_hz=kinematics_hz)
        self.vehicle.retune()
        self.faults = FaultInjector(clock=lambda: self.t, vehicle=self.vehicle,
                                    sensors=self.sensors, arm=self.arm)
        self._hooks: list[Callable[[World], None]] = []
        self.wet_brush: WetBrush | None = None
        if err.wet_brush_g_per_s > 0:
            self.wet_brush = WetBrush(self.airframe, err.wet_brush_g_per_s, err.wet_brush_max_g)
            self.on_step(self.wet_brush)
        self.running = False
        self.late_steps_dropped = 0

    @classmethod
    def from_mission(cls, mission: Any, *, home_alt_amsl_m: float | None = None,
                     **kwargs: Any) -> World:
        """A world for a loaded mission: its airframe, its origin as home, its panels.

        ``home_alt_amsl_m``: the vehicle's home (the world origin) at this altitude AMSL
        instead of the mission origin's, so that home and mission can disagree as they do in
        the field (issue 15: a mission at 12 m AMSL, the autopilot's home at 584 m). The panels
        stay where the mission puts them: AMSL for ``altitude_ref: amsl``, relative to the
        world's home for ``altitude_ref: home``.
        """
        from mission.geodesy import origin_amsl

        kwargs.setdefault("origin", tuple(mission.origin))
        if home_alt_amsl_m is not None:
            lat, lon, _ = kwargs["origin"]
            kwargs["origin"] = (lat, lon, float(home_alt_amsl_m))
        world = cls(mission.airframe, (), **kwargs)
        ref = getattr(mission, "altitude_ref", "amsl")
        # a home-relative mission's heights hang from the home the vehicle boots at
        m_origin = origin_amsl(tuple(mission.origin), ref, world.origin[2])
        for p in panels_from_mission(mission, world.origin, m_origin):
            world.add_panel(p)
        return world

    @staticmethod
    def _adapt(p: Any) -> Panel:
        if isinstance(p, Panel):
            return p
        return Panel(id=str(p.id), corner_ned=tuple(float(v) for v in p.corner_ned_m),
                     azimuth_rad=float(p.azimuth_rad), tilt_rad=float(p.tilt_rad),
                     width_m=float(p.width_m), length_m=float(p.length_m))

    def add_panel(self, panel: Any) -> Panel:
        """Add a panel (a :class:`Panel` or a mission panel) to the world."""
        p = self._adapt(panel)
        self.panels.append(p)
        if self.arm.panels is not self.panels:
            self.arm.add_panel(p)
        return p

    def swap_battery(self, soc: float = 1.0) -> None:
        """The operator fits a fresh pack (state of charge ``soc``, 0..1): only on the ground
        with the motors stopped. Raises RuntimeError otherwise (nobody changes a pack in the
        air or with the props spinning). The energy drawn so far (``vehicle.battery.energy_j``)
        is kept: it is the flight's, not the pack's. The autopilot powered by the pack reboots
        with it: :meth:`sim_bridge.autopilot.SimAutopilot.swap_battery` does both."""
        if not 0.0 < soc <= 1.0:
            raise ValueError(f"swap_battery soc must be in (0, 1], got {soc!r}")
        st = self.vehicle.state
        if st.armed:
            raise RuntimeError("battery swap refused: the vehicle is armed (disarm first)")
        if not st.landed:
            raise RuntimeError("battery swap refused: the vehicle is in the air")
        self.vehicle.battery.set_soc(soc)

    def set_machine(self, af: Airframe) -> None:
        """The simulated machine's masses change in flight (the wet brush): the arm plant and
        the vehicle take ``af``'s masses from their next step."""
        self.airframe = af
        self.arm.set_airframe(af)
        self.vehicle.set_payload_mass(af.m_T)

    def on_step(self, hook: Callable[[World], None]) -> None:
        """Call ``hook(world)`` after every physics step (keep it cheap)."""
        self._hooks.append(hook)

    # ---- stepping --------------------------------------------------------------------------
    def step(self) -> None:
        """One physics step of ``dt`` (s): arm plant, vehicle, sensors, hooks."""
        self.steps += 1
        t = self.steps * self.dt
        dt = self.dt
        self.arm.step(t, dt)
        self.vehicle.step(dt)
        self.sensors.step(t, dt)
        self.t = t
        for h in self._hooks:
            h(self)

    def advance(self, seconds: float) -> None:
        """Step synchronously for ``seconds`` (s) of simulated time (no event loop needed)."""
        n = round(seconds * self.physics_hz)
        for _ in range(n):
            self.step()

    def step_due(self, now: float, max_burst: int, until: float | None = None) -> float:
        """Real-time pacing's one round: the steps due by world time ``now`` (s), at most
        ``max_burst`` of them (and none past ``until``). A lag beyond the burst is dropped, not
        run (counted in ``late_steps_dropped``); returns the seconds the caller's clock origin
        moves by for it (0 when nothing was dropped)."""
        n = 0
        while self.t + 0.5 * self.dt <= now and (until is None or self.t < until - 1e-9):
            self.step()
            n += 1
            if n >= max_burst:
                lag = int((now - self.t) * self.physics_hz)
                if lag > 0:
                    self.late_steps_dropped += lag
                    return lag * self.dt
                break
        return 0.0

    async def run(self, until: float | None = None, max_catchup_s: float = 0.25) -> None:
        """Step the physics on the running loop's clock until world time ``until`` (s) or
        cancellation. World time = loop time − loop time at start + the world time then. If the
        loop falls behind by more than ``max_catchup_s`` (real-time runs on a busy machine), the
        missed steps are dropped (counted in ``late_steps_dropped``) rather than run in a burst."""
        loop = asyncio.get_running_loop()
        t0 = loop.time() - self.t
        max_burst = max(1, int(max_catchup_s * self.physics_hz))
        # lockstep: steps up to the next foreign event run in one go (nothing else could run
        # between them), which saves an event-loop round trip per physics step
        quiet = getattr(loop, "quiet_until", None)
        if quiet is None:
            # real time: no pause mid-run to load the compiled vehicle kernel (up to seconds
            # the first time, which would drop steps); the plain one computes the same bits
            self.vehicle.keep_kernel()
        self.running = True
        try:
            while until is None or self.t < until - 1e-9:
                now = loop.time() - t0
                if quiet is not None:
                    horizon = min(quiet() - t0, now + max_catchup_s)
                    # a foreign event at time T sees the world stepped to T
                    while (self.t + self.dt <= horizon + 1e-9
                           and (until is None or self.t < until - 1e-9)):
                        self.step()
                    now = max(now, self.t)
                t0 += self.step_due(now, max_burst, until)
                await asyncio.sleep(max(0.0, t0 + self.t + self.dt - loop.time()))
        finally:
            self.running = False
