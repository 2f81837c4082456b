"""``panelsweep rig``: the paper's hook test bench (section VI), simulated.

Runs a scenario of Table 3 (I-IV) under a condition of section VI-B on
:mod:`sim_bridge.hook_bench` with the slider law and slider PID of :mod:`companion.control` (this
module is where the two are wired together: sim_bridge may not import companion), and prints the
paper's tilt metrics (e_ss, mean, variance of e_θ) and the CoG trajectory normalised by L_x*,
L_z*; ``--plot`` draws the pictures of Fig. 16-21; ``--all`` runs every scenario × condition and
sets our figures beside the paper's (uncompensated tilt, final CoG, CoG shifts against both
baselines: the arm without rail and counterweight, and the counterweight fixed at its start).

The static law is the one ``panelsweep arm pose`` reports (:func:`mission.cog.static_law` about
the airframe's CoG reference), and each run's final pose is described by the same
:func:`companion.cli.arm.pose_record`, so both commands say the same about saturation and W_c.

The steady state: every condition of a scenario is recorded from the start of the joint motion
to 6 s after its end (``BenchConfig.settle_s``), and e_ss = e[N] is the last sample — when the
On-During slider has arrived in every scenario and the On-After slider, which starts only after
the motion, has not (:mod:`sim_bridge.hook_bench` gives the numbers). **Off-Compensated: the
paper does not say when the slider moves**; it moves during the joint motion here
(``--off-compensated during``, what the paper's numbers support: its Off-Compensated error is
the smallest of the four), ``--off-compensated after`` shows the alternative.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from companion.contracts import LawInputs, SliderLaw
from companion.laws import LAWS, LawSettings, bench_law_names, make_law, resolve_law

if TYPE_CHECKING:
    import numpy as np

__all__ = ["OFF_COMPENSATED_NOTE", "BenchLaw", "build_law", "register", "run_rig", "run_table",
           "summarise"]

OFF_COMPENSATED_NOTE = ("the paper does not say when the slider moves in Off-Compensated; here it "
                        "moves {when} the joint motion ('during': the paper's Off-Compensated "
                        "error is its smallest, which a slider still travelling at the read time "
                        "would not give)")

_SCENARIOS = ("I", "II", "III", "IV")
_CONDITIONS = ("off-uncompensated", "off-compensated", "on-during", "on-after")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``rig`` command."""
    p = subparsers.add_parser(
        "rig", help="simulate the paper's hook test bench (section VI): tilt and CoG metrics",
        description="The airframe hangs from a hook, free to pitch, rotors off; the arm moves from "
                    "q_a = (105, 115) deg to the final angles of Table 3 at equal joint speeds "
                    "with the counterweight starting at 7.5 cm. Prints e_ss, mean and variance "
                    "of the tilt error e_theta and the CoG trajectory (p_x/L_x*, p_z/L_z*).")
    p.add_argument("--scenario", choices=_SCENARIOS, help="Table 3 scenario")
    p.add_argument("--condition", choices=_CONDITIONS, default="on-during",
                   help="section VI-B condition (default on-during)")
    p.add_argument("--all", action="store_true",
                   help="run every scenario x condition and print one table")
    p.add_argument("--off-compensated", choices=("during", "after"), default="during",
                   help="when the Off-Compensated slider moves: the paper does not say "
                        "(default during: what its numbers support)")
    p.add_argument("--law", choices=bench_law_names(), default="static",
                   help="slider set-point law (default static, as in the paper's experiment): "
                        + "; ".join(f"{n}: {LAWS[resolve_law(n)].help}"
                                    for n in bench_law_names() if n in LAWS))
    p.add_argument("--airframe", default="paper-bench",
                   help="airframe preset or TOML file (default paper-bench: Table 2)")
    p.add_argument("--omega", type=float, default=1.0,
                   help="dynamic law: triple pole of the outer loop (26), rad/s (default 1.0)")
    p.add_argument("--joint-speed", type=float, default=1.0, metavar="DEG_S",
                   help="equal joint speed of both servos, deg/s (default 1.0)")
    p.add_argument("--noise-deg", type=float, default=0.05,
                   help="IMU pitch noise, 1 sigma, deg (default 0.05)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--coupling-inertia", type=float, default=None, metavar="KGM2",
                   help="pulley inertia in the pitch coupling of (22), kg m^2 (default: the "
                        "airframe's slider.I_p_body_kgm2; the paper's model uses I_p_kgm2)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--plot", metavar="F.png", help="write the figures (Fig. 16-21) to this PNG")
    p.set_defaults(func=_run)


