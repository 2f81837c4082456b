"""The paper's test bench (section VI) in hook mode: the machine hangs from a hook, free to pitch.

Rotors off, the platform (the ``paper-bench`` airframe: Table 2) hangs on a pivot and pitches;
the arm's servos move the joints from q_a = (105, 115)° (servo angles) to the final angles of
Table 3 at equal joint speeds; the counterweight starts at d_c = 7.5 cm and is driven through a
slider motion controller and the DC-motor model of section IV-B; its set-point comes from a slider
law. Integrated with the reduced-order model (22)-(23) (:mod:`mission.dynamics`) by a fixed-step
RK4 at ``physics_hz`` (1 kHz by default), the motor current exactly over each step.

What the bench measures is the paper's: the IMU pitch θ[k] (with sensor noise), the error
e_θ[k] = θ[k] − θ_0 (θ_0 the mean reading before the motion starts), its steady-state value
e_ss = e[N], mean and variance; and the CoG trajectory p̄(t) of (1) normalised by L_x*, L_z*
(MODEL-NOTES 14), beside the same trajectory without the slider system (Fig. 19-21).

The four conditions of section VI-B:

* ``off-uncompensated``: brush off, the slider never moves (its motor stays off);
* ``off-compensated``: brush off, the slider follows the law. **The paper does not say when the
  slider moves in this condition** (only that it is the brush-off run "with CoG compensation").
  The default runs it during the joint motion (``BenchConfig.off_compensated_slider =
  "during"``) because that is what the paper's numbers support: "the error is minimized when the
  brush is off" — Off-Compensated has the smallest steady-state error of all four conditions —
  and a slider that started only after the motion would still be travelling when the steady
  state is read (it would show On-After's offset). ``"after"`` is available to show that;
* ``on-during``: brush on, the slider follows the law during the motion;
* ``on-after``: brush on, the slider stays still until the joint motion is complete and starts
  ``after_delay_s`` later ("the CoG compensation is done shortly after the joint motion is
  complete"); the brush spins from the start, so its disturbance acts on the uncompensated bench
  during the motion.

**The steady-state window.** Every condition of a scenario is recorded for the same time: from
the start of the joint motion to ``settle_s`` (6 s) after its end; e_ss = e[N] is the last
sample, the mean and variance are over all N samples (section VI-B's definitions). 6 s is when
the recommended mode has settled in every scenario: the On-During slider finishes the travel the
law asks at most 5.1 s after the motion (scenario II, 24 cm against a 13 s motion at 13 mm/s; in
I, III and IV it arrives with the arm), plus the PID's last millimetre. The On-After slider starts
its whole 11-30 cm travel only 0.5 s after the motion and needs 8.7-23 s more, so at e[N] it is
still on its way and On-After
shows the offset the paper reports ("On-After results in some offset in the same metrics, as well
as higher variance"), while On-During does not. A longer window hides the offset (at +20 s only
scenario IV's On-After has not arrived): the paper gives neither its record length nor its joint
speed.

The law and the slider controller are passed in (the CLI wires :mod:`companion.control`); this
module depends on :mod:`mission` only (DESIGN.md's dependency rule).

Choices the paper leaves open, made here and stated (docs/model-notes.md has the evidence):
the hook is above the CoG reference of the airframe's static law (``paper-bench``: the CoG of the
initial pose, so the bench starts level, "initial equilibrium configuration") at the height
``af.bench.hook_below_cog_m`` (``paper-bench``: 0.35 m above the hexacopter centre, 0.43 m above
the CoG, which gives the paper's 1°-3° uncompensated tilts); the joint speed is 1°/s, slow
enough for the 13.4 mm/s slider to carry the 100 g counterweight's travel in most scenarios
(DESIGN.md: the slider is slow); the spinning brush adds a small steady drag-reaction torque and
an imbalance vibration about the pitch axis (its axis is across the arm plane), which the static
law does not know about (the paper: "the slider was positioned without accounting for the
disturbance caused by the brush").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from mission import cog
from mission.airframe import Airframe
from mission.dynamics import (
    ReducedModel,
    accelerations_scalar,
    arm_terms,
    equilibrium_pitch,
    gravity_torque,
    motor_current_step,
)
from mission.errors import PanelsweepError
from mission.kinematics import servo_to_link

__all__ = [
    "CONDITIONS",
    "INITIAL_SERVO_DEG",
    "L_X_STAR",
    "L_Z_STAR",
    "PAPER",
    "SCENARIOS",
    "BenchConfig",
    "BenchResult",
    "Condition",
    "SetpointLaw",
    "SlideController",
    "bench_model",
    "bench_pivot",
    "joint_profile",
    "run_hook_bench",
]

INITIAL_SERVO_DEG = (105.0, 115.0)
"""Initial servo angles of every scenario (section VI-A), degrees."""

SCENARIOS: dict[str, tuple[float, float]] = {
    "I": (109.0, 96.0), "II": (118.0, 117.0), "III": (123.0, 96.0), "IV": (139.0, 96.0)}
"""Final servo angles q_a,f of Table 3, degrees."""

L_X_STAR = 0.5848
"""L_x* = −R1 cφ1 + L1 + L3, m (section VI-B; MODEL-NOTES 14: 58.48 cm)."""
L_Z_STAR = 0.5921
"""L_z* = −R1 sφ1 + L1 + L3, m (MODEL-NOTES 14: 59.21 cm)."""

PAPER = {
    "d_c_ss_cm": {"I": 13.00, "II": 17.50, "III": 18.60, "IV": 21.50},  # Table 3
    "p_n_cm": {"I": (41.17, -12.13), "II": (47.83, 0.79), "III": (54.86, -20.01),
               "IV": (56.33, -24.83)},  # Table 3 (x, -z); rows I, II: x misprinted
    "max_cog_shift_pct_compensated": 2.05,   # section VI-B, On-During, with the slider
    "max_cog_shift_pct_no_slider": 6.84,     # section VI-B, simulated without the slider
    "mean_final_cog_x_pct_compensated": 3.93,  # Fig. 21
    "mean_final_cog_x_pct_no_slider": 38.5,    # Fig. 21
    "tilt_reduction_deg": (1.0, 3.0),          # abstract / section VI-B: 1°-3°
}
"""Numbers the paper prints for the bench (the e_θ statistics are only plotted, Fig. 14)."""


@dataclass(frozen=True)
class Condition:
    """One of the four conditions of section VI-B: brush on/off and when the slider runs."""

    name: str
    brush_on: bool
    slider: str  # "never" | "during" | "after"


CONDITIONS: dict[str, Condition] = {
    "off-uncompensated": Condition("off-uncompensated", False, "never"),
    # when this slider moves is BenchConfig.off_compensated_slider (the paper does not say)
    "off-compensated": Condition("off-compensated", False, "during"),
    "on-during": Condition("on-during", True, "during"),
    "on-after": Condition("on-after", True, "after"),
}


class SetpointLaw(Protocol):
    """A slider law: ``setpoint(q_a rad, pitch rad, pitch_rate rad/s, t s) -> d_c m``."""

    def setpoint(self, q_a: np.ndarray, pitch: float = 0.0, pitch_rate: float = 0.0,
                 t: float = 0.0) -> float:
        """Slider set-point d_c (m) for joint angles q_a (2,) rad, pitch rad, pitch rate rad/s
        at time t s."""
        ...


class SlideController(Protocol):
    """A slider motion controller at a fixed period ``dt``: set-point and encoder position in,
    duty in [-1, 1] out (section V)."""

    dt: float

    def update(self, setpoint_m: float, position_m: float, *, at_start: bool = False,
               at_end: bool = False) -> float:
        """Duty in [-1, 1] for one period: set-point and measured position d_c in m, the limit
        switches pressed or not."""
        ...


@dataclass(frozen=True)
class BenchConfig:
    """Settings of the bench run (SI unless the name says otherwise; reasons in the comments)."""

    joint_speed_deg_s: float = 1.0      # equal for both joints (section VI-A); see module doc
    joint_accel_deg_s2: float | None = None  # None: the airframe's servo.max_accel_deg_s2
    physics_hz: float = 1000.0
    imu_hz: float = 100.0               # BNO055 fusion output rate
    imu_noise_deg: float = 0.05         # BNO055 fused-pitch noise, 1σ
    imu_rate_noise_deg_s: float = 0.3   # gyro noise after the fusion filter, 1σ
    pre_roll_s: float = 1.0             # still, brush off: θ_0 is the mean reading here
    settle_s: float = 6.0               # steady-state window after the motion (module doc)
    after_delay_s: float = 0.5          # On-After: "shortly after the joint motion is complete"
    off_compensated_slider: str = "during"  # the paper does not say: see the module doc
    brush_torque_nm: float = 0.005      # steady drag reaction of the spinning brush in air
    brush_vibration_nm: float = 0.02    # imbalance torque amplitude at the spin frequency
    brush_spin_hz: float = 5.0          # 300 rpm spin brush
    brush_spinup_s: float = 0.3
    hook_x_m: float | None = None       # pivot x in F_B; None: above the initial CoG
    coupling_inertia_kgm2: float | None = None  # None: the paper's I_py in (22) too (dynamics)
    seed: int = 0
    duration_s: float | None = None     # None: motion + slider travel + settle (per scenario)

    def validate(self) -> None:
        """Raise :class:`PanelsweepError` naming the bad field."""
        for nm in ("joint_speed_deg_s", "physics_hz", "imu_hz"):
            val = getattr(self, nm)
            if not (math.isfinite(val) and val > 0):
                raise PanelsweepError(f"bench config: {nm} = {val!r}: must be > 0")
        for nm in ("imu_noise_deg", "imu_rate_noise_deg_s", "pre_roll_s", "settle_s",
                   "after_delay_s", "brush_torque_nm", "brush_vibration_nm"):
            val = getattr(self, nm)
            if not (math.isfinite(val) and val >= 0):
                raise PanelsweepError(f"bench config: {nm} = {val!r}: must be >= 0")
        if self.off_compensated_slider not in ("during", "after"):
            raise PanelsweepError("bench config: off_compensated_slider = "
                                  f"{self.off_compensated_slider!r}: must be 'during' or 'after'")
        ratio = self.physics_hz / self.imu_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise PanelsweepError(f"bench config: physics_hz / imu_hz = {ratio}: must be an "
                                  "integer (the control loop runs on the IMU samples)")


@dataclass
class BenchResult:
    """One bench run. Arrays are sampled at the IMU/control rate, t = 0 at the motion start."""

    scenario: str
    condition: str
    law: str
    t: np.ndarray              # s
    theta_meas: np.ndarray     # IMU pitch, rad
    theta_true: np.ndarray     # rad
    e: np.ndarray              # θ_meas − θ_0, rad
    theta_0: float             # rad
    d_c: np.ndarray            # m
    d_c_set: np.ndarray        # m (NaN while the slider is off)
    duty: np.ndarray           # [-1, 1]
    V_m: np.ndarray            # V
    q_a: np.ndarray            # (N, 2) link angles, rad
    cog_M: np.ndarray          # (N, 2) p̄ in F_M, m (eq 1)
    cog_no_slider: np.ndarray  # (N, 2) the same machine without rail and counterweight
    grav_torque: np.ndarray    # N·m about the hook (Fig. 22)
    motion_end_s: float
    pivot: tuple[float, float]
    extras: dict = field(default_factory=dict)

    def metrics(self) -> dict[str, float]:
        """The paper's e_θ statistics over the N samples from the motion start: e_ss = e[N]
        (deg), mean and variance of e_θ (deg, deg²; the paper writes θ, the same up to θ_0,
        which is level here), and the CoG numbers of section VI-B: shifts |p̄_x(t) − p̄_x(0)|
        and positions p̄ in F_M, in % of L_x*, L_z*, with and without the slider system."""
        e = np.degrees(self.e)
        px = self.cog_M[:, 0]
        px0 = self.cog_no_slider[:, 0]
        during = self.t <= self.motion_end_s
        return {
            "e_ss_deg": float(e[-1]),
            "e_ss_true_deg": float(np.degrees(self.theta_true[-1] - self.theta_true[0])),
            "mean_deg": float(e.mean()),
            "var_deg2": float(e.var()),
            "max_abs_e_deg": float(np.abs(e).max()),
            "max_cog_shift_pct": float(100 * np.abs(px - px[0]).max() / L_X_STAR),
            "max_cog_shift_during_motion_pct": float(
                100 * np.abs(px[during] - px[0]).max() / L_X_STAR),
            "max_cog_shift_no_slider_pct": float(100 * np.abs(px0 - px0[0]).max() / L_X_STAR),
            "mean_cog_x_pct": float(100 * px.mean() / L_X_STAR),
            "final_cog_x_pct": float(100 * px[-1] / L_X_STAR),
            "final_cog_z_pct": float(100 * self.cog_M[-1, 1] / L_Z_STAR),
            "final_cog_x_no_slider_pct": float(100 * px0[-1] / L_X_STAR),
            "d_c_ss_cm": float(100 * self.d_c[-1]),
            "motion_end_s": float(self.motion_end_s),
            "duration_s": float(self.t[-1]),
            "steady_state_after_motion_s": float(self.t[-1] - self.motion_end_s),
        }


# --------------------------------------------------------------------------------------------
# set-up helpers the CLI needs to build the laws for the bench
# --------------------------------------------------------------------------------------------
def bench_pivot(af: Airframe, config: BenchConfig | None = None) -> tuple[float, float]:
    """The hook in F_B (x, z down) relative to the hexacopter centre, m: above the CoG reference
    of the airframe's static law (:func:`mission.cog.cog_reference`; ``paper-bench``: the CoG of
    the initial pose) or at ``config.hook_x_m``, at the height ``af.bench.hook_below_cog_m``."""
    config = config or BenchConfig()
    if config.hook_x_m is not None:
        x = float(config.hook_x_m)
    else:
        x = cog.cog_reference(af) - float(cog.hexacopter_centre(af)[0])
    return x, float(af.bench.hook_below_cog_m)


def bench_model(af: Airframe, config: BenchConfig | None = None) -> ReducedModel:
    """The reduced-order model (22)-(23) of the hanging bench (structure inertia and pivot
    damping from ``af.bench``)."""
    config = config or BenchConfig()
    return ReducedModel.from_airframe(af, pivot=bench_pivot(af, config),
                                      fixed_inertia=af.bench.J_yy_kgm2,
                                      pivot_damping=af.bench.pivot_damping_nms,
                                      coupling_inertia=config.coupling_inertia_kgm2)


def joint_profile(q0: np.ndarray, q1: np.ndarray, t: np.ndarray, speed: float,
                  accel: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Both joints from ``q0`` to ``q1`` (rad, (2,)) at the same cruise ``speed`` (rad/s) with
    trapezoidal ramps of ``accel`` (rad/s²), both starting at t = 0. Returns (q, q̇, q̈) at the
    times ``t`` (s, (N,)) as (N, 2) arrays and the end of the motion (s)."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    t = np.asarray(t, float)[:, None]
    dist = np.abs(q1 - q0)
    sgn = np.sign(q1 - q0)
    w = np.where(dist >= speed ** 2 / accel, speed, np.sqrt(dist * accel))  # triangular if short
    ta = w / accel
    T = np.where(dist > 0, dist / np.where(w > 0, w, 1.0) + ta, 0.0)
    tc = np.clip(t, 0.0, T)
    acc_phase = tc < ta
    dec_phase = tc > T - ta
    s = np.where(acc_phase, 0.5 * accel * tc ** 2,
                 np.where(dec_phase, dist - 0.5 * accel * (T - tc) ** 2, w * (tc - 0.5 * ta)))
    sd = np.where(acc_phase, accel * tc, np.where(dec_phase, accel * (T - tc), w))
    sdd = np.where(acc_phase, accel, np.where(dec_phase, -accel, 0.0))
    moving = (t > 0) & (t < T)
    sd, sdd = np.where(moving, sd, 0.0), np.where(moving, sdd, 0.0)
    s = np.where(dist > 0, s, 0.0)
    return q0 + sgn * s, sgn * sd, sgn * sdd, float(T.max())


# --------------------------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------------------------
def run_hook_bench(af: Airframe, scenario: str, condition: str, law: SetpointLaw | None,
                   controller: SlideController | None, config: BenchConfig | None = None, *,
                   law_name: str = "", progress: Callable[[float], None] | None = None
                   ) -> BenchResult:
    """Run one scenario (I-IV) under one condition (:data:`CONDITIONS`) on the hook bench.

    ``law`` gives the slider set-point, ``controller`` turns it into a motor duty at its own
    fixed period (a multiple of the physics step); both may be ``None`` for
    ``off-uncompensated``. ``progress`` is called with the fraction done.
    """
    config = config or BenchConfig()
    config.validate()
    if scenario not in SCENARIOS:
        raise PanelsweepError(f"--scenario = {scenario!r}: unknown (choose from "
                              f"{', '.join(SCENARIOS)})")
    if condition not in CONDITIONS:
        raise PanelsweepError(f"--condition = {condition!r}: unknown (choose from "
                              f"{', '.join(CONDITIONS)})")
    cond = CONDITIONS[condition]
    if cond.slider != "never" and (law is None or controller is None):
        raise PanelsweepError(f"condition {condition!r} needs a slider law and a controller")
    rng = np.random.default_rng(config.seed)
    model = bench_model(af, config)
    dt = 1.0 / config.physics_hz
    n_ctrl = round(config.physics_hz / config.imu_hz)
    if controller is not None:
        ratio = controller.dt * config.physics_hz
        if abs(ratio - n_ctrl) > 1e-6:
            raise PanelsweepError(f"slider controller period {controller.dt} s must equal the "
                                  f"IMU period {1 / config.imu_hz} s")

    q0 = servo_to_link(np.radians(INITIAL_SERVO_DEG))
    q1 = servo_to_link(np.radians(SCENARIOS[scenario]))
    speed = math.radians(config.joint_speed_deg_s)
    accel = math.radians(config.joint_accel_deg_s2 if config.joint_accel_deg_s2 is not None
                         else af.servo.max_accel_deg_s2)
    _, _, _, t_motion = joint_profile(q0, q1, np.zeros(1), speed, accel)
    d0 = float(af.slider.d_c_initial_m)
    target = float(cog.static_law(af, q1))        # the airframe's reference (cog_reference)
    # the same record for every condition: the steady state is read settle_s after the motion
    duration = (config.duration_s if config.duration_s is not None
                else t_motion + config.settle_s)
    n_pre = round(config.pre_roll_s * config.physics_hz / n_ctrl) * n_ctrl
    n_run = round(duration * config.physics_hz / n_ctrl) * n_ctrl
    n = n_pre + n_run

    # The arm follows a prescribed q_a(t), so its terms of (22) are computed once on the grid
    # of RK4 stage times (every half step), vectorised.
    t_half = (np.arange(2 * n + 1) - 2 * n_pre) * (dt / 2)
    qh, qdh, qddh, _ = joint_profile(q0, q1, t_half, speed, accel)
    arm = arm_terms(af, qh, qdh, qddh, pivot=model.pivot)
    Mx, Mz, S2, Q1, Q2 = (a.tolist() for a in (arm.Mx, arm.Mz, arm.S2, arm.Q1, arm.Q2))

    # initial state: hanging at rest in equilibrium
    th = float(equilibrium_pitch(model, arm_terms(af, q0, pivot=model.pivot), d0))
    thd, d, dd, i_m = 0.0, d0, 0.0, 0.0
    res_m = af.slider.metres_per_count
    d_lo, d_hi = model.d_min, model.d_max
    brush_w = 2 * math.pi * config.brush_spin_hz
    brush_phase = rng.uniform(0, 2 * math.pi)
    sig_th = math.radians(config.imu_noise_deg)
    sig_rate = math.radians(config.imu_rate_noise_deg_s)
    when = config.off_compensated_slider if condition == "off-compensated" else cond.slider
    t_slider_on = {"never": math.inf, "during": 0.0,
                   "after": t_motion + config.after_delay_s}[when]

    # the brush torque on the pitch axis is a known function of time: on the half-step grid too
    if cond.brush_on:
        tp = np.maximum(t_half, 0.0)
        spin = (1.0 - np.exp(-tp / config.brush_spinup_s) if config.brush_spinup_s > 0
                else np.ones_like(tp))
        tb = np.where(t_half >= 0, spin * (config.brush_torque_nm + config.brush_vibration_nm
                                           * np.sin(brush_w * tp + brush_phase)), 0.0)
    else:
        tb = np.zeros_like(t_half)
    TB = tb.tolist()

    n_samples = n // n_ctrl
    out = {k: np.empty(n_samples) for k in ("t", "th_m", "th", "d", "dset", "duty", "V")}
    duty, d_set = 0.0, math.nan
    accel_fn = accelerations_scalar
    for k in range(n):
        t = (k - n_pre) * dt
        if k % n_ctrl == 0:  # sensors, law and slider controller at the IMU rate
            j = k // n_ctrl
            th_m = th + rng.normal(0.0, sig_th)
            rate_m = thd + rng.normal(0.0, sig_rate)
            if t >= t_slider_on:
                counts = round((d - d_lo) / res_m)  # encoder zeroed at the start switch
                pos = d_lo + counts * res_m
                q_now = np.array([qh[2 * k, 0], qh[2 * k, 1]])
                d_set = float(law.setpoint(q_now, th_m, rate_m, t))
                duty = float(controller.update(d_set, pos, at_start=d <= d_lo + 1e-4,
                                               at_end=d >= d_hi - 1e-4))
            else:
                duty, d_set = 0.0, math.nan
            out["t"][j], out["th_m"][j], out["th"][j] = t, th_m, th
            out["d"][j], out["dset"][j], out["duty"][j] = d, d_set, duty
            out["V"][j] = duty * model.V_supply
            if progress is not None and j % 500 == 0:
                progress(k / n)
        V = duty * model.V_supply
        i_m = motor_current_step(model, i_m, V, dd, dt)
        tau_m = model.K_t * i_m
        h0, h1, h2 = 2 * k, 2 * k + 1, 2 * k + 2
        tb0, tb1, tb2 = TB[h0], TB[h1], TB[h2]
        a1, b1 = accel_fn(model, Mx[h0], Mz[h0], S2[h0], Q1[h0], Q2[h0], th, thd, d, dd,
                          tau_m, tb0)
        a2, b2 = accel_fn(model, Mx[h1], Mz[h1], S2[h1], Q1[h1], Q2[h1], th + 0.5 * dt * thd,
                          thd + 0.5 * dt * a1, d + 0.5 * dt * dd, dd + 0.5 * dt * b1, tau_m, tb1)
        a3, b3 = accel_fn(model, Mx[h1], Mz[h1], S2[h1], Q1[h1], Q2[h1],
                          th + 0.5 * dt * (thd + 0.5 * dt * a1), thd + 0.5 * dt * a2,
                          d + 0.5 * dt * (dd + 0.5 * dt * b1), dd + 0.5 * dt * b2, tau_m, tb1)
        a4, b4 = accel_fn(model, Mx[h2], Mz[h2], S2[h2], Q1[h2], Q2[h2],
                          th + dt * (thd + 0.5 * dt * a2), thd + dt * a3,
                          d + dt * (dd + 0.5 * dt * b2), dd + dt * b3, tau_m, tb2)
        th += dt * (thd + dt * (a1 + a2 + a3) / 6.0)
        thd += dt * (a1 + 2 * a2 + 2 * a3 + a4) / 6.0
        d += dt * (dd + dt * (b1 + b2 + b3) / 6.0)
        dd += dt * (b1 + 2 * b2 + 2 * b3 + b4) / 6.0
        if d <= d_lo:  # hard stops at the rail ends (inelastic)
            d, dd = d_lo, max(dd, 0.0)
        elif d >= d_hi:
            d, dd = d_hi, min(dd, 0.0)
    if progress is not None:
        progress(1.0)

    keep = out["t"] >= -1e-12
    pre = ~keep
    theta_0 = float(out["th_m"][pre].mean()) if pre.any() else float(out["th_m"][0])
    ts = out["t"][keep]
    idx = np.nonzero(keep)[0] * n_ctrl * 2
    q_s = qh[idx]
    d_s = out["d"][keep]
    cog_M = cog.system_cog(af, q_s, d_s)
    cog_ns = cog.system_cog(af, q_s, 0.0, compensator=False)
    arm_s = replace(arm, Mx=arm.Mx[idx], Mz=arm.Mz[idx], S2=arm.S2[idx], Q1=arm.Q1[idx],
                    Q2=arm.Q2[idx])
    return BenchResult(
        scenario=scenario, condition=condition, law=law_name if cond.slider != "never" else "off",
        t=ts, theta_meas=out["th_m"][keep], theta_true=out["th"][keep],
        e=out["th_m"][keep] - theta_0, theta_0=theta_0, d_c=d_s, d_c_set=out["dset"][keep],
        duty=out["duty"][keep], V_m=out["V"][keep], q_a=q_s, cog_M=cog_M, cog_no_slider=cog_ns,
        grav_torque=gravity_torque(model, arm_s, out["th"][keep], d_s),
        motion_end_s=t_motion, pivot=model.pivot,
        extras={"static_target_m": target, "config": config, "slider_runs": when})
