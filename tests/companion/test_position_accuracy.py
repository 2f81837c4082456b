"""Issue 15: the position accuracy comes from GPS_RAW_INT.h_acc (mm) or PX4's ESTIMATOR_STATUS,
never from eph (the HDOP x 100); the simulator fills GPS_RAW_INT as ArduPilot and PX4 do."""

from __future__ import annotations

import math

import pytest

from companion.accuracy import accuracy_refusal, position_accuracy
from companion.link import MavLink, mavlink2
from companion.service import AutopilotVehicle
from companion.vehicle import Autopilot, mavlink_to_si
from sim_bridge.clock import run_lockstep
from sim_bridge.server import start_sim
from sim_bridge.world import World

BOUND_M = 0.10  # ExecutorConfig.max_position_accuracy_m


def _wire(msg):
    """``msg`` packed and parsed by pymavlink as MAVLink 2 (extension fields included)."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return mav.decode(bytearray(msg.pack(mav)))


def gps_raw(fix: int, eph: int, h_acc_mm: int, sats: int = 20):
    return _wire(mavlink2.MAVLink_gps_raw_int_message(
        0, fix, 244539000, 543773000, 12000, eph, 180, 0, 65535, sats, 0, h_acc_mm,
        2 * h_acc_mm, 30, 0, 0))


def test_rtk_gps_with_hdop_1_21_and_h_acc_20_mm_is_accurate_enough():
    g = mavlink_to_si(gps_raw(mavlink2.GPS_FIX_TYPE_RTK_FIXED, 121, 20), 0.0)
    assert g.hdop == pytest.approx(1.21) and g.h_acc_m == pytest.approx(0.020)
    acc = position_accuracy(g)
    assert acc.value_m == pytest.approx(0.020) and acc.source == "GPS_RAW_INT.h_acc"
    assert acc.fix == "RTK fixed"
    assert accuracy_refusal(acc, BOUND_M) is None


def test_plain_gps_with_h_acc_2_m_is_refused_and_says_its_fix():
    g = mavlink_to_si(gps_raw(mavlink2.GPS_FIX_TYPE_3D_FIX, 121, 2000), 0.0)
    acc = position_accuracy(g)
    assert acc.value_m == pytest.approx(2.0)
    short, full = accuracy_refusal(acc, BOUND_M)
    assert short == "pos accuracy 2.00m 3D fix > 0.10m" and len(short) <= 50
    assert "2.00 m (GPS_RAW_INT.h_acc, 3D fix, HDOP 1.21) > 0.10 m" in full


@pytest.mark.parametrize("eph", [1, 5, 121, 9999])
def test_eph_alone_is_never_read_as_metres(eph):
    # h_acc = 0: what ArduPilot sends when the receiver gives no accuracy (AP_GPS.cpp)
    g = mavlink_to_si(gps_raw(mavlink2.GPS_FIX_TYPE_RTK_FIXED, eph, 0), 0.0)
    assert g.h_acc_m is None
    acc = position_accuracy(g)
    assert acc.value_m is None
    short, full = accuracy_refusal(acc, BOUND_M)
    assert short.startswith("pos accuracy unknown") and "refused to clean" in full


def test_no_fix_is_unknown_even_with_an_h_acc():
    g = mavlink_to_si(gps_raw(mavlink2.GPS_FIX_TYPE_NO_FIX, 65535, 20), 0.0)
    assert g.hdop is None
    assert position_accuracy(g).value_m is None


def test_px4_estimator_accuracy_when_the_gps_gives_none():
    g = mavlink_to_si(gps_raw(mavlink2.GPS_FIX_TYPE_3D_FIX, 90, 0), 0.0)
    est = mavlink_to_si(_wire(mavlink2.MAVLink_estimator_status_message(
        0, 0, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.03, 0.05)), 0.0)
    acc = position_accuracy(g, est)
    assert acc.value_m == pytest.approx(0.03)
    assert acc.source == "ESTIMATOR_STATUS.pos_horiz_accuracy"
    nan = mavlink_to_si(_wire(mavlink2.MAVLink_estimator_status_message(
        0, 0, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, math.nan, math.nan)), 0.0)
    assert position_accuracy(g, nan).value_m is None


def test_ekf_status_report_variance_is_kept_as_a_ratio_not_an_accuracy():
    ekf = mavlink_to_si(_wire(mavlink2.MAVLink_ekf_status_report_message(
        mavlink2.EKF_POS_HORIZ_ABS, 0.1, 0.02, 0.1, 0.1, 0.0, 0.0)), 0.0)
    assert ekf.pos_horiz_test_ratio == pytest.approx(0.02)
    g = mavlink_to_si(gps_raw(mavlink2.GPS_FIX_TYPE_3D_FIX, 90, 0), 0.0)
    assert position_accuracy(g, None).value_m is None


@pytest.mark.parametrize("flavor", ["arducopter", "px4"])
@pytest.mark.parametrize("err, fix", [(0.02, 6), (0.2, 5), (2.0, 3)])
def test_simulator_gps_raw_int_and_what_the_companion_makes_of_it(flavor, err, fix):
    async def run():
        world = World(gps_error_m=err, seed=3)
        async with start_sim(flavor, ["udpin:127.0.0.1:0"], world=world) as sim:
            link = await MavLink.connect(f"udpout://127.0.0.1:{sim.address(0)[1]}",
                                         wait_heartbeat_s=5.0)
            ap = Autopilot(link)
            sub = link.subscribe("GPS_RAW_INT", maxsize=64)
            try:
                await ap.start(5.0)
                await ap.wait_ready(60.0)
                raw = None
                while raw is None or raw.fix_type < 3:
                    raw = await sub.get()
                vehicle = AutopilotVehicle(ap, (0.0, 0.0, 0.0))
                return raw, vehicle.position_accuracy_detail(), ap.interval_results
            finally:
                sub.close()
                await ap.close()
                await link.close()
    raw, acc, intervals = run_lockstep(run())
    assert raw.fix_type == fix
    # eph is HDOP x 100 with a plausible HDOP, not the error in cm
    assert 50 <= raw.eph <= 250 and raw.epv > raw.eph
    assert raw.h_acc == round(err * 1000) and raw.v_acc == round(1.5 * err * 1000)
    assert raw.vel_acc > 0
    assert acc.value_m == pytest.approx(err) and acc.source == "GPS_RAW_INT.h_acc"
    assert acc.fix_type == fix
    assert (accuracy_refusal(acc, BOUND_M) is None) == (err <= BOUND_M)
    # ESTIMATOR_STATUS is asked of PX4 only, and the simulated PX4 streams it
    assert ("ESTIMATOR_STATUS" in intervals) == (flavor == "px4")
    if flavor == "px4":
        assert intervals["ESTIMATOR_STATUS"] == "ok"
