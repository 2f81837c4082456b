# A row of 12 full-size panels (60-cell modules, 1.0 m x 1.7 m) on a ground-mount rack.
# One hover point cannot reach along 1.7 m (the arm's stroke is ~0.3 m), so the planner splits
# each panel into segments along its length, each with its own hover point.
name: row-12
altitude_ref: amsl    # the altitudes below are metres above mean sea level

origin:
  lat: 24.4520        # degrees
  lon: 54.3800        # degrees
  alt_m: 5.0          # metres AMSL

airframe: f550

cleaning:
  passes: 1
  stroke_speed_m_s: max
  hover_offset_y_m: auto
  hover_offset_z_m: auto
  transit_alt_m: 6.0          # metres above the origin, well above the rack
  max_brush_tilt_deg: 15

# Panels in east/north/up metres from the origin: the bottom-left corner of each module.
# Flow style ({...}) keeps one panel per line.
panels:
  - {id: P01, corner: {east_m: 0.00,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P02, corner: {east_m: 1.02,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P03, corner: {east_m: 2.04,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P04, corner: {east_m: 3.06,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P05, corner: {east_m: 4.08,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P06, corner: {east_m: 5.10,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P07, corner: {east_m: 6.12,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P08, corner: {east_m: 7.14,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P09, corner: {east_m: 8.16,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P10, corner: {east_m: 9.18,  north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P11, corner: {east_m: 10.20, north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
  - {id: P12, corner: {east_m: 11.22, north_m: 10.0, up_m: 0.6}, azimuth_deg: 180, tilt_deg: 25, width_m: 1.0, length_m: 1.7}
