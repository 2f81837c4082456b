"""The airframe: every physical parameter of the machine, loaded from one TOML file.

Table 2 of the paper gives the bench machine; what the paper leaves out (MODEL-NOTES.md, "What the
paper leaves out") is chosen for the parts section II names and written, with its reasoning, beside
each value in the preset files ``mission/presets/*.toml``. Keys carry their unit as a suffix
(``_m``, ``_kg``, ``_deg``, ...); the model converts to SI radians once, in the properties below.

Two presets ship: ``paper-bench`` (Table 2 exactly, the machine of the paper's experiment) and
``f550`` (the flying build, the 0.5 kg flight battery as counterweight as in section II-F; the
default).

Frame F_M (MODEL-NOTES.md): origin at the manipulator-base CoG, x forward (towards the brush, away
from the slider), z down, angles measured from +x towards +z.
"""

from __future__ import annotations

import math
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mission.errors import AirframeError
from mission.tomlfile import read_preset_or_file, validation_problems

__all__ = [
    "DEFAULT_AIRFRAME",
    "MAX_FLIGHT_MASS_KG",
    "MIN_THRUST_TO_WEIGHT",
    "PRESETS",
    "Airframe",
    "load_airframe",
    "preset_path",
]

DEFAULT_AIRFRAME = "f550"
PRESETS = ("paper-bench", "f550")

# Every number of an airframe file has a physical range (issue 13): a value outside it is a typo
# or an attack, and several set array sizes or reach the simulator's integrator. The ranges are
# wide enough for any lightweight aerial manipulator of this kind (a multirotor below the 25 kg
# class limit, an arm of a few links under a metre) and are stated in examples/README.md.
MAX_FLIGHT_MASS_KG = 25.0
"""Heaviest hexacopter plus manipulator the model accepts, kg (the 25 kg class limit)."""

MIN_THRUST_TO_WEIGHT = 1.5
"""Least total rotor thrust over flight weight: below 1.5 a multirotor has too little margin to
hold attitude against a gust with the arm out (ArduCopter's tuning guide aims at hover throttle
near 50 %, i.e. about 2); an airframe under it is refused, it would sit in take-off."""

G = 9.80665

Kg = Annotated[float, Field(gt=0, le=5)]            # one component's mass
Len = Annotated[float, Field(gt=0, le=2)]           # a link, arm, rail length, m
Off = Annotated[float, Field(ge=-2, le=2)]          # a signed offset in F_M / F_B, m
Deg = Annotated[float, Field(ge=-360, le=360)]      # an angle in the file, deg
Inertia = Annotated[float, Field(gt=0, le=10)]      # kg m^2
Frac = Annotated[float, Field(ge=0, le=2)]          # friction coefficients
Stiff = Annotated[float, Field(gt=0, le=1e7)]       # belt segment stiffness, N/m
Pulse = Annotated[float, Field(ge=100, le=3000)]    # servo pulse width, us


class _Section(BaseModel):
    # TOML has inf and nan: no airframe number means anything non-finite
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Base(_Section):
    """Manipulator base, joints and its mounting under the hexacopter (Table 2)."""

    m_M_kg: Kg = Field(description="manipulator base mass, Table 2")
    m_M1_kg: Kg = Field(description="joint-1 servo mass (at joint 1), Table 2")
    m_M2_kg: Kg = Field(description="joint-2 servo mass (at joint 2), Table 2")
    x_M_m: Off = Field(
        description="x of the hexacopter centre in F_M (p_B^M,x; Table 2 x_M = -50 mm)")
    h_M_m: Off = Field(description="z (down) of p_M^B: base below the hexacopter CoG")
    R1_m: Len = Field(description="distance base CoG -> joint 1, Table 2")
    R2_m: Len = Field(description="distance base CoG -> joint 2, Table 2")
    phi1_deg: Deg = Field(description="angle base CoG -> joint 1 in F_M, Table 2")
    phi2_deg: Deg = Field(description="angle base CoG -> joint 2 in F_M, Table 2")
    h1_m: Len = Field(description="joint 1 to the lowest hexacopter point, Table 2, eq 3")
    h2_m: Len = Field(description="joint 2 to the lowest hexacopter point, Table 2, eq 3")


