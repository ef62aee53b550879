# Large: 115,200 cells, rows of shelving with aisles, eight robots.
# Lengths in metres, times in seconds, angles in degrees.
name: warehouse
region:
  size: [30.0, 20.0, 3.0]   # x, y, z -> 120 x 80 x 12 cells
  cell_size: 0.25
  walls:
    - {start: [0.0, 10.125], end: [8.0, 10.125], thickness: 0.25}
  furniture:
    - {kind: shelf, min: [2.0, 3.0, 0.0], max: [13.0, 4.0, 2.0]}
    - {kind: shelf, min: [16.0, 3.0, 0.0], max: [28.0, 4.0, 2.0]}
    - {kind: shelf, min: [2.0, 7.0, 0.0], max: [13.0, 8.0, 2.0]}
    - {kind: shelf, min: [16.0, 7.0, 0.0], max: [28.0, 8.0, 2.0]}
    - {kind: shelf, min: [2.0, 12.0, 0.0], max: [13.0, 13.0, 2.0]}
    - {kind: shelf, min: [16.0, 12.0, 0.0], max: [28.0, 13.0, 2.0]}
    - {kind: shelf, min: [2.0, 16.0, 0.0], max: [13.0, 17.0, 2.0]}
    - {kind: shelf, min: [16.0, 16.0, 0.0], max: [28.0, 17.0, 2.0]}
    - {kind: table, min: [14.0, 9.0, 0.0], max: [15.5, 11.0, 0.75]}
robot:
  camera_height: 1.4
  clearance: 0.25
  speed: 0.8
  viewpoint_spacing: 1.5
camera:
  pans_deg: 8
  tilts_deg: [-40, -20, 0]
  zooms_deg: [[60, 45], [40, 30], [24, 18]]
  reference_zoom_deg: [60, 45]
  pan_rate_deg: 90
  tilt_rate_deg: 60
  zoom_time: 0.4
  picture_time: 0.2
  update_time: 0.1
recognizers:
  - name: fast
    time: 0.5
    effective_fraction: 0.5
    detection: {kind: analytic, peak: 0.6, near: 0.3, far: 3.0, border_falloff: 0.4}
  - name: accurate
    time: 2.0
    effective_fraction: 0.5
    detection: {kind: analytic, peak: 0.9, near: 0.3, far: 4.0, border_falloff: 0.2}
target:
  p_out: 0.05
  surface_weights: {floor: 1.0, table: 4.0, shelf: 6.0}
agents:
  count: 8
  priors: {reliability: 0.7, p_out: 0.1}
  starts: random
budget: 120.0
