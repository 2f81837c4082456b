"""sim_bridge's coupled plant as the physics backend of ArduPilot SITL (``--model JSON``).

ArduPilot SITL started with ``--model JSON:HOST`` takes its physics from an external simulator
over UDP (ArduPilot ``libraries/SITL/SIM_JSON.cpp``, ``examples/JSON/readme.md``). Per physics
frame SITL sends a binary servo packet to port 9002::

    uint16 magic (18458: 16 channels; 29569: 32 channels, SERVO_32_ENABLE=1)
    uint16 frame_rate (Hz)    uint32 frame_count    uint16 pwm[16 or 32] (µs)

little-endian, no padding (40 or 72 bytes), and blocks until the simulator answers, from the
port the packet came to, with one line of JSON framed by newlines::

    {"timestamp": s, "imu": {"gyro": [p, q, r] rad/s FRD, "accel_body": [x, y, z] m/s² FRD},
     "position": [n, e, d] m from home, "velocity": [vn, ve, vd] m/s NED,
     "quaternion": [w, x, y, z] body to NED}

``accel_body`` is the specific force an accelerometer reads (level at rest: [0, 0, -g]).
SIM_JSON's parser is no JSON parser: it finds ``"key":`` by ``strstr`` and reads the value
right after the colon (``sscanf("[%f, %f, %f]")``), so the reply is written without spaces
after the colons (``json.dumps`` separators ``(",", ":")``) and with no other key containing a
required key's name.

Lockstep: every new frame steps the :class:`~sim_bridge.world.World` once (``world.dt``) and the
reply carries the world's time; SITL takes its time from these timestamps and adapts its frame
rate to ours (``JSON::recv_fdm``: ``adjust_frame_time(1/deltat)``), so ArduPilot's clock, the
plant's and the arm's stay one. A repeated frame (SITL re-sends after 1 s without an answer,
same ``frame_count``) is answered without stepping.

ArduPilot's motor outputs drive the plant's rotors: SERVO1..6 are motors 1..6 of AP_MotorsMatrix's
hexa-X (FRAME_CLASS 2, FRAME_TYPE 1), the order of :data:`sim_bridge.vehicle.HEXA_X_MOTORS`.
PWM to thrust is :class:`MotorModel`, ArduPilot's own SITL motor model (``SIM_Motor.cpp``
``pwm_to_command`` / ``calc_thrust``), whose inverse ArduPilot's thrust linearisation
(MOT_PWM_MIN/MAX, MOT_SPIN_MIN/MAX, MOT_THST_EXPO) assumes. The rotors' lag, the battery's
thrust ceiling, drag, wind, the arm's moving CoG and reactions and the brush's contact force all
stay the plant's; the built-in ArduCopter-like controller is bypassed
(:meth:`~sim_bridge.vehicle.Hexacopter.set_rotor_commands`).

Not modelled for ArduPilot: the accelerometer is taken at the composite CoG (the lever-arm terms
ω×(ω×r) + ω̇×r to the IMU are centimetres × rates², below the SITL IMU noise), and the wind is not
reported (SIM_JSON assumes none).
"""

from __future__ import annotations

import asyncio
import json
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DEFAULT_PORT",
    "SERVO_MAGIC_16",
    "SERVO_MAGIC_32",
    "SITL_RATE_HZ",
    "ArduPilotJsonPhysics",
    "CoupledPhysics",
    "JsonProtocolError",
    "MotorModel",
    "ServoFrame",
    "fdm_reply",
    "pack_servo_packet",
    "parse_address",
    "parse_fdm_reply",
    "parse_servo_packet",
    "serve_json_physics",
    "sitl_home",
    "start_coupled_physics",
]

DEFAULT_PORT = 9002
"""UDP port SIM_JSON sends its servo packets to."""
SERVO_MAGIC_16 = 18458
SERVO_MAGIC_32 = 29569
_HEAD = struct.Struct("<HHI")
_G = 9.80665


class JsonProtocolError(ValueError):
    """A datagram that is not a SIM_JSON servo packet (size, magic), or a reply that is not one
    SIM_JSON can read."""


@dataclass(frozen=True)
class ServoFrame:
    """One SIM_JSON servo packet: ``frame_rate`` (Hz), ``frame_count``, ``pwm`` (µs, 16 or 32)."""

    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]


