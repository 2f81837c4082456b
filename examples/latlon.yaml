# A mission given in latitude/longitude: four street-light panels along a road, their corners
# read off a survey (RTK) in WGS-84 degrees, altitudes in metres AMSL.
# The loader converts each corner to north/east/down metres about the origin with pymap3d.
name: latlon-streetlights
altitude_ref: amsl    # every alt_m below (origin and corners) is metres above mean sea level

origin:
  lat: 24.45000000    # the take-off point
  lon: 54.37000000
  alt_m: 4.0

airframe: f550

cleaning:
  transit_alt_m: 12.0       # street-light poles are ~6-8 m tall
  hover_offset_y_m: auto
  hover_offset_z_m: auto

panels:
  - id: pole-1
    corner: {lat: 24.45010000, lon: 54.37005000, alt_m: 10.5}   # 7 m poles + 1.5 m of ground
    azimuth_deg: 180       # facing south
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
  - id: pole-2
    corner: {lat: 24.45010000, lon: 54.37035000, alt_m: 10.5}   # ~30 m further east
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
  - id: pole-3
    corner: {lat: 24.45010000, lon: 54.37065000, alt_m: 10.6}
    azimuth_deg: 170
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
  - id: pole-4
    corner: {lat: 24.45010000, lon: 54.37095000, alt_m: 10.6}
    azimuth_deg: 190
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
