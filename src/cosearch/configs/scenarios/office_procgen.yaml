# office's team, camera and recognizers in procedural offices: each episode draws one of
# `layouts.count` seeded random layouts of `layouts.split` (train or test: disjoint sets).
# Evaluate on the held-out set with --override "{layouts: {split: test}}".
name: office_procgen
region:
  size: [10.0, 7.5, 2.5]
  cell_size: 0.25
layouts: {split: train, count: 64, seed: 0, rooms: 3, tables_per_room: 2, shelves_per_room: 1}
robot:
  camera_height: 1.4
  clearance: 0.25
  speed: 0.5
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
  surface_weights: {floor: 1.0, table: 6.0, shelf: 4.0}
agents:
  count: 4
  priors: {reliability: 0.7, p_out: 0.1}
  starts: random
budget: 60.0
