# Built against the one-step rules (the traps suite, suite_traps.yaml): a 16 m building whose middle room,
# where the team starts, holds nearly nothing, with a likely room at each end behind a
# doorway and slow travel. The team should split, one robot to each wing; quick nearby
# looks have the best P / t one step ahead, yet are worth little.
# Lengths in metres, times in seconds, angles in degrees.
name: two_wings
region:
  size: [16.0, 7.5, 2.5]    # x, y, z -> 64 x 30 x 10 cells
  cell_size: 0.25
  walls:
    - {start: [5.125, 0.0], end: [5.125, 7.5], thickness: 0.25, doors: [[3.0, 4.25]], door_height: 2.0}
    - {start: [10.875, 0.0], end: [10.875, 7.5], thickness: 0.25, doors: [[3.0, 4.25]], door_height: 2.0}
  furniture:
    - {kind: table, min: [7.25, 1.0, 0.0], max: [8.75, 1.75, 0.75]}
    - {kind: shelf, min: [0.0, 0.5, 0.0], max: [0.5, 2.5, 1.75]}
    - {kind: shelf, min: [0.0, 5.0, 0.0], max: [0.5, 7.0, 1.75]}
    - {kind: shelf, min: [15.5, 0.5, 0.0], max: [16.0, 2.5, 1.75]}
    - {kind: shelf, min: [15.5, 5.0, 0.0], max: [16.0, 7.0, 1.75]}
robot:
  camera_height: 1.4
  clearance: 0.25
  speed: 0.25
  viewpoint_spacing: 1.0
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
  surface_weights: {floor: 0.02, table: 0.5, shelf: 20.0}
agents:
  count: 2
  priors: {reliability: 0.7, p_out: 0.1}
  starts: [[7.5, 3.5], [8.5, 3.5]]
budget: 90.0
