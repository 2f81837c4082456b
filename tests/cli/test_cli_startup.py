"""CLI start-up (issue 12): ``panelsweep --help`` imports none of the heavy libraries, and
``panelsweep plan`` none it does not need (the planner needs numpy and scipy: W_c's signed
distance and its bilinear look-up; no plotting library, no simulator, no MAVLink).
Checked in a fresh interpreter (sys.modules after the command)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("matplotlib", "scipy", "numpy", "sim_bridge", "pymavlink", "mavsdk", "pydantic", "rich")

PROBE = """
import contextlib, io, json, sys
from companion.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
    try:
        rc = main({argv!r})
    except SystemExit as e:
        rc = e.code
print(json.dumps({{"rc": rc, "loaded": sorted({{m.split('.')[0] for m in sys.modules}})}}))
"""


def _loaded(argv: list[str]) -> tuple[int, set[str]]:
    r = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv)], cwd=ROOT,
                       capture_output=True, text=True, check=True)
    res = json.loads(r.stdout.strip().splitlines()[-1])
    return res["rc"], set(res["loaded"])


def test_help_imports_no_heavy_library() -> None:
    rc, loaded = _loaded(["--help"])
    assert rc == 0
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
    rc, loaded = _loaded(["plan", "--help"])
    assert rc == 0 and not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_plan_imports_neither_plotting_nor_the_simulator(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    rc, loaded = _loaded(["plan", str(ROOT / "examples" / "rooftop-3.yaml"), "--json", str(out)])
    assert rc == 0 and out.stat().st_size > 0
    assert {"numpy", "mission"} <= loaded          # it did plan
    for mod in ("matplotlib", "sim_bridge", "pymavlink", "mavsdk"):
        assert mod not in loaded, mod
