# The default office run (office_ppo.yaml) in under three minutes on a quiet 2-core machine:
# 100,000 decisions on two torch threads. On that machine it trained in 137-142 s in six
# runs (seeds 0-5) and reached the 500k default run's J on average (docs/results.md: 0.680
# [0.673, 0.687] over seeds against 0.684 on 200 held-out episodes; seed 4 0.017 below).
# Two threads need both cores to themselves: beside another busy process they ran slower
# than one (docs/usage.md), so run several seeds one after another, or use office_ppo.yaml.
total_timesteps: 100000
threads: 2
