"""The scan step at a panel's approach and press control in the loop (issue 17).

Unit tests of the refusal rule (companion/align.py) and of the press loop on the simulator's
arm plant (companion/press.py ``PressLoop``); the flights (marked slow) fly the tiny mission
with its panel moved away from where the file says, the file stating its uncertainty."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.align import PanelAligner
from companion.cli.fly import FlyConfig, fly_mission
from companion.press import PressLoop
from companion.summary import read_events
from mission.alignment import pose_errors
from mission.loader import load_mission
from sim_bridge.world import Panel
from tests.helpers.flights import PANEL, TINY
from tests.helpers.holder_rig import LEVEL as level
from tests.helpers.holder_rig import holder_rig

UNC = "pose_uncertainty: {position_m: 0.3, tilt_deg: 3, azimuth_deg: 5}\n"


def _mission(d: Path, uncertain: bool = True) -> Path:
    text = TINY.replace("panels:\n", (UNC if uncertain else "") + "panels:\n")
    text += PANEL.format(pid="T1", east=1.0, w=0.30, length=0.25)
    d.mkdir(parents=True, exist_ok=True)
    p = d / "tiny.yaml"
    p.write_text(text)
    return p


def test_only_panels_with_an_uncertain_pose_are_scanned_and_get_the_relative_rule(tmp_path):
    m = load_mission(_mission(tmp_path))
    al = PanelAligner(m, None)
    assert al.wants("T1") and not al.wants("nope")
    # not scanned yet: the absolute rule (2 m plain GPS refused, 2 cm RTK allowed)
    assert al.accuracy_refusal("T1", 2.0, 0.10) is not None
    assert al.accuracy_refusal("T1", 0.02, 0.10) is None
    assert al.supervised("T1", 2.0) == 2.0
    al.scanning = "T1"       # while its scan runs, the supervisor does not judge the accuracy
    assert al.supervised("T1", 2.0) is None
    al.scanning = None
    # scanned: fit sigma 5 mm, 100 s from the scan to the last stroke, tau 60 s
    al._relative["T1"] = (0.005, 100.0)
    want = math.hypot(0.005, 0.02 * math.sqrt(2 * (1 - math.exp(-100 / 60))))
    assert al.relative_accuracy("T1", 0.02) == pytest.approx(want)
    assert al.supervised("T1", 0.02) == pytest.approx(want)
    assert al.accuracy_refusal("T1", 0.02, 0.10) is None
    # a plain GPS vehicle drifts ~1 m over the panel: refused on the panel-relative figure
    why = al.accuracy_refusal("T1", 0.8, 0.10)
    assert why is not None and "panel-relative" in why[1]
    assert al.accuracy_refusal("T1", None, 0.10) is not None
    al.forget("T1")
    assert al.supervised("T1", 0.02) == 0.02
    # a mission without pose_uncertainty: nothing is scanned, the rule is the old one
    plain = PanelAligner(load_mission(_mission(tmp_path / "b", uncertain=False)), None)
    assert not plain.wants("T1")


def test_coarse_then_fine_only_on_a_panel_four_footprint_radii_both_ways():
    from companion.align import AlignConfig
    cfg = AlignConfig()
    rho = float(cfg.beam.radius(0.6))                    # ~8 cm at the RTK scan's standoff
    assert cfg.coarse_for(0.65, 0.42, 0.6)               # rooftop-3's panels
    assert not cfg.coarse_for(0.30, 0.25, 0.6)           # the tiny mission's
    assert cfg.coarse_for(4 * rho, 1.0, 0.6) and not cfg.coarse_for(4 * rho - 1e-3, 1.0, 0.6)
    assert not AlignConfig(coarse_fine=False).coarse_for(0.65, 0.42, 0.6)


def test_press_loop_brings_the_holder_back_to_mid_travel_on_a_panel_3cm_high():
    """The loop's shift along the normal moves the brush (here: the plant's base, as the
    arm's pose correction does), the holder read back through the simulated sensor."""
    # the panel 3 cm higher than where the brush point is planned (a fit's offset error)
    hw, sa, clock = holder_rig(panel_up_m=0.03)
    p0 = sa.arm.af.brush.nominal_press_m
    events = []
    loop = PressLoop(hw.holder, lambda pid: p0, {"P"},
                     event=lambda t, kind, **f: events.append((kind, f)))
    fixed = PressLoop(hw.holder, lambda pid: p0, {"P"})
    fixed.enabled = False
    for ctl, stroke in ((fixed, "1/1"), (loop, "1/1")):
        sa.arm.base_pose = ((0.0, 0.0, -1.0 + p0), level)
        for _k in range(1000):                        # 20 s at 50 Hz
            clock.t += 0.02
            shift = ctl.step(clock.t, "P", stroke, 0.02)
            sa.arm.base_pose = ((0.0, 0.0, -1.0 + p0 + shift), level)
        ctl.end_stroke()
    assert loop.step(clock.t, "other", "1/1", 0.02) == 0.0   # not a scanned panel
    f_fixed = fixed.strokes[0]["mid_travel_fraction"]
    f_loop = loop.strokes[0]["mid_travel_fraction"]
    assert f_fixed < 0.5 < 0.9 <= f_loop, (f_fixed, f_loop)
    assert events and events[0][0] == "holder" and events[0][1]["panel"] == "P"


