# Parameters of the heuristic policies (agents/heuristics.py). Unknown keys are errors.
greedy:
  move_fraction: 0.25     # move when the best look here < this x best S_prob elsewhere
paper:
  w1: 1.0                 # eq (5), (8): weight of P(f) and of S_prob(x, y)
  w2: 0.002               # eq (5), (8): weight of ES(f) and E_s(x, y), per examined cell count
  w3: 0.01                # eq (8): weight of D(x, y), per metre
  move_fraction: 0.25
  delta: 0.8              # learning rate of the distance weights w_ij (paper's delta)
