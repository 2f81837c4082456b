"""The Plan data structure the companion executes, and its JSON form (round trip identical).

A :class:`Plan` holds, per panel (:class:`PanelPlan`), the segments along the panel's length
(:class:`Segment`, each with its own hover point), and per segment the strokes
(:class:`Stroke`): where the drone hovers while brushing (mission-local NED and lat/lon/alt), and
the timed set-points of the stroke: ``t`` (N,) s from the stroke's start, ``q_a`` (N, 2) active
link angles rad, ``d_c`` (N,) slider set-point m (static law (2)+(4)), ``brush_panel`` (N, 2)
the brush point (x_S, y_S) in the panel frame (y_S horizontal, as (17)), ``cog_shift_m`` (N,) the
predicted horizontal CoG offset during the motion. Units are SI; the JSON keys say them.

``Plan.to_json()`` writes every float with ``repr`` precision, so ``Plan.from_json(s)`` gives an
equal plan and ``to_json`` of that the identical string.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["PLAN_FORMAT_VERSION", "PanelPlan", "PanelPose", "Plan", "Segment", "Stroke",
           "Waypoint"]

#: 2: every panel carries its pose (``PanelPose``); a version 1 plan is refused (plan again)
PLAN_FORMAT_VERSION = 2


def _arr(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=float)


def _lst(a: np.ndarray) -> list:
    return np.asarray(a, dtype=float).tolist()


def _hover_dict(ned: np.ndarray, lla: tuple[float, float, float]) -> dict[str, Any]:
    return {"ned_m": _lst(ned), "lat": float(lla[0]), "lon": float(lla[1]),
            "alt_m": float(lla[2])}


@dataclass(eq=False, slots=True)
class Stroke:
    """One brush sweep along the slope (eq 17) while the drone holds ``hover_ned_m``."""

    index: int
    direction: str                 # "up" (odd strokes) or "down" (even strokes)
    x_S_m: float                   # x_i of (17)
    hover_ned_m: np.ndarray        # (3,) mission-local NED, m
    hover_lla: tuple[float, float, float]
    t: np.ndarray                  # (N,) s
    q_a: np.ndarray                # (N, 2) rad
    d_c: np.ndarray                # (N,) m
    y_S_m: np.ndarray              # (N,) brush y_S (horizontal, up-slope) in F_S, m
    cog_shift_m: np.ndarray        # (N,) m
    duration_s: float

    @property
    def brush_panel(self) -> np.ndarray:
        """(N, 2) brush point (x_S, y_S) in the panel frame, m (x_S is constant on a stroke;
        stored as x_S_m and y_S_m so that a farm's strokes share their arrays)."""
        return np.column_stack([np.full(len(self.y_S_m), self.x_S_m), self.y_S_m])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (SI)."""
        return {"index": self.index, "direction": self.direction, "x_S_m": float(self.x_S_m),
                "hover": _hover_dict(self.hover_ned_m, self.hover_lla),
                "duration_s": float(self.duration_s), "t_s": _lst(self.t),
                "q_a_rad": _lst(self.q_a), "d_c_m": _lst(self.d_c),
                "brush_panel_m": _lst(self.brush_panel), "cog_shift_m": _lst(self.cog_shift_m)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Stroke:
        """Inverse of :meth:`to_dict`."""
        h = d["hover"]
        return cls(index=d["index"], direction=d["direction"], x_S_m=d["x_S_m"],
                   hover_ned_m=_arr(h["ned_m"]), hover_lla=(h["lat"], h["lon"], h["alt_m"]),
                   t=_arr(d["t_s"]), q_a=_arr(d["q_a_rad"]).reshape(-1, 2), d_c=_arr(d["d_c_m"]),
                   y_S_m=_arr(d["brush_panel_m"]).reshape(-1, 2)[:, 1],
                   cog_shift_m=_arr(d["cog_shift_m"]), duration_s=d["duration_s"])


@dataclass(eq=False)
class Segment:
    """A part of the panel's length cleaned from one hover height (long panels).

    ``u_range_m``: the brush point's travel up the slope (from the bottom edge), m.
    ``hover_offset_m``: (Δp_y, Δp_z) of (19) in F_S for this segment, m. ``hover_ned_m``: the
    hover point of the segment's first stroke. ``yaw_rad``: NED yaw (ψ = ψ_S + π/2, Fig. 10).
    """

    index: int
    u_range_m: tuple[float, float]
    hover_offset_m: tuple[float, float]
    hover_ned_m: np.ndarray
    hover_lla: tuple[float, float, float]
    yaw_rad: float
    strokes: list[Stroke] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (SI)."""
        return {"index": self.index, "u_range_m": [float(v) for v in self.u_range_m],
                "hover_offset_y_m": float(self.hover_offset_m[0]),
                "hover_offset_z_m": float(self.hover_offset_m[1]),
                "hover": _hover_dict(self.hover_ned_m, self.hover_lla),
                "yaw_rad": float(self.yaw_rad), "strokes": [s.to_dict() for s in self.strokes]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Segment:
        """Inverse of :meth:`to_dict`."""
        h = d["hover"]
        return cls(index=d["index"], u_range_m=tuple(d["u_range_m"]),
                   hover_offset_m=(d["hover_offset_y_m"], d["hover_offset_z_m"]),
                   hover_ned_m=_arr(h["ned_m"]), hover_lla=(h["lat"], h["lon"], h["alt_m"]),
                   yaw_rad=d["yaw_rad"], strokes=[Stroke.from_dict(s) for s in d["strokes"]])


@dataclass(frozen=True, eq=False)
class PanelPose:
    """Where the panel is (mission-local NED, the frame F_S of ``mission.panels``).

    ``corner_ned_m`` (3,) m: the bottom-left corner, origin of F_S. ``azimuth_rad``: the compass
    bearing the panel faces (down-slope), clockwise from north. ``tilt_rad``: its slope α_S.
    ``width_m`` W_S along X_S, ``length_m`` L_S along the slope.
    """

    corner_ned_m: np.ndarray
    azimuth_rad: float
    tilt_rad: float
    width_m: float
    length_m: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (SI)."""
        return {"corner_ned_m": _lst(self.corner_ned_m), "azimuth_rad": float(self.azimuth_rad),
                "tilt_rad": float(self.tilt_rad), "width_m": float(self.width_m),
                "length_m": float(self.length_m)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PanelPose:
        """Inverse of :meth:`to_dict`."""
        return cls(corner_ned_m=_arr(d["corner_ned_m"]), azimuth_rad=d["azimuth_rad"],
                   tilt_rad=d["tilt_rad"], width_m=d["width_m"], length_m=d["length_m"])


@dataclass(eq=False)
class PanelPlan:
    """The plan of one panel. ``feasible`` False carries ``reason`` and no segments.

    ``pose``: where the panel is (its tilt is what the executor presses the brush along).

    ``margin_mm``: the smallest distance of any planned brush point from W_c's boundary (mm, the
    workspace grid's resolution). ``max_cog_shift_pct``: the largest predicted |p̄_x − x_M|
    during the strokes, in % of L_x* (section VI: L_x* = −R1 c_φ1 + L1 + L3 = 58.48 cm).
    ``max_tilt_error_deg``: the largest angle between the brush and the slope along a stroke
    (2 DoF cannot hold both position and ψ_n; position is kept exact). ``arm_line_M``: start and
    end (2, 2) of the up-stroke brush path in F_M (x, z down), m. ``ik_config``: the IK
    configuration label kept along every stroke.
    """

    id: str
    feasible: bool
    pose: PanelPose
    reason: str = ""
    segments: list[Segment] = field(default_factory=list)
    duration_s: float = 0.0
    max_cog_shift_pct: float | None = None
    margin_mm: float | None = None
    max_tilt_error_deg: float | None = None
    ik_config: str = ""
    arm_line_M: np.ndarray | None = None
    stroke_length_m: float = 0.0

    @property
    def strokes(self) -> list[Stroke]:
        """All strokes in execution order."""
        return [s for seg in self.segments for s in seg.strokes]

    @property
    def n_strokes(self) -> int:
        """Number of strokes over all segments."""
        return sum(len(seg.strokes) for seg in self.segments)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: the summary keys plus the full segment data."""
        hover = [{"segment": seg.index, "stroke": s.index,
                  **_hover_dict(s.hover_ned_m, s.hover_lla)}
                 for seg in self.segments for s in seg.strokes]
        return {
            "id": self.id, "feasible": self.feasible, "reason": self.reason or None,
            "pose": self.pose.to_dict(),
            "segments": len(self.segments), "strokes": self.n_strokes,
            "duration_s": float(self.duration_s),
            "max_cog_shift_pct": _opt(self.max_cog_shift_pct), "margin_mm": _opt(self.margin_mm),
            "max_tilt_error_deg": _opt(self.max_tilt_error_deg),
            "hover_offset_y_m": (float(self.segments[0].hover_offset_m[0])
                                 if self.segments else None),
            "hover_offset_z_m": (float(self.segments[0].hover_offset_m[1])
                                 if self.segments else None),
            "ik_config": self.ik_config, "stroke_length_m": float(self.stroke_length_m),
            "arm_line_M_m": None if self.arm_line_M is None else _lst(self.arm_line_M),
            "hover_points": hover,
            "segment_plans": [seg.to_dict() for seg in self.segments],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PanelPlan:
        """Inverse of :meth:`to_dict`."""
        return cls(id=d["id"], feasible=d["feasible"], pose=PanelPose.from_dict(d["pose"]),
                   reason=d["reason"] or "",
                   segments=[Segment.from_dict(s) for s in d["segment_plans"]],
                   duration_s=d["duration_s"], max_cog_shift_pct=d["max_cog_shift_pct"],
                   margin_mm=d["margin_mm"], max_tilt_error_deg=d["max_tilt_error_deg"],
                   ik_config=d["ik_config"],
                   arm_line_M=None if d["arm_line_M_m"] is None else _arr(d["arm_line_M_m"]),
                   stroke_length_m=d["stroke_length_m"])


@dataclass(eq=False)
class Waypoint:
    """A point of the mission route: ``kind`` is 'transit' (at transit altitude), 'hover' (the
    first hover point of a panel, reached straight down from above), 'home'."""

    kind: str
    ned_m: np.ndarray
    lla: tuple[float, float, float]
    panel_id: str | None = None
    yaw_rad: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"kind": self.kind, "panel": self.panel_id,
                "yaw_rad": None if self.yaw_rad is None else float(self.yaw_rad),
                **_hover_dict(self.ned_m, self.lla)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Waypoint:
        """Inverse of :meth:`to_dict`."""
        return cls(kind=d["kind"], ned_m=_arr(d["ned_m"]), lla=(d["lat"], d["lon"], d["alt_m"]),
                   panel_id=d["panel"], yaw_rad=d["yaw_rad"])


@dataclass(eq=False)
class Plan:
    """A whole mission's plan: panels in the file's order, ``route`` the visiting order (ids),
    ``waypoints`` the flight route (home, transit, hover points), ``transit_alt_m`` above the
    origin, ``duration_s`` the predicted mission time (cleaning + transit)."""

    mission: str
    origin: tuple[float, float, float]
    airframe: str
    transit_alt_m: float
    panels: list[PanelPlan]
    route: list[str] = field(default_factory=list)
    waypoints: list[Waypoint] = field(default_factory=list)
    duration_s: float = 0.0
    settings: dict[str, Any] = field(default_factory=dict)

    def panel(self, panel_id: str) -> PanelPlan:
        """The plan of one panel by id (KeyError if absent)."""
        for p in self.panels:
            if p.id == panel_id:
                return p
        raise KeyError(panel_id)

    def ordered_panels(self) -> list[PanelPlan]:
        """Feasible panels in route order."""
        by_id = {p.id: p for p in self.panels}
        return [by_id[i] for i in self.route]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"format": "panelsweep-plan", "version": PLAN_FORMAT_VERSION,
                "mission": self.mission, "origin": {"lat": self.origin[0], "lon": self.origin[1],
                                                    "alt_m": self.origin[2]},
                "airframe": self.airframe, "transit_alt_m": float(self.transit_alt_m),
                "duration_s": float(self.duration_s), "settings": self.settings,
                "route": list(self.route), "waypoints": [w.to_dict() for w in self.waypoints],
                "panels": [p.to_dict() for p in self.panels]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Plan:
        """Inverse of :meth:`to_dict`."""
        if d.get("format") != "panelsweep-plan":
            raise ValueError("not a panelsweep plan (missing format: panelsweep-plan)")
        if d.get("version") != PLAN_FORMAT_VERSION:
            raise ValueError(f"plan format version {d.get('version')!r}: this panelsweep reads "
                             f"version {PLAN_FORMAT_VERSION} (plan the mission again)")
        o = d["origin"]
        return cls(mission=d["mission"], origin=(o["lat"], o["lon"], o["alt_m"]),
                   airframe=d["airframe"], transit_alt_m=d["transit_alt_m"],
                   panels=[PanelPlan.from_dict(p) for p in d["panels"]], route=list(d["route"]),
                   waypoints=[Waypoint.from_dict(w) for w in d["waypoints"]],
                   duration_s=d["duration_s"], settings=dict(d["settings"]))

    def to_json(self, indent: int | None = None) -> str:
        """The plan as JSON text (floats at full precision, NaN never written)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> Plan:
        """Load a plan written by :meth:`to_json`."""
        return cls.from_dict(json.loads(text))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def _opt(v: float | None) -> float | None:
    return None if v is None else float(v)