def parse_servo_packet(data: bytes) -> ServoFrame:
    """Decode a servo packet (``SIM_JSON.h`` ``servo_packet_16`` / ``servo_packet_32``)."""
    if len(data) < _HEAD.size:
        raise JsonProtocolError(f"servo packet of {len(data)} bytes: shorter than its "
                                f"{_HEAD.size}-byte header")
    magic, rate, count = _HEAD.unpack_from(data)
    n = {SERVO_MAGIC_16: 16, SERVO_MAGIC_32: 32}.get(magic)
    if n is None:
        raise JsonProtocolError(f"servo packet magic {magic}: expected {SERVO_MAGIC_16} (16 "
                                f"channels) or {SERVO_MAGIC_32} (32 channels)")
    size = _HEAD.size + 2 * n
    if len(data) != size:
        raise JsonProtocolError(f"servo packet with magic {magic}: {len(data)} bytes, "
                                f"expected {size}")
    pwm = struct.unpack_from(f"<{n}H", data, _HEAD.size)
    return ServoFrame(frame_rate=rate, frame_count=count, pwm=tuple(pwm))


def pack_servo_packet(pwm: Sequence[int], frame_count: int, frame_rate: int = 400) -> bytes:
    """Encode a servo packet exactly as SIM_JSON sends it (tests playing ArduPilot's side)."""
    n = len(pwm)
    if n not in (16, 32):
        raise ValueError(f"a servo packet carries 16 or 32 PWM values, got {n}")
    magic = SERVO_MAGIC_16 if n == 16 else SERVO_MAGIC_32
    return _HEAD.pack(magic, frame_rate, frame_count) + struct.pack(f"<{n}H", *pwm)


@dataclass(frozen=True)
class MotorModel:
    """PWM (µs) to thrust fraction, as ArduPilot's SITL motor (``SIM_Motor.cpp``).

    command c = (pwm − pwm_lo) / (pwm_hi − pwm_lo) clamped to [0, 1], with
    pwm_lo/hi = pwm_min + spin_min/spin_max · (pwm_max − pwm_min) (``pwm_to_command``); thrust
    ∝ outflow velocity² ∝ (1 − expo) c + expo c² (``calc_thrust``, inflow neglected). Defaults:
    SIM_Frame's (pwmMin 1000, pwmMax 2000, spin_min 0.15, spin_max 0.95, propExpo 0.65), which
    match ArduCopter's MOT_SPIN_MIN/MAX and copter.parm's MOT_THST_EXPO.
    """

    pwm_min: float = 1000.0
    pwm_max: float = 2000.0
    spin_min: float = 0.15
    spin_max: float = 0.95
    expo: float = 0.65

    def command(self, pwm: float) -> float:
        """Motor command 0..1 for ``pwm`` (µs)."""
        lo = self.pwm_min + self.spin_min * (self.pwm_max - self.pwm_min)
        hi = self.pwm_min + self.spin_max * (self.pwm_max - self.pwm_min)
        c = (pwm - lo) / (hi - lo)
        return 0.0 if c < 0.0 else (1.0 if c > 1.0 else c)

    def thrust_fraction(self, pwm: float) -> float:
        """Thrust over the rotor's maximum for ``pwm`` (µs)."""
        c = self.command(pwm)
        return (1.0 - self.expo) * c + self.expo * c * c

    def pwm_for(self, fraction: float) -> float:
        """The PWM (µs) that gives thrust ``fraction`` (inverse of :meth:`thrust_fraction`)."""
        f = min(max(float(fraction), 0.0), 1.0)
        e = self.expo
        c = f if e == 0 else (-(1 - e) + math.sqrt((1 - e) ** 2 + 4 * e * f)) / (2 * e)
        lo = self.pwm_min + self.spin_min * (self.pwm_max - self.pwm_min)
        hi = self.pwm_min + self.spin_max * (self.pwm_max - self.pwm_min)
        return lo + c * (hi - lo)


