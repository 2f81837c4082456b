"""The motor witness η (issue 11): the signed front-rear thrust differential estimated on the
companion from SERVO_OUTPUT_RAW, the motor layout and the autopilot's thrust curve, against the
simulator's own η (its rotor thrusts)."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from companion.link import MavLink
from companion.service import AutopilotVehicle
from companion.vehicle import Autopilot
from mission.airframe import load_airframe
from mission.motors import (
    ARDUCOPTER_DEFAULT,
    HEXA_X_MOTORS,
    LINEAR,
    MotorCurveError,
    MotorLayoutError,
    ThrustCurve,
    ardupilot_motor_layout,
    front_rear_differential,
    px4_motor_layout,
    rotor_x,
)
from sim_bridge.clock import run_lockstep
from sim_bridge.copter_control import HEXA_X_MOTORS as SIM_HEXA_X
from sim_bridge.params import PX4_HEXA_X_ROTORS
from sim_bridge.server import start_sim
from sim_bridge.world import World

AF = load_airframe("f550")


def test_arducopter_curve_matches_its_formula_and_inverts():
    # AP_MotorsMulticopter at hover thrust 0.35: throttle (e-1 + sqrt((1-e)^2 + 4 e t)) / 2e
    e, t = 0.65, 0.35
    c = ((e - 1) + math.sqrt((1 - e) ** 2 + 4 * e * t)) / (2 * e)
    assert float(ARDUCOPTER_DEFAULT.pwm(t)) == pytest.approx(1000 + 1000 * (0.15 + 0.8 * c))
    assert float(ARDUCOPTER_DEFAULT.pwm(1.0)) == pytest.approx(1950.0)   # MOT_SPIN_MAX
    assert float(ARDUCOPTER_DEFAULT.pwm(0.0)) == pytest.approx(1150.0)   # MOT_SPIN_MIN
    ts = np.linspace(0.0, 1.0, 101)
    for curve in (ARDUCOPTER_DEFAULT, LINEAR, ThrustCurve(0.3, 0.1, 0.9, 1100, 1900)):
        assert np.allclose(curve.thrust(curve.pwm(ts)), ts, atol=1e-12)
    # a linear reading of an ArduCopter PWM is far off: the curve matters
    assert abs(float(LINEAR.thrust(ARDUCOPTER_DEFAULT.pwm(t))) - t) > 0.1
    with pytest.raises(MotorCurveError, match="MOT_SPIN_MIN"):
        ThrustCurve(0.65, 0.9, 0.5)


def test_layout_is_ardupilots_and_eta_signs_a_forward_cog():
    assert HEXA_X_MOTORS == SIM_HEXA_X
    x = rotor_x(0.275)
    assert x[4] == pytest.approx(0.275 * math.cos(math.radians(30)))   # motor 5 front right
    f = np.full(6, 5.0)
    assert float(front_rear_differential(f, x, 0.275)) == pytest.approx(0.0, abs=1e-15)
    f[x > 0] += 0.5                        # front rotors harder: nose-up torque, η > 0
    assert float(front_rear_differential(f, x, 0.275)) > 0
    assert math.isnan(float(front_rear_differential(np.zeros(6), x, 0.275)))


#: PX4's SIH hexa-X (ROMFS init.d-posix/airframes/10044_sihsim_hex): CA_ROTORi (PX, PY),
#: clockwise from front-right, rotor i on PWM_MAIN i + 1; the real SIH answered these values
#: (PX4 fork UM-iRaL/PX4-Autopilot-2026, 2026-12-17)
SIH_HEX = ((0.866, 0.5), (0.0, 1.0), (-0.866, 0.5), (-0.866, -0.5), (0.0, -1.0), (0.866, -0.5))


def test_px4_layout_comes_from_ca_rotor_and_pwm_main_func():
    sih = px4_motor_layout([p[0] for p in SIH_HEX], [p[1] for p in SIH_HEX],
                           [101, 102, 103, 104, 105, 106, 0, 0], 0.275)
    assert sih.channels == (0, 1, 2, 3, 4, 5) and sih.radius == 0.275
    # front-right (rotor 0) and front-left (rotor 5) harder: a nose-up torque, η > 0
    f = np.full(6, 0.4)
    f[[0, 5]] += 0.05
    assert sih.eta(f) == pytest.approx(2 * 0.05 * math.cos(math.radians(30)) / (6 * 0.4 + 0.1),
                                       rel=1e-3)
    # the generic hexa-X (6001) numbers its rotors as ArduPilot does: the same η as
    # ArduPilot's layout, whatever the scale and rounding of its CA_ROTOR positions
    gen = px4_motor_layout([p[0] for p in PX4_HEXA_X_ROTORS], [p[1] for p in PX4_HEXA_X_ROTORS],
                           [None] * 8, 0.275)
    ap = ardupilot_motor_layout(2, 1, [33, 34, 35, 36, 37, 38, 0, 0], 0.275)
    g = np.array([0.40, 0.41, 0.45, 0.38, 0.44, 0.37])
    assert gen.eta(g) == pytest.approx(ap.eta(g), abs=2e-4)    # 0.43 / 0.25 vs 30°
    # SIH's outputs read as ArduPilot's order would be another η altogether
    assert abs(sih.eta(g) - ap.eta(g)) > 0.02
    # motors on other channels, found by their functions
    moved = px4_motor_layout([p[0] for p in SIH_HEX], [p[1] for p in SIH_HEX],
                             [0, 0, 106, 105, 104, 103, 102, 101], 0.275)
    assert moved.channels == (7, 6, 5, 4, 3, 2)
    with pytest.raises(MotorLayoutError, match=r"motor 6 \(function 106\) is on no output"):
        px4_motor_layout([p[0] for p in SIH_HEX], [p[1] for p in SIH_HEX],
                         [101, 102, 103, 104, 105, 0, 0, 0], 0.275)


def test_ardupilot_layout_follows_servo_functions_and_knows_only_hexa_x():
    swapped = ardupilot_motor_layout(2, 1, [34, 33, 35, 36, 37, 38, 0, 0], 0.275)
    assert swapped.channels == (1, 0, 2, 3, 4, 5)
    assert ardupilot_motor_layout(2, 1, [None] * 8, 0.275).channels == (0, 1, 2, 3, 4, 5)
    with pytest.raises(MotorLayoutError, match="FRAME_CLASS 1 / FRAME_TYPE 1"):
        ardupilot_motor_layout(1, 1, [33, 34, 35, 36, 0, 0, 0, 0], 0.275)
    with pytest.raises(MotorLayoutError, match=r"motor 2 \(function 34\) is on 2 output"):
        ardupilot_motor_layout(2, 1, [33, 34, 34, 35, 36, 37, 38, 0], 0.275)


def _sih_params() -> dict[str, float]:
    # the plant's rotors wired as SIH numbers them: rotor i (clockwise from front-right) on
    # output i + 1
    out: dict[str, float] = {}
    for i, (px, py) in enumerate(SIH_HEX):
        out[f"CA_ROTOR{i}_PX"], out[f"CA_ROTOR{i}_PY"] = px, py
    return out


def _hover_eta(flavor: str, machine_error: list[str], params: dict[str, float] | None = None
               ) -> tuple[list[tuple[float, float]], str]:
    async def run():
        world = World(AF, seed=1, machine_error=machine_error)
        async with start_sim(flavor, ["udpin:127.0.0.1:0"], world=world,
                             params=params) as sim:
            link = await MavLink.connect(f"udpout://127.0.0.1:{sim.address(0)[1]}",
                                         wait_heartbeat_s=5.0)
            ap = Autopilot(link)
            vehicle = AutopilotVehicle(ap, (0.0, 0.0, 0.0),
                                       arm_length_m=AF.hexacopter.arm_length_m)
            v = world.vehicle
            xs = np.array([p[0] for p in v.rotor_positions])
            try:
                await ap.start(5.0)
                await ap.wait_ready(60.0)
                await vehicle.start()
                await ap.takeoff(2.0)
                await asyncio.sleep(15.0)          # the rate integrators take up the moment
                pairs = []
                for _ in range(20):
                    await asyncio.sleep(0.5)
                    truth = float(front_rear_differential(np.asarray(v.rotor_thrusts), xs,
                                                          AF.hexacopter.arm_length_m))
                    pairs.append((vehicle.motor_eta(), truth))
                return pairs, vehicle.thrust_curve_source
            finally:
                await vehicle.close()
                await ap.close()
                await link.close()
    return run_lockstep(run())


@pytest.mark.parametrize("flavor,params", [
    ("arducopter", None), ("px4", None),
    # the outputs rewired: motors 1 and 2 swapped, motor 3 on output 8
    ("arducopter", {"SERVO1_FUNCTION": 34, "SERVO2_FUNCTION": 33, "SERVO3_FUNCTION": 0,
                    "SERVO8_FUNCTION": 35}),
    # PX4 numbering its rotors as the SIH hexa-X does
    ("px4", _sih_params())], ids=["arducopter", "px4", "arducopter-rewired", "px4-sih-order"])
def test_eta_from_servo_output_raw_matches_the_sims_truth(flavor, params):
    """Hovering with the arm in its initial pose and the slider at its start (the payload CoG
    well forward, η ≈ 0.16) and the carrier's CoG 8 mm forward: the companion's η from the PWM
    agrees with the simulator's rotor thrusts: on average within 0.001 (no bias: what the
    feedback law integrates), each sample within 0.005 (the message is up to 0.1 s old while η
    wanders by a few thousandths in hover; PWM is whole µs). With the outputs rewired or the
    rotors numbered otherwise (both from the autopilot's parameters, as the simulator's
    SERVO_OUTPUT_RAW follows them), the layout read from the autopilot keeps it right: read as
    ArduPilot's fixed order it would be off by more than 0.02."""
    pairs, source = _hover_eta(flavor, ["body-cog+8mm"], params)
    assert source == ("autopilot" if flavor == "arducopter" else "px4-linear")
    est = np.array([p[0] for p in pairs])
    truth = np.array([p[1] for p in pairs])
    assert np.all(np.isfinite(est))
    assert float(np.mean(truth)) > 0.05        # the CoG forward: the front rotors harder
    assert abs(float(np.mean(est - truth))) < 0.001
    assert np.max(np.abs(est - truth)) < 0.005
