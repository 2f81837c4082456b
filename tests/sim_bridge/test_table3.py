"""Section VI / Table 3 reproduced with the ``paper-bench`` airframe (MODEL-NOTES conventions).

Positions: the paper prints p_n^M as (x, −z) in cm (the second number is a height, F_M is z down).
Tolerance 0.01 cm: half a unit of the printed last digit (0.005 cm) plus the fit's uncertainty
(d_n and α_n are fitted to 0.1 mm / 0.1°: 0.005 cm). Printed x of rows I and II are misprints
(MODEL-NOTES), their norms were computed from the misprinted x; row IV's Δq is (34, −19).
The slider column is NOT reproducible from Table 2 (docs/model-notes.md): ours is asserted with
the uncertainty Table 2's printed digits give it, the paper's beside it.
"""

import math

import numpy as np
import pytest

from mission import cog
from mission.airframe import load_airframe
from mission.cog import slider_limits, static_slider_setpoint, system_cog
from mission.kinematics import forward_kinematics, servo_to_link
from sim_bridge.hook_bench import L_X_STAR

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
# ours, computed once and pinned: x of the misprinted rows (cm), the static law's d_c* (cm)
OUR_X_CM = {"I": 51.16, "II": 51.82}
OUR_D_STAR_CM = {"I": 18.46, "II": 31.45, "III": 32.79, "IV": 40.07}
# uncertainty of d_c* from Table 2's printed digits (each mass ± half its last digit, lengths
# ± 0.5 mm / 0.05 mm, angles ± 0.05°, d_n ± 0.1 mm, α_n ± 0.1°), root sum of squares, cm
D_STAR_UNC_CM = {"I": 0.19, "II": 0.17, "III": 0.30, "IV": 0.37}

HALF_DIGIT = {("base", "m_M_kg"): 5e-4, ("base", "m_M1_kg"): 5e-4, ("base", "m_M2_kg"): 5e-4,
              ("arm", "m1_kg"): 5e-5, ("arm", "m2_kg"): 5e-5, ("arm", "m3_kg"): 5e-5,
              ("arm", "m4_kg"): 5e-5, ("slider", "m_s_kg"): 5e-4, ("slider", "m_c_kg"): 5e-4,
              ("brush", "m_n_kg"): 5e-4, ("arm", "L1_m"): 5e-4, ("arm", "L2_m"): 5e-4,
              ("arm", "L3_m"): 5e-4, ("arm", "L4_m"): 5e-4, ("base", "R1_m"): 5e-5,
              ("base", "R2_m"): 5e-5, ("base", "phi1_deg"): 0.05, ("base", "phi2_deg"): 0.05,
              ("brush", "d_n_m"): 1e-4, ("brush", "alpha_n_deg"): 0.1}


def _q(servo_deg):
    return servo_to_link(np.radians(servo_deg))


def _brush_cm(servo_deg, af=AF):
    p = forward_kinematics(af, _q(servo_deg)).brush
    return np.array([p[0], -p[1]]) * 100


def _d_star_cm(servo_deg, af=AF):
    """Static law (2) about the bench's reference, the CoG of the initial pose with d_c = 7.5 cm
    (section III-A; airframe cog.reference = "initial-pose"), unsaturated."""
    return float(static_slider_setpoint(af, _q(servo_deg))) * 100


def _table2_rss(fn):
    """Root sum of squares of fn's change when each Table 2 value moves by half a unit of its
    printed last digit (the model uncertainty of a figure computed from Table 2)."""
    base = np.asarray(fn(AF), dtype=float)
    dev = []
    for (sec, key), h in HALF_DIGIT.items():
        sub = getattr(AF, sec)
        af = AF.model_copy(update={sec: sub.model_copy(update={key: getattr(sub, key) + h})})
        dev.append(np.asarray(fn(af), dtype=float) - base)
    return np.sqrt((np.array(dev) ** 2).sum(axis=0))


def test_print_table3_paper_vs_computed():
    lo, hi = slider_limits(AF)
    lines = [f"{'row':4} {'q_a,f':>10} {'p_n paper':>17} {'p_n ours':>17} {'|p| paper':>9} "
             f"{'|p| ours':>8} {'d_c paper':>9} {'d_c* ours':>9} {'d_c ours':>8}"]
    p0 = _brush_cm(Q_INIT)
    lines.append(f"{'init':4} {Q_INIT!s:>10} {'(45.05, 5.37)':>17} "
                 f"({p0[0]:6.2f}, {p0[1]:6.2f}) {'33.94*':>9} {np.hypot(*p0):8.2f} "
                 f"{D_C_INIT_CM:9.2f} {_d_star_cm(Q_INIT):9.2f} {D_C_INIT_CM:8.2f}")
    for name, q, _, d_paper, p_paper, n_paper in TABLE3:
        p = _brush_cm(q)
        d = _d_star_cm(q)
        d_sat = min(max(d, lo * 100), hi * 100)
        flag = "*" if name in MISPRINTED_X else " "
        lines.append(f"{name:4} {q!s:>10} ({p_paper[0]:6.2f}{flag},{p_paper[1]:6.2f}) "
                     f"({p[0]:6.2f}, {p[1]:6.2f}) {n_paper:8.2f}{flag} {np.hypot(*p):8.2f} "
                     f"{d_paper:9.2f} {d:9.2f} {d_sat:8.2f}")
        # the height of every row and the x of the correctly printed rows: ±0.01 cm (above)
        assert p[1] == pytest.approx(p_paper[1], abs=TOL_CM), name
        if name in MISPRINTED_X:
            assert p[0] == pytest.approx(OUR_X_CM[name], abs=0.005), name   # ours, pinned
        else:
            assert p[0] == pytest.approx(p_paper[0], abs=TOL_CM), name
            assert np.hypot(*p) == pytest.approx(n_paper, abs=TOL_CM), name
        # d_c*: ours ± Table 2's digits; the paper's column is 5.5-7.3 cm less travel (below)
        assert d == pytest.approx(OUR_D_STAR_CM[name], abs=D_STAR_UNC_CM[name] + 0.005), name
        assert d_sat == pytest.approx(min(OUR_D_STAR_CM[name], 37.725), abs=D_STAR_UNC_CM[name])
    # the initial pose: the bench's reference is its own CoG, so d_c* is the 7.5 cm start
    assert _d_star_cm(Q_INIT) == pytest.approx(D_C_INIT_CM, abs=1e-9)
    lines.append("* misprint in the paper (MODEL-NOTES.md); d_c ours: static law (2) holding the "
                 "initial CoG with Table 2's m_c = 100 g, then saturated by (4)")
    print("\n" + "\n".join(lines))


