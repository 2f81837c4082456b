# A rooftop with three small panels, the size of a solar street-light module (paper, Fig. 2).
# This is the README's demo mission: `panelsweep plan examples/rooftop-3.yaml`.
name: rooftop-3

altitude_ref: amsl  # altitudes in metres above mean sea level (default home: above take-off)
# The mission origin defines the local frame; the companion maps it through GPS_GLOBAL_ORIGIN.
origin:
  lat: 24.4539        # degrees
  lon: 54.3773        # degrees
  alt_m: 12.0         # metres above mean sea level (the roof is ~12 m AMSL here)

airframe: f550        # a preset name (f550, paper-bench) or a TOML path relative to this file

cleaning:
  # brush_width_m: 0.10   # W_b; default: the airframe's brush width
  passes: 1               # how many times each stroke line is brushed (back and forth)
  stroke_speed_m_s: max   # "max" = as fast as servos, slider and CoG bound allow
  hover_offset_y_m: auto  # Δp_y of eq 19 (horizontal, up the slope), or a number in metres
  hover_offset_z_m: auto  # Δp_z of eq 19 (height above the panel corner), or metres
  transit_alt_m: 8.0      # flight height between panels, metres above the origin
  cog_bounds_mm: [-20, 20]  # ε_l, ε_u of A3 (section III-B); default: the airframe's
  max_brush_tilt_deg: 15  # largest angle the brush may make with the panel along a stroke

panels:
  # corner = the panel's bottom-left corner (seen from the front), here in metres from the origin
  - id: R1
    corner: {east_m: 2.0, north_m: 3.0, up_m: 0.3}
    azimuth_deg: 180      # the panel faces south (compass bearing of its down-slope)
    tilt_deg: 20          # α_S
    width_m: 0.65         # W_S, along the bottom edge
    length_m: 0.42        # L_S, along the slope
  - id: R2
    corner: {east_m: 3.2, north_m: 3.0, up_m: 0.3}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
  - id: R3
    corner: {east_m: 6.0, north_m: 0.5, up_m: 0.3}
    azimuth_deg: 200      # turned 20° towards the west
    tilt_deg: 15
    width_m: 0.45
    length_m: 0.40
