# The out-of-distribution suite (evaluate.py suite): named variants that no shipped model
# trained on. Each entry is a shipped scenario and overrides merged into it, validated like a
# scenario file. The pretrained PPO trained on office_procgen's *train* layouts; every entry
# here is on other layouts or changes the model. `python evaluate.py suite --list` lists them.
test_layouts:
  scenario: office_procgen
  override: {layouts: {split: test}}
  about: the 64 held-out test layouts (the reference of the suite)
reliable_priors:
  scenario: office_procgen
  override: {layouts: {split: test}, agents: {priors: {reliability: 1.0, p_out: 0.05}}}
  about: every agent's prior is the truth
misleading_priors:
  scenario: office_procgen
  override: {layouts: {split: test}, agents: {priors: {reliability: 0.2, p_out: 0.1}}}
  about: priors mostly a misleading map (reliability 0.2)
floor_target:
  scenario: office_procgen
  override: {layouts: {split: test}, target: {surface_weights: {floor: 6.0, table: 1.0, shelf: 1.0}}}
  about: the target mostly on the floor, the priors' furniture bias wrong
short_budget:
  scenario: office_procgen
  override: {layouts: {split: test}, budget: 20.0}
  about: K = 20 s instead of 60
slow_robots:
  scenario: office_procgen
  override: {layouts: {split: test}, robot: {speed: 0.2}}
  about: robots at 0.2 m/s instead of 0.5
five_rooms:
  scenario: office_procgen
  override: {layouts: {split: test, count: 16, rooms: 5}}
  about: 16 test layouts of five rooms instead of three
heavy_clutter:
  scenario: office_procgen
  override: {layouts: {split: test, count: 16, tables_per_room: 4, shelves_per_room: 2}}
  about: 16 test layouts with twice the furniture
weak_recognizers:
  scenario: office_procgen
  override:
    layouts: {split: test}
    recognizers:
      - {name: fast, time: 0.5, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.3, near: 0.3, far: 3.0, border_falloff: 0.4}}
      - {name: accurate, time: 2.0, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.5, near: 0.3, far: 4.0, border_falloff: 0.2}}
  about: both recognizers' peak detection halved
fast_weak_recognizer:
  scenario: office_procgen
  override:
    layouts: {split: test}
    recognizers:
      - {name: fast, time: 0.15, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.2, near: 0.3, far: 2.0, border_falloff: 0.4}}
      - {name: accurate, time: 3.0, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.95, near: 0.3, far: 4.0, border_falloff: 0.2}}
  about: a very fast, weak, short-sighted recognizer beside a slow, sharp one
delayed_channel:
  scenario: office_procgen
  override: {layouts: {split: test}, communication: {delay: 5.0}}
  about: broadcasts arrive 5 s late, so "unexamined by teammates" is stale
hetero_team:
  scenario: office_hetero
  override: {}
  about: office with robots of four speeds
far_room:
  scenario: far_room
  override: {}
  about: the likely room far from the starts, behind slow travel (built against P / t)
far_room_slow:
  scenario: far_room
  override:
    agents: {starts: [[0.5, 0.5], [0.5, 2.5], [0.5, 4.5], [0.5, 6.5]]}
    robot: {speed: 0.1}
    budget: 120.0
  about: far_room with every robot at the far wall, at 0.1 m/s, K = 120 s
far_room_bait:
  scenario: far_room
  override:
    agents: {starts: [[0.5, 0.5], [0.5, 2.5], [0.5, 4.5], [0.5, 6.5]]}
    robot: {speed: 0.15}
    budget: 90.0
    target: {surface_weights: {floor: 0.02, table: 3.0, shelf: 20.0}}
  about: far_room_slow at 0.15 m/s, K = 90 s, with a likelier table beside the starts as bait
