"""The flight summary printed at the end of ``panelsweep fly`` (and by ``panelsweep report``)."""

from __future__ import annotations

from typing import Any

__all__ = ["print_summary"]


def print_summary(summary: dict[str, Any]) -> None:
    """The flight summary as a rich table (per panel) and a few overall lines."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    from companion.naming import shown

    con = Console()
    # two-line headers and no outer edge: the table fits an 80-column terminal; every text
    # from a file (mission name, panel ids, reasons) is escaped: it is not markup
    tab = Table(title=f"panelsweep: {shown(summary.get('mission', ''))}  "
                      f"(law {shown(summary.get('law', '?'))}, "
                      f"{shown(summary.get('flavor', ''))})",
                box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for col in ("panel", "status", "clean\n%", "stroke", "e_θmax\n°", "e_θrms\n°",
                "CoGmax\n%Lx*", "CoGavg\n%Lx*", "time\ns", "energy\nkJ"):
        tab.add_column(col, justify="right" if col not in ("panel", "status") else "left",
                       no_wrap=True)
    reasons: dict[str, list[str]] = {}   # reason -> panel ids: each reason printed once
    for p in summary.get("panels", []):
        if p.get("reason"):
            reasons.setdefault(shown(p["reason"], 400), []).append(shown(p["id"]))
        tab.add_row(shown(p["id"]), shown(p["status"]), f"{p['cleaned_fraction'] * 100:.1f}",
                    f"{p.get('strokes_done', 0)}/{p.get('strokes_planned', 0)}",
                    f"{p['max_pitch_err_deg']:.2f}", f"{p['rms_pitch_err_deg']:.2f}",
                    f"{p['max_cog_shift_pct']:.2f}", f"{p['mean_cog_shift_pct']:.2f}",
                    f"{p['duration_s']:.0f}", f"{p['energy_j'] / 1000:.1f}")
    con.print(tab)
    for reason, ids in reasons.items():
        con.print(f"{', '.join(ids)}: {reason}")
    faults = summary.get("faults") or {}
    panels = summary.get("panels", [])
    by_status: dict[str, int] = {}
    for p in panels:   # the words of the table's status column, counted
        st = shown(p["status"])
        by_status[st] = by_status.get(st, 0) + 1
    con.print(f"panels: {', '.join(f'{n} {st}' for st, n in by_status.items()) or 'none'}"
              f" (of {len(panels)})")
    con.print("faults: " + (", ".join(f"{shown(k)} x{shown(v)}" for k, v in faults.items())
                            or "none"))
    if "flight_time_s" in summary:
        clock = "simulated" if summary.get("sim") else "wall clock"
        over = summary.get("pitch_err_over", "brushing")
        pitch = ("no panel reached" if over == "none" else
                 f"{summary.get('rms_pitch_err_deg', 0):.3f} deg RMS, "
                 f"{summary.get('max_pitch_err_deg', 0):.2f} max "
                 f"({'while brushing' if over == 'brushing' else 'at the panels'})")
        con.print(f"flight {summary['flight_time_s']:.0f} s ({clock}), cleaning "
                  f"{summary.get('cleaning_time_s', 0):.0f} s, energy "
                  f"{summary.get('energy_j', 0) / 1000:.1f} kJ")
        con.print(f"pitch error {pitch}")
        by = summary.get("time_by_phase_s") or {}
        if "plan_duration_s" in summary and by:
            # the plan's estimate is one sortie of strokes, steps and transits: say where the
            # flown time went so the two can be compared
            parts = " + ".join(f"{v:.0f} {k}" for k, v in
                               sorted(by.items(), key=lambda kv: -kv[1]))
            con.print(f"time: planned {summary['plan_duration_s']:.0f} s (one sortie, no "
                      f"waits); flown {summary['flight_time_s']:.0f} s in "
                      f"{summary.get('sorties', 1)} sortie(s) = {parts}")
    if summary.get("flight_dir"):
        con.print(f"logs and plots: {shown(summary['flight_dir'], 400)}")
