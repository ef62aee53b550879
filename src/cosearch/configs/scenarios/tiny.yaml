# A few dozen cells and two agents: for exact reference computations and fast tests.
# Lengths in metres, times in seconds, angles in degrees.
name: tiny
region:
  size: [3.0, 2.0, 1.5]     # x, y, z -> 6 x 4 x 3 cells
  cell_size: 0.5
  furniture:
    - {kind: table, min: [1.0, 1.0, 0.0], max: [1.5, 1.5, 0.5]}
robot:
  camera_height: 0.9
  clearance: 0.0
  speed: 0.5
  viewpoint_spacing: 1.0
camera:
  pans_deg: 4               # a count: 0, 90, 180, 270
  tilts_deg: [-30, 0]
  zooms_deg: [[60, 45], [30, 22.5]]
  reference_zoom_deg: [60, 45]
  pan_rate_deg: 90
  tilt_rate_deg: 90
  zoom_time: 0.5
  picture_time: 0.2
  update_time: 0.1
recognizers:
  - name: fast
    time: 0.5
    effective_fraction: 0.5
    detection: {kind: analytic, peak: 0.8, near: 0.2, far: 2.5, border_falloff: 0.3}
target:
  p_out: 0.1
  surface_weights: {floor: 1.0, table: 3.0}
agents:
  count: 2
  priors: {reliability: 1.0, p_out: 0.2}
  starts: [[0.75, 0.75], [2.75, 1.25]]
budget: 20.0
