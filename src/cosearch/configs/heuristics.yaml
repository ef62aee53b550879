# Parameters of the heuristic policies (agents/heuristics.py). Unknown keys are errors.
# A section sets what differs from the defaults, which are written once, in GreedyParams and
# PaperParams: the paper's published values (w1 = 1, w2 = 0.002 per examined cell count,
# w3 = 0.01 per metre, eq (5) and (8); move_fraction 0.25; delta = 0.8, the learning rate of
# the distance weights w_ij).
greedy: {}
paper: {}
# Tuned values (policies greedy_tuned, paper_tuned): optuna 5.1.0 TPE (sampler seed 0), trial
# 0 = the defaults, objective = mean exact J over the same 60 episodes of object_search_v1
# on office_procgen's train layouts, seeds 100000..100059 (never used for testing):
#   python train.py tune --policy greedy --trials 20 --episodes 60   (J 0.5094 -> 0.5386)
#   python train.py tune --policy paper --trials 60 --episodes 60    (J 0.4536 -> 0.5365)
#   python train.py tune --policy paper_norm --trials 60 --episodes 60  (J 0.5022 -> 0.5102;
#   ES(f), E_s(x, y) as the examined fraction of the cells, policy paper_norm_tuned)
greedy_tuned:
  move_fraction: 0.06132
paper_tuned:
  w1: 1.351
  w2: 3.878e-05
  w3: 0.1033
  move_fraction: 0.09456
paper_norm_tuned:
  w1: 7.08
  w2: 0.1143
  w3: 0.4163
  move_fraction: 0.573
# The linear feature rule (policy linear_tuned, agents/rules.py): a weight per action feature
# on top of rate's 1 (all zero, trial 0, is the rate rule); tuned as above, 60 trials x 60
# episodes (seeds 100000..100059, office_procgen's train layouts), 281 s:
#   python train.py tune --policy linear --trials 60 --episodes 60   (J 0.6072 -> 0.6109)
linear_tuned:
  p_own: 0.3812
  p_new: 0.1154
  log_p_new: -0.9615
  time: -0.5109
  sensible: 0.2961
  closer: 0.3587
