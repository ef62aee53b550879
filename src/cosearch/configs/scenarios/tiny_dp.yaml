# Two rooms with one fixed viewpoint each and instant pan/tilt/zoom, so every look has a
# fixed time: the instance on which the exact DP optimum of P[F] (cosearch.limits) is the
# true optimum of the env. Lengths in metres, times in seconds, angles in degrees.
name: tiny_dp
region:
  size: [4.0, 2.0, 1.5]     # 8 x 4 x 3 cells
  cell_size: 0.5
  walls:
    - {start: [2.25, 0.0], end: [2.25, 2.0], thickness: 0.5}
  furniture:
    - {kind: table, min: [1.0, 1.0, 0.0], max: [1.5, 1.5, 0.5]}
    - {kind: table, min: [3.0, 0.0, 0.0], max: [3.5, 0.5, 0.5]}
robot:
  camera_height: 0.9
  clearance: 0.0
  speed: 0.5
  viewpoint_spacing: 1.5    # lattice points at x = 0.75 and 3.75 only, split by the wall
camera:
  pans_deg: 4
  tilts_deg: [-30, 0]
  zooms_deg: [[60, 45], [30, 22.5]]
  reference_zoom_deg: [60, 45]
  pan_rate_deg: 1.0e+9
  tilt_rate_deg: 1.0e+9
  zoom_time: 0.0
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
  starts: [[0.75, 0.75], [3.75, 0.75]]
budget: 3.3
