"""The simulator computes the flight it computed before it was made faster (issue 12).

The reference (``tests/data/sim_reference.json``, see ``tests/sim_reference.py``) is the
one-panel flight recorded on main at 48bb8e4; this flies it again with today's code. The runs are
deterministic (two recordings on the same code are bit-identical), so the tolerances below only
leave room for rounding-level changes of the arithmetic (a reordered sum, a math.cos for an
np.cos) that a closed loop carries on: the trajectory sampled at 1 Hz within 2 cm / 0.5° /
0.01 rad (joints) / 3 mm (counterweight) / 0.3 N (brush force) / 0.001 (charge), the summary's
times within 1 s, energy within 0.5 %, pitch errors within 0.05° RMS / 0.3° max, the CoG shift
within 0.1 % of L_x*, and the panel's cleaned fraction within 0.3 %.

A commit that changes what the flight computes on purpose (a controller gain, an executor
rule) re-records the reference with ``python tests/sim_reference.py --record`` and says so in its
message; a speed-up never needs to.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from sim_reference import REFERENCE, fly_reference

TRAJ_TOL = {"n": 0.02, "e": 0.02, "d": 0.02, "roll": math.radians(0.5),
            "pitch": math.radians(0.5), "yaw": math.radians(0.5), "q1": 0.01, "q2": 0.01,
            "d_c": 0.003, "fn": 0.3, "soc": 0.001}
SUMMARY_TOL = {"flight_time_s": 1.0, "cleaning_time_s": 1.0, "sim_time_s": 1.0,
               "duration_s": 1.0, "rms_pitch_err_deg": 0.05, "max_pitch_err_deg": 0.3,
               "max_cog_shift_pct": 0.1, "mean_cog_shift_pct": 0.1, "motor_imbalance_rms": 0.01,
               "cleaned_fraction": 0.003}
REL_TOL = {"energy_j": 0.005}


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    ref = json.loads(REFERENCE.read_text())
    return ref, fly_reference(Path(tmp_path_factory.mktemp("reference")))


def _close(key: str, got: object, want: object) -> bool:
    if key in SUMMARY_TOL:
        return abs(float(got) - float(want)) <= SUMMARY_TOL[key]  # type: ignore[arg-type]
    if key in REL_TOL:
        return abs(float(got) - float(want)) <= REL_TOL[key] * abs(float(want))  # type: ignore[arg-type]
    return got == want


@pytest.mark.slow
def test_summary_and_panel_metrics_as_recorded(flown) -> None:
    ref, now = flown
    for part in ("summary", "panel"):
        for key, want in ref[part].items():
            assert _close(key, now[part][key], want), (part, key, now[part][key], want)


@pytest.mark.slow
def test_trajectory_as_recorded(flown) -> None:
    ref, now = flown
    cols = ref["columns"]
    assert now["columns"] == cols
    a, b = ref["trajectory"], now["trajectory"]
    assert len(a) > 200 and abs(len(a) - len(b)) <= 1
    worst = dict.fromkeys(TRAJ_TOL, 0.0)
    for ra, rb in zip(a, b):
        assert rb[0] == pytest.approx(ra[0], abs=1e-6)  # the same sampling instants
        for i, c in enumerate(cols[1:], start=1):
            if ra[i] is None or rb[i] is None:
                assert ra[i] is rb[i] is None, (c, ra[0])
                continue
            d = abs(rb[i] - ra[i])
            if c in ("roll", "pitch", "yaw"):
                d = abs((rb[i] - ra[i] + math.pi) % (2 * math.pi) - math.pi)
            worst[c] = max(worst[c], d)
    bad = {c: w for c, w in worst.items() if w > TRAJ_TOL[c]}
    assert not bad, f"trajectory off the reference (worst, tolerance): " \
        f"{ {c: (w, TRAJ_TOL[c]) for c, w in bad.items()} }"
