"""Every shipped example flies in the simulator and every panel is at least 98 % cleaned.

rooftop-3 (the README demo) is flown by tests/cli/test_fly_sim.py. latlon (four pole-top modules
given by latitude/longitude) is flown whole. row-12 is twelve 1.0 × 1.7 m modules, each about
50 simulated minutes and five battery swaps: one module of it is flown here (`--panels P01`),
the whole row takes about ten simulated hours (`panelsweep fly --sim examples/row-12.yaml`).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.cli import main

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.parametrize("example, extra, panels", [
    ("latlon.yaml", [], 4),
    ("row-12.yaml", ["--panels", "P01"], 1),
])
def test_example_flies_and_every_panel_is_cleaned(tmp_path: Path, example: str,
                                                  extra: list[str], panels: int) -> None:
    out = tmp_path / "summary.json"
    rc = main(["fly", "--sim", str(ROOT / "examples" / example), "--quiet", *extra,
               "--flight-dir", str(tmp_path / "flight"), "--summary", str(out)])
    s = json.loads(out.read_text())
    assert rc == 0 and s["completed"] is True
    assert s["panels_cleaned"] == panels and s["panels_skipped"] == 0
    for p in s["panels"]:
        assert p["status"] == "cleaned"
        assert p["strokes_done"] == p["strokes_planned"]
        assert p["cleaned_fraction"] >= 0.98, (p["id"], p["cleaned_fraction"])