class Arm(_Section):
    """The five-bar links (Table 2)."""

    L1_m: Len
    L2_m: Len
    L3_m: Len
    L4_m: Len
    m1_kg: Kg
    m2_kg: Kg
    m3_kg: Kg
    m4_kg: Kg


class Brush(_Section):
    """Brush, rigid on link 4 (MODEL-NOTES.md: psi_n = q4 + alpha_n)."""

    m_n_kg: Kg = Field(description="brush mass with its motor, Table 2")
    d_n_m: Annotated[float, Field(gt=0, le=0.5)] = Field(
        description="brush length, fitted to Table 3 (MODEL-NOTES.md)")
    alpha_n_deg: Deg = Field(description="brush offset from link 4, fitted to Table 3")
    width_m: Annotated[float, Field(gt=0, le=0.5)] = Field(
        description="brush width W_b across the arm plane (default for missions)")
    motor_power_w: Annotated[float, Field(ge=0, le=500)] = Field(
        description="spinning-brush motor power at full duty")
    contact_friction: Frac = Field(description="brush-panel Coulomb friction coefficient")
    contact_force_n: Annotated[float, Field(ge=0, le=50)] = Field(
        description="nominal brush normal force on the panel")
    contact_stiffness_n_m: Annotated[float, Field(gt=0, le=1e5)] = Field(
        description="bristle stiffness normal to the panel")
    mount_travel_m: Annotated[float, Field(ge=0, le=0.5)] = Field(
        default=0.0, description="travel of the spring-loaded brush holder along the panel "
        "normal (0: the brush is rigid on link 4 and only the bristles give)")
    mount_preload_n: Annotated[float, Field(ge=0, le=50)] = Field(
        default=0.0, description="the holder spring's force at the start of its travel")
    mount_stiffness_n_m: Annotated[float, Field(ge=0, le=1e4)] = Field(
        default=0.0, description="the holder spring's rate over its travel")

    @model_validator(mode="after")
    def _mount(self) -> Brush:
        if self.mount_travel_m > 0 and self.mount_preload_n + self.mount_stiffness_n_m <= 0:
            raise ValueError("brush.mount_travel_m > 0 needs mount_preload_n or "
                             "mount_stiffness_n_m > 0 (a holder with no spring gives no force)")
        return self

    @property
    def compliant(self) -> bool:
        """True when the brush rides on a spring-loaded holder (``mount_travel_m`` > 0)."""
        return self.mount_travel_m > 0

    @property
    def nominal_press_m(self) -> float:
        """Penetration the companion flies the brush into the panel along its normal (m): with a
        holder, the bristles' preload deflection plus half the holder's travel (the force then
        changes least with a position error either way); rigid, half the bristle deflection at
        ``contact_force_n``."""
        if self.compliant:
            return self.mount_preload_n / self.contact_stiffness_n_m + self.mount_travel_m / 2
        return 0.5 * self.contact_force_n / self.contact_stiffness_n_m


