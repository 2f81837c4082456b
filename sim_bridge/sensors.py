"""Sensors as the autopilot sees them: GPS with its error model, the EKF estimate and its
readiness after boot, and the IMU; implements ``SensorSuite``.

GPS error (per horizontal axis, m): a first-order Gauss-Markov bias (the slowly wandering
multipath/ionosphere error, correlation time ``bias_tau_s``) plus white noise, split so that the
total horizontal RMS error is ``gps_error_m`` (2 cm for RTK fixed, 2 m for plain GPS); vertical
errors are 1.5 times larger. The bias starts from its stationary distribution (seeded), so the
error is there from the first fix. A glitch adds a constant offset for a while.

EKF: the estimate is the truth plus the GPS bias, the GPS white noise low-passed with the EKF's
time constant and the glitch offset (the EKF follows a persistent glitch, as ArduPilot's does
after its innovation gate times out); it has an absolute position only ``ekf_delay_s`` after
boot with a 3-D fix (MAVLINK-NOTES: tens of seconds on a real Copter; default a few seconds).

IMU: attitude and rate with white noise (``att_noise_rad``, ``gyro_noise_rad_s``).

Random numbers come from one ``random.Random(seed)``, so runs are deterministic.
"""

from __future__ import annotations

import math
import random

import numpy as np

from mission.geodesy import ned_to_geodetic_point
from sim_bridge.contracts import GpsReading, VehicleState

__all__ = [
    "GPS_FIX_3D",
    "GPS_FIX_NONE",
    "GPS_FIX_RTK_FIXED",
    "GPS_FIX_RTK_FLOAT",
    "HDOP_BY_SATELLITES",
    "VDOP_OVER_HDOP",
    "Sensors",
    "fix_type_for_error",
]

#: HDOP with this many satellites in view (chosen: plausible open-sky values, below 1 with 20+
#: satellites; 1.21 is the RTK-fixed receiver of issue 15)
HDOP_BY_SATELLITES = {24: 0.62, 14: 1.21}
#: VDOP / HDOP (chosen: the vertical geometry is the weaker one, all satellites being above)
VDOP_OVER_HDOP = 1.6

# MAVLink GPS_FIX_TYPE
GPS_FIX_NONE = 1
GPS_FIX_3D = 3
GPS_FIX_RTK_FLOAT = 5
GPS_FIX_RTK_FIXED = 6


_TWOPI = 2.0 * math.pi   # random.TWOPI


def _floats(v: object) -> list[float]:
    """A 3-vector as Python floats (ndarray.tolist, else float() of each item)."""
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]  # type: ignore[attr-defined]


def fix_type_for_error(gps_error_m: float) -> int:
    """MAVLink GPS_FIX_TYPE a receiver with this horizontal RMS error (m) reports."""
    if gps_error_m <= 0.05:
        return GPS_FIX_RTK_FIXED
    if gps_error_m <= 0.5:
        return GPS_FIX_RTK_FLOAT
    return GPS_FIX_3D


