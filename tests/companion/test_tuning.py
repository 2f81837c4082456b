"""The pitch-tuning warning (companion.tuning): the machine's composite inertia, the mixer's
authorities, the wanted pitch/roll rate-gain ratio, and the check against a simulated
autopilot's parameters over a real pymavlink link."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.link import MavLink
from companion.loops import stow_pose
from companion.tuning import RATE_P_PARAMS, check_rate_gains, preflight_tuning, scaled_pitch_gains
from companion.vehicle import Autopilot
from mission.airframe import load_airframe
from mission.cog import composite_inertia, static_slider_setpoint
from mission.motors import pitch_roll_gain_ratio, roll_pitch_authority
from sim_bridge.clock import run_lockstep
from sim_bridge.server import start_sim
from sim_bridge.world import World

F550 = load_airframe("f550")
QUAD_X = ((45.0, 1), (-135.0, 1), (-45.0, -1), (135.0, -1))


def test_composite_inertia_is_the_simulated_vehicles_own():
    """The companion's model of the inertia and the plant's agree to rounding: same masses,
    same poses, the parallel-axis theorem about the composite CoG."""
    w = World(F550, physics_hz=400)
    for _ in range(5):
        w.step()
    J = w.vehicle._J
    mine = composite_inertia(F550, np.asarray(w.arm.q_a), float(w.arm.d_c))
    np.testing.assert_allclose(mine, (J[0], J[4], J[8]), rtol=1e-9)
    # the arm lies in the x-z plane: pitch carries it, roll hardly does
    assert mine[1] / mine[0] > 2.5


def test_roll_pitch_authority_of_ardupilot_mixers():
    """AP_MotorsMatrix factors normalised to 0.5: hexa-X has sqrt(3)/1.5 = 1.155x more pitch
    than roll authority; quad-X the same in both."""
    r, p = roll_pitch_authority()
    assert r == pytest.approx(1.5) and p == pytest.approx(math.sqrt(3))
    r4, p4 = roll_pitch_authority(QUAD_X)
    assert r4 == pytest.approx(p4)


def test_the_f550_wants_two_and_a_half_to_three_and_a_half_times_the_roll_gain_in_pitch():
    """Stowed, with the counterweight at section VI's 7.5 cm: 2.47; where the static law
    puts it for the stowed arm (32 cm back, balancing the brush 45 cm forward): 3.50."""
    q = stow_pose(F550)
    assert pitch_roll_gain_ratio(F550, q, 0.075) == pytest.approx(2.47, abs=0.01)
    k = pitch_roll_gain_ratio(F550, q, float(static_slider_setpoint(F550, q)))
    assert k == pytest.approx(3.50, abs=0.01)
    # a bare frame (the arm's mass removed) would want the roll gain
    ixx, iyy, _ = (F550.hexacopter.Ixx_kgm2, F550.hexacopter.Iyy_kgm2, 0)
    assert iyy / ixx * 1.5 / math.sqrt(3) < 1.0 < k


def test_stock_gains_are_too_soft_scaled_ones_fit_and_five_times_is_too_stiff():
    stock = check_rate_gains(0.135, 0.135, 2.47)
    assert not stock.ok
    assert "too soft" in stock.message() and "ATC_RAT_PIT_P 0.135" in stock.message()
    assert "scale the pitch rate P/I/D by 2.47" in stock.message()
    assert len(stock.short()) <= 50
    assert check_rate_gains(0.135, 0.135 * 2.47, 2.47).ok
    assert check_rate_gains(0.135, 0.30, 2.47).ok          # within the factor-2 tolerance
    stiff = check_rate_gains(0.135, 5 * 0.135 * 2.47, 2.47)
    assert not stiff.ok and "too stiff" in stiff.message()
    with pytest.raises(ValueError, match="ATC_RAT_RLL_P 0"):
        check_rate_gains(0.0, 0.135, 2.47)
    assert scaled_pitch_gains({"P": 0.135, "I": 0.135, "D": 0.0036}, 2.0) == {
        "ATC_RAT_PIT_P": 0.27, "ATC_RAT_PIT_I": 0.27, "ATC_RAT_PIT_D": 0.0072}


class _Mission:
    airframe = F550


def _preflight(flavor: str, params: dict[str, float] | None = None):
    said: list[tuple[str, int]] = []

    async def run():
        world = World(F550, seed=1)
        async with start_sim(flavor, ["udpin:127.0.0.1:0"], world=world,
                             params=params) as sim:
            link = await MavLink.connect(f"udpout://127.0.0.1:{sim.address(0)[1]}",
                                         wait_heartbeat_s=5.0)
            ap = Autopilot(link)
            try:
                await ap.start(5.0)
                return await preflight_tuning(ap, _Mission(), stow_pose(F550),
                                              notify=lambda t, s: said.append((t, s)))
            finally:
                await ap.close()
                await link.close()
    return run_lockstep(run()), said


@pytest.mark.parametrize("flavor", ["arducopter", "px4"])
def test_the_simulated_autopilot_reports_gains_tuned_for_its_machine(flavor):
    """Our simulated controller is tuned on the vehicle's inertia in both axes at its initial
    pose (counterweight at 7.5 cm: ratio 2.47); the companion checks the flying pose
    (counterweight at the static set-point: 3.50): within the tolerance, no warning."""
    chk, said = _preflight(flavor)
    assert chk is not None and chk.params == RATE_P_PARAMS[flavor]
    assert chk.ratio == pytest.approx(2.47, abs=0.01)
    assert chk.wanted_ratio == pytest.approx(3.50, abs=0.01)
    assert chk.ok and said == []


def test_an_autopilot_with_bare_frame_pitch_gains_gets_the_warning():
    chk, said = _preflight("arducopter", {"ATC_RAT_PIT_P": 0.135})
    assert chk is not None and not chk.ok
    assert said == [(chk.short(), 4)] and said[0][0].startswith("PS tune pitch")