class Slider(_Section):
    """Counterweight slider and its belt drive (Table 2, section II-F, section IV-B)."""

    m_s_kg: Kg = Field(description="slider rail, motor and pulleys (static), Table 2")
    m_c_kg: Kg = Field(description="moving counterweight mass")
    L_s_m: Len = Field(description="slider length, Table 2")
    L_c_m: Len = Field(description="counterweight length along the rail, Table 2")
    d_x_m: Off = Field(description="x offset of the slider start behind joint 1, eq 1")
    h_c_m: Off = Field(description="z (down) of the counterweight CoG below joint 1, eq 1")
    rail_cog_m: tuple[Off, Off] = Field(description="slider rail CoG (x, z) in F_M")
    d_c_initial_m: Annotated[float, Field(ge=0, le=2)] = Field(
        description="counterweight position at start (section VI)")
    r_p_m: Annotated[float, Field(gt=0, le=0.1)] = Field(description="pulley radius, section II-F")
    mu_f: Frac = Field(description="platform-rail friction coefficient, section II-F")
    stall_torque_nm: Annotated[float, Field(gt=0, le=100)] = Field(
        description="motor stall torque at the output, section II-F")
    no_load_speed_rpm: Annotated[float, Field(gt=0, le=20000)] = Field(
        description="motor no-load speed at the output, section II-F")
    supply_voltage_v: Annotated[float, Field(gt=0, le=60)] = Field(
        description="motor driver supply voltage")
    R_m_ohm: Annotated[float, Field(gt=0, le=1000)] = Field(description="motor armature resistance")
    L_m_h: Annotated[float, Field(gt=0, le=1)] = Field(description="motor armature inductance")
    gear_efficiency: Annotated[float, Field(gt=0, le=1)] = Field(
        description="gearbox efficiency, section II-F's conservative 50 %")
    I_p_kgm2: Annotated[float, Field(gt=0, le=1)] = Field(
        description="pulley inertia incl. the motor rotor reflected at output")
    I_p_body_kgm2: Annotated[float, Field(ge=0, le=1)] | None = Field(
        default=None, description="pulley inertia the body feels in the pitch coupling of (22): "
        "N·I_rotor + I_pulley behind an N:1 gearbox (default: I_p_kgm2, the paper's one I_py)")
    belt_stiffness_n_m: tuple[Stiff, Stiff, Stiff] = Field(description="belt segments k1, k2, k3")
    b_c_ns_m: Annotated[float, Field(ge=0, le=1000)] = Field(
        description="viscous damping of the counterweight on its rails")
    encoder_counts_per_rev: Annotated[int, Field(ge=1, le=1_000_000)] = Field(
        description="quadrature counts per output-shaft revolution")

    @property
    def K_e(self) -> float:
        """Back-emf constant at the output shaft, V·s/rad (no-load line of section II-F)."""
        return self.supply_voltage_v / (self.no_load_speed_rpm * 2 * math.pi / 60)

    @property
    def K_t(self) -> float:
        """Torque constant at the output shaft, N·m/A, so that stall = K_t V / R_m."""
        return self.stall_torque_nm * self.R_m_ohm / self.supply_voltage_v

    @property
    def d_c_min_m(self) -> float:
        """Lowest counterweight position, m (eq 4, corrected by MODEL-NOTES.md typo 2)."""
        return self.L_c_m / 2

    @property
    def d_c_max_m(self) -> float:
        """Highest counterweight position, m (eq 4)."""
        return self.L_s_m - self.L_c_m / 2

    @property
    def max_speed_m_s(self) -> float:
        """No-load slider speed r_p·ω0, m/s (about 13.4 mm/s for the paper's motor)."""
        return self.r_p_m * self.no_load_speed_rpm * 2 * math.pi / 60

    @property
    def metres_per_count(self) -> float:
        """Counterweight travel per encoder count, m."""
        return 2 * math.pi * self.r_p_m / self.encoder_counts_per_rev


class Servo(_Section):
    """The two joint servos (30 kg·cm class, section II-E) and the joint range (A1)."""

    q_r_deg: Annotated[float, Field(gt=0, le=360)] = Field(
        description="servo rotation range q_r, section III-B")
    q1_min_deg: Deg = Field(description="lowest link angle of joint 1 (q_01,min)")
    q2_min_deg: Deg = Field(description="lowest link angle of joint 2 (q_02,min)")
    stall_torque_nm: Annotated[float, Field(gt=0, le=100)] = Field(
        description="servo stall torque (30 kg·cm)")
    max_speed_deg_s: Annotated[float, Field(gt=0, le=3600)] = Field(
        description="servo speed under load")
    max_accel_deg_s2: Annotated[float, Field(gt=0, le=1e5)] = Field(
        description="acceleration the planner allows")
    pulse_min_us: Pulse = Field(description="pulse width at servo angle 0°")
    pulse_max_us: Pulse = Field(description="pulse width at servo angle q_r")
    power_w: Annotated[float, Field(ge=0, le=200)] = Field(
        description="electrical power per servo while holding under load")


