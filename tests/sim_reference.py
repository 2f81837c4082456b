"""The lockstep simulation's reference flight: one small panel, seed 0, ArduCopter, the dynamic
law, flown by ``fly --sim`` with the world's truth sampled at 1 Hz.

``tests/data/sim_reference.json`` was recorded by ``python tests/sim_reference.py --record`` on
main at 48bb8e4, before the simulator's speed-ups (issue 12), and recorded again with the fix
that presses the brush along the panel normal (issue 10's tilt bug: a change of the flight, not
of the simulator): ``tests/sim_bridge/test_sim_reference.py`` flies the same mission and holds
today's simulator to it, so a faster simulator computes the same flight (a deliberate change of
behaviour re-records it and says so in its commit). Not a test module itself (no ``test_``
prefix): the recorder and the comparison share it.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "sim_reference.json"

MISSION = """\
name: reference
altitude_ref: amsl
origin: {lat: 24.4539, lon: 54.3773, alt_m: 12.0}
airframe: f550
cleaning:
  passes: 1
  stroke_speed_m_s: max
  hover_offset_y_m: auto
  hover_offset_z_m: auto
  transit_alt_m: 3.0
panels:
  - id: T1
    corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.3
    length_m: 0.25
"""

SUMMARY_KEYS = ("completed", "ended_by", "panels_cleaned", "flight_time_s", "cleaning_time_s",
                "energy_j", "rms_pitch_err_deg", "max_pitch_err_deg", "motor_imbalance_rms",
                "max_cog_shift_pct", "sim_time_s")
PANEL_KEYS = ("cleaned_fraction", "strokes_done", "rms_pitch_err_deg", "max_pitch_err_deg",
              "max_cog_shift_pct", "mean_cog_shift_pct", "duration_s", "energy_j")


class Sampler:
    """World hook: the truth every ``period`` simulated seconds (vehicle position, attitude,
    arm joints, counterweight, brush normal force, battery charge)."""

    def __init__(self, period: float = 1.0) -> None:
        self.period = period
        self.rows: list[list[float]] = []
        self._next = 0.0

    def __call__(self, world: Any) -> None:
        world.on_step(self._step)

    def _step(self, w: Any) -> None:
        if w.t + 1e-9 < self._next:
            return
        self._next += self.period
        st = w.vehicle.state
        q1, q2 = w.arm.q_a
        self.rows.append([round(w.t, 4), *(float(v) for v in st.pos_ned),
                          *(float(v) for v in st.rpy), float(q1), float(q2), float(w.arm.d_c),
                          float(w.arm.normal_force), float(st.battery_remaining)])


COLUMNS = ("t", "n", "e", "d", "roll", "pitch", "yaw", "q1", "q2", "d_c", "fn", "soc")


def fly_reference(tmp: Path) -> dict[str, Any]:
    """Fly the reference mission in ``tmp``; returns {"summary": ..., "panel": ...,
    "columns": ..., "trajectory": [[t, ...], ...]}."""
    from companion.cli.fly import FlyConfig, fly_mission

    tmp.mkdir(parents=True, exist_ok=True)
    m = tmp / "reference.yaml"
    m.write_text(MISSION)
    sampler = Sampler()
    # no PNGs (~11 % of this flight's CPU, py-spy): nothing here reads them, and the summary
    # and the trajectory do not depend on them
    cfg = FlyConfig(mission=str(m), sim=True, quiet=True, takeoff_alt=2.0, seed=0,
                    flight_dir=str(tmp / "f"), plots=False)
    s = fly_mission(cfg, progress=False, world_hook=sampler)
    return {"summary": {k: s[k] for k in SUMMARY_KEYS},
            "panel": {k: s["panels"][0][k] for k in PANEL_KEYS},
            "columns": list(COLUMNS),
            "trajectory": [[round(v, 6) if math.isfinite(v) else None for v in r]
                           for r in sampler.rows]}


if __name__ == "__main__":
    import tempfile

    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/sim_reference.py --record")
    with tempfile.TemporaryDirectory() as d:
        ref = fly_reference(Path(d))
    REFERENCE.write_text(json.dumps(ref, separators=(",", ":")) + "\n")
    print(f"wrote {REFERENCE} ({len(ref['trajectory'])} samples)")
