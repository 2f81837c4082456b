"""The mission file's schema (YAML, written by hand), validated with pydantic.

The file's units are in its key names (``_m``, ``_deg``, ``_mm``, ``_m_s``); :mod:`mission.loader`
converts once to SI radians and to the mission-local NED frame. These models describe only the
*shape* of the file and the checks one field can make on its own (ranges, types); checks that need
several fields or the airframe (duplicate ids, distance from the origin, a brush wider than a
panel, a panel shorter than the brush, the transit altitude) live in the loader so that every
problem of a file is reported at once.

Conventions (see examples/README.md):

- ``altitude_ref``: the datum of every altitude in the file (``origin.alt_m`` and geodetic
  corners' ``alt_m``): ``home`` (metres above the autopilot's home, the take-off point: the
  default, and the safe one on a roof), ``amsl`` (metres above mean sea level, as MAVLink's
  HOME_POSITION / GPS_GLOBAL_ORIGIN give it) or ``ellipsoid`` (WGS-84 ellipsoidal height:
  refused by the loader, no geoid model is available offline; see :data:`ALTITUDE_REFS`).
- ``origin``: latitude/longitude in degrees and altitude in ``altitude_ref``'s datum in metres;
  it defines the mission-local frame (NED about the origin, flat within
  :data:`MAX_PANEL_DISTANCE_M`).
- a panel's ``corner`` is its bottom-left corner (origin of the paper's F_S, Fig. 10): the low
  corner on the left when you stand in front of the panel and look at its face. Either
  ``lat``/``lon``/``alt_m`` (``altitude_ref``'s datum) or ``east_m``/``north_m``/``up_m``
  from the origin.
- ``azimuth_deg``: the compass bearing (clockwise from true north) the panel *faces*, i.e. the
  horizontal direction of its down-slope, the usual PV convention (180 = south-facing). The
  paper's ψ_S (angle of X_S in an east-north-up F_E, counter-clockwise) is π − azimuth.
- ``tilt_deg``: α_S, the panel's slope from horizontal, 0-75°.
- ``width_m`` W_S along X_S (the bottom edge), ``length_m`` L_S along the slope.
- ``pose_uncertainty`` (issue 17): ``position_m``, ``tilt_deg``, ``azimuth_deg``, the largest
  error the file's pose may have, for the whole mission or per panel (the panel's wins); none
  means the pose is exact (surveyed to the centimetre, the only case before issue 17).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

__all__ = [
    "ALTITUDE_REFS",
    "MAX_ALT_AMSL_M",
    "MAX_AZIMUTH_UNCERTAINTY_DEG",
    "MAX_PANEL_DISTANCE_M",
    "MAX_PANEL_HEIGHT_M",
    "MAX_PANEL_SIZE_M",
    "MAX_POSITION_UNCERTAINTY_M",
    "MAX_TILT_DEG",
    "MAX_TILT_UNCERTAINTY_DEG",
    "MIN_ALT_AMSL_M",
    "CleaningSpec",
    "CornerSpec",
    "MissionSpec",
    "OriginSpec",
    "PanelSpec",
    "PoseUncertaintySpec",
]

ALTITUDE_REFS = ("home", "amsl", "ellipsoid")
"""The datums ``altitude_ref`` names; ``home`` when the file gives none."""

AltitudeRef = Literal["home", "amsl", "ellipsoid"]

MAX_TILT_DEG = 75.0
"""Steepest panel the planner accepts: beyond, the brush cannot lie on the surface."""

MAX_PANEL_DISTANCE_M = 5000.0
"""Farthest a panel may lie from the mission origin (horizontal), m. The mission-local frame is
a tangent plane; at 5 km the flat-earth error of a NED offset is below 2 m of height, so the
loader converts every point through pymap3d anyway, but a panel farther than this is almost
always a typo in the coordinates (a swapped lat/lon, a missing digit)."""

MAX_PANEL_HEIGHT_M = 100.0
"""Highest (and lowest) a panel corner may lie above (below) the origin, m: the transit altitude
is at most 120 m (the usual legal ceiling above ground) and must clear every panel top."""

MIN_ALT_AMSL_M, MAX_ALT_AMSL_M = -500.0, 9000.0
"""Altitudes AMSL a mission can name, m: the Dead Sea shore (-430 m) to above Everest."""

MAX_PANEL_SIZE_M = 10.0
"""Widest and longest panel, m: a table of a few modules; sizes set the planner's array sizes
(strokes across, segments along, the coverage grid)."""

MAX_POSITION_UNCERTAINTY_M = 1.0
"""Largest stated position uncertainty of a panel pose, m (issue 17). The scan at the approach
looks for the panel within this distance of where the file puts it: the arm's sweep reaches
about half a metre in its plane and the vehicle steps sideways for the rest; beyond a metre
the pose is not a pose but a guess (survey it, or take it from imagery first)."""

MAX_TILT_UNCERTAINTY_DEG = 10.0
"""Largest stated tilt uncertainty, deg: the hover point of the approach is planned for the
stated tilt, and W_c's margins (a few centimetres at the brush) no longer hold a brush path
10° off the slope it was planned for."""

MAX_AZIMUTH_UNCERTAINTY_DEG = 20.0
"""Largest stated azimuth uncertainty, deg: the arm plane crosses the panel at the azimuth
error; past 20° the scan's line across the panel is too oblique to find both side edges."""

