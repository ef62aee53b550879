# The traps suite (evaluate.py suite --suite traps): scenarios built so that the one-step
# rules fail, where a team must commit to long travel before its looks pay. Validated like
# the out-of-distribution suite (suite.yaml); no shipped model trained on any of them. The
# fixed-size pretrained PPO runs only on a team of four on office's 40 x 30 footprint, so
# these (teams of one and two, a 16 m building) are beyond it: they are the planners' and
# the rules' ground. The entries were chosen on seeds 1000-1005 (6 episodes each; the
# table runs seeds 0-19), from far_room's 2-robot variants, a lone robot and two_wings.
pair_far_room:
  scenario: far_room
  override: {agents: {count: 2, starts: [[0.5, 0.5], [0.5, 6.5]]}}
  about: far_room with a team of two in the empty room
pair_far_wall_slow:
  scenario: far_room
  override:
    agents: {count: 2, starts: [[0.5, 0.5], [0.5, 6.5]]}
    robot: {speed: 0.1}
    budget: 120.0
  about: two robots at the far wall, 0.1 m/s, K = 120 s
pair_bait:
  scenario: far_room
  override:
    agents: {count: 2, starts: [[0.5, 0.5], [0.5, 6.5]]}
    robot: {speed: 0.15}
    budget: 90.0
    target: {surface_weights: {floor: 0.02, table: 3.0, shelf: 20.0}}
  about: two robots at the far wall, 0.15 m/s, K = 90 s, a likelier table beside them
solo_far_room:
  scenario: far_room
  override: {agents: {count: 1, starts: [[0.5, 3.5]]}, budget: 90.0}
  about: one robot at the far wall of far_room, K = 90 s
two_wings:
  scenario: two_wings
  override: {}
  about: two robots in the empty middle room of a 16 m building, a likely room at each end
