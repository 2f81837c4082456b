"""Flight logs and the flight summary.

Per flight the service writes into its flight directory:

* ``control.csv`` - one row per control tick (:data:`CONTROL_COLUMNS`, SI units);
* ``events.jsonl`` - phase changes, stroke starts and ends, supervisor reactions;
* ``contact.csv`` - the brush path in contact with each panel, in the panel frame F_S
  (x_S across, y_S up the panel, m): from the simulated plant under ``--sim`` (the real brush
  contact, not the plan), estimated from the commanded arm and the vehicle position otherwise;
* ``summary.json`` - :func:`build_summary`;
* ``flight.tlog`` - every MAVLink message (written by the link).

The cleaned fraction of a panel is the share of its area swept by the brush footprint
(:func:`mission.coverage.coverage_grid`: a W_b × d_n rectangle at the contact point, W_b across
the stroke, rasterised on a fine grid).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from companion.contracts import FREE_AT_PANEL_PHASES, Phase, phase_values
from mission.coverage import coverage_grid  # the footprint model, one copy (re-exported)

__all__ = [
    "CONTACT_COLUMNS",
    "CONTROL_COLUMNS",
    "CONTROL_HEADER",
    "CONTROL_UNITS",
    "RUN_GAP_S",
    "ControlLog",
    "EventLog",
    "PanelInfo",
    "build_summary",
    "continued_time",
    "coverage_grid",
    "last_logged_time",
    "panel_metrics",
    "read_contact_csv",
    "read_control_csv",
    "read_events",
    "reference_length_x",
]

#: Columns of control.csv: time s; phase; panel id; stroke label; commanded link angles q1, q2
#: rad; slider set-point and measured d_c m; slider duty; pitch, roll rad; pitch rate rad/s;
#: pitch error rad; horizontal CoG shift m (eq 1 with the commanded q_a and measured d_c); brush
#: duty; estimated position NED m; distance from the position target m; battery V and A;
#: motor imbalance (max - min)/mean of the rotor outputs; eta, the signed front-rear thrust
#: differential of the rotors (mission.motors, from SERVO_OUTPUT_RAW); slider law active;
#: ctl 1 while the companion has control (GUIDED/OFFBOARD and link up), else 0.
CONTROL_COLUMNS = (
    "t", "phase", "panel", "stroke", "q1", "q2", "d_c_sp", "d_c", "duty", "pitch", "roll",
    "pitch_rate", "pitch_err", "cog_x", "brush", "n", "e", "d", "pos_err", "battery_v",
    "battery_a", "motor_imbalance", "eta", "law", "ctl",
)
_TEXT_COLUMNS = {"phase", "panel", "stroke", "law"}
#: the unit of each numeric column, written into control.csv's header (``pitch_rad``,
#: ``d_c_m``: the CLI speaks degrees and centimetres, the log SI); "" = no unit
CONTROL_UNITS = {"t": "s", "q1": "rad", "q2": "rad", "d_c_sp": "m", "d_c": "m", "pitch": "rad",
                 "roll": "rad", "pitch_rate": "rad_s", "pitch_err": "rad", "cog_x": "m",
                 "n": "m", "e": "m", "d": "m", "pos_err": "m"}
#: control.csv's header: the column names with their units (battery_v / battery_a carry
#: theirs already; duty, brush, motor_imbalance, ctl are ratios or flags)
CONTROL_HEADER = tuple(f"{c}_{CONTROL_UNITS[c]}" if CONTROL_UNITS.get(c) else c
                       for c in CONTROL_COLUMNS)
_FROM_HEADER = {h: c for h, c in zip(CONTROL_HEADER, CONTROL_COLUMNS)}
CONTACT_COLUMNS = ("t", "panel", "x_s", "u_s", "force")


def reference_length_x(af: Any) -> float:
    """L_x* = -R_1 cos φ_1 + L_1 + L_3 (m), the paper's horizontal reference length (section VI)
    that CoG shifts are normalised by (58.48 cm for Table 2)."""
    b, a = af.base, af.arm
    return -b.R1_m * math.cos(math.radians(b.phi1_deg)) + a.L1_m + a.L3_m


class ControlLog:
    """CSV writer of control ticks; rows are buffered and flushed every ``flush_every`` rows.

    ``append``: a resumed flight's run adds its rows to the file the earlier runs wrote (a
    torn last row from a kill is ended first, so it stays one bad row the reader skips);
    ``t_offset`` (s) is added to every row's ``t``, so the runs follow one another on one time
    axis (:func:`continued_time`)."""

    def __init__(self, path: str | Path, flush_every: int = 200, *, append: bool = False,
                 t_offset: float = 0.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.t_offset = float(t_offset)
        resume = append and self.path.exists() and self.path.stat().st_size > 0
        self._f: IO[str] = _open_continued(self.path) if resume else \
            open(self.path, "w", newline="", encoding="utf-8")
        self._w = csv.writer(self._f)
        if not resume:
            self._w.writerow(CONTROL_HEADER)
        self._buf: list[Sequence[Any]] = []
        self.flush_every = flush_every
        self.rows = 0

    def write(self, row: Mapping[str, Any]) -> None:
        if self.t_offset and isinstance(row.get("t"), float | int):
            row = {**row, "t": float(row["t"]) + self.t_offset}
        self._buf.append([_fmt(row.get(c, "")) for c in CONTROL_COLUMNS])
        self.rows += 1
        if len(self._buf) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        if self._f.closed:
            return
        if self._buf:
            self._w.writerows(self._buf)
            self._buf.clear()
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self.flush()
            self._f.close()


def _open_continued(path: Path) -> IO[str]:
    """``path`` opened for appending, after a newline if a kill left its last line torn."""
    with open(path, "rb") as f:
        f.seek(-1, 2)
        torn = f.read(1) != b"\n"
    f2 = open(path, "a", newline="", encoding="utf-8")
    if torn:
        f2.write("\n")
    return f2


#: seconds between the end of one run's records and the start of the next on the flight's time
#: axis (a resumed flight: :func:`continued_time`)
RUN_GAP_S = 1.0


def last_logged_time(flight_dir: str | Path) -> float | None:
    """The latest ``t`` (s) in the flight's control.csv and events.jsonl (None: nothing yet);
    read from their tails (a torn last line is skipped)."""
    d = Path(flight_dir)
    best: float | None = None
    for name, parse in (("control.csv", _csv_t), ("events.jsonl", _json_t)):
        p = d / name
        if not p.exists():
            continue
        with open(p, "rb") as f:
            f.seek(0, 2)
            f.seek(max(0, f.tell() - 65536))
            lines = f.read().decode("utf-8", "replace").splitlines()
        for line in reversed(lines):
            t = parse(line)
            if t is not None:
                best = t if best is None else max(best, t)
                break
    return best


def _csv_t(line: str) -> float | None:
    cells = line.split(",")
    if len(cells) != len(CONTROL_COLUMNS):
        return None
    try:
        t = float(cells[0])
    except ValueError:
        return None
    return t if math.isfinite(t) else None


def _json_t(line: str) -> float | None:
    try:
        t = float(json.loads(line)["t"])
    except (ValueError, KeyError, TypeError):
        return None
    return t if math.isfinite(t) else None


def continued_time(flight_dir: str | Path, now: float) -> float:
    """The offset (s) to add to this run's clock (``now``: its reading at the start) so that
    its records follow the earlier runs' in ``flight_dir`` by :data:`RUN_GAP_S`; 0 when the
    flight has no records yet. The simulator's clock starts at 0 in every run and a real
    flight's monotonic clock at an arbitrary value: both end up on one time axis."""
    last = last_logged_time(flight_dir)
    return 0.0 if last is None else last + RUN_GAP_S - float(now)


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    if v is None:
        return ""
    return v