# Every number of a mission file has a physical range (issue 13); examples/README.md states them.
AltAmsl = Annotated[float, Field(ge=MIN_ALT_AMSL_M, le=MAX_ALT_AMSL_M)]
Lat = Annotated[float, Field(ge=-90, le=90)]
Lon = Annotated[float, Field(ge=-180, le=180)]
Offset = Annotated[float, Field(ge=-MAX_PANEL_DISTANCE_M, le=MAX_PANEL_DISTANCE_M)]
Size = Annotated[float, Field(gt=0, le=MAX_PANEL_SIZE_M)]


class _Spec(BaseModel):
    # YAML reads .nan / .inf as floats: no field of a mission file means anything non-finite
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class OriginSpec(_Spec):
    """The mission origin: defines the mission-local frame (not the autopilot's origin)."""

    lat: Lat = Field(description="latitude, deg")
    lon: Lon = Field(description="longitude, deg")
    alt_m: AltAmsl | None = Field(default=None, description="altitude in altitude_ref's "
                                  "datum, m (default 0 with altitude_ref home: the take-off "
                                  "height)")


class CornerSpec(_Spec):
    """A panel's bottom-left corner: geodetic or east/north/up metres from the origin."""

    lat: Lat | None = None
    lon: Lon | None = None
    alt_m: AltAmsl | None = None
    east_m: Offset | None = None
    north_m: Offset | None = None
    up_m: Annotated[float, Field(ge=-MAX_PANEL_HEIGHT_M, le=MAX_PANEL_HEIGHT_M)] | None = None

    @model_validator(mode="after")
    def _one_form(self) -> CornerSpec:
        geo = (self.lat, self.lon, self.alt_m)
        enu = (self.east_m, self.north_m, self.up_m)
        geo_full, enu_full = all(v is not None for v in geo), all(v is not None for v in enu)
        geo_any, enu_any = any(v is not None for v in geo), any(v is not None for v in enu)
        if geo_any and enu_any:
            raise ValueError("give either lat/lon/alt_m or east_m/north_m/up_m, not both")
        if not (geo_full or enu_full):
            raise ValueError("needs all of lat, lon, alt_m or all of east_m, north_m, up_m")
        return self

    @property
    def is_geodetic(self) -> bool:
        """True when given as lat/lon/alt_m."""
        return self.lat is not None


