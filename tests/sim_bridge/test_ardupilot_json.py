"""sim_bridge.ardupilot_json: the coupled plant as ArduPilot SITL's JSON physics backend.

These tests play ArduPilot's side of the protocol (SIM_JSON.cpp): servo packets in its exact
binary layout, replies read the way its strstr/sscanf parser reads them. The closed-loop test
flies the plant with a small hexa-X attitude/altitude loop that sees nothing but the replies,
so a wrong sign or frame in gyro, quaternion, position or velocity makes it diverge. The run
against the real SITL binary is tests/companion/test_real_autopilot.py.
"""

from __future__ import annotations

import asyncio
import math
import socket
import struct
from pathlib import Path

import pytest

from sim_bridge.ardupilot_json import (
    SERVO_MAGIC_16,
    SERVO_MAGIC_32,
    ArduPilotJsonPhysics,
    JsonProtocolError,
    MotorModel,
    pack_servo_packet,
    parse_fdm_reply,
    parse_servo_packet,
    serve_json_physics,
)
from sim_bridge.vehicle import HEXA_X_MOTORS
from sim_bridge.world import World

G = 9.80665
ROOT = Path(__file__).resolve().parents[2]


def _sim_json_packet(pwm: list[int], count: int, rate: int = 400) -> bytes:
    """struct servo_packet_16 as SIM_JSON.h declares it, packed by hand (not via our packer)."""
    return struct.pack("<HHI16H", 18458, rate, count, *pwm)


def _pwm(values: list[float]) -> list[int]:
    return [round(v) for v in values] + [0] * (16 - len(values))


def test_servo_packet_layout_is_sim_json_h():
    pwm = [1000 + 50 * i for i in range(16)]
    raw = _sim_json_packet(pwm, 12345, 1200)
    assert len(raw) == 40
    fr = parse_servo_packet(raw)
    assert (fr.frame_rate, fr.frame_count, fr.pwm) == (1200, 12345, tuple(pwm))
    assert pack_servo_packet(pwm, 12345, 1200) == raw
    raw32 = struct.pack("<HHI32H", 29569, 400, 7, *range(1000, 1032))
    fr32 = parse_servo_packet(raw32)
    assert len(raw32) == 72 and fr32.pwm == tuple(range(1000, 1032))
    assert (SERVO_MAGIC_16, SERVO_MAGIC_32) == (18458, 29569)


@pytest.mark.parametrize("raw, what", [
    (b"\x1aH\x90\x01", "shorter than"),
    (struct.pack("<HHI16H", 1234, 400, 1, *([1000] * 16)), "magic 1234"),
    (struct.pack("<HHI16H", 18458, 400, 1, *([1000] * 16))[:-2], "38 bytes, expected 40"),
    (struct.pack("<HHI16H", 29569, 400, 1, *([1000] * 16)), "40 bytes, expected 72"),
])
def test_bad_servo_packets_are_named(raw, what):
    with pytest.raises(JsonProtocolError, match=what):
        parse_servo_packet(raw)


def test_motor_model_is_sim_motor():
    mm = MotorModel()
    # SIM_Motor::pwm_to_command: 1000 + 0.15*1000 .. 1000 + 0.95*1000
    assert mm.command(1150) == 0.0 and mm.command(1950) == 1.0 and mm.command(900) == 0.0
    assert mm.command(1550) == pytest.approx(0.5)
    assert mm.thrust_fraction(1550) == pytest.approx(0.35 * 0.5 + 0.65 * 0.25)
    for f in (0.0, 0.1, 0.39, 0.8, 1.0):
        assert mm.thrust_fraction(mm.pwm_for(f)) == pytest.approx(f, abs=1e-9)


def test_hexa_x_is_ap_motors_matrix_order():
    # AP_MotorsMatrix::setup_hexa_matrix, MOTOR_FRAME_TYPE_X: motors 1..6 (SERVO1..6)
    assert HEXA_X_MOTORS == ((90.0, -1), (-90.0, 1), (-30.0, -1), (150.0, 1), (30.0, 1),
                             (-150.0, -1))