def _quaternion(R: Sequence[float]) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the row-major body-to-NED rotation ``R`` (Shepperd's method)."""
    tr = R[0] + R[4] + R[8]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (R[7] - R[5]) / s, (R[2] - R[6]) / s, (R[3] - R[1]) / s)
    elif R[0] > R[4] and R[0] > R[8]:
        s = 2.0 * math.sqrt(1.0 + R[0] - R[4] - R[8])
        q = ((R[7] - R[5]) / s, 0.25 * s, (R[1] + R[3]) / s, (R[2] + R[6]) / s)
    elif R[4] > R[8]:
        s = 2.0 * math.sqrt(1.0 + R[4] - R[0] - R[8])
        q = ((R[2] - R[6]) / s, (R[1] + R[3]) / s, 0.25 * s, (R[5] + R[7]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[8] - R[0] - R[4])
        q = ((R[3] - R[1]) / s, (R[2] + R[6]) / s, (R[5] + R[7]) / s, 0.25 * s)
    if q[0] < 0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


def fdm_reply(world: Any) -> bytes:
    """The world's vehicle state as one SIM_JSON input line (``b"\\n{...}\\n"``)."""
    v = world.vehicle
    R = v.rotation
    st = v.state
    ax, ay, az = v.acceleration_ned
    az -= _G                        # specific force = acceleration − gravity (NED)
    # to body: Rᵀ f
    fb = (R[0] * ax + R[3] * ay + R[6] * az, R[1] * ax + R[4] * ay + R[7] * az,
          R[2] * ax + R[5] * ay + R[8] * az)
    w = st.omega_body
    p = v.body_position
    vel = st.vel_ned
    msg = {
        "timestamp": round(float(world.t), 9),
        "imu": {"gyro": [float(w[0]), float(w[1]), float(w[2])],
                "accel_body": [fb[0], fb[1], fb[2]]},
        "position": [p[0], p[1], p[2]],
        "velocity": [float(vel[0]), float(vel[1]), float(vel[2])],
        "quaternion": list(_quaternion(R)),
    }
    return b"\n" + json.dumps(msg, separators=(",", ":")).encode() + b"\n"


_REQUIRED = (("", "timestamp"), ("imu", "gyro"), ("imu", "accel_body"), ("", "position"),
             ("", "velocity"))


def parse_fdm_reply(data: bytes) -> dict[str, Any]:
    """Check a reply the way SIM_JSON reads it and return it parsed (tests).

    Raises :class:`JsonProtocolError` if the line is not framed by newlines, lacks a required
    field or attitude, or a value does not sit right after ``"key":`` as SIM_JSON's ``strstr`` /
    ``sscanf`` parser needs."""
    if not (data.startswith(b"\n") and data.endswith(b"\n")):
        raise JsonProtocolError("reply not framed by newlines")
    text = data.strip(b"\n").decode()
    if "\n" in text:
        raise JsonProtocolError("reply holds more than one line")
    msg = json.loads(text)
    for section, key in _REQUIRED:
        start = text.find(f'"{section}"') + len(section) + 3 if section else 0
        i = text.find(f'"{key}"', start)
        if i < 0:
            raise JsonProtocolError(f"reply lacks {section + '/' if section else ''}{key}")
        after = text[i + len(key) + 2:]
        if not after.startswith(":") or after[1:2] == " ":
            raise JsonProtocolError(f"{key}: value not right after the colon")
    if "quaternion" not in msg and "attitude" not in msg:
        raise JsonProtocolError("reply has neither quaternion nor attitude")
    return msg


class ArduPilotJsonPhysics:
    """Answers SIM_JSON servo packets by stepping ``world`` with ArduPilot's motor outputs.

    ``world``: a :class:`~sim_bridge.world.World` (its vehicle's rotors are handed to ArduPilot
    here). ``motor``: the PWM to thrust model. Counters: ``frames`` (stepped), ``repeats``
    (re-sent frames answered without a step), ``restarts`` (frame count went back: SITL
    restarted), ``bad_packets``.
    """

    def __init__(self, world: Any, motor: MotorModel | None = None) -> None:
        self.world = world
        self.motor = motor or MotorModel()
        self.frames = 0
        self.repeats = 0
        self.restarts = 0
        self.bad_packets = 0
        self.last_frame: ServoFrame | None = None
        self._f_max = float(world.vehicle.f_max)
        self._spinning = False
        world.vehicle.set_rotor_commands([0.0] * 6)

    def handle(self, data: bytes) -> bytes | None:
        """One datagram in, the reply out (None for a datagram that is not a servo packet)."""
        try:
            frame = parse_servo_packet(data)
        except JsonProtocolError:
            self.bad_packets += 1
            return None
        last = self.last_frame
        if last is not None and frame.frame_count == last.frame_count:
            self.repeats += 1
            return fdm_reply(self.world)
        if last is not None and frame.frame_count < last.frame_count:
            self.restarts += 1
        self.last_frame = frame
        self.apply(frame.pwm)
        self.world.step()
        self.frames += 1
        return fdm_reply(self.world)

    def apply(self, pwm: Sequence[int]) -> None:
        """Set the six rotors from SERVO1..6 (µs); the vehicle counts as armed while any spins."""
        mm = self.motor
        fm = self._f_max
        cmd = [mm.thrust_fraction(float(pwm[i])) * fm for i in range(6)]
        v = self.world.vehicle
        v.set_rotor_commands(cmd)
        spinning = any(c > 0.0 for c in cmd)
        if spinning != self._spinning:
            self._spinning = spinning
            v.set_armed(spinning)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, physics: ArduPilotJsonPhysics) -> None:
        self.physics = physics
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        reply = self.physics.handle(data)
        if reply is not None and self.transport is not None:
            self.peer = addr
            self.transport.sendto(reply, addr)