class CleaningSpec(_Spec):
    """Cleaning settings shared by all panels of a mission."""

    brush_width_m: Annotated[float, Field(gt=0, le=0.5)] | None = Field(
        default=None, description="W_b; default the airframe's brush.width_m")
    passes: Annotated[int, Field(ge=1, le=20)] = Field(
        default=1, description="how many times every panel is swept")
    stroke_speed_m_s: Annotated[float, Field(ge=0.005, le=1)] | Literal["max"] = Field(
        default="max", description="brush speed along a stroke, or 'max' = fastest the slider, "
        "servos and CoG bound allow")
    hover_offset_y_m: Annotated[float, Field(ge=-2, le=2)] | Literal["auto"] = Field(
        default="auto", description="Δp_y of (19) in the panel frame (horizontal, up-slope), "
        "m, for the first segment (later segments shift up the slope with it)")
    hover_offset_z_m: Annotated[float, Field(ge=-1, le=2)] | Literal["auto"] = Field(
        default="auto", description="Δp_z of (19): hover height above the panel corner, m (first "
        "segment)")
    transit_alt_m: Annotated[float, Field(gt=0, le=120)] = Field(
        default=10.0, description="transit height above the origin, m")
    cog_bounds_mm: tuple[Annotated[float, Field(ge=-200, le=200)],
                         Annotated[float, Field(ge=-200, le=200)]] | None = Field(
        default=None, description="(ε_l, ε_u) of A3 in mm; default the airframe's; may only "
        "narrow the airframe's own bound")
    max_brush_tilt_deg: Annotated[float, Field(gt=0, le=45)] = Field(
        default=15.0, description="largest angle between brush and panel slope along a stroke")
    min_margin_mm: Annotated[float, Field(ge=0, le=100)] = Field(
        default=8.0, description="smallest distance every brush point keeps from W_c's boundary")
    slider_speed_fraction: Annotated[float, Field(ge=0.05, le=1)] = Field(
        default=0.8, description="share of the slider's no-load top speed a plan may use "
        "(the motor is slower under load, section II-F)")
    slider_lag_s: Annotated[float, Field(ge=0, le=5)] = Field(
        default=0.3, description="how far the slider's position loop lags its set-point, s: the "
        "CoG shift this lag causes must stay inside the bounds during a stroke")
    rotor_clearance_m: Annotated[float, Field(ge=0, le=2)] = Field(
        default=0.10, description="height the rotor discs keep above the panel plane, m")
    rotor_radius_m: Annotated[float, Field(gt=0, le=2)] | None = Field(
        default=None, description="radius of the rotor footprint around the hexacopter centre, "
        "m; default the airframe's arm length plus a 10-inch propeller's radius")
    min_overlap_m: Annotated[float, Field(ge=0, le=1)] | Literal["auto"] = Field(
        default="auto", description="least overlap of neighbouring strokes (and overhang of "
        "the outer ones past the side edges, half of it), m: covers the hover point's "
        "cross-track position error; 'auto' = twice the stated hover accuracy "
        "(mission.loader.HOVER_ACCURACY_M); 0 = the paper's (17) exactly; less than W_b")
    end_overrun_m: Annotated[float, Field(ge=0, le=1)] | Literal["auto"] = Field(
        default="auto", description="how far each stroke runs past the paper's ends "
        "(u = d_n/2 and L_S − d_n/2) along the slope, so the brush overhangs the bottom and top "
        "edges by this much, m: covers the hover point's along-track error (the GPS's slowly "
        "wandering bias, the bristle friction's push); 'auto' = twice the stated along-track "
        "accuracy (mission.loader.ALONG_TRACK_ACCURACY_M, 40 mm); 0 = the paper's ends; less "
        "than d_n/2 (the brush point stays on the panel)")
    lateral_speed_m_s: Annotated[float, Field(ge=0.01, le=2)] = Field(
        default=0.2, description="drone speed when it steps sideways between strokes")
    transit_speed_m_s: Annotated[float, Field(ge=0.1, le=15)] = Field(
        default=2.0, description="drone speed between panels")

    @field_validator("cog_bounds_mm")
    @classmethod
    def _bounds_ordered(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not v[0] < 0 < v[1]:
            raise ValueError("needs lower < 0 < upper (mm)")
        return v


class PoseUncertaintySpec(_Spec):
    """How well the file knows a panel's pose (issue 17): half-widths of the errors it may have.

    All three are needed (an uncertainty left out is not "exact", it is unknown). Zero in all
    three is a pose known to the centimetre (surveyed with RTK): the plan is flown as planned.
    """

    position_m: Annotated[float, Field(ge=0, le=MAX_POSITION_UNCERTAINTY_M)] = Field(
        description="position of the corner, any direction, m")
    tilt_deg: Annotated[float, Field(ge=0, le=MAX_TILT_UNCERTAINTY_DEG)] = Field(
        description="slope α_S, deg")
    azimuth_deg: Annotated[float, Field(ge=0, le=MAX_AZIMUTH_UNCERTAINTY_DEG)] = Field(
        description="the bearing the panel faces, deg")


class PanelSpec(_Spec):
    """One panel (Fig. 10): its bottom-left corner, orientation and size."""

    id: Annotated[str, Field(min_length=1, max_length=64)]
    corner: CornerSpec
    azimuth_deg: Annotated[float, Field(ge=0, lt=360)] = Field(
        description="compass bearing the panel faces (down-slope), deg")
    tilt_deg: Annotated[float, Field(ge=0, le=MAX_TILT_DEG)] = Field(description="α_S, deg")
    width_m: Size = Field(description="W_S along X_S, m")
    length_m: Size = Field(description="L_S along the slope, m")
    pose_uncertainty: PoseUncertaintySpec | None = Field(
        default=None, description="how well this panel's pose is known; default the "
        "mission's pose_uncertainty")

    @field_validator("id", mode="before")
    @classmethod
    def _id_text(cls, v: object) -> object:
        # YAML reads `id: 3` as an int; accept it as the text the person wrote
        return str(v) if isinstance(v, int) and not isinstance(v, bool) else v


class MissionSpec(_Spec):
    """The whole file."""

    # a label only (tables, logs, the journal's content): file names are derived from it safely
    # (companion.naming), so any text is valid
    name: Annotated[str, Field(min_length=1)]
    altitude_ref: AltitudeRef | None = Field(default=None, description="datum of the file's "
                                             "altitudes: home (default), amsl or ellipsoid")
    origin: OriginSpec
    airframe: str = Field(default="f550", description="preset name or TOML path (relative to "
                          "the mission file)")
    cleaning: CleaningSpec = CleaningSpec()
    pose_uncertainty: PoseUncertaintySpec | None = Field(
        default=None, description="how well every panel's pose is known (a panel's own "
        "pose_uncertainty wins); none: the poses are exact (surveyed)")
    panels: Annotated[list[PanelSpec], Field(min_length=1)]