# --------------------------------------------------------------------------------------------
# wiring (used by the tests too)
# --------------------------------------------------------------------------------------------
class BenchLaw:
    """The hook bench's set-point port (``sim_bridge.hook_bench.SetpointLaw``: q_a, pitch, pitch
    rate, t) over a registered law: hanging from the hook the machine is always "over the panel"
    and in the companion's hands, and there is no autopilot attitude target."""

    def __init__(self, law: SliderLaw) -> None:
        self.law = law

    def setpoint(self, q_a: np.ndarray, pitch: float = 0.0, pitch_rate: float = 0.0,
                 t: float = 0.0) -> float:
        """d_c (m) of the law for joint angles q_a (2,) rad, pitch rad, pitch rate rad/s, t s."""
        return self.law.setpoint(LawInputs(t=float(t), q_a=q_a, pitch=float(pitch),
                                           pitch_rate=float(pitch_rate), over_panel=True)).d_c_m

    def reset(self) -> None:
        self.law.reset()


def build_law(af: Any, law: str, config: Any, omega: float = 1.0) -> BenchLaw:
    """The registered slider law ``law`` built for the bench: the static law (2)+(4) about the
    airframe's CoG reference (:func:`mission.cog.cog_reference`; ``paper-bench``: the CoG of the
    initial pose, section III-A's t = 0 reference — the same law ``panelsweep arm pose``
    reports), the dynamic law (25) about the hook with the bench's inertia. A law the bench does
    not run is one clear error."""
    from mission.errors import PanelsweepError
    from sim_bridge.hook_bench import bench_model

    if law not in bench_law_names():
        raise PanelsweepError(f"--law = {law!r}: the bench runs "
                              f"{', '.join(repr(n) for n in bench_law_names())}")
    m = bench_model(af, config)
    return BenchLaw(make_law(law, af, LawSettings(omega=omega, fixed_inertia=m.J_fix,
                                                  pivot=m.pivot)))


def run_rig(af: Any, scenario: str, condition: str, law: str = "static", *,
            config: Any = None, omega: float = 1.0, progress: Any = None) -> Any:
    """One bench run with the companion's own law and slider PID; returns a
    :class:`sim_bridge.hook_bench.BenchResult`."""
    from companion.control import SliderPID
    from sim_bridge.hook_bench import BenchConfig, run_hook_bench

    config = config or BenchConfig()
    lw = build_law(af, law, config, omega)
    pid = SliderPID.for_airframe(af, rate_hz=config.imu_hz)
    return run_hook_bench(af, scenario, condition, lw, pid, config, law_name=law,
                          progress=progress)


def run_table(af: Any, law: str = "static", *, config: Any = None, omega: float = 1.0,
              scenarios: tuple[str, ...] = _SCENARIOS,
              conditions: tuple[str, ...] = _CONDITIONS, progress: Any = None) -> list[Any]:
    """Every scenario x condition; ``progress(i, n, label)`` after each run."""
    out = []
    runs = [(s, c) for s in scenarios for c in conditions]
    for i, (s, c) in enumerate(runs):
        out.append(run_rig(af, s, c, law, config=config, omega=omega))
        if progress is not None:
            progress(i + 1, len(runs), f"{s} {c}")
    return out


def _row(res: Any, af: Any) -> dict[str, Any]:
    from companion.cli.arm import pose_record
    from sim_bridge.hook_bench import PAPER

    m = res.metrics()
    row = {"scenario": res.scenario, "condition": res.condition, "law": res.law,
           "airframe": af.name, **m,
           "paper_d_c_ss_cm": PAPER["d_c_ss_cm"][res.scenario],
           "final_pose": pose_record(af, res.q_a[-1])}
    if res.condition == "off-compensated":
        row["slider_timing_note"] = OFF_COMPENSATED_NOTE.format(when=res.extras["slider_runs"])
    return row