def test_d_star_uncertainty_is_what_table2s_digits_give():
    got = _table2_rss(lambda af: [_d_star_cm(r[1], af) for r in TABLE3])
    assert got == pytest.approx([D_STAR_UNC_CM[r[0]] for r in TABLE3], abs=0.01)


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


def test_slider_column_fits_a_heavier_moving_mass():
    """The paper's d_c,ss column (13.0 / 17.5 / 18.6 / 21.5 cm) is (2) with an effective moving
    mass of 231 g, not Table 2's 100 g: fitted by least squares, the column then agrees within
    0.75 cm (row I; the others within 0.4 cm), against 5.5-18.6 cm with 100 g. Row IV's 100 g
    set-point (40.1 cm) is beyond the 400 mm rail: (4) saturates it at 37.725 cm."""
    heavy = AF.model_copy(update={"slider": AF.slider.model_copy(update={"m_c_kg": 0.231})})
    paper = np.array([r[3] for r in TABLE3])
    fit = np.array([_d_star_cm(r[1], heavy) for r in TABLE3])
    ours = np.array([_d_star_cm(r[1]) for r in TABLE3])
    assert np.abs(fit - paper).max() == pytest.approx(0.75, abs=0.05)
    assert np.abs(fit - paper)[1:].max() < 0.4
    assert (ours - paper).min() > 5.0
    assert list(np.argsort(ours)) == list(np.argsort(paper))     # the same ordering
    assert ours[-1] > slider_limits(AF)[1] * 100


# ---- Fig. 21's final CoG: which unstated parameter moves which number ------------------------
def _final_cog_pct(af, compensator=True, ref_x=0.0):
    """Mean over I-IV of the final p̄_x − ref_x (F_M, % of L_x*) with the static law's slider
    (compensated, as On-During ends) or without rail and counterweight."""
    vals = []
    for r in TABLE3:
        q = _q(r[1])
        d = float(cog.static_law(af, q)) if compensator else 0.0
        vals.append(system_cog(af, q, d, compensator=compensator)[0] - ref_x)
    return 100 * float(np.mean(vals)) / L_X_STAR


def test_fig21_final_cog_ours_and_what_would_give_the_papers():
    """Ours (Table 2, rail mid-rail, 100 g, p̄ in F_M): 11.00 % compensated, 32.77 % without the
    slider; the paper: 3.93 % and 38.5 %. Tolerance for each figure: ±0.005 for the paper's last
    digit plus ours' Table 2 uncertainty (±0.05 %, propagated as in the slider column).

    * The compensated figure is the initial pose's CoG (the law holds it): the rail's CoG at the
      rail's far end (−434.8 mm, all of m_s there) gives 4.08 %, section II-F's 0.5 kg
      counterweight 3.88 %; the hook and the p̄ reference do not move it relative to the arm.
    * The no-slider figure depends on neither the rail, the counterweight nor the hook: only a
      different origin can move it; joint 1's (x = −34.8 mm) gives 38.72 %.
    * Both at once cannot be had: their difference, 34.6 % in the paper, 21.8 % ours, is the
      same for every origin and hook; with the rail at its far end it is 28.7 %.
    We keep Table 2 (docs/model-notes.md gives the reasons)."""
    unc = _table2_rss(lambda af: [_final_cog_pct(af), _final_cog_pct(af, False)])
    assert unc.max() < 0.055
    C, X = _final_cog_pct(AF), _final_cog_pct(AF, False)
    assert C == pytest.approx(11.00, abs=0.005 + 0.05)          # paper 3.93
    assert X == pytest.approx(32.77, abs=0.005 + 0.05)          # paper 38.5
    far = AF.model_copy(update={"slider": AF.slider.model_copy(
        update={"rail_cog_m": (AF.joint_positions[0, 0] - AF.slider.L_s_m, -0.04207)})})
    heavy = AF.model_copy(update={"slider": AF.slider.model_copy(update={"m_c_kg": 0.5})})
    assert _final_cog_pct(far) == pytest.approx(4.08, abs=0.055)      # paper 3.93
    assert _final_cog_pct(heavy) == pytest.approx(3.88, abs=0.055)    # paper 3.93
    for af in (far, heavy):   # neither moves the arm-only figure
        assert _final_cog_pct(af, False) == pytest.approx(X, abs=1e-9)
    J1x = AF.joint_positions[0, 0]
    assert _final_cog_pct(AF, False, J1x) == pytest.approx(38.72, abs=0.055)   # paper 38.5
    for ref in (0.0, J1x, AF.base.x_M_m, -AF.base.x_M_m):
        assert (_final_cog_pct(AF, False, ref) - _final_cog_pct(AF, True, ref)
                == pytest.approx(21.77, abs=0.055))                   # paper 34.6
    assert _final_cog_pct(far, False) - _final_cog_pct(far) == pytest.approx(28.69, abs=0.055)
