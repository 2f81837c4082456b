"""Load a mission file (YAML) into a validated :class:`Mission` in SI units and mission-local NED.

Every mistake of a file is reported at once, in one :class:`mission.errors.MissionError` whose
``problems`` are :class:`mission.errors.FieldProblem` s naming the file, the YAML line (from
PyYAML's composed node marks), the field, the value and the reason. Nothing is planned on error.

Checks: YAML syntax; duplicate keys (PyYAML would keep the last silently); unknown keys; missing
fields; types and ranges (tilt 0-75°, positive sizes, latitude/longitude ranges, ...); a corner
given in neither or both forms; duplicate panel ids; a panel farther than
:data:`mission.schema.MAX_PANEL_DISTANCE_M` from the origin; a brush wider than a panel; a panel
shorter than the brush (no stroke (17) exists); a transit altitude below a panel top plus
:data:`TRANSIT_CLEARANCE_M`; an airframe file that does not load; an altitude datum
(``altitude_ref``) that cannot be used or is missing where ``origin.alt_m`` needs one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from mission.airframe import PRESETS, Airframe, load_airframe, preset_path
from mission.errors import AirframeError, FieldProblem, MissionError
from mission.geodesy import Geodetic, geodetic_to_ned
from mission.schema import (
    MAX_PANEL_DISTANCE_M,
    MAX_PANEL_HEIGHT_M,
    CleaningSpec,
    MissionSpec,
    PanelSpec,
    PoseUncertaintySpec,
)
from mission.tomlfile import read_text_bounded

__all__ = [
    "ALONG_TRACK_ACCURACY_M",
    "HOVER_ACCURACY_M",
    "MAX_FILE_BYTES",
    "MAX_INT_DIGITS",
    "MAX_PANELS",
    "MAX_STROKES_PER_PANEL",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "PROP_RADIUS_M",
    "TRANSIT_CLEARANCE_M",
    "Cleaning",
    "Mission",
    "Panel",
    "PoseUncertainty",
    "load_mission",
    "mission_from_dict",
    "select_panels",
]

TRANSIT_CLEARANCE_M = 2.0
"""The transit altitude must clear the highest panel top by this much, m."""

PROP_RADIUS_M = 0.127
"""Radius of the F550's 10-inch propellers (airframe comment: 920 KV + 10×4.5 prop), m; the
rotor footprint is the airframe's arm length plus this unless the mission sets rotor_radius_m."""

HOVER_ACCURACY_M = 0.015
"""Stated cross-track accuracy of the hover point while brushing, m: an ArduCopter on an RTK
fix (2 cm horizontal RMS, of which the slowly wandering part moves neighbouring strokes
together) holding station against the brush's ~2 N contact force. ``cleaning.min_overlap_m:
auto`` is twice this: two neighbouring strokes off by it in opposite directions still meet."""


ALONG_TRACK_ACCURACY_M = 0.02
"""Stated accuracy of the brush along a stroke, m: the RTK fix's slowly wandering bias (~1.3 cm
per axis, which neighbouring strokes share, so the top and bottom edges see it whole) and what
the arm's along-stroke correction leaves of the bristles' push. ``cleaning.end_overrun_m: auto``
is twice this (40 mm), at most d_n/2 − 10 mm (the brush point starts 10 mm inside the edge)."""


MAX_FILE_BYTES = 2 * 1024 * 1024
"""Largest mission file read, bytes: 10,000 panels in block style are ~1.4 MB. A Pi has 1-8 GB
and PyYAML builds a node per scalar: the bound keeps parsing to seconds and tens of MB."""

MAX_PANELS = 10_000
"""Most panels in one mission (a farm of 10,000 modules is bench/plan_farm.py's case)."""

MAX_YAML_NODES = 250_000
"""Most YAML nodes a mission file may stand for once every alias is expanded (a panel is ~19
nodes, so MAX_PANELS panels fit): an alias "bomb" (anchors of lists of aliases of lists...)
is refused while it is composed, before anything is built from it."""

MAX_YAML_DEPTH = 32
"""Deepest nesting of YAML collections (a mission needs 4): deeper is refused while composing,
before PyYAML's recursive composer reaches Python's recursion limit."""

MAX_INT_DIGITS = 20
"""Longest integer literal, digits (Python refuses to parse more than 4300 and the mission's
largest meaningful integer has two)."""