class EventLog:
    """JSON-lines event log; each event is flushed at once (events are rare and precious).

    ``append`` (default): add to the events the flight's earlier runs wrote (a torn last line
    from a kill is ended first); otherwise the log starts empty. ``t_offset`` as in
    :class:`ControlLog`."""

    def __init__(self, path: str | Path, *, append: bool = True, t_offset: float = 0.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.t_offset = float(t_offset)
        if append and self.path.exists() and self.path.stat().st_size > 0:
            self._f: IO[str] = _open_continued(self.path)
        else:
            self._f = open(self.path, "a" if append else "w", encoding="utf-8")

    def write(self, t: float, kind: str, **fields: Any) -> None:
        self._f.write(json.dumps({"t": round(float(t) + self.t_offset, 4), "kind": kind,
                                  **fields}, default=str) + "\n")
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """All events of an ``events.jsonl`` (a torn last line from a kill is ignored)."""
    out = []
    p = Path(path)
    if not p.exists():
        return out
    for line in p.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out


def read_control_csv(path: str | Path) -> dict[str, np.ndarray]:
    """control.csv as column arrays: floats (NaN where empty) and strings for the text columns."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty control log")
    head, body = rows[0], rows[1:]
    body = [r for r in body if len(r) == len(head)]  # a torn last row from a kill
    cols = list(zip(*body)) if body else [() for _ in head]
    out: dict[str, np.ndarray] = {}
    for name, col in zip(head, cols):
        name = _FROM_HEADER.get(name, name)   # older logs had bare names: both read the same
        if name in _TEXT_COLUMNS:
            out[name] = np.array(col, dtype=str)
        else:
            out[name] = np.array([float(v) if v != "" else np.nan for v in col], dtype=float)
    return out


def read_contact_csv(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """contact.csv grouped by panel: ``{panel: {"t", "x_s", "u_s", "force"}}``."""
    p = Path(path)
    if not p.exists():
        return {}
    with open(p, newline="", encoding="utf-8") as f:
        rows = [r for r in csv.reader(f)][1:]
    groups: dict[str, list[list[float]]] = {}
    for r in rows:
        if len(r) != len(CONTACT_COLUMNS):
            continue
        groups.setdefault(r[1], []).append([float(r[0]), float(r[2]), float(r[3]), float(r[4])])
    out = {}
    for pid, vals in groups.items():
        a = np.array(vals, dtype=float).reshape(-1, 4)
        out[pid] = {"t": a[:, 0], "x_s": a[:, 1], "u_s": a[:, 2], "force": a[:, 3]}
    return out


@dataclass
class PanelInfo:
    """What the summary needs to know about one planned panel (sizes m)."""

    id: str
    width_m: float
    length_m: float
    brush_width_m: float
    strokes_planned: int
    feasible: bool = True
    brush_length_m: float = 0.01       # contact length along the stroke (the brush's d_n)
    reason: str = ""
    status: str = "pending"            # cleaned | skipped | aborted | partial | pending
    strokes_done: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def panel_metrics(log: Mapping[str, np.ndarray], panel_id: str, lx_star_m: float
                  ) -> dict[str, float]:
    """Pitch error, CoG shift, time and energy over the ticks logged for ``panel_id``.

    Pitch error in degrees (max |e_θ| and RMS), CoG shift in % of L_x* (max |.| and mean |.|),
    ``duration_s`` the span of the panel's ticks, ``energy_j`` = ∫ V·I dt over them, motor
    imbalance RMS, and ``rms_motor_imbalance_brushing`` / ``_free``: the RMS of η (the signed
    front-rear thrust differential from the motor outputs, control.csv's ``eta``) while
    brushing (phase clean) and free (FREE_AT_PANEL_PHASES). All NaN-safe; a panel without
    ticks gives zeros.
    """
    sel = log["panel"] == panel_id
    if not np.any(sel):
        return {"max_pitch_err_deg": 0.0, "rms_pitch_err_deg": 0.0, "max_cog_shift_pct": 0.0,
                "mean_cog_shift_pct": 0.0, "duration_s": 0.0, "energy_j": 0.0,
                "motor_imbalance_rms": 0.0, "rms_motor_imbalance_brushing": 0.0,
                "rms_motor_imbalance_free": 0.0}
    t = log["t"][sel]
    use = _metric_ticks(log, panel_id)
    e = np.degrees(np.abs(log["pitch_err"][use]))
    c = np.abs(log["cog_x"][use]) / lx_star_m * 100.0
    mi = log["motor_imbalance"][sel]  # the arm is out over the whole panel window
    power = log["battery_v"][sel] * log["battery_a"][sel]
    return {
        "max_pitch_err_deg": _nanmax(e),
        "rms_pitch_err_deg": _nanrms(e),
        "max_cog_shift_pct": _nanmax(c),
        "mean_cog_shift_pct": _nanmean(c),
        "duration_s": float(t[-1] - t[0]) if t.size > 1 else 0.0,
        "energy_j": _trapz_nan(power, t),
        "motor_imbalance_rms": _nanrms(mi),
        "rms_motor_imbalance_brushing": _nanrms(_eta(log, sel & (log["phase"]
                                                               == Phase.CLEAN.value))),
        "rms_motor_imbalance_free": _nanrms(_eta(log, sel & np.isin(
            log["phase"], phase_values(FREE_AT_PANEL_PHASES)))),
    }


def _eta(log: Mapping[str, np.ndarray], sel: np.ndarray) -> np.ndarray:
    """η at the ticks ``sel`` (empty for a log from before the column existed)."""
    eta = log.get("eta")
    return eta[sel] if eta is not None and np.any(sel) else np.zeros(0)


def _metric_ticks(log: Mapping[str, np.ndarray], panel_id: str) -> np.ndarray:
    """The ticks a panel's pitch and CoG metrics are taken over: its brushing ticks, or all its
    ticks when it was never brushed (approached and refused, say). The overall figures use the
    union of these, so they agree with the per-panel ones."""
    sel = log["panel"] == panel_id
    brushing = sel & (log["phase"] == Phase.CLEAN.value)
    return brushing if np.any(brushing) else sel


def build_summary(*, mission: str, panels: Sequence[PanelInfo],
                  log: Mapping[str, np.ndarray], contact: Mapping[str, Mapping[str, np.ndarray]],
                  faults: Mapping[str, int], lx_star_m: float, contact_source: str,
                  meta: Mapping[str, Any] | None = None,
                  reactions: Iterable[Mapping[str, Any]] = ()) -> dict[str, Any]:
    """The flight summary (JSON-ready): per panel the cleaned fraction from the brush contact
    path, pitch and CoG metrics, time and energy; overall counts and faults."""
    out_panels = []
    for p in panels:
        m = panel_metrics(log, p.id, lx_star_m)
        ct = contact.get(p.id)
        frac = 0.0
        if ct is not None and ct["x_s"].size:
            _, frac = coverage_grid(np.stack([ct["x_s"], ct["u_s"]], axis=1), ct["force"] > 0,
                                    p.width_m, p.length_m, p.brush_width_m,
                                    patch_m=p.brush_length_m)
        out_panels.append({"id": p.id, "status": p.status, "reason": p.reason,
                           "cleaned_fraction": round(frac, 4),
                           "strokes_done": p.strokes_done, "strokes_planned": p.strokes_planned,
                           "width_m": p.width_m, "length_m": p.length_m,
                           "brush_width_m": p.brush_width_m,
                           "brush_length_m": p.brush_length_m,
                           **{k: round(v, 4) for k, v in m.items()}, **p.extra})
    t = log["t"] if log["t"].size else np.zeros(1)
    clean = log["phase"] == Phase.CLEAN.value
    over = np.zeros(log["t"].shape, dtype=bool)
    for p in panels:
        over |= _metric_ticks(log, p.id)
    e_all = np.degrees(np.abs(log["pitch_err"][over])) if np.any(over) else np.zeros(1)
    at_panel = log["panel"] != ""
    mi_all = log["motor_imbalance"][at_panel] if np.any(at_panel) else np.zeros(1)
    skipped = [p for p in out_panels if p["status"] != "cleaned"]
    # near a panel with the arm out but the brush off the surface (unfolding, settling,
    # retracting): what the CoG does to the vehicle without contact forces on top
    free = np.isin(log["phase"], phase_values(FREE_AT_PANEL_PHASES)) & (log["panel"] != "")
    e_free = np.degrees(np.abs(log["pitch_err"][free])) if np.any(free) else np.zeros(1)
    mi_free = log["motor_imbalance"][free] if np.any(free) else np.zeros(1)
    mi_brush = log["motor_imbalance"][clean] if np.any(clean) else np.zeros(1)
    return {
        "mission": mission,
        **(dict(meta) if meta else {}),
        "contact_source": contact_source,
        "panels": out_panels,
        "panels_cleaned": sum(p["status"] == "cleaned" for p in out_panels),
        "panels_skipped": len(skipped),
        # the statuses as they are (cleaned / partial / aborted / skipped): what the CLI prints
        "panels_by_status": {st: sum(p["status"] == st for p in out_panels)
                             for st in dict.fromkeys(p["status"] for p in out_panels)},
        # the overall pitch-error figures are over these ticks (the per-panel selections)
        "pitch_err_over": "brushing" if np.any(over & clean) and not np.any(over & ~clean)
        else ("panels" if np.any(over) else "none"),
        "skipped": {p["id"]: p["reason"] or p["status"] for p in skipped},
        "faults": dict(faults),
        "reactions": list(reactions),
        "flight_time_s": round(float(t[-1] - t[0]), 3),
        # where the flown time went (the control loop's phase of each tick), to set against
        # the plan's estimate: one sortie of strokes, steps and transits, no settling waits,
        # take-offs, returns or battery swaps
        "time_by_phase_s": _time_by_phase(log),
        "cleaning_time_s": round(float(np.sum(np.diff(t)[clean[:-1]])) if t.size > 1 else 0.0,
                                 3),
        "energy_j": round(_trapz_nan(log["battery_v"] * log["battery_a"], log["t"]), 1),
        "rms_pitch_err_deg": round(_nanrms(e_all), 4),
        "max_pitch_err_deg": round(_nanmax(e_all), 4),
        "motor_imbalance_rms": round(_nanrms(mi_all), 5),
        "motor_imbalance_free_rms": round(_nanrms(mi_free), 5),
        "motor_imbalance_brushing_rms": round(_nanrms(mi_brush), 5),
        # η from the motor outputs (the feedback law's witness), RMS over every panel
        "rms_motor_imbalance_brushing": round(_nanrms(_eta(log, clean & at_panel)), 5),
        "rms_motor_imbalance_free": round(_nanrms(_eta(log, free)), 5),
        "rms_pitch_err_free_deg": round(_nanrms(e_free), 4),
        "max_cog_shift_pct": round(max((p["max_cog_shift_pct"] for p in out_panels),
                                       default=0.0), 4),
    }


#: control-log phases grouped the way the plan's estimate can be compared with
TIME_GROUPS = {"clean": "brushing", "settle": "settling at a stroke",
               "reposition": "settling at a stroke", "hold": "settling at a stroke",
               "approach": "approach / retract", "retract": "approach / retract",
               "back_off": "approach / retract", "transit": "transit", "paused": "paused"}


def _time_by_phase(log: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Seconds per :data:`TIME_GROUPS` group (the rest: take-off, return, on the ground
    between sorties), from the ticks' time steps."""
    t = log["t"]
    if t.size < 2:
        return {}
    dt = np.diff(t)
    out: dict[str, float] = {}
    for ph, d in zip(log["phase"][:-1], dt):
        g = TIME_GROUPS.get(str(ph), "take-off / return / ground")
        out[g] = out.get(g, 0.0) + float(d)
    return {k: round(v, 1) for k, v in out.items()}


# ---- pure numpy ------------------------------------------------------------------------------
def _nanmax(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else 0.0


def _nanmean(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else 0.0


def _nanrms(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else 0.0


def _trapz_nan(y: np.ndarray, t: np.ndarray) -> float:
    ok = np.isfinite(y) & np.isfinite(t)
    if ok.sum() < 2:
        return 0.0
    y, t = y[ok], t[ok]
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))