async def serve_json_physics(physics: ArduPilotJsonPhysics, host: str = "127.0.0.1",
                             port: int = DEFAULT_PORT) -> tuple[asyncio.DatagramTransport, Any]:
    """Listen for SIM_JSON on ``host:port`` (UDP) and answer from ``physics``; returns the
    transport (close it to stop) and the protocol (``.peer``: SITL's address once heard)."""
    loop = asyncio.get_running_loop()
    transport, proto = await loop.create_datagram_endpoint(
        lambda: _Protocol(physics), local_addr=(host, port))
    return transport, proto  # type: ignore[return-value]


def parse_address(text: str, default_port: int = DEFAULT_PORT) -> tuple[str, int]:
    """``HOST:PORT``, ``HOST`` or ``:PORT`` -> (host, port); ValueError naming the value."""
    host, sep, port_s = text.rpartition(":")
    if not sep:
        host, port_s = text, ""
    host = host or "127.0.0.1"
    try:
        port = int(port_s) if port_s else default_port
    except ValueError:
        raise ValueError(f"{text!r}: port {port_s!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"{text!r}: port {port} is not 0..65535")
    return host, port


def sitl_home(world: Any) -> str:
    """SITL's ``--home`` value (lat,lon,alt AMSL,heading) for ``world``: the JSON positions are
    metres from SITL's home, so home must be the world's origin (where the plant boots)."""
    lat, lon, alt = world.origin
    return f"{lat:.7f},{lon:.7f},{alt:.2f},0"


@dataclass
class CoupledPhysics:
    """The plant served to SITL with the companion's simulated machine on it: ``world``,
    ``physics``, ``hardware`` (``sim_bridge.sim_hw.sim_hardware`` on the world's arm plant:
    the servos, slider and brush the companion drives load the vehicle ArduPilot flies)."""

    world: Any
    physics: ArduPilotJsonPhysics
    transport: asyncio.DatagramTransport
    hardware: Any

    def close(self) -> None:
        """Stop answering SITL (it then waits, printing that no JSON arrives)."""
        self.transport.close()


SITL_RATE_HZ = 1200.0
"""The plant's step rate as SITL's physics: SITL's own SIM_RATE_HZ default. Every reply is one
step, so this is the IMU rate ArduPilot sees; at the built-in simulator's 400 Hz ArduCopter
refuses to arm ("Arm: Gyro 0 rate 400Hz < loop ratex1.8 720Hz": its 400 Hz loop wants the
gyro at 1.8 times that, AP_InertialSensor's arming check)."""


async def start_coupled_physics(mission: Any, host: str = "127.0.0.1",
                                port: int = DEFAULT_PORT, **world_kwargs: Any) -> CoupledPhysics:
    """A world for ``mission`` (its origin is SITL's home: :func:`sitl_home`) served on
    ``host:port`` in this process, with the simulated machine's devices on its arm plant.
    The devices' clock is the world's, which SITL's frames advance; the plant steps at
    :data:`SITL_RATE_HZ` unless ``physics_hz`` is given."""
    from sim_bridge.sim_hw import sim_hardware
    from sim_bridge.world import World

    world_kwargs.setdefault("physics_hz", SITL_RATE_HZ)
    world = World.from_mission(mission, **world_kwargs)
    physics = ArduPilotJsonPhysics(world)
    transport, _ = await serve_json_physics(physics, host, port)
    return CoupledPhysics(world=world, physics=physics, transport=transport,
                          hardware=sim_hardware(world))