MAX_STROKES_PER_PANEL = 500
"""Most strokes (17) across one panel: W_S / (W_b - min_overlap_m), the number that sizes the
planner's arrays; a 10 m panel with the default 100 mm brush and 30 mm overlap needs 143."""


@dataclass(frozen=True)
class PoseUncertainty:
    """How far a panel's pose in the mission may be from the truth (issue 17), SI: the corner's
    position (any direction) within ``position_m`` m, the slope α_S within ``tilt_rad`` and the
    bearing it faces within ``azimuth_rad`` (rad, half-widths)."""

    position_m: float
    tilt_rad: float
    azimuth_rad: float

    @property
    def exact(self) -> bool:
        """All three zero: a surveyed pose, flown as planned."""
        return self.position_m == 0 and self.tilt_rad == 0 and self.azimuth_rad == 0


@dataclass(frozen=True)
class Panel:
    """One panel in SI and mission-local NED.

    ``corner_ned_m``: bottom-left corner (origin of F_S), m. ``azimuth_rad``: compass bearing the
    panel faces (down-slope), clockwise from north. ``tilt_rad``: α_S. ``width_m``: W_S along
    X_S. ``length_m``: L_S along the slope. ``line``: the YAML line of the panel (0 if built in
    code). ``pose_uncertainty``: how well the pose is known (the panel's own or the mission's),
    None for an exact pose.
    """

    id: str
    corner_ned_m: np.ndarray
    azimuth_rad: float
    tilt_rad: float
    width_m: float
    length_m: float
    line: int = 0
    pose_uncertainty: PoseUncertainty | None = None

    @property
    def psi_S_rad(self) -> float:
        """The paper's ψ_S (eq 16): angle of X_S in an east-north-up F_E, counter-clockwise."""
        return math.pi - self.azimuth_rad

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Panel):
            return NotImplemented
        return (self.id, self.azimuth_rad, self.tilt_rad, self.width_m, self.length_m,
                self.pose_uncertainty) == (
            other.id, other.azimuth_rad, other.tilt_rad, other.width_m, other.length_m,
            other.pose_uncertainty) and \
            bool(np.array_equal(self.corner_ned_m, other.corner_ned_m))

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Cleaning:
    """Cleaning settings in SI. ``None`` means ``auto`` (hover offsets) or ``max`` (speed)."""

    brush_width_m: float
    passes: int = 1
    stroke_speed_m_s: float | None = None
    hover_offset_y_m: float | None = None
    hover_offset_z_m: float | None = None
    transit_alt_m: float = 10.0
    cog_bounds_m: tuple[float, float] = (-0.02, 0.02)
    max_brush_tilt_rad: float = math.radians(15.0)
    min_margin_m: float = 0.008
    slider_speed_fraction: float = 0.8
    slider_lag_s: float = 0.3
    rotor_clearance_m: float = 0.10
    rotor_radius_m: float = 0.402
    lateral_speed_m_s: float = 0.2
    transit_speed_m_s: float = 2.0
    min_overlap_m: float = 0.0
    end_overrun_m: float = 0.0


@dataclass(frozen=True)
class Mission:
    """A validated mission: origin (lat deg, lon deg, alt m in ``altitude_ref``'s datum),
    airframe, cleaning, panels.

    ``altitude_ref``: ``amsl`` (the origin's altitude is metres above mean sea level) or
    ``home`` (metres above the autopilot's home: resolved on connect with
    :func:`mission.geodesy.origin_amsl`). Files say which (``home`` by default); a mission
    built in code is ``amsl``.
    """

    name: str
    origin: Geodetic
    airframe: Airframe
    cleaning: Cleaning
    panels: list[Panel] = field(default_factory=list)
    source: str = "<memory>"
    altitude_ref: str = "amsl"


# ---- YAML with line numbers, bounded ------------------------------------------------------------

