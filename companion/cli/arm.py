"""``panelsweep arm pose|ik``: the five-bar model at the command line.

Angles on the command line are the servo angles of the paper's section VI, in degrees (servo 90°
= straight down; the equations' link angle is q = 180° − q_servo). Positions are centimetres in
F_M (origin at the manipulator-base CoG, x forward, **z down**; the paper's Table 3 prints
(x, −z)). ``q_deg`` reports all four joints in the servo convention (180° − link angle) so that
``arm ik`` output can be fed straight back into ``arm pose``; ``q_link_deg`` gives the link
angles of the equations.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from companion.cli._args import finite

if TYPE_CHECKING:  # heavy imports only for type checkers: --help stays fast
    import numpy as np

    from mission.airframe import Airframe

__all__ = ["pose_record", "register"]


def _branch(text: str) -> int:
    if text not in ("1", "+1", "-1"):
        raise argparse.ArgumentTypeError(f"branch must be +1 (the paper's) or -1, got {text!r}")
    return int(text)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``arm pose`` and ``arm ik`` to the panelsweep parser."""
    arm = subparsers.add_parser("arm", help="five-bar arm: forward and inverse kinematics",
                                description=__doc__)
    sub = arm.add_subparsers(dest="arm_command", metavar="{pose,ik}",
                             parser_class=type(arm))
    sub.required = True

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--airframe", metavar="NAME|FILE", default=None,
                       help="airframe preset name (paper-bench, f550) or TOML file "
                            "(default f550)")
        p.add_argument("--json", action="store_true", help="print JSON instead of a table")

    pose = sub.add_parser("pose", help="passive angles, brush, CoG, static-law slider, W_c "
                          "(the same law and W_c test as panelsweep rig)")
    pose.add_argument("q1", type=finite("Q1"), metavar="Q1", help="servo 1 angle, deg")
    pose.add_argument("q2", type=finite("Q2"), metavar="Q2", help="servo 2 angle, deg")
    pose.add_argument("--branch", type=_branch, default=1,
                      help="assembly branch: +1 the paper's (sin(q3-q4) > 0), or -1")
    common(pose)
    pose.set_defaults(func=_cmd_pose)

    ik = sub.add_parser("ik", help="every IK configuration of a brush point, feasible or why not")
    ik.add_argument("x_cm", type=finite("X_CM"), metavar="X_CM", help="brush x in F_M, cm")
    ik.add_argument("z_cm", type=finite("Z_CM"), metavar="Z_CM",
                    help="brush z in F_M (down), cm")
    ik.add_argument("--psi-deg", type=finite("--psi-deg"), default=None,
                    help="also realise the brush angle psi_n (F_M, deg) through alpha_n")
    common(ik)
    ik.set_defaults(func=_cmd_ik)


def pose_record(af: Airframe, q_link: np.ndarray, branch: int = 1) -> dict:
    """JSON-ready description of one configuration (link angles q_link (2,) rad)."""
    import numpy as np

    from mission.cog import cog_reference, saturate_slider, static_slider_setpoint, system_cog
    from mission.kinematics import forward_kinematics
    from mission.workspace import explain_infeasible, joint_torques, servo_degrees

    q_link = np.asarray(q_link, dtype=float)
    fk = forward_kinematics(af, q_link, branch)
    ref = cog_reference(af)
    d_star = float(static_slider_setpoint(af, q_link, branch))
    d_c = float(saturate_slider(af, d_star))
    cog = system_cog(af, q_link, d_c, branch)
    reasons = explain_infeasible(af, q_link, branch)
    tau = joint_torques(af, q_link, None, branch)
    q_deg = np.degrees(fk.q)
    servo = servo_degrees(af, fk.q)
    return {
        "q_deg": [round(float(v), 4) for v in servo],
        "q_link_deg": [round(float(v), 4) for v in q_deg],
        "branch": branch,
        "brush_cm": [round(float(v) * 100, 4) for v in fk.brush],
        "tip_cm": [round(float(v) * 100, 4) for v in fk.tip],
        "psi_n_deg": round(math.degrees(float(fk.psi_n)), 4),
        "cog_cm": [round(float(v) * 100, 4) for v in cog],
        "cog_reference": af.cog.reference,
        "cog_reference_x_cm": round(ref * 100, 4),
        "cog_shift_mm": round(float(cog[0] - ref) * 1000, 3),
        "slider_cm": round(d_c * 100, 4),
        "slider_unsaturated_cm": round(d_star * 100, 4),
        "slider_saturated": bool(abs(d_c - d_star) > 1e-12),
        "joint_torque_nm": [round(float(v), 4) for v in tau],
        "in_workspace": not reasons,
        "reasons": reasons,
    }