def summarise(results: list[Any]) -> dict[str, Any]:
    """Our figures beside the paper's numbers from a run of every scenario × condition:
    uncompensated tilt |e_ss| (paper 1-3°), the mean final p̄_x On-During and without the slider
    (Fig. 21: 3.93 %, 38.5 % of L_x*), the largest CoG shift On-During against both baselines —
    the arm without rail and counterweight (simulated, paper 6.84 %) and the counterweight fixed
    at its start (Off-Uncompensated; the paper prints no number) — and On-During's 2.05 %."""
    import numpy as np

    from sim_bridge.hook_bench import PAPER

    by = {(r.scenario, r.condition): r.metrics() for r in results}
    scen = [s for s in _SCENARIOS if any(k[0] == s for k in by)]

    def col(cond: str, key: str) -> list[float]:
        return [by[s, cond][key] for s in scen if (s, cond) in by]

    out: dict[str, Any] = {"scenarios": scen}
    unc = [abs(v) for v in col("off-uncompensated", "e_ss_deg")]
    if unc:
        out["uncompensated_abs_e_ss_deg"] = {"ours": [min(unc), max(unc)], "per_scenario": unc,
                                             "paper": list(PAPER["tilt_reduction_deg"])}
        out["max_cog_shift_pct_fixed_counterweight"] = {
            "ours": max(col("off-uncompensated", "max_cog_shift_pct")), "paper": None}
    dur = col("on-during", "final_cog_x_pct")
    if dur:
        out["mean_final_cog_x_pct_on_during"] = {
            "ours": float(np.mean(dur)), "paper": PAPER["mean_final_cog_x_pct_compensated"]}
        out["mean_final_cog_x_pct_no_slider"] = {
            "ours": float(np.mean(col("on-during", "final_cog_x_no_slider_pct"))),
            "paper": PAPER["mean_final_cog_x_pct_no_slider"]}
        out["max_cog_shift_pct_on_during"] = {
            "ours": max(col("on-during", "max_cog_shift_pct")),
            "paper": PAPER["max_cog_shift_pct_compensated"]}
        out["max_cog_shift_pct_no_slider"] = {
            "ours": max(col("on-during", "max_cog_shift_no_slider_pct")),
            "paper": PAPER["max_cog_shift_pct_no_slider"]}
    return out


def _trajectory(res: Any, every_s: float = 1.0) -> dict[str, list[float]]:
    import numpy as np

    from sim_bridge.hook_bench import L_X_STAR, L_Z_STAR

    step = max(1, round(every_s / max(res.t[1] - res.t[0], 1e-9)))
    idx = np.r_[np.arange(0, len(res.t), step), len(res.t) - 1]
    idx = np.unique(idx)
    r = lambda a: [round(float(v), 5) for v in a]  # noqa: E731
    return {"t_s": r(res.t[idx]),
            "p_x_norm": r(res.cog_M[idx, 0] / L_X_STAR),
            "p_z_norm": r(res.cog_M[idx, 1] / L_Z_STAR),
            "p_x_norm_no_slider": r(res.cog_no_slider[idx, 0] / L_X_STAR),
            "p_z_norm_no_slider": r(res.cog_no_slider[idx, 1] / L_Z_STAR),
            "d_c_cm": r(100 * res.d_c[idx]),
            "e_deg": r(np.degrees(res.e[idx]))}