def _fly_perturbed(tmp: Path, gps_error_m: float, move=(0.1, -0.05, -0.05), dtilt=2.0,
                   daz=3.0):
    truth: dict[str, Panel] = {}

    def hook(world):
        p = world.panels[0]
        q = Panel(p.id, (p.corner_ned[0] + move[0], p.corner_ned[1] + move[1],
                         p.corner_ned[2] + move[2]), p.azimuth_rad + math.radians(daz),
                  p.tilt_rad + math.radians(dtilt), p.width_m, p.length_m)
        world.panels[0] = q
        if world.arm.panels is not world.panels:
            world.arm.panels[0] = q
        truth["world"] = q
        truth["offset"] = np.asarray(q.corner_ned) - np.asarray(p.corner_ned)

    cfg = FlyConfig(mission=str(_mission(tmp)), sim=True, quiet=True, takeoff_alt=2.0,
                    flight_dir=str(tmp / "f"), gps_error_m=gps_error_m)
    s = fly_mission(cfg, progress=False, world_hook=hook)
    return s, read_events(tmp / "f" / "events.jsonl"), truth


@pytest.mark.slow
def test_a_moved_panel_is_found_replanned_and_cleaned_with_rtk(tmp_path):
    s, ev, truth = _fly_perturbed(tmp_path, 0.02)
    p = s["panels"][0]
    assert p["status"] == "cleaned", p
    assert p["cleaned_fraction"] >= 0.98, p          # issue 17; measured 1.0 (seed 0)
    al = [e for e in ev if e["kind"] == "alignment"]
    assert len(al) == 1 and al[0]["refused"] is None
    # the summary's per-panel report: estimate vs mission and vs the truth (the sim knows it)
    rep = s["alignment"]
    assert [r["panel"] for r in rep] == ["T1"] and rep[0]["estimated"] is not None
    err = rep[0]["error_vs_truth"]
    # issue 17's bounds: the plane within 1 cm and 1 deg. Measured at seed 0: offset 5.5 mm,
    # tilt 0.04 deg, azimuth 3.4 deg, corner 15 mm (before the sweeps ran to their ends and
    # the fit left out sweeps with few interior readings: 16 mm, 2.4, 11 deg against the
    # prior's 9.5 deg gate, 30 mm)
    assert abs(err["offset_m"]) < 0.01 and err["tilt_deg"] < 1.0, err
    assert err["azimuth_deg"] < 6.0 and err["corner_m"] < 0.04, err
    # the same error computed here from the world's panel, independently of the report
    m = load_mission(tmp_path / "tiny.yaml").panels[0]
    w = truth["world"]
    est = rep[0]["estimated"]
    mine = pose_errors(np.asarray(est["corner_ned_m"]), math.radians(est["azimuth_deg"]),
                       math.radians(est["tilt_deg"]), np.asarray(m.corner_ned_m) + truth["offset"],
                       w.azimuth_rad, w.tilt_rad, w.width_m, w.length_m)
    assert mine["corner_m"] == pytest.approx(err["corner_m"], abs=1e-4)
    holder = [e for e in ev if e["kind"] == "holder"]
    assert len(holder) == p["strokes_done"] == p["strokes_planned"]
    # the holder in the middle half of its travel over >= 95 % of every stroke (issue 17):
    # measured 1.0 / 1.0 / 1.0 / 0.989 / 1.0 (seed 0; 0.67 / 0.73 / 0.99 / 0.85 / 0.07 before
    # the arm held its correction at the joint bound and settled onto each stroke's start;
    # 0.94 on stroke 4 with the 11 deg azimuth error, which started it off the top edge)
    fr = [e["mid_travel_fraction"] for e in holder]
    assert min(fr) >= 0.95, fr
    assert list((tmp_path / "f").glob("scan-*.npz")) and list((tmp_path / "f").glob("scan-*.png"))
    json.dumps(rep)
    # the scan's budget (AlignConfig.budget_s) predicts its sweeps and the moves between them
    # as flown (from the first sweep's start; the old budget, 0.5 m/s and 3 s a move, said
    # 42.5 s for 39.9 s flown before the shaped position target)
    assert al[0]["flown_s"] == pytest.approx(al[0]["budget_s"], rel=0.10), al[0]


