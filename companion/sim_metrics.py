"""The compensation metrics, measured on the simulated vehicle's truth.

Two numbers say whether the slider law helps, and both are defined here once, the same for
every law (``off``, ``static``, ``dynamic``):

* **pitch error** e_θ = θ − θ_t (rad): the body pitch minus the pitch the autopilot's position
  loop asks its attitude loop to hold (ArduCopter's lean-angle target). The absolute pitch is
  *not* an error: the position loop leans the vehicle on purpose to hold station against the
  brush's push and to move (a climb-off after a stroke swings the target by ±15°), and that lean
  is the same whatever the slider does.
* **motor imbalance** η = Σ x_i f_i / (R Σ f_i) (dimensionless, signed, + = front rotors push
  harder = nose-up torque): the front-rear thrust differential of the hexa-X rotors at x_i (m,
  F_B forward) with thrusts f_i (N), normalised by the arm length R and the total thrust, i.e.
  the rotors' pitch torque as a fraction of T·R. It is what an unbalanced payload moment costs
  once the attitude loop's integrator has taken it up. (The old (max − min)/mean of the PWM mixed
  in roll and yaw and could not tell nose-up from nose-down.)

* **composite moment shift** c = Σ x_i f_i / (m_T g) (m): the rotors' pitch moment about the
  rotor centre, averaged over 1 s (the rotors also carry the attitude loop's transient moments,
  which are no CoG), as the shift of the manipulator system's CoG that would need it. In steady
  hover it balances the weight moment of everything *and* the brush's contact moment, so it is
  the CoG shift that counts when the CoG is moved on purpose against the contact moment ((2c):
  there the model CoG of eq 1 is off by design while this is ~0). Reported as its max over the
  brushing and free windows in % of L_x* (``max_cog_shift_pct``); and over the lift-off
  (``max_lift_off_shift_pct``: retracting, from the press's release, companion/liftoff.py,
  to ``quiet_before_s`` after the brush left, which the free window leaves out).

Windows (per physics sample, from the plant's contact force and the companion's phase log):
*brushing* = the brush touches a panel (normal force > 0); *free* = near a panel (a panel in the
control log, not in transit) with no contact for ``quiet_before_s`` before and ``quiet_after_s``
after the sample, so the release transient of the autopilot's wound-up position integrators
after a stroke (a contact effect) is not counted as "no contact".

On real hardware the autopilot's own log (ATTITUDE_TARGET / RATE, RCOU) gives the same two
signals; the sim autopilot does not stream ATTITUDE_TARGET, so the simulator's truth is recorded
by :class:`TruthRecorder` (a ``world_hook`` of ``fly_mission``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.contracts import TRAVEL_PHASES, Phase, phase_values

__all__ = ["TruthRecorder", "compensation_metrics", "composite_shift", "motor_imbalance",
           "window_masks"]


class TruthRecorder:
    """World hook recording, every ``every`` physics steps: t (s), pitch and its target (rad),
    the six rotor thrusts (N) and the brush normal force (N). ``rotor_x`` (6,) m and the arm
    length ``arm_m`` (m) after the first sample.

    Every 2 steps (5 ms at the 400 Hz physics) by default: with the simulated autopilot's
    attitude target shaped (no 50 Hz chatter any more) every 1 and every 2 give the same
    figures (static law, bench --quick flight, seed 0: RMS pitch error brushing 0.3583 against
    0.3580 / 0.3586 on either phase of 2, free 0.2756 against 0.2743 / 0.2769; η and the CoG
    shifts within 0.1 %); every 8, the old default, moved the free pitch error by ±1.4 % with
    its phase (and before the shaping aliased it: 0.417° where every 1-4 gave 0.536°)."""

    def __init__(self, every: int = 2) -> None:
        self.every = int(every)
        self.rows: list[tuple[float, ...]] = []
        self.rotor_x: np.ndarray | None = None
        self.arm_m = math.nan
        self._n = 0

    def __call__(self, world: Any) -> None:
        world.on_step(self._step)

    def _step(self, w: Any) -> None:
        self._n += 1
        if self._n % self.every:
            return
        v = w.vehicle
        if self.rotor_x is None:
            self.rotor_x = np.array([p[0] for p in v.rotor_positions], dtype=float)
            self.arm_m = max(math.hypot(*p) for p in v.rotor_positions)
        R = v.rotation
        pitch = -math.asin(max(-1.0, min(1.0, R[6])))
        self.rows.append((w.t, pitch, v.att_target[1], *v.rotor_thrusts, w.arm.normal_force))

    def arrays(self) -> dict[str, np.ndarray]:
        """``t`` (N,), ``pitch`` (N,), ``pitch_target`` (N,), ``thrust`` (N, 6), ``force``."""
        a = np.asarray(self.rows, dtype=float).reshape(-1, 10)
        return {"t": a[:, 0], "pitch": a[:, 1], "pitch_target": a[:, 2],
                "thrust": a[:, 3:9], "force": a[:, 9]}


# ---- pure numpy ------------------------------------------------------------------------------
def motor_imbalance(thrust: np.ndarray, rotor_x: np.ndarray, arm_m: float) -> np.ndarray:
    """η = Σ x_i f_i / (R Σ f_i) (...): rotor thrusts ``thrust`` (..., n) N at body x positions
    ``rotor_x`` (n,) m (F_B, forward), arm length R = ``arm_m`` (m, centre to rotor): the
    front-rear differential as a fraction of T·R (see the module docstring). NaN where the
    rotors are off."""
    f = np.asarray(thrust, dtype=float)
    x = np.asarray(rotor_x, dtype=float)
    arm = float(arm_m)
    tot = f.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(tot > 1e-6, (f @ x) / (arm * tot), np.nan)


def composite_shift(t: np.ndarray, thrust: np.ndarray, rotor_x: np.ndarray, m_T: float,
                    window_s: float = 1.0) -> np.ndarray:
    """c = Σ x_i f_i / (m_T g) (m) of thrusts ``thrust`` (N, n) N at ``rotor_x`` (n,) m, as a
    centred moving average over ``window_s`` s of the samples at times ``t`` (s) (module
    docstring)."""
    t = np.asarray(t, dtype=float)
    c = np.asarray(thrust, dtype=float) @ np.asarray(rotor_x, dtype=float) / (m_T * 9.80665)
    if t.size < 2:
        return c
    dt = float(np.median(np.diff(t)))
    n = max(1, round(window_s / dt))
    k = np.ones(n) / n
    return np.convolve(c, k, mode="same")


def window_masks(t: np.ndarray, force: np.ndarray, near_panel: np.ndarray,
                 quiet_before_s: float = 3.0, quiet_after_s: float = 0.5
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(brushing, free) bool masks over samples at times ``t`` (N,) s with brush normal force
    ``force`` (N,) N and ``near_panel`` (N,) bool (see the module docstring)."""
    t = np.asarray(t, dtype=float)
    contact = np.asarray(force, dtype=float) > 0
    ct = t[contact]
    if ct.size == 0:
        return contact, np.asarray(near_panel, dtype=bool).copy()
    # time to the previous and to the next contact sample
    i = np.searchsorted(ct, t, side="right")
    prev = np.where(i > 0, t - ct[np.maximum(i - 1, 0)], np.inf)
    j = np.searchsorted(ct, t, side="left")
    nxt = np.where(j < ct.size, ct[np.minimum(j, ct.size - 1)] - t, np.inf)
    free = (np.asarray(near_panel, dtype=bool) & ~contact & (prev > quiet_before_s)
            & (nxt > quiet_after_s))
    return contact, free


