# Built against the rate rule P(f) / t(f) (the out-of-distribution suite): a team of four
# starts between two bare-floored rooms at the ends of a 16 m building, each room with one
# long shelf where the target most likely is, behind a doorway and slow travel (0.15 m/s).
# Quick looks near the middle have the best P / t one step ahead; the mass is split between
# the two ends, so the team must split and commit.
# Lengths in metres, times in seconds, angles in degrees.
name: two_wings
region:
  size: [16.0, 5.0, 2.5]
  cell_size: 0.25
  walls:
    - {start: [5.125, 0.0], end: [5.125, 5.0], thickness: 0.25, doors: [[2.0, 3.0]], door_height: 2.0}
    - {start: [10.875, 0.0], end: [10.875, 5.0], thickness: 0.25, doors: [[2.0, 3.0]], door_height: 2.0}
  furniture:
    - {kind: table, min: [7.0, 0.0, 0.0], max: [9.0, 0.75, 0.75]}
    - {kind: table, min: [7.0, 4.25, 0.0], max: [9.0, 5.0, 0.75]}
    - {kind: shelf, min: [0.0, 0.5, 0.0], max: [0.5, 4.5, 1.75]}
    - {kind: shelf, min: [15.5, 0.5, 0.0], max: [16.0, 4.5, 1.75]}
robot:
  camera_height: 1.4
  clearance: 0.25
  speed: 0.15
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
  surface_weights: {floor: 0.02, table: 1.0, shelf: 20.0}
agents:
  count: 4
  priors: {reliability: 0.7, p_out: 0.1}
  starts: [[7.5, 2.0], [8.5, 2.0], [7.5, 3.0], [8.5, 3.0]]
budget: 120.0