class Sensors:
    """GPS, EKF and IMU of one vehicle; implements ``SensorSuite``.

    IMU noise is drawn per reading (``imu()``, ``estimated_state()``).

    ``vehicle``: anything with a ``state`` (:class:`VehicleState`). ``origin``: (lat deg, lon
    deg, alt m AMSL) of the local NED origin. ``gps_error_m``: horizontal RMS error (m, > 0).
    ``gps_rate_hz``: GPS update rate. ``gps_fix_delay_s``: time to the first fix after boot.
    ``ekf_delay_s``: boot to EKF absolute position (≥ the fix delay). ``ekf_tau_s``: the EKF's
    smoothing time constant of the GPS noise (s).
    """

    EKF_HZ = 50.0

    def __init__(self, vehicle: object, origin: tuple[float, float, float], *,
                 gps_error_m: float = 0.02, gps_rate_hz: float = 10.0,
                 gps_fix_delay_s: float = 1.0, ekf_delay_s: float = 3.0,
                 ekf_tau_s: float = 0.5, bias_tau_s: float = 60.0,
                 att_noise_rad: float = 0.002, gyro_noise_rad_s: float = 0.005,
                 seed: int = 0) -> None:
        if not gps_error_m > 0:
            raise ValueError(f"gps_error_m must be > 0 m, got {gps_error_m!r}")
        if not gps_rate_hz > 0:
            raise ValueError(f"gps_rate_hz must be > 0, got {gps_rate_hz!r}")
        if ekf_delay_s < 0 or gps_fix_delay_s < 0:
            raise ValueError("ekf_delay_s and gps_fix_delay_s must be >= 0 s")
        self.vehicle = vehicle
        self.origin = (float(origin[0]), float(origin[1]), float(origin[2]))
        self.gps_error_m = float(gps_error_m)
        self.gps_period = 1.0 / gps_rate_hz
        self.gps_fix_delay_s = float(gps_fix_delay_s)
        self.ekf_delay_s = max(float(ekf_delay_s), float(gps_fix_delay_s))
        self.ekf_tau_s = float(ekf_tau_s)
        self.bias_tau_s = float(bias_tau_s)
        self.att_noise = float(att_noise_rad)
        self.gyro_noise = float(gyro_noise_rad_s)
        self._rng = random.Random(seed)
        # IMU noise is drawn per reading: its own stream, so how often someone reads the IMU
        # cannot change the GPS error sequence (and so the trajectory)
        self._rng_imu = random.Random(seed + 7919)
        # per-axis error budget: 80 % of the variance in the bias, 20 % white
        sig_axis = self.gps_error_m / math.sqrt(2.0)
        self._sig_b = (sig_axis * math.sqrt(0.8),) * 2 + (1.5 * sig_axis * math.sqrt(0.8),)
        self._sig_n = (sig_axis * math.sqrt(0.2),) * 2 + (1.5 * sig_axis * math.sqrt(0.2),)
        self.vel_noise = 0.01 + 0.02 * min(self.gps_error_m, 2.5)
        g = self._rng.gauss
        self._bias = [g(0.0, s) for s in self._sig_b]
        self._noise = [0.0, 0.0, 0.0]
        self._ekf_noise = [0.0, 0.0, 0.0]
        self._glitch = (0.0, 0.0, 0.0)
        self._glitch_until = -math.inf
        self._ekf_glitch = [0.0, 0.0, 0.0]
        self._gps_lost_until = -math.inf
        self._t = 0.0
        self._t_ekf = 0.0
        self._next_ekf = 0.0
        self._next_gps = 0.0
        self._gps: GpsReading = self._make_gps(0.0, no_fix=True)

    # ---- faults ------------------------------------------------------------------------------
    def glitch(self, offset_ned: tuple[float, float, float], t_start: float,
               duration_s: float) -> None:
        """GPS glitch: add ``offset_ned`` (m) to the GPS position from ``t_start`` for
        ``duration_s`` (s)."""
        self._glitch = (float(offset_ned[0]), float(offset_ned[1]), float(offset_ned[2]))
        self._glitch_start = float(t_start)
        self._glitch_until = float(t_start) + float(duration_s)

    def glitch_active(self) -> bool:
        """True while a GPS glitch is being applied."""
        return getattr(self, "_glitch_start", math.inf) <= self._t < self._glitch_until

    # ---- stepping ----------------------------------------------------------------------------
    def step(self, t: float, dt: float) -> None:
        """Advance to time ``t`` (s) (``dt`` s since the last call). The error processes update
        at the EKF rate ``EKF_HZ`` (exact discretisation over the elapsed time), the GPS at its
        own rate; steps in between cost nothing."""
        self._t = t
        if t + 1e-12 < self._next_ekf and t + 1e-12 < self._next_gps:
            return
        if t + 1e-12 >= self._next_ekf:
            h = t - self._t_ekf
            self._t_ekf = t
            self._next_ekf = t + 1.0 / self.EKF_HZ
            g = self._rng.gauss
            # Gauss-Markov bias over h: b ← b e^{−h/τ} + σ √(1 − e^{−2h/τ}) N(0, 1)
            phi = math.exp(-h / self.bias_tau_s)
            q = math.sqrt(max(1.0 - phi * phi, 0.0))
            b = self._bias
            for k in range(3):
                b[k] = b[k] * phi + self._sig_b[k] * q * g(0.0, 1.0)
            # EKF: first-order smoothing of the GPS white noise and of the glitch step
            ae = 1.0 - math.exp(-h / self.ekf_tau_s)
            gl = self._glitch if self.glitch_active() else (0.0, 0.0, 0.0)
            en, eg = self._ekf_noise, self._ekf_glitch
            for k in range(3):
                en[k] += ae * (self._noise[k] - en[k])
                eg[k] += ae * (gl[k] - eg[k])
        if t + 1e-12 >= self._next_gps:
            self._next_gps += self.gps_period
            gn = self._rng.gauss
            self._noise = [gn(0.0, s) for s in self._sig_n]
            self._gps = self._make_gps(t, no_fix=t < self.gps_fix_delay_s)

    def _make_gps(self, t: float, no_fix: bool) -> GpsReading:
        st: VehicleState = self.vehicle.state  # type: ignore[attr-defined]
        if no_fix:
            lat, lon, alt = self.origin
            return GpsReading(t=t, lat_deg=lat, lon_deg=lon, alt_amsl_m=alt,
                              vel_ned=(0.0, 0.0, 0.0), fix_type=GPS_FIX_NONE, satellites=0,
                              hdop=None, vdop=None, h_acc_m=None, v_acc_m=None)
        gl = self._glitch if self.glitch_active() else (0.0, 0.0, 0.0)
        p = st.pos_ned
        e = [self._bias[k] + self._noise[k] + gl[k] for k in range(3)]
        lat, lon, alt = ned_to_geodetic_point(float(p[0] + e[0]), float(p[1] + e[1]),
                                              float(p[2] + e[2]), self.origin)
        g = self._rng.gauss
        v = st.vel_ned
        vel = (float(v[0]) + g(0.0, self.vel_noise), float(v[1]) + g(0.0, self.vel_noise),
               float(v[2]) + g(0.0, 1.5 * self.vel_noise))
        fix = fix_type_for_error(self.gps_error_m)
        sats = 24 if fix >= GPS_FIX_RTK_FLOAT else 14
        # the DOP is geometry, not error: the same sky gives the same HDOP with or without
        # RTK corrections (the receiver's own accuracy estimate is h_acc)
        hdop = HDOP_BY_SATELLITES[sats]
        return GpsReading(t=t, lat_deg=float(lat), lon_deg=float(lon), alt_amsl_m=float(alt),
                          vel_ned=vel, fix_type=fix, satellites=sats, hdop=hdop,
                          vdop=VDOP_OVER_HDOP * hdop, h_acc_m=self.gps_error_m,
                          v_acc_m=1.5 * self.gps_error_m, vel_acc_m_s=self.vel_noise)

    # ---- SensorSuite ---------------------------------------------------------------------------
    def gps(self) -> GpsReading:
        """The latest GPS reading (updated at ``gps_rate_hz``)."""
        return self._gps

    def position_error_ned(self) -> tuple[float, float, float]:
        """EKF position error (estimate − truth), m, NED: what the position controller flies on."""
        b, n, g = self._bias, self._ekf_noise, self._ekf_glitch
        return (b[0] + n[0] + g[0], b[1] + n[1] + g[1], b[2] + n[2] + g[2])

    def estimated_state(self) -> VehicleState:
        """The EKF's estimate: truth plus the position error, attitude and rates with IMU noise."""
        st: VehicleState = self.vehicle.state  # type: ignore[attr-defined]
        b, n, g = self._bias, self._ekf_noise, self._ekf_glitch
        nz = self._imu_sample()
        p0, p1, p2 = _floats(st.pos_ned)
        r0, r1, r2 = _floats(st.rpy)
        w0, w1, w2 = _floats(st.omega_body)
        # the fields spelled out (dataclasses.replace introspects the class on every call, and
        # the autopilot asks for an estimate per message built); the sums as plain floats, the
        # same additions numpy's would do (position_error_ned's, then the truth's)
        return VehicleState(t=st.t, pos_ned=np.array([p0 + (b[0] + n[0] + g[0]),
                                                      p1 + (b[1] + n[1] + g[1]),
                                                      p2 + (b[2] + n[2] + g[2])]),
                            vel_ned=st.vel_ned.copy(), acc_ned=st.acc_ned,
                            rpy=np.array([r0 + nz[0], r1 + nz[1], r2 + nz[2]]),
                            omega_body=np.array([w0 + nz[3], w1 + nz[4], w2 + nz[5]]),
                            motors=st.motors, battery_v=st.battery_v, battery_a=st.battery_a,
                            battery_remaining=st.battery_remaining, energy_j=st.energy_j,
                            armed=st.armed, landed=st.landed)

    def _imu_sample(self) -> tuple[float, ...]:
        """Six N(0, σ) draws (attitude σ = att_noise ×3, rates σ = gyro_noise ×3): what six calls
        of ``random.Random.gauss`` return, its Box-Muller pairs inlined (and its spare value
        kept in ``gauss_next``, as gauss keeps it)."""
        rng = self._rng_imu
        a, w = self.att_noise, self.gyro_noise
        sig = (a, a, a, w, w, w)
        out = [0.0] * 6
        i = 0
        z = rng.gauss_next
        rng.gauss_next = None
        if z is not None:
            out[0] = 0.0 + z * a
            i = 1
        rnd = rng.random
        while i < 6:
            x2pi = rnd() * _TWOPI
            g2rad = math.sqrt(-2.0 * math.log(1.0 - rnd()))
            out[i] = 0.0 + (math.cos(x2pi) * g2rad) * sig[i]
            z2 = math.sin(x2pi) * g2rad
            if i + 1 < 6:
                out[i + 1] = 0.0 + z2 * sig[i + 1]
            else:
                rng.gauss_next = z2
            i += 2
        return tuple(out)

    def imu(self) -> tuple[float, float, float, float, float, float]:
        """Noisy (roll, pitch, yaw, p, q, r): rad and rad/s, FRD."""
        st: VehicleState = self.vehicle.state  # type: ignore[attr-defined]
        nz = self._imu_sample()
        r, w = st.rpy, st.omega_body
        return (float(r[0]) + nz[0], float(r[1]) + nz[1], float(r[2]) + nz[2],
                float(w[0]) + nz[3], float(w[1]) + nz[4], float(w[2]) + nz[5])

    def ekf_position_ok(self) -> bool:
        """True once the EKF has an absolute position: ``ekf_delay_s`` after boot with a fix."""
        return self._t >= self.ekf_delay_s and self._gps.fix_type >= GPS_FIX_3D