class CogBounds(_Section):
    """Allowed horizontal CoG shift (A3, section III-B) and the point the static law (2) holds
    the CoG over (``mission.cog.cog_reference``)."""

    eps_lower_m: Annotated[float, Field(ge=-0.2, lt=0)]
    eps_upper_m: Annotated[float, Field(gt=0, le=0.2)]
    reference: Literal["x_M", "initial-pose"] = Field(
        default="x_M", description="CoG reference p̄_d of (2) and A3: x_M, the hexacopter centre "
        "(section III-B2, flight), or the CoG of reference_pose_servo_deg with the slider at "
        "slider.d_c_initial_m (section III-A: the unperturbed system at t = 0; the hook bench)")
    reference_pose_servo_deg: tuple[Deg, Deg] = Field(
        default=(105.0, 115.0), description="servo angles of the initial pose (section VI-A)")

    @model_validator(mode="after")
    def _ordered(self) -> CogBounds:
        if not self.eps_lower_m < self.eps_upper_m:
            raise ValueError(f"eps_lower_m ({self.eps_lower_m}) must be below eps_upper_m "
                             f"({self.eps_upper_m})")
        return self


class Hexacopter(_Section):
    """The carrier (F550 class) without the manipulator system of Table 2."""

    mass_kg: Annotated[float, Field(gt=0, le=MAX_FLIGHT_MASS_KG)] = Field(
        description="frame, motors, ESCs, electronics (and battery if not m_c)")
    Ixx_kgm2: Inertia
    Iyy_kgm2: Inertia
    Izz_kgm2: Inertia
    arm_length_m: Len = Field(description="centre to rotor axis")
    rotors: Annotated[int, Field(ge=4, le=12)] = 6
    max_thrust_per_rotor_n: Annotated[float, Field(gt=0, le=500)]
    yaw_moment_per_thrust_m: Annotated[float, Field(gt=0, le=1)] = Field(
        description="rotor drag torque / thrust")
    motor_time_constant_s: Annotated[float, Field(gt=0, le=1)]
    drag_coefficient_n_s_m: Annotated[float, Field(ge=0, le=100)] = Field(
        description="linear translational drag")
    hover_power_w_per_kg: Annotated[float, Field(gt=0, le=1000)] = Field(
        description="electrical hover power per kg of mass")


class Battery(_Section):
    """Flight battery (LiPo)."""

    cells: Annotated[int, Field(ge=1, le=14)]
    capacity_mah: Annotated[float, Field(gt=0, le=100_000)]
    cell_full_v: Annotated[float, Field(gt=0, le=5)]
    cell_empty_v: Annotated[float, Field(gt=0, le=5)]
    internal_resistance_ohm: Annotated[float, Field(ge=0, le=1)]


class Bench(_Section):
    """The hook test bench of section VI: the platform hangs free to pitch, rotors off."""

    J_yy_kgm2: Inertia = Field(
        description="pitch inertia of the fixed structure about the hook (moving parts added)")
    pivot_damping_nms: Annotated[float, Field(ge=0, le=100)] = Field(
        description="viscous damping of the hook pivot")
    hook_below_cog_m: Off = Field(description="z (down) of the hook pivot from F_B's origin")


