"""Benchmark: the same mission flown with every registered slider law (off, static (2)+(4)+(2c),
the paper's dynamic law (25), feedback on the motor witness), side by side, on the nominal machine
or on a machine error (``--machine-error``, sim_bridge/machine_error.py: the simulated machine
differs from the airframe the companion plans and compensates with).

Each run is a full ``panelsweep fly --sim`` flight (lockstep simulator, same seed, same wind).
The compensation metrics are defined once in companion/sim_metrics.py, the same for every law,
on the simulator's truth: pitch error e = pitch - the pitch the autopilot is asked to hold
(its lean-angle target), and motor imbalance eta = sum x_i f_i / (R sum f_i), the front-rear
rotor thrust differential (signed; RMS and mean printed), each *while brushing* (brush normal
force > 0) and *free* (at a panel, no contact for 3 s before and 0.5 s after). Also printed:
the summary's old metrics (absolute pitch by phase; (max-min)/mean of the rotors), the
companion's own eta estimate from SERVO_OUTPUT_RAW (the summary's, beside the truth's), max
CoG shift (% of L_x*: the composite moment shift of companion/sim_metrics.py, on the truth;
and the model's eq-1 estimate the summary gives), energy, cleaning time, cleaned fraction,
panels cleaned; then the ratios of every law to off and to static. The laws are the
registry's (companion/laws.py): every registered one, or those given with ``--law``.

The default mission is the one-panel test mission (``tests/sim_reference.py``: 0.30 x 0.25 m,
five strokes); ``--quick`` narrows its panel to 0.1 m (two strokes); the laws fly in parallel
processes (``--jobs``, default one per core). The rooftop demo (three panels, 54 strokes, about
half an hour simulated per law) is ``bench/compensation.py examples/rooftop-3.yaml``.

    /work/venv/bin/python bench/compensation.py [MISSION.yaml] [--panels IDS] [--quick]
                                                [--machine-error NAME]... [--jobs N]
                                                [--airframe TOML] [--stroke-speed M_S]
                                                [--wind N E D] [--json OUT]

A law that learns (``feedback``: its trim) flies twice in one flight dir, as two sorties of one
machine do: ``feedback-1st`` from nothing, then ``feedback`` with the trim the first learnt
(``--no-relearn``: once, from nothing).

``--json OUT`` writes ``{"laws": {LAW: {"rms_eta_brushing", "rms_eta_free",
"rms_pitch_err_brushing_deg", "rms_pitch_err_free_deg", "max_cog_shift_pct",
"cleaned_fraction", "energy_j", ...}}, "mission", "machine_error", "seed", "wind"}``: every
number measured on the simulator's truth (``energy_j``: the battery's V·I over the panels'
ticks; ``cleaned_fraction``: the mean over the panels, from the plant's contact path).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.cli.fly import FlyConfig, fly_mission  # noqa: E402
from companion.laws import law_names  # noqa: E402
from companion.sim_metrics import TruthRecorder, compensation_metrics  # noqa: E402
from companion.summary import read_control_csv  # noqa: E402

#: every registered law, the baselines first: off, then static (the ratios are against them)
LAWS = tuple(sorted(law_names(), key=lambda n: (n != "off", n != "static", n)))
METRICS = (("rms_pitch_err_brushing_deg", "RMS pitch-target err, brushing (deg)"),
           ("rms_pitch_err_free_deg", "RMS pitch-target err, free (deg)"),
           ("rms_eta_brushing", "RMS rotor pitch diff eta, brushing"),
           ("rms_eta_free", "RMS rotor pitch diff eta, free"),
           ("est_rms_eta_brushing", "  companion's eta (SERVO_OUTPUT_RAW)"),
           ("est_rms_eta_free", "  companion's eta, free"),
           ("motor_imbalance_brushing_mean", "mean eta (signed), brushing"),
           ("motor_imbalance_free_mean", "mean eta (signed), free"),
           ("old_rms_pitch_err_deg", "old: RMS |pitch| phase=clean (deg)"),
           ("old_rms_pitch_err_free_deg", "old: RMS |pitch| approach/settle/retr"),
           ("old_motor_imbalance_free_rms", "old: (max-min)/mean PWM, free phases"),
           ("old_motor_imbalance_brushing_rms", "old: (max-min)/mean PWM, clean"),
           ("max_cog_shift_pct", "max composite CoG shift (% L_x*)"),
           ("max_lift_off_shift_pct", "  over the lift-off (% L_x*)"),
           ("model_max_cog_shift_pct", "max eq-1 CoG shift, model (% L_x*)"),
           ("trim_d_c_cm", "learnt trim (cm)"),
           ("energy_j", "energy at the panels (J)"),
           ("sim_energy_j", "flight energy, sim (J)"),
           ("cleaning_time_s", "cleaning time (s)"),
           ("cleaned_fraction", "cleaned fraction"),
           ("panels_cleaned", "panels cleaned"))


def run(mission: str, law: str, wind: tuple[float, float, float] | None, seed: int,
        machine_error: tuple[str, ...] = (), panels: tuple[str, ...] = (),
        flight_dir: str | None = None) -> dict:
    """One flight of ``law``; its metrics (module docstring). ``flight_dir``: fly there (kept;
    a learnt trim there is used), else in a temporary directory."""
    from mission.loader import load_mission

    rec = TruthRecorder()
    with tempfile.TemporaryDirectory() as d:
        fd = Path(flight_dir) if flight_dir else Path(d) / law
        cfg = FlyConfig(mission=mission, sim=True, law=law, takeoff_alt=3.0, quiet=True,
                        flight_dir=str(fd), seed=seed, wind_ned=wind, fresh=True,
                        machine_error=tuple(machine_error), panels=tuple(panels))
        t0, c0 = time.perf_counter(), time.process_time()
        s = fly_mission(cfg, progress=False, world_hook=rec)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        log = read_control_csv(fd / "control.csv")
    af = load_mission(mission).airframe
    m = compensation_metrics(rec.arrays(), rec.rotor_x, rec.arm_m, log["t"], log["panel"],
                             log["phase"], m_T=af.m_T, lx_star_m=float(s["lx_star_m"]))
    panels_out = s["panels"]
    return {
        **m,
        "rms_eta_brushing": m["motor_imbalance_brushing_rms"],
        "rms_eta_free": m["motor_imbalance_free_rms"],
        "est_rms_eta_brushing": s.get("rms_motor_imbalance_brushing", float("nan")),
        "est_rms_eta_free": s.get("rms_motor_imbalance_free", float("nan")),
        "model_max_cog_shift_pct": s["max_cog_shift_pct"],
        "trim_d_c_cm": 100 * float(s.get("learnt", {}).get("trim_d_c_m", 0.0)),
        "learnt_at_start": s.get("learnt_at_start", {}),
        "energy_j": sum(p["energy_j"] for p in panels_out),
        "cleaned_fraction": (sum(p["cleaned_fraction"] for p in panels_out)
                             / max(1, len(panels_out))),
        "old_rms_pitch_err_deg": s["rms_pitch_err_deg"],
        "old_rms_pitch_err_free_deg": s["rms_pitch_err_free_deg"],
        "old_motor_imbalance_free_rms": s["motor_imbalance_free_rms"],
        "old_motor_imbalance_brushing_rms": s["motor_imbalance_brushing_rms"],
        "sim_energy_j": s.get("sim_energy_j") or 0.0,
        "cleaning_time_s": s["cleaning_time_s"],
        "panels_cleaned": s["panels_cleaned"],
        "wall_s": wall,
        "cpu_s": cpu,
        "sim_time_s": s.get("sim_time_s"),
    }


def run_learning(mission: str, law: str, wind: tuple[float, float, float] | None, seed: int,
                 machine_error: tuple[str, ...] = (), panels: tuple[str, ...] = ()
                 ) -> tuple[dict, dict]:
    """A law that learns (``learnt()`` not empty: ``feedback``) flown twice in one flight dir:
    the first flight starts from nothing, the second from what the first learnt (the trim kept
    per airframe next to the journal, as the next sortie uses it). Returns (first, second)."""
    with tempfile.TemporaryDirectory() as d:
        fd = str(Path(d) / law)
        first = run(mission, law, wind, seed, machine_error, panels, flight_dir=fd)
        second = run(mission, law, wind, seed, machine_error, panels, flight_dir=fd)
    return first, second


def _learns(law: str) -> bool:
    from companion.laws import make_law
    from mission.airframe import load_airframe

    return bool(make_law(law, load_airframe()).learnt())


def _default_mission(d: Path, quick: bool, airframe: str | None = None,
                     stroke_speed: float | None = None) -> str:
    """The tests' one-panel reference mission (0.1 m wide, two strokes, with ``quick``), flown
    by ``airframe`` (a TOML file, copied beside the mission) instead of the f550 when given,
    its strokes at ``stroke_speed`` (m/s) instead of the fastest the slider follows."""
    sys.path.insert(0, str(ROOT / "tests"))
    from sim_reference import MISSION

    text = MISSION.replace("width_m: 0.3", "width_m: 0.1") if quick else MISSION
    if airframe:
        src = Path(airframe)
        (d / src.name).write_text(src.read_text())
        assert "airframe: f550\n" in text
        text = text.replace("airframe: f550\n", f"airframe: {src.name}\n")
    if stroke_speed is not None:
        assert "stroke_speed_m_s: max\n" in text
        text = text.replace("stroke_speed_m_s: max\n", f"stroke_speed_m_s: {stroke_speed}\n")
    p = d / ("tiny-2-strokes.yaml" if quick else "tiny.yaml")
    p.write_text(text)
    return str(p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", nargs="?", default=None,
                    help="mission file (default: the one-panel test mission)")
    ap.add_argument("--quick", action="store_true",
                    help="the default mission's panel narrowed to 0.1 m (two strokes)")
    ap.add_argument("--jobs", type=int, default=min(len(LAWS), os.cpu_count() or 1),
                    help="laws flown at once, one process each (default: one per core)")
    ap.add_argument("--wind", nargs=3, type=float, metavar=("N", "E", "D"), default=None,
                    help="mean wind, m/s NED (default calm)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the numbers here")
    ap.add_argument("--no-relearn", action="store_true",
                    help="fly a learning law once (from nothing), not twice (then with what "
                         "it learnt, as the next sortie does)")
    ap.add_argument("--panels", default="", metavar="ID[,ID...]",
                    help="fly only these panels of the mission (default: all)")
    ap.add_argument("--machine-error", action="append", default=[], metavar="NAME",
                    help="the simulated machine's error (sim_bridge/machine_error.py; "
                         "repeatable)")
    ap.add_argument("--airframe", default=None, metavar="TOML",
                    help="fly the default mission with this airframe file instead of the f550 "
                         "(the what-if bench/airframes/f550-fast-slider.toml: a 10x faster "
                         "slider), the companion's model and the simulated machine alike")
    ap.add_argument("--stroke-speed", type=float, default=None, metavar="M_S",
                    help="the default mission's strokes at this speed (default: the fastest "
                         "the slider follows; a faster slider's strokes are faster too)")
    ap.add_argument("--law", action="append", choices=LAWS, default=None,
                    help="fly only this law (repeatable; default: every registered law)")
    a = ap.parse_args(argv)
    wind = tuple(a.wind) if a.wind else None
    laws = tuple(n for n in LAWS if a.law is None or n in a.law)
    panels = tuple(x.strip() for x in a.panels.split(",") if x.strip())
    err = tuple(a.machine_error)
    from sim_bridge.machine_error import machine_error

    machine_error(err)   # a bad spec is refused before anything flies
    if a.mission and a.stroke_speed is not None:
        ap.error("--stroke-speed: only with the default mission (a mission file names its own)")
    if a.airframe:
        if a.mission:
            ap.error("--airframe: only with the default mission (a mission file names its own)")
        from mission.airframe import AirframeError, load_airframe

        try:
            load_airframe(a.airframe)
        except AirframeError as exc:
            print(exc, file=sys.stderr)
            return 2
    res = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        mission = a.mission or _default_mission(Path(d), a.quick, a.airframe, a.stroke_speed)
        with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
            futs = {law: pool.submit(run_learning if _learns(law) and not a.no_relearn else run,
                                     mission, law, wind, a.seed, err, panels)
                    for law in laws}
            for law in laws:
                got = futs[law].result()
                # a learning law: its first flight (from nothing) and the next one (with
                # what it learnt), side by side; the law's own column is the next one
                flights = ([(f"{law}-1st", got[0]), (law, got[1])] if isinstance(got, tuple)
                           else [(law, got)])
                for name_, r in flights:
                    res[name_] = r
                    print(f"  flew law={name_:12s} {r['sim_time_s']:.0f} s simulated in "
                          f"{r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, "
                          f"{r['panels_cleaned']} panels cleaned, trim "
                          f"{r['learnt_at_start'].get('trim_d_c_m', 0) * 100:.2f} -> "
                          f"{r['trim_d_c_cm']:.2f} cm", flush=True)
    laws = tuple(res)
    name = Path(a.mission).name if a.mission else ("one-panel test mission, two strokes"
                                                   if a.quick else "one-panel test mission")
    if a.airframe:
        name += f", airframe {Path(a.airframe).name}"
    if a.stroke_speed is not None:
        name += f", strokes at {a.stroke_speed} m/s"
    print(f"\ncompensation benchmark: {name}, machine error {', '.join(err) or 'none'}, "
          f"seed {a.seed}, wind {wind or 'calm'}; "
          f"{time.perf_counter() - t0:.0f} s wall for the {len(laws)} flights ({a.jobs} at once)")
    # each law against the baselines flown: off, then static
    pairs = [(n, base) for base in ("off", "static") if base in laws
             for n in laws if n not in ("off", base)]
    head = f"{'metric':40s}" + "".join(f"{law:>14s}" for law in laws) + \
        "".join(f"{n[:8] + '/' + b[:4]:>15s}" for n, b in pairs)
    print(head)
    print("-" * len(head))

    def ratio(a_: float, b_: float) -> str:
        return f"{a_ / b_:.3f}" if b_ else "n/a"
    for key, label in METRICS:
        print(f"{label:40s}" + "".join(f"{res[law][key]:14.4g}" for law in laws)
              + "".join(f"{ratio(res[n][key], res[b][key]):>15s}" for n, b in pairs))
    if a.json:
        Path(a.json).write_text(json.dumps({"laws": res, "mission": name,
                                            "machine_error": list(err), "seed": a.seed,
                                            "airframe": a.airframe or "f550",
                                            "stroke_speed_m_s": a.stroke_speed,
                                            "wind": wind}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
