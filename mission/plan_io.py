"""The Plan data structure the companion executes, and its JSON form (round trip identical).

A :class:`Plan` holds, per panel (:class:`PanelPlan`), the segments along the panel's length
(:class:`Segment`, each with its own hover point), and per segment the strokes
(:class:`Stroke`): where the drone hovers while brushing (mission-local NED and lat/lon/alt), and
the timed set-points of the stroke: ``t`` (N,) s from the stroke's start, ``q_a`` (N, 2) active
link angles rad, ``d_c`` (N,) slider set-point m (static law (2)+(4)), ``brush_panel`` (N, 2)
the brush point (x_S, y_S) in the panel frame (y_S horizontal, as (17)), ``cog_shift_m`` (N,) the
predicted horizontal CoG offset during the motion. Units are SI; the JSON keys say them.

The JSON form (format version 3) is compact: the strokes of a panel repeat one arm motion (the
drone moves across the panel, the arm sweeps the same line; a down stroke is the up stroke's
time reverse), so each distinct motion ``(t, q_a, d_c, cog_shift)`` is written once per panel
(``profiles``) at the planner's samples, which are the executor's set-points (it interpolates
them in time), as the up stroke runs it; every stroke names its profile, and a down stroke runs
it backwards in time. A segment's strokes are columns (directions as one string of ``u`` /
``d``, numbered on from ``first_index``; profile, x_S, hover point NED). Two things are not
stored but computed again on load as the planner computes them: a hover point's lat/lon/alt,
from its NED about the plan's origin (mission.geodesy), and the brush's y_S along the
segment's line, y_S(s) = (u_a + s·ℓ)·cos α_S for the up stroke (s = 0 … 1 at the N samples,
u_a the start of the segment's ``u_range_m``, ℓ the panel's ``stroke_length_m``), reversed for
the down stroke; writing a stroke that does not follow them is refused (ValueError).

One panel is one line of the file; :class:`PlanWriter` writes a plan panel by panel (a farm's
plan need not be in memory whole) and ``Plan.to_json()`` is the same text. Floats are written
with ``repr`` precision, so ``Plan.from_json(s)`` gives a plan equal to the one written (the
set-point arrays and hover points bit for bit, the computed lat/lon/alt and y_S to rounding:
1e-9 deg, 1e-6 m, 1e-9 m) and ``to_json`` of that the identical string. A plan of an older
format version is refused with one line (plan the mission again).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np

__all__ = ["PLAN_FORMAT_VERSION", "PanelPlan", "PanelPose", "Plan", "PlanWriter", "Segment",
           "Stroke", "Waypoint"]

#: 2: every panel carries its pose (``PanelPose``); 3: compact (one arm motion per panel written
#: once, strokes as columns, panels streamed one a line). Older versions are refused (plan again)
PLAN_FORMAT_VERSION = 3

#: how far a stroke's brush y_S (m), its hover point (m), and the hover point's lat/lon (deg)
#: and altitude (m) may be from what loading computes again and still be written (rounding of
#: the planner's own computation; anything else is not a stroke this format can hold)
_Y_S_TOLERANCE_M = 1e-9
_HOVER_TOLERANCE_M = 1e-9
_LATLON_TOLERANCE_DEG = 1e-9
_ALT_TOLERANCE_M = 1e-6
#: panels checked and written together by PlanWriter (one geodetic conversion each batch)
_BATCH = 256
_DIRECTION_CODE = {"up": "u", "down": "d"}
_DIRECTION_NAME = {v: k for k, v in _DIRECTION_CODE.items()}


def _arr(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=float)


def _lst(a: np.ndarray) -> list:
    if type(a) is np.ndarray and a.dtype == np.float64:   # the planner's: no conversion
        return a.tolist()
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


@dataclass(eq=False)
class _Profile:
    """One arm motion as written: the samples of (t, q_a, d_c, cog_shift) and the duration."""

    t: np.ndarray
    q_a: np.ndarray
    d_c: np.ndarray
    cog_shift_m: np.ndarray
    duration_s: float
    _reversed: tuple[np.ndarray, ...] | None = None

    def matches(self, st: Stroke) -> bool | None:
        """True: ``st`` runs this motion; False: its time reverse; None: neither."""
        if float(st.duration_s) != float(self.duration_s) or len(st.t) != len(self.t):
            return None
        if (np.array_equal(st.t, self.t) and np.array_equal(st.q_a, self.q_a)
                and np.array_equal(st.d_c, self.d_c)
                and np.array_equal(st.cog_shift_m, self.cog_shift_m)):
            return True
        r = self.reverse()
        if (np.array_equal(st.t, r[0]) and np.array_equal(st.q_a, r[1])
                and np.array_equal(st.d_c, r[2]) and np.array_equal(st.cog_shift_m, r[3])):
            return False
        return None

    def reverse(self) -> tuple[np.ndarray, ...]:
        """The time reverse (t' = T − t reversed, the rest reversed), the planner's down stroke;
        computed once, so the down strokes of a loaded plan share their arrays."""
        if self._reversed is None:
            T = float(self.t[-1])
            self._reversed = (T - self.t[::-1], self.q_a[::-1], self.d_c[::-1],
                              self.cog_shift_m[::-1])
        return self._reversed

    def to_dict(self) -> dict[str, Any]:
        return {"duration_s": float(self.duration_s), "t_s": _lst(self.t),
                "q_a_rad": _lst(self.q_a), "d_c_m": _lst(self.d_c),
                "cog_shift_m": _lst(self.cog_shift_m)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> _Profile:
        return cls(t=_arr(d["t_s"]), q_a=_arr(d["q_a_rad"]).reshape(-1, 2), d_c=_arr(d["d_c_m"]),
                   cog_shift_m=_arr(d["cog_shift_m"]), duration_s=d["duration_s"])


def _check_lla(panels: list[PanelPlan], origin: tuple[float, float, float]) -> None:
    """ValueError unless the hover lat/lon/alt of each panel's first stroke is its NED about
    ``origin`` (the planner computes every stroke's in one conversion: the first stands for
    the panel; one conversion here for all of ``panels``)."""
    from mission.geodesy import ned_to_geodetic

    firsts = [(p.id, p.segments[0].strokes[0]) for p in panels
              if p.segments and p.segments[0].strokes]
    if not firsts:
        return
    lat, lon, alt = ned_to_geodetic(np.stack([st.hover_ned_m for _, st in firsts]), origin)
    have = np.array([st.hover_lla for _, st in firsts], dtype=float)
    bad = ((np.abs(have[:, 0] - lat) > _LATLON_TOLERANCE_DEG)
           | (np.abs(have[:, 1] - lon) > _LATLON_TOLERANCE_DEG)
           | (np.abs(have[:, 2] - alt) > _ALT_TOLERANCE_M))
    if bad.any():
        pid, st = firsts[int(np.argmax(bad))]
        raise ValueError(f"panel {pid!r} stroke {st.index}: hover_lla {st.hover_lla} is not "
                         "its hover_ned_m about the plan's origin")


def _set_lla(panels: list[PanelPlan], origin: tuple[float, float, float]) -> None:
    """Every stroke's hover lat/lon/alt from its NED about ``origin`` (one conversion)."""
    from mission.geodesy import ned_to_geodetic

    strokes = [st for p in panels for st in p.strokes]
    if not strokes:
        return
    lat, lon, alt = ned_to_geodetic(np.stack([st.hover_ned_m for st in strokes]), origin)
    for st, lla in zip(strokes, np.stack([lat, lon, alt], axis=-1).tolist(), strict=True):
        st.hover_lla = tuple(lla)
    for p in panels:   # a segment's hover point is its first stroke's
        for seg in p.segments:
            if seg.strokes:
                seg.hover_lla = seg.strokes[0].hover_lla


def _hover_S(segments: list[dict[str, Any]] | list[Segment]) -> np.ndarray:
    """(n, 3) the hover points of a panel's strokes in F_S, (x_S, Δp_y, Δp_z) of (19): a
    stroke's x across the panel and its segment's hover offsets."""
    rows: list[tuple[float, float, float]] = []
    for seg in segments:
        if isinstance(seg, Segment):
            dy, dz = seg.hover_offset_m
            rows += [(st.x_S_m, dy, dz) for st in seg.strokes]
        else:
            dy, dz = seg["hover_offset_y_m"], seg["hover_offset_z_m"]
            rows += [(x, dy, dz) for x in seg["strokes"]["x_S_m"]]
    return np.array(rows, dtype=float).reshape(-1, 3)


def _hover_ned(pose: PanelPose, hover_S: np.ndarray) -> np.ndarray:
    """(n, 3) mission NED of hover points (n, 3) in F_S: the planner's corner + p_S·R."""
    from mission.frames import panel_axes_ned

    return pose.corner_ned_m + hover_S @ panel_axes_ned(pose.azimuth_rad)


def _segment_y_S(u_a: float, ell: float, n: int, tilt_rad: float,
                 s: np.ndarray | None = None) -> np.ndarray:
    """The up stroke's brush y_S (n,) along a segment starting at u_a, ℓ long, m (the
    planner's layout: uniform in path length, y_S = u·cos α_S); ``s``: linspace(0, 1, n)
    if the caller has it."""
    if s is None or len(s) != n:
        s = np.linspace(0.0, 1.0, n)
    return (u_a + s * ell) * math.cos(tilt_rad)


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

    def to_dict(self, profile_of: Callable[[Stroke], int]) -> dict[str, Any]:
        """JSON-ready dict (SI); ``profile_of(stroke)``: the panel's profile the stroke runs
        (forward when it goes up, time-reversed when down). The strokes are columns: their
        directions as one string of ``u``/``d``, numbered on from ``first_index``."""
        sts = self.strokes
        j0 = int(sts[0].index) if sts else 0
        if any(int(st.index) != j0 + j for j, st in enumerate(sts)):
            raise ValueError(f"segment {self.index}: stroke indices "
                             f"{[st.index for st in sts]} are not consecutive")
        return {"index": self.index, "u_range_m": [float(v) for v in self.u_range_m],
                "hover_offset_y_m": float(self.hover_offset_m[0]),
                "hover_offset_z_m": float(self.hover_offset_m[1]),
                "yaw_rad": float(self.yaw_rad),
                "strokes": {
                    "first_index": j0,
                    "direction": "".join(_DIRECTION_CODE[st.direction] for st in sts),
                    "profile": [profile_of(st) for st in sts],
                    "x_S_m": [float(st.x_S_m) for st in sts]}}

    @classmethod
    def from_dict(cls, d: dict[str, Any], profiles: list[_Profile], ell: float,
                  tilt_rad: float, hover_ned: np.ndarray) -> Segment:
        """Inverse of :meth:`to_dict`: the strokes get the arrays of their profiles (shared,
        as the planner shares them), the segment's brush line and ``hover_ned`` (n, 3), their
        hover points as :class:`PanelPlan` computes them; their lat/lon/alt are NaN until
        :meth:`Plan.from_dict` computes them (for all at once)."""
        c = d["strokes"]
        dirs = c["direction"]
        n = len(dirs)
        if not (len(c["profile"]) == len(c["x_S_m"]) == n) or n == 0:
            raise ValueError(f"segment {d['index']}: stroke columns of different lengths "
                             "or none")
        if set(dirs) - set(_DIRECTION_NAME):
            raise ValueError(f"segment {d['index']}: stroke direction {dirs!r}: only "
                             f"{' and '.join(_DIRECTION_NAME)}")
        nan3 = (math.nan, math.nan, math.nan)
        seg = cls(index=d["index"], u_range_m=tuple(d["u_range_m"]),
                  hover_offset_m=(d["hover_offset_y_m"], d["hover_offset_z_m"]),
                  hover_ned_m=hover_ned[0], hover_lla=nan3, yaw_rad=d["yaw_rad"])
        lines: dict[tuple[int, str], np.ndarray] = {}
        j0 = c["first_index"]
        for j in range(n):
            prof = profiles[c["profile"][j]]
            direction = _DIRECTION_NAME[dirs[j]]
            t, q_a, d_c, shift = (prof.t, prof.q_a, prof.d_c, prof.cog_shift_m) \
                if direction == "up" else prof.reverse()
            key = (len(t), direction)
            if key not in lines:
                y = _segment_y_S(seg.u_range_m[0], ell, len(t), tilt_rad)
                lines[key] = y if direction == "up" else y[::-1]
            seg.strokes.append(Stroke(
                index=j0 + j, direction=direction, x_S_m=c["x_S_m"][j],
                hover_ned_m=hover_ned[j], hover_lla=nan3, t=t, q_a=q_a, d_c=d_c,
                y_S_m=lines[key], cog_shift_m=shift, duration_s=prof.duration_s))
        return seg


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
        """JSON-ready dict: the summary keys, the panel's distinct arm motions (``profiles``)
        and the segments with their strokes as columns (the hover points' lat/lon/alt are
        not written: :class:`PlanWriter` checks they are their NED about the plan's origin)."""
        profiles: list[_Profile] = []
        last: dict[bool, tuple[Any, ...]] = {}   # per direction: the last stroke's arrays

        def profile_of(st: Stroke) -> int:
            # a profile is the up motion; a down stroke runs one backwards in time
            up = st.direction == "up"
            c = last.get(up)
            if (c is not None and st.t is c[0] and st.q_a is c[1] and st.d_c is c[2]
                    and st.cog_shift_m is c[3]):
                return c[4]   # the planner's strokes share their arrays: one look each
            i = _find_profile(st, up)
            last[up] = (st.t, st.q_a, st.d_c, st.cog_shift_m, i)
            return i

        def _find_profile(st: Stroke, up: bool) -> int:
            for i, p in enumerate(profiles):
                if p.matches(st) is up:
                    return i
            t, q_a = _arr(st.t), _arr(st.q_a).reshape(-1, 2)
            d_c, shift = _arr(st.d_c), _arr(st.cog_shift_m)
            if not up:   # its own time reverse is the profile it runs backwards
                T = float(t[-1])
                t, q_a, d_c, shift = T - t[::-1], q_a[::-1], d_c[::-1], shift[::-1]
            profiles.append(_Profile(t, q_a, d_c, shift, float(st.duration_s)))
            if profiles[-1].matches(st) is not up:
                raise ValueError(f"panel {self.id!r} stroke {st.index}: its set-points are "
                                 "not a time reverse of themselves reversed (t not from 0?)")
            return len(profiles) - 1

        if self.segments:
            have = np.stack([st.hover_ned_m for st in self.strokes])
            err = np.abs(have - _hover_ned(self.pose, _hover_S(self.segments))).max(axis=1)
            bad = err > _HOVER_TOLERANCE_M
            if bad.any():
                st = self.strokes[int(np.argmax(bad))]
                raise ValueError(f"panel {self.id!r} stroke {st.index}: hover point "
                                 f"{_lst(st.hover_ned_m)} is not its x_S and its segment's "
                                 "hover offsets in the panel's frame (19)")
        s = None
        for seg in self.segments:
            if not seg.strokes or not (seg.hover_ned_m is seg.strokes[0].hover_ned_m
                                       or np.array_equal(seg.hover_ned_m,
                                                         seg.strokes[0].hover_ned_m)):
                raise ValueError(f"panel {self.id!r} segment {seg.index}: no strokes, or a "
                                 "hover point not its first stroke's")
            # the brush line: checked once per distinct y_S array (the planner shares them)
            for st in {id(st.y_S_m): st for st in seg.strokes}.values():
                n = len(st.y_S_m)
                if s is None or len(s) != n:
                    s = np.linspace(0.0, 1.0, n)
                y = _segment_y_S(seg.u_range_m[0], self.stroke_length_m, n,
                                 self.pose.tilt_rad, s)
                if st.direction != "up":
                    y = y[::-1]
                if np.abs(st.y_S_m - y).max() > _Y_S_TOLERANCE_M:
                    raise ValueError(f"panel {self.id!r} stroke {st.index}: its brush y_S does "
                                     "not follow its segment's line (not a planned stroke)")
        segments = [seg.to_dict(profile_of) for seg in self.segments]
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
            "profiles": [p.to_dict() for p in profiles],
            "segment_plans": segments,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PanelPlan:
        """Inverse of :meth:`to_dict` but for the hover points' lat/lon/alt (NaN here:
        :meth:`Plan.from_dict` computes them from their NED about the plan's origin)."""
        pose = PanelPose.from_dict(d["pose"])
        profiles = [_Profile.from_dict(p) for p in d["profiles"]]
        ned = _hover_ned(pose, _hover_S(d["segment_plans"]))
        segments, k = [], 0
        for sd in d["segment_plans"]:
            n = len(sd["strokes"]["x_S_m"])
            segments.append(Segment.from_dict(sd, profiles, d["stroke_length_m"], pose.tilt_rad,
                                              ned[k:k + n]))
            k += n
        return cls(id=d["id"], feasible=d["feasible"], pose=pose,
                   reason=d["reason"] or "", segments=segments,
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

    def head(self) -> dict[str, Any]:
        """The plan's keys before its panels (what :class:`PlanWriter` starts with)."""
        return _head(self.mission, self.origin, self.airframe, self.transit_alt_m,
                     self.settings)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the keys in the file's order: the panels before the route, which a
        streamed plan knows only once every panel is planned)."""
        _check_lla(self.panels, self.origin)
        return {**self.head(), "panels": [p.to_dict() for p in self.panels],
                **_tail(self.route, self.waypoints, self.duration_s)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Plan:
        """Inverse of :meth:`to_dict`; ValueError (one line) for anything but a plan of this
        format version."""
        if not isinstance(d, dict) or d.get("format") != "panelsweep-plan":
            raise ValueError("not a panelsweep plan (missing format: panelsweep-plan)")
        if d.get("version") != PLAN_FORMAT_VERSION:
            raise ValueError(f"plan format version {d.get('version')!r}: this panelsweep reads "
                             f"version {PLAN_FORMAT_VERSION} (plan the mission again)")
        o = d["origin"]
        origin = (o["lat"], o["lon"], o["alt_m"])
        panels = [PanelPlan.from_dict(p) for p in d["panels"]]
        _set_lla(panels, origin)
        return cls(mission=d["mission"], origin=origin,
                   airframe=d["airframe"], transit_alt_m=d["transit_alt_m"], panels=panels,
                   route=list(d["route"]),
                   waypoints=[Waypoint.from_dict(w) for w in d["waypoints"]],
                   duration_s=d["duration_s"], settings=dict(d["settings"]))

    def write(self, f: IO[str]) -> None:
        """Write the plan's JSON to the text file ``f``, panel by panel (:class:`PlanWriter`)."""
        w = PlanWriter(f, self.head())
        w.add(self.panels)
        w.close(self.route, self.waypoints, self.duration_s)

    def to_json(self) -> str:
        """The plan as JSON text: the text :meth:`write` and :class:`PlanWriter` write (one
        panel a line, floats at full precision, NaN never written)."""
        import io

        buf = io.StringIO()
        self.write(buf)
        return buf.getvalue()

    @classmethod
    def from_json(cls, text: str) -> Plan:
        """Load a plan written by :meth:`to_json` (or :class:`PlanWriter`)."""
        return cls.from_dict(json.loads(text))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def _head(mission: str, origin: tuple[float, float, float], airframe: str,
          transit_alt_m: float, settings: dict[str, Any]) -> dict[str, Any]:
    return {"format": "panelsweep-plan", "version": PLAN_FORMAT_VERSION, "mission": mission,
            "origin": {"lat": origin[0], "lon": origin[1], "alt_m": origin[2]},
            "airframe": airframe, "transit_alt_m": float(transit_alt_m), "settings": settings}


def _tail(route: list[str], waypoints: list[Waypoint], duration_s: float) -> dict[str, Any]:
    return {"route": list(route), "waypoints": [w.to_dict() for w in waypoints],
            "duration_s": float(duration_s)}


def _dumps(v: Any) -> str:
    return json.dumps(v, allow_nan=False, separators=(",", ":"))


class PlanWriter:
    """Write a plan's JSON as it is planned: :meth:`add` writes panels (one a line) and lets
    them go, :meth:`close` the route, waypoints and duration that follow them. The text is
    :meth:`Plan.to_json`'s for the same plan; the farm's panels are never all in memory.

    ``head``: :meth:`Plan.head` (or the same keys for a plan being made).
    """

    def __init__(self, f: IO[str], head: dict[str, Any]) -> None:
        self._f = f
        o = head["origin"]
        self._origin = (o["lat"], o["lon"], o["alt_m"])
        self._n = 0
        self._closed = False
        f.write(_dumps(head)[:-1] + ',\n"panels":[')

    def add(self, panels: Iterable[PanelPlan]) -> None:
        """Write ``panels`` (in the plan's panel order), each on its own line; ValueError,
        before anything of a batch is written, for a panel the format cannot hold."""
        if self._closed:
            raise ValueError("PlanWriter.add after close")
        batch: list[PanelPlan] = []
        for p in panels:
            batch.append(p)
            if len(batch) == _BATCH:
                self._write(batch)
                batch = []
        self._write(batch)

    def _write(self, panels: list[PanelPlan]) -> None:
        _check_lla(panels, self._origin)   # one geodetic conversion per batch
        for p in panels:
            self._f.write(("\n" if self._n == 0 else ",\n") + _dumps(p.to_dict()))
            self._n += 1

    def close(self, route: list[str], waypoints: list[Waypoint], duration_s: float) -> None:
        """Finish the file: the route (panel ids), its waypoints and the mission's duration."""
        t = _tail(route, waypoints, duration_s)
        wps = ",\n".join(_dumps(w) for w in t["waypoints"])
        self._f.write(f'\n],\n"route":{_dumps(t["route"])},\n"waypoints":[\n{wps}\n],\n'
                      f'"duration_s":{_dumps(t["duration_s"])}}}\n')
        self._closed = True

    @property
    def panels_written(self) -> int:
        """How many panels :meth:`add` has written."""
        return self._n


def _opt(v: float | None) -> float | None:
    return None if v is None else float(v)