class Airframe(_Section):
    """All parameters of one machine, SI in the properties (degrees only in the file)."""

    # printed in tables and plot titles: plain words only (no markup, no mathtext, no path)
    name: Annotated[str, Field(min_length=1, max_length=64,
                               pattern=r"^[A-Za-z0-9][A-Za-z0-9 ._+()-]*$")]
    description: Annotated[str, Field(max_length=1000)] = ""
    base: Base
    arm: Arm
    brush: Brush
    slider: Slider
    servo: Servo
    cog: CogBounds
    hexacopter: Hexacopter
    battery: Battery
    bench: Bench
    source: str = Field(default="", exclude=True)

    @model_validator(mode="after")
    def _consistent(self) -> Airframe:
        s = self.slider
        if not s.L_c_m < s.L_s_m:
            raise ValueError(f"slider.L_c_m ({s.L_c_m}) must be shorter than slider.L_s_m "
                             f"({s.L_s_m})")
        if not s.d_c_min_m <= s.d_c_initial_m <= s.d_c_max_m:
            raise ValueError(f"slider.d_c_initial_m ({s.d_c_initial_m}) must lie in "
                             f"[{s.d_c_min_m}, {s.d_c_max_m}] (eq 4)")
        if not self.servo.pulse_min_us < self.servo.pulse_max_us:
            raise ValueError("servo.pulse_min_us must be below servo.pulse_max_us")
        if not self.battery.cell_empty_v < self.battery.cell_full_v:
            raise ValueError("battery.cell_empty_v must be below battery.cell_full_v")
        m = self.total_flight_mass_kg
        if m > MAX_FLIGHT_MASS_KG:
            raise ValueError(f"hexacopter.mass_kg plus the manipulator is {m:.3g} kg, above "
                             f"{MAX_FLIGHT_MASS_KG:g} kg")
        h = self.hexacopter
        tw = h.rotors * h.max_thrust_per_rotor_n / (m * G)
        if tw < MIN_THRUST_TO_WEIGHT:
            raise ValueError(f"hexacopter.max_thrust_per_rotor_n = {h.max_thrust_per_rotor_n:g} N "
                             f"x {h.rotors} rotors lifts {tw:.2f} x the {m:.3g} kg flight weight, "
                             f"needs at least {MIN_THRUST_TO_WEIGHT:g} x")
        return self

    # ---- derived quantities (SI, radians) -------------------------------------------------
    @property
    def link_lengths(self) -> np.ndarray:
        """(L1, L2, L3, L4), m."""
        a = self.arm
        return np.array([a.L1_m, a.L2_m, a.L3_m, a.L4_m])

    @property
    def joint_positions(self) -> np.ndarray:
        """Joint 1 and 2 positions in F_M, shape (2, 2) rows (x, z), m: R_i (cos φ_i, sin φ_i)."""
        b = self.base
        phi = np.radians([b.phi1_deg, b.phi2_deg])
        R = np.array([b.R1_m, b.R2_m])
        return np.stack([R * np.cos(phi), R * np.sin(phi)], axis=1)

    @property
    def alpha_n(self) -> float:
        """Brush offset α_n, rad."""
        return math.radians(self.brush.alpha_n_deg)

    @property
    def q_min(self) -> np.ndarray:
        """Lowest link angles (q_01,min, q_02,min), rad (A1)."""
        return np.radians([self.servo.q1_min_deg, self.servo.q2_min_deg])

    @property
    def q_r(self) -> float:
        """Servo range q_r, rad (A1)."""
        return math.radians(self.servo.q_r_deg)

    @property
    def p_M_B(self) -> np.ndarray:
        """p_M^B: manipulator base in F_B as (x, z), m (z down).

        Table 2's x_M is the hexacopter centre's x in F_M (MODEL-NOTES.md), so p_M^B,x = -x_M;
        h_M is how far the base hangs below the hexacopter CoG."""
        return np.array([-self.base.x_M_m, self.base.h_M_m])

    @cached_property
    def m_T(self) -> float:
        """Total mass of the manipulator system of Table 2 (the set K), kg (1285.3 g)."""
        return (self.base.m_M_kg + self.base.m_M1_kg + self.base.m_M2_kg
                + self.arm.m1_kg + self.arm.m2_kg + self.arm.m3_kg + self.arm.m4_kg
                + self.brush.m_n_kg + self.slider.m_s_kg + self.slider.m_c_kg)

    @property
    def total_flight_mass_kg(self) -> float:
        """Hexacopter plus manipulator system, kg."""
        return self.hexacopter.mass_kg + self.m_T


def preset_path(name: str) -> Path:
    """Path of a shipped preset file by name (``paper-bench`` or ``f550``)."""
    return Path(str(resources.files("mission") / "presets" / f"{name}.toml"))


def load_airframe(name_or_path: str | Path | None = None) -> Airframe:
    """Load an airframe by preset name or TOML path; ``None`` gives the default preset.

    Raises :class:`AirframeError` naming the file, field, value and reason of every problem.
    """
    if name_or_path is None:
        name_or_path = DEFAULT_AIRFRAME
    path, data = read_preset_or_file(name_or_path, PRESETS, preset_path, AirframeError,
                                     "airframe")
    try:
        af = Airframe.model_validate({**data, "source": str(path)})
    except ValidationError as exc:
        raise AirframeError(validation_problems(str(path), exc)) from None
    return af
