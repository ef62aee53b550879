# office with a heterogeneous team: two slow robots (0.2 m/s) and two fast ones (1.0 m/s),
# for the paper's learned distance weights w_ij (benchmarks/distance_weights.py).
# Lengths in metres, times in seconds, angles in degrees.
name: office_hetero
region:
  size: [10.0, 7.5, 2.5]    # x, y, z -> 40 x 30 x 10 cells
  cell_size: 0.25
  walls:
    - {start: [5.125, 0.0], end: [5.125, 7.5], thickness: 0.25, doors: [[3.0, 4.25]], door_height: 2.0}
  furniture:
    - {kind: table, min: [1.0, 1.0, 0.0], max: [2.5, 1.75, 0.75]}
    - {kind: table, min: [1.0, 4.5, 0.0], max: [2.5, 5.25, 0.75]}
    - {kind: shelf, min: [3.0, 7.0, 0.0], max: [4.5, 7.5, 1.25]}
    - {kind: table, min: [6.5, 2.0, 0.0], max: [8.0, 3.0, 0.75]}
    - {kind: table, min: [7.0, 5.0, 0.0], max: [9.0, 5.75, 0.75]}
    - {kind: shelf, min: [9.5, 0.5, 0.0], max: [10.0, 2.5, 1.75]}
robot:
  camera_height: 1.4
  clearance: 0.25
  speed: 0.5
  viewpoint_spacing: 1.0
camera:
  pans_deg: 8               # a count: every 45 degrees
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
  surface_weights: {floor: 1.0, table: 6.0, shelf: 4.0}
agents:
  count: 4
  priors: {reliability: 0.7, p_out: 0.1}
  starts: random
  speeds: [0.2, 0.2, 1.0, 1.0]   # m/s per robot (robot.speed is the default for all)
budget: 60.0