class _LimitError(yaml.YAMLError):
    """A mission file beyond one of the loader's bounds (nodes, depth, digits)."""

    def __init__(self, reason: str, mark: yaml.Mark | None):
        super().__init__(reason)
        self.problem, self.problem_mark = reason, mark


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with every expansion counted.

    PyYAML composes an alias as a second reference to the anchored node, so the composed graph
    stays small while anything that walks it as a tree (the constructor's consumers, the line
    index, pydantic) sees every alias expanded: a few hundred bytes can stand for 10^9 nodes.
    ``compose_node`` keeps a running count of the nodes the document stands for (an alias
    adds the expanded size of its anchor), refuses more than :data:`MAX_YAML_NODES`, an alias
    of a node still being composed (a recursive structure) and nesting deeper than
    :data:`MAX_YAML_DEPTH`; ``construct_yaml_int`` refuses integers longer than
    :data:`MAX_INT_DIGITS` digits.
    """

    def __init__(self, stream: str):
        super().__init__(stream)
        self._expanded = 0
        self._depth = 0
        self._size: dict[int, int] = {}   # id(anchored node) -> expanded size, once composed

    def _count(self, n: int, mark: yaml.Mark) -> None:
        self._expanded += n
        if self._expanded > MAX_YAML_NODES:
            raise _LimitError(f"more than {MAX_YAML_NODES} YAML nodes once aliases are "
                              "expanded (an alias bomb?)", mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            node = self.anchors.get(event.anchor)
            # PyYAML registers an anchor before composing its children; its size is known
            # only once it is complete, so an alias without one is inside its own anchor
            if node is not None and id(node) not in self._size:
                raise _LimitError(f"alias *{event.anchor} inside the node it refers to (a "
                                  "recursive structure)", event.start_mark)
            node = super().compose_node(parent, index)
            self._count(self._size[id(node)], event.start_mark)
            return node
        self._depth += 1
        if self._depth > MAX_YAML_DEPTH:
            raise _LimitError(f"nested deeper than {MAX_YAML_DEPTH} levels", event.start_mark)
        self._count(1, event.start_mark)
        before = self._expanded
        node = super().compose_node(parent, index)
        self._depth -= 1
        if getattr(event, "anchor", None) is not None:
            self._size[id(node)] = self._expanded - before + 1
        return node

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        digits = sum(ch.isdigit() for ch in str(node.value))
        if digits > MAX_INT_DIGITS:
            raise _LimitError(f"an integer of {digits} digits (at most {MAX_INT_DIGITS})",
                              node.start_mark)
        return super().construct_yaml_int(node)


_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)


Path_ = tuple[Any, ...]


def _index_nodes(node: yaml.Node, path: Path_, lines: dict[Path_, int],
                 dup: list[tuple[Path_, int]]) -> None:
    """Record the 1-based line of every value (and key) under ``path``; collect duplicate keys."""
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen: set[Any] = set()
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k.start_mark)
            if key in seen:
                dup.append(((*path, key), k.start_mark.line + 1))
            seen.add(key)
            lines[(*path, key, "<key>")] = k.start_mark.line + 1
            _index_nodes(v, (*path, key), lines, dup)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _index_nodes(v, (*path, i), lines, dup)


def _line_of(lines: dict[Path_, int], loc: Path_, key_line: bool = False) -> int | None:
    if key_line and (*loc, "<key>") in lines:
        return lines[(*loc, "<key>")]
    for n in range(len(loc), -1, -1):
        if loc[:n] in lines:
            return lines[loc[:n]]
    return None


def _field_name(loc: Path_) -> str:
    out = ""
    for p in loc:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(file)"


def _short(value: Any) -> Any:
    if isinstance(value, dict):
        small = len(value) <= 6 and all(isinstance(v, (int, float, str, type(None)))
                                        for v in value.values())
        return dict(value) if small else "{…}"
    if isinstance(value, list):
        return "[…]" if len(value) > 4 else value
    if isinstance(value, str) and len(value) > 80:
        return f"{value[:60]}…({len(value)} characters)"
    return value


def _problems(file: str, err: ValidationError, prefix: Path_,
              lines: dict[Path_, int]) -> list[FieldProblem]:
    out = []
    for e in err.errors():
        # drop pydantic's union-member tags ('constrained-float', "literal['max']", ...)
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and (
            p in ("float", "int", "str", "bool") or "[" in p or "-" in p)))
        loc = (*prefix, *loc)
        value: Any = _short(e.get("input"))
        reason = e["msg"].removeprefix("Value error, ")
        key_line = False
        if e["type"] == "extra_forbidden":
            reason, key_line = "unknown key", True
        elif e["type"] == "missing":
            reason, value = "missing field", None
        out.append(FieldProblem(file=file, field=_field_name(loc), value=value, reason=reason,
                                line=_line_of(lines, loc, key_line)))
    return out


def _dedupe(problems: list[FieldProblem]) -> list[FieldProblem]:
    # pydantic reports a union field once per member ("not a float", "not 'auto'"); keep one
    seen: dict[tuple[str, int | None], FieldProblem] = {}
    for p in problems:
        k = (p.field, p.line)
        if k in seen:
            if p.reason not in seen[k].reason:
                seen[k] = FieldProblem(p.file, p.field, seen[k].value,
                                       f"{seen[k].reason}; or {p.reason}", p.line)
        else:
            seen[k] = p
    return list(seen.values())


# ---- public API ---------------------------------------------------------------------------------

def select_panels(mission: Mission, ids: list[str] | tuple[str, ...]) -> Mission:
    """The mission restricted to the panels ``ids`` (in the mission's order), e.g. to clean
    again the one a gust spoiled. Unknown ids raise :class:`MissionError` naming each; an empty
    selection is the whole mission."""
    want = [str(i) for i in ids]
    if not want:
        return mission
    have = [str(p.id) for p in mission.panels]
    bad = [i for i in want if i not in have]
    if bad:
        raise MissionError([FieldProblem(mission.source, "panels", i,
                                         f"no panel with this id in the mission "
                                         f"(ids: {', '.join(have)})") for i in bad])
    return replace(mission, panels=[p for p in mission.panels if str(p.id) in want])


def load_mission(path: str | Path, *, allow_airframe_path: bool = False) -> Mission:
    """Load and validate a mission file; raise :class:`MissionError` listing every problem."""
    file = str(path)
    text = read_text_bounded(file, MissionError, MAX_FILE_BYTES)
    try:
        ldr = _BoundedLoader(text)
        try:
            node = ldr.get_single_node()
            data = ldr.construct_document(node) if node is not None else None
        finally:
            ldr.dispose()
    except _LimitError as exc:
        mark = exc.problem_mark
        raise MissionError([FieldProblem(
            file=file, field="(file)", value=None, reason=f"refused: {exc.problem}",
            line=mark.line + 1 if mark is not None else None)]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        reason = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise MissionError([FieldProblem(file=file, field="(syntax)", value=None,
                                         reason=f"not valid YAML: {reason}", line=line)]) from None
    except (ValueError, OverflowError) as exc:
        # a scalar YAML resolves to a type it then cannot build (2026-13-45 as a date, ...)
        raise MissionError([FieldProblem(file=file, field="(syntax)", value=None,
                                         reason=f"a value YAML cannot read: {exc}")]) from None
    lines: dict[Path_, int] = {}
    dups: list[tuple[Path_, int]] = []
    if node is not None:
        _index_nodes(node, (), lines, dups)
    pre = [FieldProblem(file=file, field=_field_name(p), value=None,
                        reason="duplicate key (YAML would silently keep the last one)", line=ln)
           for p, ln in dups]
    return mission_from_dict(data, source=file, lines=lines, base_dir=Path(path).parent,
                             problems=pre, allow_airframe_path=allow_airframe_path)


def mission_from_dict(data: Any, source: str = "<memory>", lines: dict[Path_, int] | None = None,
                      base_dir: Path | None = None,
                      problems: list[FieldProblem] | None = None, *,
                      allow_airframe_path: bool = False) -> Mission:
    """Validate a mission given as plain data (what the YAML file holds); see :func:`load_mission`.

    ``lines`` maps a key path to its 1-based YAML line (``load_mission`` fills it in).
    ``airframe:`` names a preset or a ``.toml`` file under ``base_dir`` (the mission file's
    directory; the working directory when None) or the presets' directory; anything else is
    refused unless ``allow_airframe_path`` (the CLI's ``--allow-airframe-path``).
    """
    lines = lines or {}
    probs: list[FieldProblem] = list(problems or [])
    f = source
    if not isinstance(data, dict):
        probs.append(FieldProblem(f, "(file)", _short(data),
                                  "a mission file is a mapping with name, origin, panels", 1))
        raise MissionError(probs)
    # Validate section by section so that one bad panel does not hide the others' problems,
    # and so that cross-field checks still run on everything that did validate.
    known = set(MissionSpec.model_fields)
    for k in data:
        if k not in known:
            probs.append(FieldProblem(f, str(k), _short(data[k]), "unknown key",
                                      _line_of(lines, (k,), key_line=True)))
    for k in ("name", "origin", "panels"):
        if k not in data:
            probs.append(FieldProblem(f, k, None, "missing field", 1))
    head = {k: data[k] for k in ("name", "altitude_ref", "origin", "airframe", "cleaning",
                                 "pose_uncertainty") if k in data}
    head_spec = None
    try:
        head_spec = MissionSpec.model_validate({**head, "panels": [_DUMMY_PANEL],
                                                "name": head.get("name", "x"),
                                                "origin": head.get("origin", _DUMMY_ORIGIN)})
    except ValidationError as exc:
        probs.extend(_problems(f, exc, (), lines))

    raw_panels = data.get("panels")
    panel_specs: list[tuple[int, PanelSpec]] = []
    if isinstance(raw_panels, list) and len(raw_panels) > MAX_PANELS:
        probs.append(FieldProblem(f, "panels", f"[{len(raw_panels)} panels]",
                                  f"at most {MAX_PANELS} panels in one mission",
                                  _line_of(lines, ("panels",))))
        raise MissionError(probs)
    if "panels" in data:
        if not isinstance(raw_panels, list) or not raw_panels:
            probs.append(FieldProblem(f, "panels", _short(raw_panels),
                                      "must be a non-empty list of panels",
                                      _line_of(lines, ("panels",))))
        else:
            for i, rp in enumerate(raw_panels):
                try:
                    panel_specs.append((i, PanelSpec.model_validate(rp)))
                except ValidationError as exc:
                    probs.extend(_problems(f, exc, ("panels", i), lines))

    af: Airframe | None = None
    af_raw = data.get("airframe", "f550")
    if isinstance(af_raw, str):
        af_name, refused = _airframe_path(af_raw, base_dir, allow_airframe_path)
        try:
            if refused:
                raise AirframeError([FieldProblem(f, "(airframe)", af_raw, refused)])
            af = load_airframe(af_name)
        except AirframeError as exc:
            ln = _line_of(lines, ("airframe",))
            for p in exc.problems:
                if p.field == "(airframe)":
                    probs.append(FieldProblem(f, "airframe", af_raw, p.reason, ln))
                else:
                    probs.append(FieldProblem(f, f"airframe ({p.file}: {p.field})", p.value,
                                              p.reason, ln))

    # cross-field checks run on the raw values too, so that a panel with one bad field still
    # gets its other problems (duplicate id, distance, size against the brush) reported
    cleaning = _cleaning(head_spec.cleaning, af) if head_spec is not None and af else None
    altitude_ref, ref_probs = _altitude_ref(f, head_spec, lines)
    probs.extend(ref_probs)
    origin = ((head_spec.origin.lat, head_spec.origin.lon, head_spec.origin.alt_m or 0.0)
              if head_spec is not None else None)
    brush_w = cleaning.brush_width_m if cleaning else _raw_brush_width(data, af)
    probs.extend(_overlap_check(f, data, cleaning, brush_w, lines))
    probs.extend(_overrun_check(f, data, cleaning, af, lines))
    probs.extend(_cog_bounds_check(f, head_spec, af, lines))
    overlap = cleaning.min_overlap_m if cleaning is not None else None
    first_line: dict[str, int] = {}
    if isinstance(raw_panels, list):
        for i, rp in enumerate(raw_panels):
            if not isinstance(rp, dict):
                continue
            probs.extend(_raw_panel_checks(f, i, rp, origin, brush_w, af, lines))
            probs.extend(_stroke_count_check(f, i, rp, brush_w, overlap, lines))
            pid = rp.get("id")
            if isinstance(pid, (str, int)) and not isinstance(pid, bool):
                pid = str(pid)
                ln = _line_of(lines, ("panels", i, "id"))
                if pid in first_line:
                    probs.append(FieldProblem(f, f"panels[{i}].id", pid,
                                              f"duplicate id (first used at line "
                                              f"{first_line[pid]})", ln))
                else:
                    first_line[pid] = ln or 0

    mission = None
    if head_spec is not None and cleaning is not None and origin is not None and af is not None:
        mission_pu = _pose_uncertainty(head_spec.pose_uncertainty)
        panels = [_panel(ps, origin, _line_of(lines, ("panels", i)) or 0, mission_pu)
                  for i, ps in panel_specs]
        if panels and len(panel_specs) == len(raw_panels or []):
            top = max(panels, key=lambda p: -p.corner_ned_m[2] + p.length_m * math.sin(p.tilt_rad))
            top_up = -top.corner_ned_m[2] + top.length_m * math.sin(top.tilt_rad)
            if cleaning.transit_alt_m < top_up + TRANSIT_CLEARANCE_M:
                probs.append(FieldProblem(
                    f, "cleaning.transit_alt_m", cleaning.transit_alt_m,
                    f"must clear the top of panel {top.id!r} ({top_up:.2f} m above the origin) "
                    f"by {TRANSIT_CLEARANCE_M:g} m",
                    _line_of(lines, ("cleaning", "transit_alt_m"))))
        mission = Mission(name=head_spec.name, origin=origin, airframe=af, cleaning=cleaning,
                          panels=panels, source=source, altitude_ref=altitude_ref)
    if probs:
        raise MissionError(sorted(_dedupe(probs), key=lambda p: (p.line or 0)))
    assert mission is not None
    return mission


def _airframe_path(text: str, base_dir: Path | None, allow_any: bool) -> tuple[str, str]:
    """(what to load, why it is refused or ""): a preset name, or a .toml file that resolves
    (symbolic links followed) under the mission's directory or the presets' directory."""
    if text in PRESETS:
        return text, ""
    if "\0" in text:
        return text, "contains a NUL byte"
    base = base_dir if base_dir is not None else Path.cwd()
    p = Path(text)
    if not p.is_absolute():
        p = base / p
    if allow_any:
        return str(p), ""
    if p.suffix.lower() != ".toml" and p.exists():
        return str(p), (f"not a preset name ({', '.join(PRESETS)}) nor a .toml file "
                        "(--allow-airframe-path to load any file)")
    real = p.resolve()
    roots = [base.resolve(), preset_path(PRESETS[0]).parent.resolve()]
    if not any(real.is_relative_to(r) for r in roots):
        return str(p), ("outside the mission file's directory and the presets: refused "
                        "(--allow-airframe-path to load it anyway)")
    return str(p), ""


def _altitude_ref(f: str, spec: MissionSpec | None, lines: dict[Path_, int]
                  ) -> tuple[str, list[FieldProblem]]:
    """The file's altitude datum (``home`` when it names none) and what is wrong with it.

    ``ellipsoid`` is refused: converting a WGS-84 ellipsoidal height to AMSL needs a geoid
    model (EGM96 / EGM2008 undulation, tens of metres), and none installs with its data from the
    registries (pyproj downloads its geoid grids at run time, pygeodesy wants the grid files
    given to it); a guessed undulation is how a drone meets the ground. A file that gives
    ``origin.alt_m`` (other than 0) without naming its datum is refused too: an AMSL height
    read as a height above home (or the other way round) is exactly issue 15's crash.
    """
    if spec is None:
        return "home", []
    ref = spec.altitude_ref
    alt = spec.origin.alt_m
    ln = lines.get(("altitude_ref",)) or _line_of(lines, ("origin", "alt_m"))
    if ref == "ellipsoid":
        return "ellipsoid", [FieldProblem(
            f, "altitude_ref", "ellipsoid",
            "no geoid model is installed to convert WGS-84 ellipsoidal heights to mean sea "
            "level (pyproj and pygeodesy ship no geoid grid); give the heights as amsl, or as "
            "home (metres above the take-off point)", ln)]
    if ref is None and alt is not None and alt != 0:
        return "home", [FieldProblem(
            f, "altitude_ref", None,
            f"missing: origin.alt_m = {alt:g} needs its datum: amsl (metres above mean sea "
            "level) or home (metres above the take-off point)", ln)]
    if ref == "amsl" and alt is None:
        return "amsl", [FieldProblem(f, "origin.alt_m", None,
                                     "missing: altitude_ref amsl needs the origin's altitude "
                                     "above mean sea level", _line_of(lines, ("origin",)))]
    return ref or "home", []


def _num(v: Any) -> float | None:
    # raw values before validation: only finite numbers take part in cross-field checks (the
    # field's own problem is reported by its range); a huge int becomes inf, which is refused
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def _overlap_check(f: str, data: dict, cleaning: Cleaning | None, brush_w: float | None,
                   lines: dict[Path_, int]) -> list[FieldProblem]:
    """cleaning.min_overlap_m must be less than the brush width (else no number of strokes
    advances across the panel, stroke_count of mission.panels)."""
    c = data.get("cleaning")
    raw = c.get("min_overlap_m") if isinstance(c, dict) else None
    o = cleaning.min_overlap_m if cleaning is not None else _num(raw)
    if o is None or brush_w is None or not o >= brush_w:
        return []
    where = "the brush width" if raw is not None else "the brush width (auto = 2 x hover accuracy)"
    return [FieldProblem(f, "cleaning.min_overlap_m", raw if raw is not None else o,
                         f"must be less than {where} W_b = {brush_w:g} m: neighbouring strokes "
                         "would never advance across the panel",
                         _line_of(lines, ("cleaning", "min_overlap_m"))
                         or _line_of(lines, ("cleaning",)))]


def _overrun_check(f: str, data: dict, cleaning: Cleaning | None, af: Airframe | None,
                   lines: dict[Path_, int]) -> list[FieldProblem]:
    """cleaning.end_overrun_m must be less than d_n/2: past that the brush point itself would
    leave the panel at the stroke ends."""
    c = data.get("cleaning")
    raw = c.get("end_overrun_m") if isinstance(c, dict) else None
    e = cleaning.end_overrun_m if cleaning is not None else _num(raw)
    if e is None or af is None or not e >= af.brush.d_n_m / 2:
        return []
    return [FieldProblem(f, "cleaning.end_overrun_m", raw if raw is not None else e,
                         f"must be less than half the brush length d_n/2 = "
                         f"{af.brush.d_n_m / 2:g} m: the brush point would leave the panel",
                         _line_of(lines, ("cleaning", "end_overrun_m"))
                         or _line_of(lines, ("cleaning",)))]


def _cog_bounds_check(f: str, spec: MissionSpec | None, af: Airframe | None,
                      lines: dict[Path_, int]) -> list[FieldProblem]:
    """cleaning.cog_bounds_mm may narrow the airframe's A3 bound, never widen it: the bound
    protects the vehicle (its attitude control authority), the mission cannot relax it."""
    if spec is None or af is None or spec.cleaning.cog_bounds_mm is None:
        return []
    lo, hi = spec.cleaning.cog_bounds_mm
    alo, ahi = af.cog.eps_lower_m * 1000, af.cog.eps_upper_m * 1000
    if lo >= alo and hi <= ahi:
        return []
    return [FieldProblem(f, "cleaning.cog_bounds_mm", [lo, hi],
                         f"wider than the airframe's own bound [{alo:g}, {ahi:g}] mm "
                         f"({af.name}): a mission may only narrow it",
                         _line_of(lines, ("cleaning", "cog_bounds_mm")))]


def _stroke_count_check(f: str, i: int, rp: dict, brush_w: float | None,
                        overlap: float | None, lines: dict[Path_, int]) -> list[FieldProblem]:
    """The strokes across a panel, W_S / (W_b - o) (mission.panels.stroke_count), size the
    planner's arrays: at most :data:`MAX_STROKES_PER_PANEL`."""
    w = _num(rp.get("width_m"))
    if w is None or w <= 0 or brush_w is None or overlap is None or not overlap < brush_w:
        return []
    n = w / (brush_w - overlap)
    if n <= MAX_STROKES_PER_PANEL:
        return []
    return [FieldProblem(f, f"panels[{i}].width_m", w,
                         f"needs {math.ceil(n)} strokes across with W_b = {brush_w:g} m and "
                         f"min_overlap_m = {overlap:g} m (at most {MAX_STROKES_PER_PANEL})",
                         _line_of(lines, ("panels", i, "width_m")))]


def _raw_brush_width(data: dict, af: Airframe | None) -> float | None:
    c = data.get("cleaning")
    if isinstance(c, dict) and _num(c.get("brush_width_m")) is not None:
        return _num(c.get("brush_width_m"))
    return af.brush.width_m if af is not None else None


def _raw_panel_checks(f: str, i: int, rp: dict, origin: Geodetic | None, brush_w: float | None,
                      af: Airframe | None, lines: dict[Path_, int]) -> list[FieldProblem]:
    out = []
    c = rp.get("corner")
    dist = None
    if isinstance(c, dict):
        e, n = _num(c.get("east_m")), _num(c.get("north_m"))
        la, lo = _num(c.get("lat")), _num(c.get("lon"))
        if e is not None and n is not None:
            dist = math.hypot(e, n)
        elif la is not None and lo is not None and origin is not None and abs(la) <= 90:
            ned = geodetic_to_ned(la, lo, origin[2], origin)
            dist = float(np.hypot(ned[0], ned[1]))
    up = None
    if isinstance(c, dict):
        up = _num(c.get("up_m"))
        alt = _num(c.get("alt_m"))
        if up is None and alt is not None and origin is not None:
            up = alt - origin[2]
    if up is not None and abs(up) > MAX_PANEL_HEIGHT_M:
        out.append(FieldProblem(
            f, f"panels[{i}].corner", _short(c),
            f"{up:.4g} m above the origin (limit ±{MAX_PANEL_HEIGHT_M:g} m): check the "
            "coordinates", _line_of(lines, ("panels", i, "corner"))))
    if dist is not None and dist > MAX_PANEL_DISTANCE_M:
        out.append(FieldProblem(
            f, f"panels[{i}].corner", _short(c),
            f"{dist / 1000:.1f} km from the origin (limit {MAX_PANEL_DISTANCE_M / 1000:g} km): "
            "check the coordinates", _line_of(lines, ("panels", i, "corner"))))
    w = _num(rp.get("width_m"))
    if w is not None and w > 0 and brush_w is not None and brush_w > w:
        out.append(FieldProblem(f, f"panels[{i}].width_m", w,
                                f"panel narrower than the brush (W_b = {brush_w:g} m)",
                                _line_of(lines, ("panels", i, "width_m"))))
    L = _num(rp.get("length_m"))
    if L is not None and L > 0 and af is not None and L <= af.brush.d_n_m:
        out.append(FieldProblem(f, f"panels[{i}].length_m", L,
                                f"panel not longer than the brush (d_n = {af.brush.d_n_m:g} m): "
                                "eq 17 has no stroke", _line_of(lines, ("panels", i, "length_m"))))
    return out


_DUMMY_PANEL = {"id": "x", "corner": {"east_m": 0, "north_m": 0, "up_m": 0}, "azimuth_deg": 0,
                "tilt_deg": 0, "width_m": 1, "length_m": 1}
_DUMMY_ORIGIN = {"lat": 0, "lon": 0, "alt_m": 0}


def _cleaning(c: CleaningSpec, af: Airframe) -> Cleaning:
    bounds = ((c.cog_bounds_mm[0] / 1000, c.cog_bounds_mm[1] / 1000) if c.cog_bounds_mm
              else (af.cog.eps_lower_m, af.cog.eps_upper_m))
    return Cleaning(
        brush_width_m=c.brush_width_m if c.brush_width_m is not None else af.brush.width_m,
        passes=c.passes,
        stroke_speed_m_s=None if c.stroke_speed_m_s == "max" else float(c.stroke_speed_m_s),
        hover_offset_y_m=None if c.hover_offset_y_m == "auto" else float(c.hover_offset_y_m),
        hover_offset_z_m=None if c.hover_offset_z_m == "auto" else float(c.hover_offset_z_m),
        transit_alt_m=c.transit_alt_m, cog_bounds_m=bounds,
        max_brush_tilt_rad=math.radians(c.max_brush_tilt_deg), min_margin_m=c.min_margin_mm / 1000,
        slider_speed_fraction=c.slider_speed_fraction, slider_lag_s=c.slider_lag_s,
        rotor_clearance_m=c.rotor_clearance_m,
        rotor_radius_m=(c.rotor_radius_m if c.rotor_radius_m is not None
                        else af.hexacopter.arm_length_m + PROP_RADIUS_M),
        lateral_speed_m_s=c.lateral_speed_m_s,
        transit_speed_m_s=c.transit_speed_m_s,
        min_overlap_m=(2 * HOVER_ACCURACY_M if c.min_overlap_m == "auto"
                       else float(c.min_overlap_m)),
        end_overrun_m=(min(2 * ALONG_TRACK_ACCURACY_M, 0.5 * af.brush.d_n_m - 0.01)
                       if c.end_overrun_m == "auto" else float(c.end_overrun_m)))


def _pose_uncertainty(spec: PoseUncertaintySpec | None) -> PoseUncertainty | None:
    if spec is None:
        return None
    return PoseUncertainty(position_m=spec.position_m, tilt_rad=math.radians(spec.tilt_deg),
                           azimuth_rad=math.radians(spec.azimuth_deg))


def _panel(ps: PanelSpec, origin: Geodetic, line: int,
           mission_pu: PoseUncertainty | None = None) -> Panel:
    c = ps.corner
    if c.is_geodetic:
        ned = geodetic_to_ned(c.lat, c.lon, c.alt_m, origin)
    else:
        ned = np.array([c.north_m, c.east_m, -c.up_m], float)
    return Panel(id=ps.id, corner_ned_m=np.asarray(ned, float).reshape(3),
                 azimuth_rad=math.radians(ps.azimuth_deg), tilt_rad=math.radians(ps.tilt_deg),
                 width_m=ps.width_m, length_m=ps.length_m, line=line,
                 pose_uncertainty=(_pose_uncertainty(ps.pose_uncertainty)
                                   if ps.pose_uncertainty is not None else mission_pu))
