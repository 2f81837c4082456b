"""Section VI / Table 3 reproduced with the ``paper-bench`` airframe (MODEL-NOTES conventions).

Positions: the paper prints p_n^M as (x, −z) in cm (the second number is a height, F_M is z down).
Tolerance 0.01 cm, one unit of the printed last digit: d_n and α_n are fitted to 0.1 mm / 0.1°,
so agreement to half a unit cannot be promised. Printed x of rows I and II are misprints
(MODEL-NOTES), their norms were computed from the misprinted x; row IV's Δq is (34, −19).
The slider column is NOT reproducible from Table 2 (MODEL-NOTES): ours is printed beside it.
"""

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from mission.cog import slider_limits, static_slider_setpoint, system_cog
from mission.kinematics import forward_kinematics, servo_to_link

AF = load_airframe("paper-bench")
Q_INIT = (105.0, 115.0)
D_C_INIT_CM = 7.5
TOL_CM = 0.01
# scenario, q_a,f (servo deg), Δq_a,f as printed, d_c,ss (cm), p_n^M (x, -z) cm, ‖p_n^M‖ cm
TABLE3 = [
    ("I", (109, 96), (4, -19), 13.00, (41.17, -12.13), 42.92),
    ("II", (118, 117), (13, 2), 17.50, (47.83, 0.79), 47.84),
    ("III", (123, 96), (18, -19), 18.60, (54.86, -20.01), 58.40),
    ("IV", (139, 96), (24, -19), 21.50, (56.33, -24.83), 61.56),
]
MISPRINTED_X = {"I", "II"}
MISPRINTED_DQ = {"IV": (34, -19)}


def _brush_cm(servo_deg):
    p = forward_kinematics(AF, servo_to_link(np.radians(servo_deg))).brush
    return np.array([p[0], -p[1]]) * 100


def _our_slider_cm(servo_deg):
    """Static law (2) holding the CoG of the initial pose with d_c = 7.5 cm (section III-A)."""
    ref = system_cog(AF, servo_to_link(np.radians(Q_INIT)), D_C_INIT_CM / 100)[0]
    d = static_slider_setpoint(AF, servo_to_link(np.radians(servo_deg)), reference_x=ref)
    return float(d) * 100


def test_print_table3_paper_vs_computed():
    lo, hi = slider_limits(AF)
    lines = [f"{'row':4} {'q_a,f':>10} {'p_n paper':>17} {'p_n ours':>17} {'|p| paper':>9} "
             f"{'|p| ours':>8} {'d_c paper':>9} {'d_c* ours':>9} {'d_c ours':>8}"]
    p0 = _brush_cm(Q_INIT)
    lines.append(f"{'init':4} {Q_INIT!s:>10} {'(45.05, 5.37)':>17} "
                 f"({p0[0]:6.2f}, {p0[1]:6.2f}) {'33.94*':>9} {np.hypot(*p0):8.2f} "
                 f"{D_C_INIT_CM:9.2f} {D_C_INIT_CM:9.2f} {D_C_INIT_CM:8.2f}")
    for name, q, _, d_paper, p_paper, n_paper in TABLE3:
        p = _brush_cm(q)
        d = _our_slider_cm(q)
        flag = "*" if name in MISPRINTED_X else " "
        lines.append(f"{name:4} {q!s:>10} ({p_paper[0]:6.2f}{flag},{p_paper[1]:6.2f}) "
                     f"({p[0]:6.2f}, {p[1]:6.2f}) {n_paper:8.2f}{flag} {np.hypot(*p):8.2f} "
                     f"{d_paper:9.2f} {d:9.2f} {min(max(d, lo * 100), hi * 100):8.2f}")
    lines.append("* misprint in the paper (MODEL-NOTES.md); d_c ours: static law (2) holding the "
                 "initial CoG with Table 2's m_c = 100 g, then saturated by (4)")
    print("\n" + "\n".join(lines))
    assert len(lines) == len(TABLE3) + 3


def test_initial_configuration():
    p = _brush_cm(Q_INIT)
    assert p == pytest.approx([45.05, 5.37], abs=0.05)   # 0.5 mm
    assert np.hypot(*p) == pytest.approx(45.37, abs=TOL_CM)  # MODEL-NOTES 15, not 33.94


@pytest.mark.parametrize("row", TABLE3, ids=[r[0] for r in TABLE3])
def test_table3_row_positions(row):
    name, q, dq, _, p_paper, n_paper = row
    p = _brush_cm(q)
    assert p[1] == pytest.approx(p_paper[1], abs=TOL_CM)
    if name in MISPRINTED_X:
        # the printed x is not ours, and the printed norm was computed from the printed x
        assert abs(p[0] - p_paper[0]) > 1.0
        assert math.hypot(*p_paper) == pytest.approx(n_paper, abs=TOL_CM)
    else:
        assert p[0] == pytest.approx(p_paper[0], abs=TOL_CM)
        assert np.hypot(*p) == pytest.approx(n_paper, abs=TOL_CM)
    delta = tuple(int(a - b) for a, b in zip(q, Q_INIT))
    assert delta == MISPRINTED_DQ.get(name, dq)
    if name in MISPRINTED_DQ:
        assert delta != dq


def test_slider_column_not_reproducible_with_table2_mass():
    """MODEL-NOTES: (2) with m_c = 100 g needs about twice the paper's slider travel."""
    ours = np.array([_our_slider_cm(r[1]) for r in TABLE3]) - D_C_INIT_CM
    paper = np.array([r[3] for r in TABLE3]) - D_C_INIT_CM
    # the same ordering of the scenarios ...
    assert list(np.argsort(ours)) == list(np.argsort(paper))
    # ... but 1.7-2.4x the travel: an effective moving mass of ~200-240 g would fit instead
    ratio = ours / paper
    assert np.all((ratio > 1.5) & (ratio < 2.6)), ratio
    # row IV's set-point (40.1 cm) is beyond the 400 mm rail: (4) saturates it at 37.725 cm
    assert ours[-1] + D_C_INIT_CM > slider_limits(AF)[1] * 100