@pytest.fixture()
def physics():
    return ArduPilotJsonPhysics(World(seed=0))


def test_reply_at_rest_on_the_ground(physics):
    msg = parse_fdm_reply(physics.handle(_sim_json_packet(_pwm([1000] * 8), 1)))
    assert msg["timestamp"] == pytest.approx(physics.world.dt)
    assert msg["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -G], abs=1e-6)
    assert msg["imu"]["gyro"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert msg["position"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    assert msg["velocity"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert msg["quaternion"] == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-9)
    assert physics.frames == 1


def test_reply_frames_heading_east(physics):
    physics.world.vehicle.place((3.0, -2.0, 0.0), yaw=math.pi / 2)
    msg = parse_fdm_reply(physics.handle(_sim_json_packet(_pwm([1000] * 6), 1)))
    c = math.cos(math.pi / 4)
    assert msg["quaternion"] == pytest.approx([c, 0.0, 0.0, c], abs=1e-9)   # yaw +90°: east
    assert msg["position"] == pytest.approx([3.0, -2.0, 0.0], abs=1e-6)
    assert msg["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -G], abs=1e-6)


def test_repeated_frame_is_not_stepped(physics):
    pkt = _sim_json_packet(_pwm([1000] * 6), 5)
    a = parse_fdm_reply(physics.handle(pkt))
    b = parse_fdm_reply(physics.handle(pkt))
    assert a["timestamp"] == b["timestamp"] and physics.repeats == 1 and physics.frames == 1
    assert physics.handle(b"junk") is None and physics.bad_packets == 1
    physics.handle(_sim_json_packet(_pwm([1000] * 6), 1))   # SITL restarted: count goes back
    assert physics.restarts == 1 and physics.frames == 2


def test_full_pwm_accelerates_upwards(physics):
    w = physics.world
    msg = None
    for k in range(1, 121):                       # 0.3 s at 400 Hz
        msg = parse_fdm_reply(physics.handle(_sim_json_packet(_pwm([2000] * 6), k)))
    assert msg is not None
    # f550: 6 x max thrust against ~2.9 kg: specific force well above 1 g, upwards (−z body)
    a_up = -msg["imu"]["accel_body"][2]
    assert a_up > 1.3 * G
    assert msg["velocity"][2] < -0.5 and msg["position"][2] < -0.05
    assert not w.vehicle.state.landed
    assert msg["timestamp"] == pytest.approx(120 * w.dt)


def test_idle_pwm_stays_on_the_ground(physics):
    for k in range(1, 401):
        msg = parse_fdm_reply(physics.handle(_sim_json_packet(_pwm([1100] * 6), k)))
    assert msg["position"][2] == pytest.approx(0.0, abs=1e-6)
    assert physics.world.vehicle.state.landed


def _quat_to_rpy(q: list[float]) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _fly_hover(seconds: float, swap: tuple[int, int] | None = None) -> list[dict]:
    """ArduPilot's side in miniature: climb at 0.5 m/s to 3 m and hold it, level, heading
    north, with an altitude + attitude (PI) + rate loop mixed onto the hexa-X motor order, all
    from the replies alone. ``swap``: two motors' outputs exchanged (a wrong SERVO order)."""
    world = World(seed=0)
    phys = ArduPilotJsonPhysics(world)
    mm = phys.motor
    hover = world.vehicle.hover_thrust_fraction
    # mixer factors as AP_MotorsMatrix::add_motor_raw: roll = cos(angle + 90), pitch = cos(angle)
    fac = [(math.cos(math.radians(a + 90)), math.cos(math.radians(a)), y)
           for a, y in HEXA_X_MOTORS]
    if swap is not None:
        fac[swap[0]], fac[swap[1]] = fac[swap[1]], fac[swap[0]]
    pwm = [1000] * 6
    i_alt = i_r = i_p = 0.0
    out = []
    for k in range(1, round(400 * seconds) + 1):
        msg = parse_fdm_reply(phys.handle(_sim_json_packet(_pwm(pwm), k)))
        out.append(msg)
        roll, pitch, yaw = _quat_to_rpy(msg["quaternion"])
        p, q, r = msg["imu"]["gyro"]
        alt = -msg["position"][2]
        vz = msg["velocity"][2]
        e = min(3.0, 0.5 * msg["timestamp"]) - alt
        if abs(e) < 0.3:
            i_alt += e / 400
        thr = min(max(hover * (1.0 + 0.3 * e + 0.5 * vz + 0.1 * i_alt), 0.2), 0.75)
        if alt > 0.05:
            i_r -= roll / 400
            i_p -= pitch / 400
        tr = 0.15 * (6.0 * -roll - p) + 0.5 * i_r
        tp = 0.15 * (6.0 * -pitch - q) + 0.5 * i_p
        ty = 0.3 * (2.0 * -yaw - r)
        pwm = [round(mm.pwm_for(thr + fr * tr + fp * tp + fy * ty)) for fr, fp, fy in fac]
    return out


def test_closed_loop_hover_from_the_replies_alone():
    """Fails if a reply field has a wrong sign or frame (the loop diverges or the fields
    disagree with each other), or if the motor order does not match the plant's rotors."""
    msgs = _fly_hover(12.0)
    late = [m for m in msgs if m["timestamp"] > 8.0]
    alts = [-m["position"][2] for m in late]
    assert min(alts) > 2.75 and max(alts) < 3.25
    tilts = [max(abs(a) for a in _quat_to_rpy(m["quaternion"])[:2]) for m in late]
    assert math.degrees(max(tilts)) < 3.0
    # the fields agree: velocity = d(position)/dt, R accel_body + g = d(velocity)/dt
    dt = msgs[1]["timestamp"] - msgs[0]["timestamp"]
    for a, b in zip(msgs[400::97], msgs[401::97]):
        for i in range(3):
            assert (b["position"][i] - a["position"][i]) / dt == pytest.approx(
                b["velocity"][i], abs=0.02)
        w, x, y, z = b["quaternion"]
        R = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
        f = b["imu"]["accel_body"]
        acc = [sum(R[i][j] * f[j] for j in range(3)) + (G if i == 2 else 0.0) for i in range(3)]
        for i in range(3):
            assert (b["velocity"][i] - a["velocity"][i]) / dt == pytest.approx(acc[i], abs=0.05)


def test_swapped_motors_tip_the_plant_over():
    """The same loop with motors 1 and 4 swapped cannot hold it: so the hover test does
    check the motor order."""
    msgs = _fly_hover(4.0, swap=(0, 3))
    tilts = [max(abs(a) for a in _quat_to_rpy(m["quaternion"])[:2]) for m in msgs]
    assert math.degrees(max(tilts)) > 30.0


def test_over_udp_reply_goes_back_to_the_sender():
    async def main():
        world = World(seed=0)
        phys = ArduPilotJsonPhysics(world)
        transport, proto = await serve_json_physics(phys, "127.0.0.1", 0)
        port = transport.get_extra_info("sockname")[1]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        sock.bind(("127.0.0.1", 0))
        loop = asyncio.get_running_loop()
        try:
            replies = []
            for k in range(1, 11):
                await loop.sock_sendto(sock, _sim_json_packet(_pwm([1000] * 6), k),
                                       ("127.0.0.1", port))
                data = await asyncio.wait_for(loop.sock_recv(sock, 4096), 2.0)
                replies.append(parse_fdm_reply(data))
            assert proto.peer == sock.getsockname()
            assert [r["timestamp"] for r in replies] == pytest.approx(
                [k * world.dt for k in range(1, 11)])
        finally:
            sock.close()
            transport.close()

    asyncio.run(main())


def test_reply_parser_rejects_what_sim_json_cannot_read():
    with pytest.raises(JsonProtocolError, match="framed"):
        parse_fdm_reply(b'{"timestamp":1}')
    spaced = (b'\n{"timestamp": 1, "imu": {"gyro": [0, 0, 0], "accel_body": [0, 0, -9.8]}, '
              b'"position": [0, 0, 0], "velocity": [0, 0, 0], "quaternion": [1, 0, 0, 0]}\n')
    with pytest.raises(JsonProtocolError, match="right after the colon"):
        parse_fdm_reply(spaced)
    no_att = (b'\n{"timestamp":1,"imu":{"gyro":[0,0,0],"accel_body":[0,0,-9.8]},'
              b'"position":[0,0,0],"velocity":[0,0,0]}\n')
    with pytest.raises(JsonProtocolError, match="quaternion nor attitude"):
        parse_fdm_reply(no_att)


def test_coupled_physics_the_companions_devices_load_the_plant_sitl_flies(tmp_path):
    """start_coupled_physics: the servos the companion drives move the arm of the plant SITL's
    frames step, and the arm's moving CoG reaches the vehicle (what makes the CoG law matter
    when ArduPilot flies it). Frames come over UDP exactly as SIM_JSON sends them."""
    from mission.loader import load_mission
    from sim_bridge.ardupilot_json import sitl_home, start_coupled_physics

    async def main():
        mission = load_mission(ROOT / "examples" / "rooftop-3.yaml")
        cp = await start_coupled_physics(mission, "127.0.0.1", 0)
        port = cp.transport.get_extra_info("sockname")[1]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        sock.bind(("127.0.0.1", 0))
        loop = asyncio.get_running_loop()
        w = cp.world
        try:
            assert tuple(w.origin) == tuple(mission.origin)
            assert sitl_home(w).startswith(f"{mission.origin[0]:.7f},{mission.origin[1]:.7f},")
            cog0 = w.vehicle.composite_cog_body
            q0 = w.arm.q_a
            k = 0
            for step in range(800):                  # 2 s of SITL frames
                if step % 8 == 0:                    # the companion's 50 Hz control loop
                    for servo, q in zip(cp.hardware.servos, q0):
                        servo.set_angle(q - 0.5)
                k += 1
                await loop.sock_sendto(sock, _sim_json_packet(_pwm([1000] * 6), k),
                                       ("127.0.0.1", port))
                parse_fdm_reply(await asyncio.wait_for(loop.sock_recv(sock, 4096), 2.0))
            assert w.t == pytest.approx(800 * w.dt)
            assert cp.physics.frames == 800
            moved = [abs(a - b) for a, b in zip(w.arm.q_a, q0)]
            assert min(moved) > 0.3                  # the arm followed the companion's servos
            assert abs(w.vehicle.composite_cog_body[0] - cog0[0]) > 1e-3   # and moved the CoG
            assert cp.hardware.servos[0].plant is w.arm.servos[0]
        finally:
            sock.close()
            cp.close()
            cp.hardware.close()

    asyncio.run(main())


@pytest.mark.parametrize("argv, says", [
    (["--hardware", "pi", "--physics-for-ardupilot"], "needs --hardware sim"),
    (["--hardware", "sim", "--physics-for-ardupilot", "127.0.0.1:99999"], "not 0..65535"),
    (["--sim", "--physics-for-ardupilot"], "with --sim: the built-in autopilot"),
])
def test_fly_physics_for_ardupilot_bad_use_is_one_line(tmp_path, capsys, argv, says):
    from companion.cli import main

    rc = main(["fly", str(ROOT / "examples" / "rooftop-3.yaml"), "--connect",
               "udpout://127.0.0.1:9", "--quiet", "--flight-dir", str(tmp_path / "f"),
               "--journal", str(tmp_path / "j.json"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and says in err[0], err
    assert not (tmp_path / "f").exists()


def test_sim_physics_for_ardupilot_refuses_mavlink_options(capsys):
    from companion.cli import main

    rc = main(["sim", "--physics-for-ardupilot", "--listen", "tcpin:127.0.0.1:5760",
               "--param", "FS_GCS_ENABLE=1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "--listen, --param do not apply" in err[0]
