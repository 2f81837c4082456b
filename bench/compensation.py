"""Benchmark: the same mission flown with the slider law off, static (2)+(4) and dynamic (25).

Each run is a full ``panelsweep fly --sim`` flight (lockstep simulator, same seed, same wind).
Printed per law: RMS and max pitch error while brushing, and RMS pitch error with the arm out
near a panel but off its surface (unfolding, settling, retracting); max CoG shift (% of L_x*);
RMS motor imbalance ((max - min)/mean of the rotor outputs above idle) off the surface and
while brushing; energy drawn (simulated battery, whole flight, and V·I over the panels);
cleaning time; mean cleaned fraction; then the ratios static/off, dynamic/off, dynamic/static.

    /work/venv/bin/python bench/compensation.py [MISSION.yaml] [--wind N E D] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.cli.fly import FlyConfig, fly_mission  # noqa: E402

LAWS = ("off", "static", "dynamic")
METRICS = (("rms_pitch_err_deg", "RMS pitch err brushing (deg)"),
           ("max_pitch_err_deg", "max pitch err brushing (deg)"),
           ("rms_pitch_err_free_deg", "RMS pitch err arm out, no contact (deg)"),
           ("max_cog_shift_pct", "max CoG shift (% L_x*)"),
           ("motor_imbalance_free_rms", "motor imbalance arm out, no contact"),
           ("motor_imbalance_brushing_rms", "motor imbalance brushing"),
           ("clean_energy_j", "energy while cleaning (J)"),
           ("sim_energy_j", "flight energy, sim (J)"),
           ("cleaning_time_s", "cleaning time (s)"),
           ("mean_cleaned_pct", "mean cleaned (%)"))


def run(mission: str, law: str, wind: tuple[float, float, float] | None, seed: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        cfg = FlyConfig(mission=mission, sim=True, law=law, takeoff_alt=3.0, quiet=True,
                        flight_dir=str(Path(d) / law), seed=seed, wind_ned=wind)
        t0 = time.perf_counter()
        s = fly_mission(cfg, progress=False)
        wall = time.perf_counter() - t0
    panels = s["panels"]
    return {
        "rms_pitch_err_deg": s["rms_pitch_err_deg"],
        "max_pitch_err_deg": s["max_pitch_err_deg"],
        "rms_pitch_err_free_deg": s["rms_pitch_err_free_deg"],
        "max_cog_shift_pct": s["max_cog_shift_pct"],
        "motor_imbalance_free_rms": s["motor_imbalance_free_rms"],
        "motor_imbalance_brushing_rms": s["motor_imbalance_brushing_rms"],
        "clean_energy_j": sum(p["energy_j"] for p in panels),
        "sim_energy_j": s.get("sim_energy_j") or 0.0,
        "cleaning_time_s": s["cleaning_time_s"],
        "mean_cleaned_pct": 100 * sum(p["cleaned_fraction"] for p in panels) / max(1, len(panels)),
        "panels_cleaned": s["panels_cleaned"],
        "wall_s": wall,
        "sim_time_s": s.get("sim_time_s"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", nargs="?", default=str(ROOT / "examples" / "rooftop-3.yaml"))
    ap.add_argument("--wind", nargs=3, type=float, metavar=("N", "E", "D"), default=None,
                    help="mean wind, m/s NED (default calm)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the numbers here")
    a = ap.parse_args(argv)
    wind = tuple(a.wind) if a.wind else None
    res = {}
    for law in LAWS:
        res[law] = run(a.mission, law, wind, a.seed)
        r = res[law]
        print(f"  flew law={law:8s} {r['sim_time_s']:.0f} s simulated in {r['wall_s']:.1f} s "
              f"wall, {r['panels_cleaned']} panels cleaned", flush=True)
    print(f"\ncompensation benchmark: {Path(a.mission).name}, seed {a.seed}, wind "
          f"{wind or 'calm'}")
    head = f"{'metric':40s}" + "".join(f"{law:>12s}" for law in LAWS) + \
        f"{'static/off':>12s}{'dyn/off':>10s}{'dyn/static':>12s}"
    print(head)
    print("-" * len(head))
    for key, label in METRICS:
        v = [res[law][key] for law in LAWS]

        def ratio(a_: float, b_: float) -> str:
            return f"{a_ / b_:.3f}" if b_ else "n/a"
        print(f"{label:40s}" + "".join(f"{x:12.4g}" for x in v)
              + f"{ratio(v[1], v[0]):>12s}{ratio(v[2], v[0]):>10s}{ratio(v[2], v[1]):>12s}")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