# --------------------------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------------------------
def _run(args: argparse.Namespace) -> int:
    import json
    import sys

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from companion.cli._args import check_output
    from mission.airframe import load_airframe
    from mission.errors import PanelsweepError
    from sim_bridge.hook_bench import PAPER, BenchConfig

    check_output("--plot", args.plot, ".png")
    if not args.all and args.scenario is None:
        raise PanelsweepError("rig: --scenario = None: give a scenario (I, II, III, IV) or --all")
    for nm, val, lo in (("--joint-speed", args.joint_speed, 0.0), ("--omega", args.omega, 0.0)):
        if not val > lo:
            raise PanelsweepError(f"rig: {nm} = {val!r}: must be > 0")
    if not args.noise_deg >= 0:
        raise PanelsweepError(f"rig: --noise-deg = {args.noise_deg!r}: must be >= 0")
    if args.coupling_inertia is not None and not args.coupling_inertia >= 0:
        raise PanelsweepError(f"rig: --coupling-inertia = {args.coupling_inertia!r}: must be "
                              ">= 0 kg m^2")
    af = load_airframe(args.airframe)
    config = BenchConfig(joint_speed_deg_s=args.joint_speed, imu_noise_deg=args.noise_deg,
                         seed=args.seed, coupling_inertia_kgm2=args.coupling_inertia,
                         off_compensated_slider=args.off_compensated)
    note = OFF_COMPENSATED_NOTE.format(when=args.off_compensated)
    err = Console(stderr=True)
    cols = (TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/"
            "{task.total}"), TimeElapsedColumn())
    if args.all:
        with Progress(*cols, console=err, transient=True) as prog:
            task = prog.add_task("hook bench", total=len(_SCENARIOS) * len(_CONDITIONS))

            def tick(i: int, n: int, label: str) -> None:
                prog.update(task, completed=i, description=f"hook bench {label}")

            results = run_table(af, args.law, config=config, omega=args.omega, progress=tick)
        rows = [_row(r, af) for r in results]
        summary = summarise(results)
        if args.json:
            print(json.dumps({"law": args.law, "airframe": af.name, "runs": rows,
                              "summary": summary, "physics_hz": config.physics_hz,
                              "steady_state_after_motion_s": config.settle_s,
                              "off_compensated_timing": note, "paper": PAPER}, indent=1))
        else:
            _print_table(rows, args.law, af.name, summary, note)
        if args.plot:
            _plot_all(results, args.plot)
            err.print(f"wrote {args.plot}")
        return 0

    with Progress(*cols, console=err, transient=True) as prog:
        task = prog.add_task(f"scenario {args.scenario} {args.condition}", total=100)
        res = run_rig(af, args.scenario, args.condition, args.law, config=config,
                      omega=args.omega,
                      progress=lambda f: prog.update(task, completed=round(100 * f)))
    row = _row(res, af)
    if args.json:
        print(json.dumps({**row, "cog_trajectory": _trajectory(res), "paper": PAPER}, indent=1))
    else:
        _print_single(row, res)
    if args.plot:
        _plot_single(res, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _print_table(rows: list[dict[str, Any]], law: str, af_name: str,
                 summary: dict[str, Any] | None = None, note: str = "") -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"hook bench, {af_name}, law {law} (angles deg, CoG % of L_x*)")
    for col in ("scen.", "condition", "e_ss", "mean", "var deg²", "max|e|", "ΔCoG_x max",
                "ΔCoG_x no slider", "CoG_x final", "d_c,ss cm", "paper d_c,ss cm", "final pose"):
        t.add_column(col, justify="right")
    for r in rows:
        fp = r["final_pose"]
        pose = ("in W_c" if fp["in_workspace"] else "outside W_c") + \
            (", slider saturated" if fp["slider_saturated"] else "")
        t.add_row(r["scenario"], r["condition"], f"{r['e_ss_deg']:.2f}", f"{r['mean_deg']:.2f}",
                  f"{r['var_deg2']:.3f}", f"{r['max_abs_e_deg']:.2f}",
                  f"{r['max_cog_shift_pct']:.2f}", f"{r['max_cog_shift_no_slider_pct']:.2f}",
                  f"{r['final_cog_x_pct']:.2f}", f"{r['d_c_ss_cm']:.1f}",
                  f"{r['paper_d_c_ss_cm']:.1f}", pose)
    c = Console()
    if not c.is_terminal:  # piped or captured: do not squeeze the table into 80 columns
        c = Console(width=160)
    c.print(t)
    if summary:
        s = Table(title="ours beside the paper (docs/model-notes.md explains the differences)")
        for col in ("figure", "ours", "paper"):
            s.add_column(col, justify="right")
        lab = {"uncompensated_abs_e_ss_deg": "uncompensated |e_ss| (deg)",
               "mean_final_cog_x_pct_on_during": "final p̄_x On-During, mean (% L_x*)",
               "mean_final_cog_x_pct_no_slider": "final p̄_x without the slider, mean",
               "max_cog_shift_pct_on_during": "max ΔCoG_x On-During (%)",
               "max_cog_shift_pct_no_slider": "max ΔCoG_x, arm without rail/counterweight",
               "max_cog_shift_pct_fixed_counterweight": "max ΔCoG_x, counterweight fixed"}
        for k, name in lab.items():
            if k not in summary:
                continue
            v = summary[k]
            ours = v["ours"]
            o = (f"{ours[0]:.2f}-{ours[1]:.2f}" if isinstance(ours, list) else f"{ours:.2f}")
            pp = v["paper"]
            p = ("—" if pp is None else f"{pp[0]:g}-{pp[1]:g}" if isinstance(pp, list)
                 else f"{pp:g}")
            s.add_row(name, o, p)
        c.print(s)
    after = f"{rows[0]['steady_state_after_motion_s']:.0f} s" if rows else "settle_s"
    c.print(f"e_theta statistics are only plotted in the paper (Fig. 14); e_ss is read {after} "
            "after the joint motion. d_c,ss differs: (2) with Table 2's 100 g needs ~2.2x the "
            "paper's travel (docs/model-notes.md).")
    if note:
        c.print(f"Off-Compensated: {note}.")


