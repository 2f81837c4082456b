"""The flight's report: the contact record, the CoG column, the summary, the plots.

After the tasks have stopped: ``contact.csv`` from the simulator's record (``contact_writer``) or
estimated from the plan's brush path of the strokes done, the CoG shift (eq 1) of every logged
tick in one vectorised call, ``summary.json`` (companion/summary.py) and the plots.

A resumed flight's logs hold every run (each run appends, on one time axis: summary.ControlLog),
so the summary, the coverage and the plots are of the whole flight; the faults and reactions of
the earlier runs come from the events they logged, this run's from its supervisor.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from companion.executor import MissionResult
from companion.journal import Journal, atomic_write_text, iter_plan_strokes, route_panels
from companion.plots import plot_flight
from companion.service.sorties import SortieOutcome
from companion.service.wiring import Service
from companion.summary import (
    CONTACT_COLUMNS,
    CONTROL_COLUMNS,
    CONTROL_HEADER,
    PanelInfo,
    build_summary,
    read_contact_csv,
    read_control_csv,
    read_events,
    reference_length_x,
)
from mission.airframe import Airframe
from mission.cog import cog_shift_x
from mission.loader import Mission
from mission.plan_io import PanelPlan, Plan

__all__ = ["report", "write_report"]


def write_report(svc: Service, outcome: SortieOutcome, *,
                 contact_writer: Callable[[Path], None] | None = None,
                 contact_source: str = "estimate",
                 meta: dict[str, object] | None = None) -> dict[str, object]:
    """Write contact.csv, the CoG column, summary.json and the plots; returns the summary."""
    sup = svc.supervisor
    this_run = [{"t": round(r.t + svc.t_offset, 3), "fault": r.fault.value,
                 "action": r.action.value, "severity": r.severity.name, "message": r.message}
                for r in sup.history if not r.cleared]
    return report(svc.plan, svc.mission, svc.journal, svc.flight_dir, law=svc.cfg.law,
                  result=outcome.result, strokes_this_run=outcome.strokes_run,
                  sorties=outcome.sorties, faults=dict(sup.counts), reactions=this_run,
                  t_start=svc.t_start, contact_writer=contact_writer, plots=svc.cfg.plots,
                  contact_source=contact_source,
                  # the law's learnt trim: what this run started with and what it ends with
                  meta={**(meta or {}), "learnt_at_start": dict(svc.trim_loaded),
                        "learnt": svc.law.learnt()})


def report(plan: Plan, mission: Mission, journal: Journal, flight_dir: Path, *, law: str,
           result: MissionResult | None = None, strokes_this_run: list[str] | None = None,
           sorties: int = 0, faults: dict[str, int] | None = None,
           reactions: list[dict[str, object]] | None = None, t_start: float = math.inf,
           contact_writer: Callable[[Path], None] | None = None,
           contact_source: str = "estimate",
           meta: dict[str, object] | None = None, plots: bool = True) -> dict[str, object]:
    """The flight's report from its files (every run) and this run's own counts: ``faults``
    and ``reactions`` of this run (its supervisor's), added to those the events before
    ``t_start`` (s, the flight's time axis) record. Without a ``result`` (a resumed flight
    whose strokes were all done already: nothing flew this run) the statuses are the
    journal's. Writes contact.csv (``contact_writer`` or the estimate), the CoG column,
    summary.json and (``plots``) the plots; returns the summary."""
    af = mission.airframe
    if contact_writer is None:
        _estimate_contact(plan, flight_dir, journal)
        contact_source = "estimate"
    else:
        contact_writer(flight_dir / "contact.csv")
    control = read_control_csv(flight_dir / "control.csv")
    control["cog_x"] = _cog_column(af, control)
    _rewrite_column(flight_dir / "control.csv", "cog_x", control["cog_x"])
    events = read_events(flight_dir / "events.jsonl")
    earlier = [e for e in events if e.get("kind") == "supervisor" and not e.get("cleared")
               and float(e.get("t", math.inf)) < t_start]
    all_faults: dict[str, int] = {}
    for e in earlier:
        all_faults[str(e["fault"])] = all_faults.get(str(e["fault"]), 0) + 1
    for k, n in (faults or {}).items():
        all_faults[k] = all_faults.get(k, 0) + int(n)
    prior = [{"t": e["t"], "fault": e["fault"], "action": e.get("action", ""),
              "severity": e.get("severity", ""), "message": e.get("message", "")}
             for e in earlier]
    completed = (result.completed if result is not None else journal.complete) \
        or not journal.remaining(plan)   # a low battery on the very last stroke: nothing left
    summary: dict[str, object] = build_summary(
        mission=mission.name,
        panels=_panel_infos(plan, mission, result, journal),
        log=control,
        contact=read_contact_csv(flight_dir / "contact.csv"),
        faults=all_faults, lx_star_m=reference_length_x(af),
        contact_source=contact_source,
        meta={**(meta or {}), "law": law, "lx_star_m": reference_length_x(af),
              "completed": completed,
              "ended_by": result.ended_by if result is not None else "none",
              "journal": str(journal.path), "run": journal.runs,
              # the service's starts on this flight (a resumed flight: more than one)
              "service_runs": max(1, sum(e.get("kind") == "start" for e in events)),
              "strokes_this_run": list(strokes_this_run or []), "sorties": sorties,
              "plan_duration_s": round(float(plan.duration_s), 1),
              "flight_dir": str(flight_dir)},
        reactions=[*prior, *(reactions or [])])
    atomic_write_text(flight_dir / "summary.json", json.dumps(summary, indent=1) + "\n")
    try:
        if plots:
            plot_flight(flight_dir)
    except Exception as exc:  # plots are a convenience; never lose the summary over them
        summary["plot_error"] = str(exc)
    return summary


def _panel_infos(plan: Plan, mission: Mission, result: MissionResult | None,
                 journal: Journal) -> list[PanelInfo]:
    brush_w = float(mission.cleaning.brush_width_m)
    done_by_panel: dict[str, int] = {}
    for k in journal.done:
        done_by_panel[k.panel_id] = done_by_panel.get(k.panel_id, 0) + 1
    out = []
    for pp in route_panels(plan):
        pid = str(pp.id)
        st = (result.panel_status.get(pid) if result is not None else None) or \
            journal.panels.get(pid) or \
            {"status": "pending", "reason": ""}
        n_planned = sum(len(s.strokes) for s in pp.segments) if pp.feasible else 0
        out.append(PanelInfo(
            id=pid, width_m=pp.pose.width_m, length_m=pp.pose.length_m, brush_width_m=brush_w,
            brush_length_m=float(mission.airframe.brush.d_n_m),
            strokes_planned=n_planned, feasible=bool(pp.feasible),
            reason=st.get("reason", ""), status=st.get("status", "pending"),
            strokes_done=done_by_panel.get(pid, 0)))
    return out


def _cog_column(af: Airframe, log: dict[str, np.ndarray]) -> np.ndarray:
    """Horizontal CoG shift (m, eq 1) of every logged tick: commanded q_a, measured d_c."""
    q = np.stack([log["q1"], log["q2"]], axis=-1)
    d = log["d_c"]
    out = np.full(d.shape, np.nan)
    ok = np.isfinite(d) & np.all(np.isfinite(q), axis=-1)
    if np.any(ok):
        out[ok] = cog_shift_x(af, q[ok], d[ok])
    return out


def _rewrite_column(path: Path, name: str, values: np.ndarray) -> None:
    """Fill column ``name`` of a CSV written by ControlLog (atomically: temp + replace)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header = CONTROL_HEADER[CONTROL_COLUMNS.index(name)] if name in CONTROL_COLUMNS else name
    k = rows[0].index(header if header in rows[0] else name)
    body = [r for r in rows[1:] if len(r) == len(rows[0])]
    for r, v in zip(body, values):
        r[k] = "" if not np.isfinite(v) else f"{v:.6g}"
    buf = io.StringIO()
    csv.writer(buf).writerows([rows[0], *body])
    atomic_write_text(path, buf.getvalue())


def _estimate_contact(plan: Plan, flight_dir: Path, journal: Journal) -> None:
    """Without a contact sensor: the planned brush path of the strokes the journal has as done
    (every run of the flight), at the plan's samples (``contact_source = estimate``)."""
    done = {str(k) for k in journal.done}
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(CONTACT_COLUMNS)
    for key, pp, _seg, st in iter_plan_strokes(plan):
        if str(key) not in done:
            continue
        bp = np.asarray(st.brush_panel, dtype=float)
        u = _surface_u(pp, bp)
        for ti, (x, uu) in zip(st.t, zip(bp[:, 0], u)):
            w.writerow([f"{ti:.3f}", pp.id, f"{x:.4f}", f"{uu:.4f}", "1"])
    atomic_write_text(flight_dir / "contact.csv", buf.getvalue())


def _surface_u(pp: PanelPlan, bp: np.ndarray) -> np.ndarray:
    """Distance up the slope u = y_S / cos α_S from the plan's horizontal y_S (mission/panels)."""
    return bp[:, 1] / max(math.cos(pp.pose.tilt_rad), 1e-6)
