"""Every shipped example flies in the simulator and every panel is at least 98 % cleaned.

rooftop-3 (the README demo) is flown whole by tests/cli/test_fly_sim.py: the suite's one long
end-to-end flight (54 strokes, ~27 simulated minutes, three sorties). latlon
(four pole-top modules given by latitude/longitude, altitudes above mean sea level, 12 m transit)
is flown one module, pole-4 (the farthest from the origin, 90 m east, azimuth 190°): what is
latlon's own, corners from WGS-84 and AMSL heights, is flown by any of its modules, and the four
are the same 20-stroke module (`panelsweep plan examples/latlon.yaml`; all four are planned in
tests/cli/test_cli_plan.py); the whole example is 80 strokes (predicted 27 minutes of
cleaning; some 45 simulated minutes with transits and battery swaps). row-12 is twelve
1.0 × 1.7 m modules, each about 50 simulated minutes and five battery swaps: one module of it
(`--panels P01`: at the 3.7x real time per CPU second of bench/sim_speed.py about 13 CPU
minutes, more than the suite's 10-minute budget by itself) is flown when PANELSWEEP_LONG_TESTS=1
is set (`PANELSWEEP_LONG_TESTS=1 python -m pytest tests/cli/test_examples.py`); the whole row
takes about ten simulated hours (`panelsweep fly --sim examples/row-12.yaml`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from companion.cli import main

ROOT = Path(__file__).resolve().parents[2]


LONG = pytest.mark.skipif(
    not os.environ.get("PANELSWEEP_LONG_TESTS"),
    reason="one row-12 module is ~50 simulated minutes: PANELSWEEP_LONG_TESTS=1 flies it")


@pytest.mark.slow
@pytest.mark.parametrize("example, extra, panels", [
    ("latlon.yaml", ["--panels", "pole-4"], 1),
    pytest.param("row-12.yaml", ["--panels", "P01"], 1, marks=LONG),
])
def test_example_flies_and_every_panel_is_cleaned(tmp_path: Path, example: str,
                                                  extra: list[str], panels: int) -> None:
    out = tmp_path / "summary.json"
    rc = main(["fly", "--sim", str(ROOT / "examples" / example), "--quiet", "--no-plots", *extra,
               "--flight-dir", str(tmp_path / "flight"), "--summary", str(out)])
    s = json.loads(out.read_text())
    assert rc == 0 and s["completed"] is True
    assert s["panels_cleaned"] == panels and s["panels_skipped"] == 0
    for p in s["panels"]:
        assert p["status"] == "cleaned"
        assert p["strokes_done"] == p["strokes_planned"]
        assert p["cleaned_fraction"] >= 0.98, (p["id"], p["cleaned_fraction"])