def _print_single(row: dict[str, Any], res: Any) -> None:
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from sim_bridge.hook_bench import L_X_STAR, L_Z_STAR

    c = Console()
    t = Table(title=f"scenario {row['scenario']}, {row['condition']}, law {row['law']}")
    t.add_column("metric")
    t.add_column("value", justify="right")
    for k, fmt, unit in (("e_ss_deg", ".3f", "deg"), ("mean_deg", ".3f", "deg"),
                         ("var_deg2", ".4f", "deg²"), ("max_abs_e_deg", ".2f", "deg"),
                         ("max_cog_shift_pct", ".2f", "% L_x*"),
                         ("max_cog_shift_no_slider_pct", ".2f", "% L_x*"),
                         ("mean_cog_x_pct", ".2f", "% L_x*"), ("final_cog_x_pct", ".2f", "% L_x*"),
                         ("final_cog_z_pct", ".2f", "% L_z*"), ("d_c_ss_cm", ".2f", "cm"),
                         ("paper_d_c_ss_cm", ".2f", "cm"), ("motion_end_s", ".1f", "s"),
                         ("duration_s", ".1f", "s")):
        t.add_row(k, f"{row[k]:{fmt}} {unit}")
    c.print(t)
    traj = Table(title="CoG trajectory (p̄ in F_M / L*)")
    for col in ("t s", "p̃_x", "p̃_z", "p̃_x no slider", "d_c cm", "e_θ deg"):
        traj.add_column(col, justify="right")
    for i in np.unique(np.linspace(0, len(res.t) - 1, 12).round().astype(int)):
        traj.add_row(f"{res.t[i]:.1f}", f"{res.cog_M[i, 0] / L_X_STAR:.4f}",
                     f"{res.cog_M[i, 1] / L_Z_STAR:.4f}",
                     f"{res.cog_no_slider[i, 0] / L_X_STAR:.4f}", f"{100 * res.d_c[i]:.2f}",
                     f"{np.degrees(res.e[i]):.3f}")
    c.print(traj)
    fp = row["final_pose"]
    c.print(f"final pose: static-law slider {fp['slider_cm']:.2f} cm"
            + (" (saturated, eq 4)" if fp["slider_saturated"] else "")
            + ("; in W_c" if fp["in_workspace"] else "; outside W_c: " + "; ".join(fp["reasons"]))
            + f"; e_ss read {row['steady_state_after_motion_s']:.0f} s after the joint motion",
            highlight=False)
    if "slider_timing_note" in row:
        c.print(f"Off-Compensated: {row['slider_timing_note']}.", highlight=False)