@pytest.mark.slow
def test_plain_gps_is_refused_by_the_panel_relative_rule_with_its_reason(tmp_path):
    s, _ev, _ = _fly_perturbed(tmp_path, 2.0)
    p = s["panels"][0]
    assert p["status"] == "skipped" and "search window" in p["reason"], p
    assert p["strokes_done"] == 0


def test_a_coarse_sweep_up_the_slope_trims_the_next_and_moves_the_sweeps_across(tmp_path):
    """The scan step's coarse-then-fine (AlignConfig.coarse_fine): the first sweep up the
    slope finds the panel 0.2 m down-slope of the mission's pose; the second sweep up is
    trimmed to that extent and the sweeps across go onto it (the mission's places would miss
    the panel's lower part)."""
    from mission.alignment import scan_pattern
    from mission.replan import prior_pose
    from sim_bridge.rangefinder import VL53L1X_SHORT

    m = load_mission(_mission(tmp_path))
    panel = m.panels[0]
    prior = prior_pose(panel, 0.02)
    X, U, _ = prior.axes()
    truth = Panel("T1", tuple(np.asarray(panel.corner_ned_m) - 0.2 * U), panel.azimuth_rad,
                  panel.tilt_rad, panel.width_m, panel.length_m)
    O, D, sw = scan_pattern(prior, spacing_m=0.015, lines=2, cross_lines=2)
    ii = sw == 0
    r = VL53L1X_SHORT.ranges(O[ii], D[ii], [truth], ground_down_m=0.0,
                             rng=np.random.default_rng(0))
    al = PanelAligner(m, None)
    keep = np.ones(len(O), bool)
    moved = {k: np.zeros(3) for k in range(4)}
    got = (None, None, O[ii], D[ii], r, sw[ii])
    h = al._refine(prior, O, D, sw, keep, moved, False, got, [0, 1], [2, 3], None)
    assert h is not None and abs(h) < 0.03              # the panel's surface, not the ground
    assert keep[sw != 1].all() and 0 < keep[sw == 1].sum() < 0.7 * (sw == 1).sum()
    # the sweeps across moved down-slope by about the panel's shift, along U
    for j in (2, 3):
        assert float(moved[j] @ U) == pytest.approx(-0.2, abs=0.04)
        assert abs(float(moved[j] @ X)) < 1e-9
    assert not moved[0].any() and not moved[1].any()


def test_the_scan_of_rooftop_3_is_shorter_coarse_then_fine_and_finds_every_panel():
    """bench/alignment.py's pipeline (the flight's scan, fit, re-plan and budget) on
    rooftop-3, one seed: coarse-then-fine (the default) budgets its worst panel's time at
    1.18x the plan's with exact poses (the full scan: 1.25x), and with the poses moved it
    refuses none (R1 was refused when the coarse sweep across took the ground beside the
    panel for it)."""
    import importlib.util

    root = Path(__file__).resolve().parents[2]
    spec = importlib.util.spec_from_file_location("alignment_bench_t", root / "bench" /
                                                  "alignment.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    m = load_mission(root / "examples" / "rooftop-3.yaml")

    def worst(coarse: bool) -> float:
        bench.COARSE_FINE = coarse
        rows = bench.run_case(m, "rtk", 1, exact=True)["rows"]
        assert all(r["refused"] is None for r in rows), rows
        return max((r["plan_s"] + r["scan_s"]) / r["plan_s"] for r in rows)

    fine, full = worst(True), worst(False)
    assert fine < 1.20 < 1.23 < full, (fine, full)      # measured 1.184, 1.249
    bench.COARSE_FINE = True
    moved = bench.run_case(m, "rtk", 1)["rows"]
    assert [r["refused"] for r in moved] == [None] * 3, moved
    assert max(r["tilt_deg"] for r in moved) < 1.0