def compensation_metrics(truth: dict[str, np.ndarray], rotor_x: np.ndarray, arm_m: float,
                         log_t: np.ndarray, log_panel: np.ndarray, log_phase: np.ndarray,
                         quiet_before_s: float = 3.0, quiet_after_s: float = 0.5,
                         m_T: float | None = None, lx_star_m: float | None = None
                         ) -> dict[str, float]:
    """RMS pitch error e_θ = θ − θ_t (deg) and RMS motor imbalance η while brushing and free,
    plus the mean η (signed) of each window and the sample counts; with ``m_T`` (kg) and
    ``lx_star_m`` (m) also ``max_cog_shift_pct``, the composite moment shift's max over both
    windows in % of L_x* (module docstring), and ``max_lift_off_shift_pct`` over the lift-off.
    ``truth`` from :meth:`TruthRecorder.arrays`; ``log_t``/``log_panel``/``log_phase`` the
    control log's time (s), panel and phase columns (same clock), which say when the vehicle is
    at a panel."""
    t = truth["t"]
    k = np.clip(np.searchsorted(log_t, t, side="right") - 1, 0, max(0, log_t.size - 1))
    in_log = (t >= log_t[0]) & (t <= log_t[-1]) if log_t.size else np.zeros(t.shape, bool)
    near = (in_log & (log_panel[k] != "")
            & ~np.isin(log_phase[k], phase_values(TRAVEL_PHASES)))
    brush, free = window_masks(t, truth["force"], near, quiet_before_s, quiet_after_s)
    e = np.degrees(truth["pitch"] - truth["pitch_target"])
    eta = motor_imbalance(truth["thrust"], rotor_x, arm_m)
    out: dict[str, float] = {}
    for name, m in (("brushing", brush), ("free", free)):
        ee, hh = e[m], eta[m]
        hh = hh[np.isfinite(hh)]
        out[f"rms_pitch_err_{name}_deg"] = _rms(ee)
        out[f"motor_imbalance_{name}_rms"] = _rms(hh)
        out[f"motor_imbalance_{name}_mean"] = float(hh.mean()) if hh.size else 0.0
        out[f"samples_{name}"] = float(m.sum())
    if m_T is not None and lx_star_m is not None:
        c_all = composite_shift(t, truth["thrust"], rotor_x, m_T)
        c = c_all[brush | free]
        c = c[np.isfinite(c)]
        out["max_cog_shift_pct"] = float(np.max(np.abs(c))) / lx_star_m * 100 if c.size else 0.0
        # the lift-off: retracting, from the release to quiet_before_s after the brush left
        # (the part of it the free window leaves out)
        ct = t[truth["force"] > 0]
        i = np.searchsorted(ct, t, side="right")
        since = np.where(i > 0, t - ct[np.maximum(i - 1, 0)], np.inf)
        lift = (near & (log_phase[k] == Phase.RETRACT.value) & (since <= quiet_before_s)
                & np.isfinite(c_all))
        out["max_lift_off_shift_pct"] = (float(np.max(np.abs(c_all[lift]))) / lx_star_m * 100
                                         if lift.any() else 0.0)
    return out


def _rms(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else 0.0