# --------------------------------------------------------------------------------------------
# pictures
# --------------------------------------------------------------------------------------------
def _plot_single(res: Any, path: str) -> None:
    """Fig. 16 (tilt, slider, motor voltage), Fig. 19/20 (CoG vs no slider), Fig. 22."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sim_bridge.hook_bench import L_X_STAR, L_Z_STAR

    fig, ax = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    t = res.t
    a = ax[0, 0]
    a.plot(t, np.degrees(res.e), lw=0.7)
    a.axvline(res.motion_end_s, color="k", ls=":", lw=0.8)
    a.set_ylabel("e_θ (deg)")
    a.set_title(f"scenario {res.scenario}, {res.condition}, law {res.law}")
    a = ax[1, 0]
    a.plot(t, 100 * res.d_c, label="d_c")
    a.plot(t, 100 * res.d_c_set, ls="--", label="set-point")
    a.set_ylabel("slider (cm)")
    a.legend(loc="best")
    a = ax[2, 0]
    a.plot(t, res.V_m, lw=0.7)
    a.set_ylabel("motor voltage (V)")
    a.set_xlabel("t (s)")
    a = ax[0, 1]
    a.plot(t, 100 * res.cog_M[:, 0] / L_X_STAR, label="with slider")
    a.plot(t, 100 * res.cog_no_slider[:, 0] / L_X_STAR, ls="--", label="no slider")
    a.set_ylabel("p̃_x (% L_x*)")
    a.legend(loc="best")
    a = ax[1, 1]
    a.plot(t, 100 * res.cog_M[:, 1] / L_Z_STAR, label="with slider")
    a.plot(t, 100 * res.cog_no_slider[:, 1] / L_Z_STAR, ls="--", label="no slider")
    a.set_ylabel("p̃_z (% L_z*)")
    a = ax[2, 1]
    a.plot(t, res.grav_torque, lw=0.8)
    a.set_ylabel("gravity torque at hook (N·m)")
    a.set_xlabel("t (s)")
    for a in ax.flat:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_all(results: list[Any], path: str) -> None:
    """Fig. 17/18 (e_θ per scenario and condition), Fig. 14 (e_ss, variance), Fig. 21 (final
    CoG in the robot plane, with and without the slider)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sim_bridge.hook_bench import L_X_STAR, L_Z_STAR

    scen = sorted({r.scenario for r in results}, key=_SCENARIOS.index)
    conds = [c for c in _CONDITIONS if any(r.condition == c for r in results)]
    fig = plt.figure(figsize=(14, 10))
    gs = fig.add_gridspec(3, max(len(scen), 2))
    for j, s in enumerate(scen):
        a = fig.add_subplot(gs[0, j])
        for r in results:
            if r.scenario == s:
                a.plot(r.t, np.degrees(r.e), lw=0.6, label=r.condition)
        a.set_title(f"scenario {s}: e_θ (deg)")
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
        if j == 0:
            a.legend(fontsize=7)
    a1 = fig.add_subplot(gs[1, : max(len(scen), 2) // 2])
    a2 = fig.add_subplot(gs[1, max(len(scen), 2) // 2:])
    w = 0.8 / max(len(conds), 1)
    for k, c in enumerate(conds):
        rs = [next(r for r in results if r.scenario == s and r.condition == c) for s in scen]
        x = np.arange(len(scen)) + k * w
        a1.bar(x, [r.metrics()["e_ss_deg"] for r in rs], w, label=c)
        a2.bar(x, [r.metrics()["var_deg2"] for r in rs], w, label=c)
    for a, lab in ((a1, "e_ss (deg)"), (a2, "variance (deg²)")):
        a.set_xticks(np.arange(len(scen)) + 0.4 - w / 2, scen)
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
    a1.legend(fontsize=7)
    a3 = fig.add_subplot(gs[2, :])
    for r in results:
        if r.condition == "on-during":
            a3.plot(100 * r.cog_M[:, 0] / L_X_STAR, 100 * r.cog_M[:, 1] / L_Z_STAR, lw=0.8)
            a3.scatter(100 * r.cog_M[-1, 0] / L_X_STAR, 100 * r.cog_M[-1, 1] / L_Z_STAR,
                       marker="o", label=f"{r.scenario} with slider")
            a3.scatter(100 * r.cog_no_slider[-1, 0] / L_X_STAR,
                       100 * r.cog_no_slider[-1, 1] / L_Z_STAR, marker="x",
                       label=f"{r.scenario} no slider")
    a3.set_xlabel("p̃_x (% L_x*)")
    a3.set_ylabel("p̃_z (% L_z*), z down")
    a3.set_title("final CoG in the robot plane (On-During), Fig. 21")
    a3.grid(alpha=0.3)
    a3.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