def _cmd_pose(args: argparse.Namespace) -> int:
    import numpy as np

    from mission.airframe import load_airframe
    from mission.kinematics import servo_to_link

    af = load_airframe(args.airframe)
    rec = pose_record(af, servo_to_link(np.radians([args.q1, args.q2])), args.branch)
    rec = {"airframe": af.name, **rec}
    if args.json:
        import json
        print(json.dumps(rec))
        return 0
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"arm pose ({args.q1:g}, {args.q2:g})° servo — airframe {af.name}",
              show_header=False)
    t.add_column("quantity", style="bold")
    t.add_column("value")
    q = rec["q_link_deg"]
    t.add_row("link angles q1..q4 (eqs, F_M)", ", ".join(f"{v:.2f}°" for v in q))
    t.add_row("passive q3, q4 (servo convention)",
              f"{rec['q_deg'][2]:.2f}°, {rec['q_deg'][3]:.2f}°")
    x, z = rec["brush_cm"]
    t.add_row("brush p_n (x, z) F_M", f"({x:.2f}, {z:.2f}) cm   [Table 3 style (x, −z): "
              f"({x:.2f}, {-z:.2f})]")
    t.add_row("brush angle ψ_n", f"{rec['psi_n_deg']:.2f}°")
    t.add_row("system CoG p̄ (x, z) F_M", f"({rec['cog_cm'][0]:.2f}, {rec['cog_cm'][1]:.2f}) cm")
    what = ("x_M, the hexacopter centre" if rec["cog_reference"] == "x_M" else
            "the initial pose's CoG, section III-A")
    t.add_row("CoG reference of the static law", f"x = {rec['cog_reference_x_cm']:.2f} cm "
              f"({what})")
    t.add_row("CoG offset p̄_x − reference", f"{rec['cog_shift_mm']:.1f} mm")
    sat = " (saturated, eq 4)" if rec["slider_saturated"] else ""
    t.add_row("static-law slider d_c", f"{rec['slider_cm']:.2f} cm{sat}  "
              f"[d_c* = {rec['slider_unsaturated_cm']:.2f} cm]")
    t.add_row("servo torque under contact", ", ".join(f"{v:.3f} N·m" for v in
                                                     rec["joint_torque_nm"]))
    t.add_row("inside W_c", "yes" if rec["in_workspace"] else
              "no: " + "; ".join(rec["reasons"]))
    Console().print(t)
    return 0


def _cmd_ik(args: argparse.Namespace) -> int:
    import numpy as np

    from mission.airframe import load_airframe
    from mission.kinematics import inverse_kinematics, inverse_kinematics_pose

    af = load_airframe(args.airframe)
    p = np.array([args.x_cm, args.z_cm]) / 100.0
    if args.psi_deg is None:
        sol = inverse_kinematics(af, p)
        alpha = None
    else:
        sol = inverse_kinematics_pose(af, p, math.radians(args.psi_deg))
        alpha = sol.alpha_n
    out = []
    for k, label in enumerate(sol.labels):
        entry: dict = {"config": label}
        if not sol.ok[k]:
            entry.update(feasible=False, reason=str(sol.reason[k]))
            out.append(entry)
            continue
        branch = int(sol.branch[k])
        if alpha is None:
            rec = pose_record(af, sol.q[k, :2], branch)
        else:
            a = float(alpha[k])
            af_k = af.model_copy(update={"brush": af.brush.model_copy(
                update={"alpha_n_deg": math.degrees(a)})})
            rec = pose_record(af_k, sol.q[k, :2], branch)
            rec["alpha_n_deg"] = round(math.degrees(a), 4)
        entry.update(rec)
        entry["feasible"] = rec["in_workspace"]
        entry["reason"] = "; ".join(rec["reasons"])
        out.append(entry)
    if args.json:
        import json
        print(json.dumps(out))
        return 0
    from rich.console import Console
    from rich.table import Table

    title = f"arm ik brush ({args.x_cm:g}, {args.z_cm:g}) cm F_M — airframe {af.name}"
    if args.psi_deg is not None:
        title += f", ψ_n = {args.psi_deg:g}°"
    t = Table(title=title)
    for col in ("config", "servo q1, q2", "link q3, q4", "branch", "ψ_n", "slider d_c",
                "feasible"):
        t.add_column(col)
    for e in out:
        if "q_deg" not in e:
            t.add_row(e["config"], "—", "—", "—", "—", "—", "[red]no[/]")
            continue
        t.add_row(e["config"], f"{e['q_deg'][0]:.2f}°, {e['q_deg'][1]:.2f}°",
                  f"{e['q_link_deg'][2]:.2f}°, {e['q_link_deg'][3]:.2f}°", f"{e['branch']:+d}",
                  f"{e['psi_n_deg']:.2f}°", f"{e['slider_cm']:.2f} cm",
                  "[green]yes[/]" if e["feasible"] else "[red]no[/]")
    con = Console()
    con.print(t)
    for e in out:
        if not e["feasible"]:
            reasons = e.get("reasons") or [e["reason"]]
            con.print(f"[bold]{e['config']}[/] not feasible:", highlight=False)
            for r in reasons:
                con.print(f"  - {r}", highlight=False, markup=False)
    return 0
